"""The steady start's pedal search is done once per car, speed and grade in a process
(``plant._SETTLED``): a second car started the same way gets exactly the state the search
gives, and any change of what the search depends on searches again."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import plant
from ua_sumo.vehicle.params import midsize_sedan
from ua_sumo.vehicle.plant import Vehicle


@pytest.fixture
def steps(monkeypatch):
    """The count of plant steps run (the search runs 1700 of them)."""
    count = {"n": 0}
    step = Vehicle.step

    def counted(self, inp, dt_s):
        count["n"] += 1
        return step(self, inp, dt_s)

    monkeypatch.setattr(Vehicle, "step", counted)
    monkeypatch.setattr(plant, "_SETTLED", {})
    return count


def _values(out) -> np.ndarray:
    """Every field of a ``PlantOutput`` (the per-wheel arrays included) as one row."""
    return np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)) for v in
                           dataclasses.astuple(out)])  # fmt: skip


def _drive(car: Vehicle, n: int = 150) -> np.ndarray:
    """Outputs of ``n`` steps through a gas step, braking and steering."""
    rows = []
    for i in range(n):
        inp = PlantInput(0.6 if i < 60 else 0.0, 0.0 if i < 90 else 0.5, 0.02 * (i > 30), 0.02)
        rows.append(_values(car.step(inp, 0.02)))
    return np.array(rows)


def test_second_start_is_the_searched_state(steps):
    first = Vehicle()
    out_first = first.reset(25.0, 0.02)
    searched = steps["n"]
    assert searched > 1000  # the bisection ran
    second = Vehicle()
    out_second = second.reset(25.0, 0.02)
    assert steps["n"] == searched  # taken, not searched again
    # The whole work array (state and the last sub-step's outputs), bit for bit.
    assert second._work.tobytes() == first._work.tobytes()
    np.testing.assert_array_equal(_values(out_second), _values(out_first))
    assert 0.0 < out_second.accel_pedal < 1.0
    np.testing.assert_array_equal(_drive(second), _drive(first))


def test_same_as_a_process_that_never_searched_before(steps):
    taken = Vehicle()
    taken.reset(25.0, 0.02)
    taken = Vehicle()
    taken.reset(25.0, 0.02)  # from the memo
    plant._SETTLED.clear()
    fresh = Vehicle()
    fresh.reset(25.0, 0.02)  # searched
    assert taken._work.tobytes() == fresh._work.tobytes()
    np.testing.assert_array_equal(_drive(taken), _drive(fresh))


@pytest.mark.parametrize(
    "change",
    [
        lambda: (Vehicle(), 25.0, 0.03),  # grade
        lambda: (Vehicle(), 24.0, 0.02),  # speed
        lambda: (  # the car
            Vehicle(dataclasses.replace(midsize_sedan(), substep_s=0.002)),
            25.0,
            0.02,
        ),
    ],
)
def test_any_change_searches_again(steps, change):
    Vehicle().reset(25.0, 0.02)
    before = steps["n"]
    car, speed, grade = change()
    car.reset(speed, grade)
    assert steps["n"] > before + 1000
    assert car.state.vx_mps == pytest.approx(speed, abs=1e-12)


def test_memo_is_bounded(steps):
    for i in range(plant._SETTLED_MAX + 3):
        Vehicle().reset(20.0 + 0.1 * i, 0.0)
        assert len(plant._SETTLED) <= plant._SETTLED_MAX
