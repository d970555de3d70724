"""The one loop: the fault, a mitigation and a detector each visibly reach the car and the
trace; several egos share one world and see each other; the scripted world's platoon."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from ua_sumo.components import Detection
from ua_sumo.datasets.car_following import CarFollowingParams, run_car
from ua_sumo.drivers.simple_follower import SimpleFollower, SimpleFollowerParams
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import EgoPose
from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds, run_episode
from ua_sumo.sim.loop import EgoStack, TraceSource, run_loop, start_egos
from ua_sumo.sim.observers import TraceRecorder
from ua_sumo.sim.scripted import LeadTraceWorld
from ua_sumo.sim.sumo_world import SumoParams
from ua_sumo.sim.traffic import TrafficParams
from ua_sumo.trace import COLUMNS, Column, TraceBuffer, columns
from ua_sumo.vehicle import make_plant

DT = 0.02
UA = FaultConfig(kind="ua_square", start_s=3.0, square_amplitude=0.5, square_on_s=3.0)
"""One UA pulse of 0.5 pedal from 3 s to 6 s (period 15 s)."""


class ThrottleCut:
    """A mitigation that cuts the engine from ``at_s`` on (what brake assist does)."""

    name = "cut"
    columns = (Column("cut_engine_cut", "bool", "-", "engine power cut"),)

    def __init__(self, at_s: float) -> None:
        self.at_s = at_s
        self.t = 0.0

    def reset(self, rng):
        self.t = 0.0

    def step(self, plant_input, command, last_detections, last_output):
        self.t += DT
        cut = self.t > self.at_s
        inp = dataclasses.replace(plant_input, throttle_limit=0.0) if cut else plant_input
        return inp, {"cut_engine_cut": cut}


class AccelThreshold:
    """A detector that warns when the measured acceleration exceeds a threshold."""

    name = "thr"
    columns = (
        Column("thr_warning", "bool", "-", "warning"),
        Column("thr_score", "f8", "m/s^2", "measured acceleration"),
        Column("thr_engine_cut_seen", "bool", "-", "the context said the engine is cut"),
    )

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold

    def reset(self, rng):
        pass

    def step(self, reading, snapshot, context):
        a = reading.long_accel_mps2
        seen = bool(context.get("cut_engine_cut", False))
        return Detection(a > self.threshold, a, {"thr_engine_cut_seen": seen})


def _lead(seconds: float, speed: float = 20.0, gap: float = 40.0):
    n = round(seconds / DT)
    t = np.arange(n + 1) * DT
    front = 100.0 + gap + 4.5 + speed * t
    return front, np.full(n + 1, speed)


def _scripted_run(seconds, fault=None, mitigation=None, detectors=(), speed=20.0):
    front, v = _lead(seconds, speed)
    world = LeadTraceWorld(front, v, 4.5, DT)
    sensors = SensorSuite(SensorParams())
    sensors.reset(np.random.default_rng(3))
    kw = {"fault": fault} if fault is not None else {}
    if mitigation is not None:
        kw["mitigation"] = mitigation
    stack = EgoStack(
        "ego",
        make_plant("vehicle"),
        SimpleFollower(SimpleFollowerParams(desired_speed_mps=speed)),
        EgoPose(100.0 - 2.4, world.road.lane_lateral_m(0), 0.0, speed),
        sensors=sensors,
        detectors=tuple(detectors),
        **kw,
    )
    n = round(seconds / DT)
    rec = TraceRecorder(n)
    start_egos(world, [stack])
    result = run_loop(world, [stack], n, [rec])
    return rec.frame("ego"), result


def _ua_fault(seconds):
    fault = build_fault(UA, horizon_s=seconds)
    fault.reset(np.random.default_rng(1))
    return fault


def test_ua_reaches_the_full_vehicle_in_the_scripted_world():
    base, _ = _scripted_run(8.0)
    ua, _ = _scripted_run(8.0, fault=_ua_fault(8.0))
    before = base["time_s"] <= 3.0
    physics = ["speed_mps", "accel_mps2", "engine_torque_nm", "accel_pedal_cmd", "s_m"]
    pd.testing.assert_frame_equal(base.loc[before, physics], ua.loc[before, physics])
    during = (ua["time_s"] > 3.5) & (ua["time_s"] < 6.0)
    assert ua.loc[during, "ua_active"].all() and not base["ua_active"].any()
    np.testing.assert_allclose(
        ua.loc[during, "accel_pedal"] - ua.loc[during, "accel_pedal_cmd"], 0.5, atol=1e-9
    )
    # The car pulls with the fault: torque, acceleration and speed well above the fault-free run.
    assert (ua.loc[during, "engine_torque_nm"] - base.loc[during, "engine_torque_nm"]).mean() > 40
    # The engine, converter and gearbox lag: the pull builds over half a second.
    first = (ua["time_s"] > 3.5) & (ua["time_s"] < 4.5)
    assert (ua.loc[first, "accel_mps2"] - base.loc[first, "accel_mps2"]).mean() > 0.5
    at6 = ua["time_s"].sub(6.0).abs().idxmin()
    assert ua.loc[at6, "speed_mps"] - base.loc[at6, "speed_mps"] > 0.5


def test_a_throttle_cut_reaches_the_plant_and_the_trace():
    free, _ = _scripted_run(6.0, fault=_ua_fault(6.0))
    cut, _ = _scripted_run(6.0, fault=_ua_fault(6.0), mitigation=ThrottleCut(3.5))
    assert "cut_engine_cut" in cut and "cut_engine_cut" not in free
    on = cut["cut_engine_cut"]
    assert not on[cut["time_s"] < 3.4].any() and on[cut["time_s"] > 3.6].all()
    late = cut["time_s"] > 4.5
    assert (cut.loc[late, "throttle"] < 0.02).all() and (free.loc[late, "throttle"] > 0.2).all()
    assert (free.loc[late, "engine_torque_nm"] - cut.loc[late, "engine_torque_nm"]).min() > 40
    assert free["speed_mps"].iloc[-1] - cut["speed_mps"].iloc[-1] > 0.5


def test_a_detector_flag_reaches_the_trace_and_sees_the_mitigation():
    det = AccelThreshold(0.3)
    tr, _ = _scripted_run(6.0, fault=_ua_fault(6.0), mitigation=ThrottleCut(4.5), detectors=[det])
    expected = tr["meas_long_accel_mps2"] > 0.3
    pd.testing.assert_series_equal(tr["thr_warning"], expected, check_names=False)
    np.testing.assert_array_equal(tr["thr_score"], tr["meas_long_accel_mps2"])
    assert tr.loc[tr["time_s"] > 3.3, "thr_warning"].any()  # UA sets it off
    # The detector of a tick sees that tick's mitigation state.
    pd.testing.assert_series_equal(tr["thr_engine_cut_seen"], tr["cut_engine_cut"],
                                   check_names=False)  # fmt: skip


def test_the_platoon_behind_a_lead_sees_each_other():
    """Two egos behind the scripted lead: each sees the car directly ahead; a UA on the front
    ego reaches the rear one only through the gap it closes."""

    def run(front_fault):
        front, v = _lead(10.0, 20.0, gap=40.0)
        world = LeadTraceWorld(front, v, 4.5, DT)
        lane = world.road.lane_lateral_m(0)
        stacks = []
        for ego_id, s, fault in (("ego", 60.0, None), ("ego1", 100.0, front_fault)):
            kw = {"fault": fault} if fault is not None else {}
            stacks.append(
                EgoStack(ego_id, make_plant("vehicle"),
                         SimpleFollower(SimpleFollowerParams(desired_speed_mps=20.0)),
                         EgoPose(s, lane, 0.0, 20.0), **kw)
            )  # fmt: skip
        rec = TraceRecorder(500)
        start_egos(world, stacks)
        first = world.snapshots()
        run_loop(world, stacks, 500, [rec])
        return first, rec.frame("ego"), rec.frame("ego1")

    first, rear, front_ego = run(None)
    assert first["ego"].leader.vehicle_id == "ego1"
    assert first["ego"].leader.gap_m == pytest.approx(40.0 - 4.8)
    assert first["ego1"].leader.vehicle_id == "lead" and first["ego1"].follower.vehicle_id == "ego"
    _, rear_ua, front_ua = run(_ua_fault(10.0))
    at6 = front_ua["time_s"].sub(6.0).abs().idxmin()
    assert front_ua["speed_mps"].iloc[at6] - front_ego["speed_mps"].iloc[at6] > 0.5
    # The rear ego's own inputs are untouched; it reacts to the leader ego pulling away.
    pre = rear["time_s"] <= 3.02
    pd.testing.assert_frame_equal(rear[pre], rear_ua[pre])
    assert not rear_ua["ua_active"].any()
    assert (rear_ua["leader_gap_m"] - rear["leader_gap_m"]).iloc[-1] > 0.3
    assert not rear_ua["accel_pedal_cmd"].equals(rear["accel_pedal_cmd"])


def test_car_following_ua_points_show_the_acceleration_the_fault_implies():
    """The data set's UA points: the same car with and without the fault (same seeds)."""
    p = CarFollowingParams(points=40, lead_traces=("hwfet",))
    fault = FaultConfig(kind="ua_square", start_s=10.0, square_amplitude=0.4, square_on_s=3.0)

    def car(faults):
        rngs = [np.random.default_rng(s) for s in (5, 6, 7)]
        return run_car(p, faults, SensorParams(), 0, *rngs).points

    base, ua = car(FaultConfig()), car(fault)
    hit = ua["ua_active"]
    assert hit.sum() >= 6 and not base["ua_active"].any()
    # The point just after UA starts acting: the ECU's pedal 0.4 above the driver's; the car
    # accelerates harder than it would have.
    np.testing.assert_allclose(
        (ua["accel_pedal"] - ua["accel_pedal_cmd"])[hit & (ua["ua_active_fraction"] == 1.0)],
        0.4,
        atol=1e-9,
    )
    # The engine pulls with it at every UA point, and the car gains speed over the block
    # (the driver answers by lifting off, so the gain is in speed, not in every sample).
    full = hit & (ua["ua_active_fraction"] == 1.0)
    assert (ua.loc[full, "engine_torque_nm"] - base.loc[full, "engine_torque_nm"]).min() > 50.0
    last = np.flatnonzero(full.to_numpy())[2]
    assert ua["speed_mps"].iloc[last] - base["speed_mps"].iloc[last] > 0.8


@pytest.mark.sumo
def test_ua_on_vs_off_in_sumo_changes_speed_torque_and_the_drivers_reaction():
    # Cruising near its desired speed: the driver's pedal is low, so the 0.5 of UA tells.
    params = EpisodeParams(road="flat_hill", duration_s=9.0, ego_start_speed_mps=32.0)
    traffic = TrafficParams(density_veh_per_km_lane=2.0)
    seeds = EpisodeSeeds.of_episode(11, 0)
    base = run_episode(params, traffic, SumoParams(), seeds, faults=FaultConfig()).trace
    ua = run_episode(params, traffic, SumoParams(), seeds, faults=UA).trace
    pre = base["time_s"] <= 3.0
    pd.testing.assert_series_equal(base.loc[pre, "speed_mps"], ua.loc[pre, "speed_mps"])
    during = (ua["time_s"] > 3.2) & (ua["time_s"] < 4.0)
    assert (ua.loc[during, "engine_torque_nm"] - base.loc[during, "engine_torque_nm"]).mean() > 40
    assert (ua.loc[during, "accel_mps2"] - base.loc[during, "accel_mps2"]).mean() > 0.3
    reacted = ua.loc[ua["time_s"] > 3.0, "driver_reaction"] != "normal"
    assert reacted.any() and (base["driver_reaction"] == "normal").all()


@pytest.mark.sumo
def test_two_egos_in_sumo_see_each_other_with_the_right_gap_and_speed():
    params = EpisodeParams(
        road="oval_climb", duration_s=2.0, egos=2, ego_spacing_m=50.0, ego_start_speed_mps=20.0,
        driver="simple", competitor_answers=False,
    )  # fmt: skip
    traffic = TrafficParams(density_veh_per_km_lane=0.0)
    out = run_episode(params, traffic, SumoParams(), EpisodeSeeds.of_episode(3, 0))
    rear, front = out.trace, out.other_egos["ego1"]
    assert (rear["leader_id"] == "ego1").all()
    # SUMO's gap to the leader ego equals the gap of the two true poses.
    true_gap = front["s_m"].to_numpy()[:-1] - rear["s_m"].to_numpy()[:-1] - 4.8
    np.testing.assert_allclose(rear["leader_gap_m"].to_numpy()[1:], true_gap, atol=0.05)
    np.testing.assert_allclose(
        rear["leader_speed_mps"].to_numpy()[1:], front["speed_mps"].to_numpy()[:-1], atol=1e-6
    )
    assert (front["follower_gap_m"].iloc[1:] < 50.0).all()


def test_a_replayed_driver_reproduces_the_recorded_run_open_loop():
    """Replaying a recorded driver's pedals and steering gives the same run (the two runs of
    a with/without comparison then differ only by what acts after the driver)."""
    from ua_sumo.sim.scripted import ReplayDriver

    recorded, _ = _scripted_run(5.0, fault=_ua_fault(5.0))
    front, v = _lead(5.0)
    world = LeadTraceWorld(front, v, 4.5, DT)
    sensors = SensorSuite(SensorParams())
    sensors.reset(np.random.default_rng(3))
    stack = EgoStack(
        "ego", make_plant("vehicle"), ReplayDriver.from_trace(recorded),
        EgoPose(100.0 - 2.4, world.road.lane_lateral_m(0), 0.0, 20.0),
        sensors=sensors, fault=_ua_fault(5.0),
    )  # fmt: skip
    rec = TraceRecorder(250)
    start_egos(world, [stack])
    run_loop(world, [stack], 250, [rec])
    pd.testing.assert_frame_equal(rec.frame("ego"), recorded)


@pytest.mark.sumo
def test_background_traffic_leaves_room_for_every_ego():
    params = EpisodeParams(
        road="oval_climb", duration_s=3.0, egos=3, ego_spacing_m=40.0, ego_start_speed_mps=15.0,
        driver="simple", competitor_answers=False,
    )  # fmt: skip
    traffic = TrafficParams(density_veh_per_km_lane=20.0)
    out = run_episode(params, traffic, SumoParams(), EpisodeSeeds.of_episode(5, 0))
    traces = [out.trace, *out.other_egos.values()]
    assert len(traces) == 3 and len(out.trace) == 150
    for tr in traces:
        assert not tr["collision"].any()
        assert tr["leader_gap_m"].iloc[0] > 2.0 and tr["follower_gap_m"].iloc[0] > 2.0


def _row_as_before(road, e, source_values) -> dict:
    """The trace row as the recorder built it before its fixed part: one dict per tick."""
    pose, snap, cmd, inp, out = e.pose, e.snapshot, e.command, e.faulted, e.output
    x, y, z, _, _, _ = road.frame_at(pose.s_m, pose.lateral_m)
    row = {"time_s": e.time_s, "step": e.step, "x_m": x, "y_m": y, "z_m": z}
    row |= {k: getattr(pose, k) for k in ("s_m", "lateral_m", "heading_rad")}
    row |= {"lane": road.lane_of(pose.lateral_m), "accel_mps2": out.long_accel_mps2}
    row |= {k: getattr(snap, k) for k in ("grade", "curvature_1pm", "sumo_speed_mps")}
    row["sumo_lane"] = snap.sumo_lane_index
    for k in ("speed_mps", "vx_mps", "vy_mps", "vz_mps", "yaw_rate_radps", "throttle",
              "engine_rpm", "gear", "engine_torque_nm", "brake_torque_nm"):  # fmt: skip
        row[k] = getattr(out, k)
    for k in ("accel_pedal", "brake_pedal", "steering_wheel_rad"):
        row[k + ("_cmd" if k != "steering_wheel_rad" else "")] = getattr(cmd, k)
    row |= {"accel_pedal": inp.accel_pedal, "brake_pedal": inp.brake_pedal}
    for name, n in (("leader", snap.leader), ("follower", snap.follower)):
        row[f"{name}_gap_m"] = math.nan if n is None else n.gap_m
        row[f"{name}_speed_mps"] = math.nan if n is None else n.speed_mps
    row["leader_id"] = "" if snap.leader is None else snap.leader.vehicle_id
    for name, n in (("leader", snap.adjacent_leader), ("follower", snap.adjacent_follower)):
        row[f"adjacent_{name}_gap_m"] = math.nan if n is None else n.gap_m
    row["collision"] = bool(e.collisions)
    row["collision_with"] = ";".join(sorted({h.other_id for h in e.collisions}))
    row |= e.label.as_row()
    if e.reading is not None:
        row |= e.reading.as_row()
    else:
        row |= {c.name: math.nan for c in COLUMNS if c.name.startswith("meas_") and c.dtype == "f8"}
    row |= source_values
    row |= e.mitigation_values
    for name, det in e.detections.items():
        row |= {f"{name}_warning": det.warning, f"{name}_score": det.score, **det.values}
    return row


@pytest.mark.parametrize("with_sensors", [True, False])
def test_the_recorders_trace_equals_the_one_dict_per_tick_path(with_sensors):
    """The trace recorder (fixed tuple + dict per tick) against the row of one dict per tick,
    over a scripted run with a UA pulse, a throttle cut, a detector and a trace source."""
    n = 400
    world = LeadTraceWorld(*_lead(n * 0.02, 20.0), 4.5, 0.02)
    sensors = None
    if with_sensors:
        sensors = SensorSuite(SensorParams())
        sensors.reset(np.random.default_rng(3))
    fault = build_fault(UA, horizon_s=n * 0.02)
    fault.reset(np.random.default_rng(1))
    ticks = iter(range(n))
    # A trace source read once per tick; the reference replays what the recorder was given.
    seen = []
    live = TraceSource(
        columns("driver_mode", "competitor_q"),
        lambda: seen.append({"driver_mode": "free", "competitor_q": next(ticks) * 0.1}) or seen[-1],
    )
    stack = EgoStack(
        "ego", make_plant("vehicle"), SimpleFollower(SimpleFollowerParams(desired_speed_mps=20.0)),
        EgoPose(100.0 - 2.4, world.road.lane_lateral_m(0), 0.0, 20.0), fault=fault,
        mitigation=ThrottleCut(5.0), sensors=sensors,
        detectors=(AccelThreshold(1.0),) if with_sensors else (), sources=(live,),
    )  # fmt: skip

    class Before:
        def start(self, world, stacks):
            self.buf = TraceBuffer(n, stacks[0].columns)

        def step(self, steps):
            self.buf.append(_row_as_before(world.road, steps["ego"], seen[-1]))

    rec, before = TraceRecorder(n), Before()
    start_egos(world, [stack])
    run_loop(world, [stack], n, [rec, before])
    new, old = rec.frame("ego"), before.buf.to_frame()
    pd.testing.assert_frame_equal(new, old)
    assert new["ua_active"].any() and new["cut_engine_cut"].any()
    assert new["meas_speed_mps_valid"].all() == with_sensors
    assert new["competitor_q"].tolist() == pytest.approx(0.1 * np.arange(n))
