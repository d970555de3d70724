"""The full vehicle's output: each per-wheel array is its own block of the last sub-step's
outputs, and a later step leaves an earlier output unchanged."""

import numpy as np

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle import _kernel as k


def test_wheel_arrays_are_the_aux_blocks_and_outlive_the_next_step():
    car = Vehicle()
    car.reset(15.0, 0.02)
    first = car.step(PlantInput(0.4, 0.0, 0.1, 0.02), STEP_S)
    aux = car._aux.copy()
    for name, start in (("tyre_fx_n", k.A_FX0), ("tyre_fy_n", k.A_FY0),
                        ("tyre_fz_n", k.A_FZ0), ("wheel_torque_nm", k.A_TW0)):  # fmt: skip
        assert np.array_equal(getattr(first, name), aux[start : start + 4]), name
    kept = {n: getattr(first, n).copy() for n in ("tyre_fx_n", "tyre_fz_n", "wheel_torque_nm")}
    second = car.step(PlantInput(0.0, 0.6, -0.1, 0.02), STEP_S)
    for name, values in kept.items():
        assert np.array_equal(getattr(first, name), values), name
        assert not np.array_equal(getattr(second, name), values), name
    assert first.brake_torque_nm == 0.0 < second.brake_torque_nm
