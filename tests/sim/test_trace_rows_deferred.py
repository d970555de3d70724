"""The trace recorder keeps each tick's records and builds the rows when a frame is asked for:
the rows must be those read at the tick itself, column by column, across a fault's changing
labels, a detector, a mitigation, sensors, and a frame asked for in the middle of a run."""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
import pytest

from ua_sumo.components import Detection
from ua_sumo.drivers.simple_follower import SimpleFollower, SimpleFollowerParams
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import EgoPose
from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
from ua_sumo.sim.observers import TraceRecorder
from ua_sumo.sim.scripted import LeadTraceWorld
from ua_sumo.trace import Column
from ua_sumo.vehicle import make_plant

DT = 0.02


class Score:
    """A detector whose score is the measured acceleration (a value that moves every tick);
    its columns come as a dict, or as a read-only view of one where the score is positive
    (the recorder merges a view's copy)."""

    name = "sc"
    columns = (
        Column("sc_warning", "bool", "-", "warning"),
        Column("sc_score", "f8", "m/s^2", "score"),
        Column("sc_speed", "f8", "m/s", "measured speed"),
    )

    def reset(self, rng):
        pass

    def step(self, reading, snapshot, context):
        a = reading.long_accel_mps2
        values = {"sc_speed": reading.speed_mps}
        return Detection(a > 0.3, a, MappingProxyType(values) if a > 0 else values)


class Eager:
    """The reference: each tick's columns read from the tick's records at that tick."""

    def __init__(self, road) -> None:
        self.road = road
        self.rows: list[dict] = []

    def start(self, world, stacks) -> None:
        pass

    def step(self, steps) -> None:
        e = steps["ego"]
        p, snap, out = e.pose, e.snapshot, e.output
        x, y, z, _, _, _ = self.road.frame_at(p.s_m, p.lateral_m)
        lead = snap.leader
        row = {
            "time_s": e.time_s, "step": e.step, "s_m": p.s_m, "lateral_m": p.lateral_m,
            "heading_rad": p.heading_rad, "x_m": x, "y_m": y, "z_m": z,
            "lane": self.road.lane_of(p.lateral_m), "grade": snap.grade,
            "curvature_1pm": snap.curvature_1pm, "speed_mps": out.speed_mps,
            "vx_mps": out.vx_mps, "vy_mps": out.vy_mps, "vz_mps": out.vz_mps,
            "accel_mps2": out.long_accel_mps2, "yaw_rate_radps": out.yaw_rate_radps,
            "accel_pedal_cmd": e.command.accel_pedal, "brake_pedal_cmd": e.command.brake_pedal,
            "steering_wheel_rad": e.command.steering_wheel_rad,
            "accel_pedal": e.faulted.accel_pedal, "brake_pedal": e.faulted.brake_pedal,
            "throttle": out.throttle, "engine_rpm": out.engine_rpm, "gear": out.gear,
            "engine_torque_nm": out.engine_torque_nm, "brake_torque_nm": out.brake_torque_nm,
            "leader_id": "" if lead is None else lead.vehicle_id,
            "leader_gap_m": math.nan if lead is None else lead.gap_m,
            "leader_speed_mps": math.nan if lead is None else lead.speed_mps,
            "sumo_speed_mps": snap.sumo_speed_mps, "collision": bool(e.collisions),
            "sc_warning": e.detections["sc"].warning, "sc_score": e.detections["sc"].score,
            **e.detections["sc"].values, **e.mitigation_values,
            **e.label.as_row(), **e.reading.as_row(),
        }  # fmt: skip
        self.rows.append(row)


class Peek:
    """Asks the recorder for its frame after tick ``at`` (the recorder then goes on)."""

    def __init__(self, rec: TraceRecorder, at: int | None) -> None:
        self.rec, self.at, self.middle = rec, at, None

    def start(self, world, stacks) -> None:
        pass

    def step(self, steps) -> None:
        if steps["ego"].step + 1 == self.at:
            self.middle = self.rec.frame("ego")


def _run(seconds: float, split_at: int | None = None, capacity: int | None = None):
    n = round(seconds / DT)
    t = np.arange(n + 1) * DT
    world = LeadTraceWorld(100.0 + 40.0 + 4.5 + 20.0 * t, np.full(n + 1, 20.0), 4.5, DT)
    sensors = SensorSuite(SensorParams())
    sensors.reset(np.random.default_rng(3))
    ua = FaultConfig(kind="ua_square", start_s=1.0, square_amplitude=0.5, square_on_s=1.5)
    fault = build_fault(ua, horizon_s=seconds)
    fault.reset(np.random.default_rng(1))
    stack = EgoStack(
        "ego", make_plant("vehicle"), SimpleFollower(SimpleFollowerParams(desired_speed_mps=20.0)),
        EgoPose(97.6, world.road.lane_lateral_m(0), 0.0, 20.0), sensors=sensors,
        detectors=(Score(),), fault=fault,
    )  # fmt: skip
    rec, eager = TraceRecorder(n if capacity is None else capacity), Eager(world.road)
    start_egos(world, [stack])
    peek = Peek(rec, split_at)
    run_loop(world, [stack], n, [rec, eager, peek])
    return rec.frame("ego"), eager.rows, peek.middle


@pytest.mark.parametrize("split_at", [None, 70])
def test_deferred_rows_equal_the_rows_read_at_each_tick(split_at):
    frame, rows, middle = _run(4.0, split_at)
    assert len(frame) == len(rows) == 200
    assert frame["ua_active"].any() and not frame["ua_active"].all()  # labels change
    assert (frame["sc_score"] > 0).any() and (frame["sc_score"] <= 0).any()  # views and dicts
    for name in rows[0]:
        want = [r[name] for r in rows]
        got = frame[name].tolist()
        if isinstance(want[0], str):
            assert got == want, name
        else:
            np.testing.assert_array_equal(np.array(got, float), np.array(want, float), name)
    if middle is not None:  # a frame asked for mid-run holds the ticks so far, unchanged
        assert len(middle) == split_at
        assert middle.equals(frame.iloc[:split_at].reset_index(drop=True))


def test_a_full_recorder_refuses_a_tick():
    with pytest.raises(IndexError, match="full"):
        _run(0.4, capacity=19)
