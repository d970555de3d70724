"""The rational copy's parts: the sensed neighbours placed around the copy, the pedal inverse, the
body integrator, and the faithful driver in the loop."""

import math

import numpy as np
import pytest

from ua_sumo.detect.rational import (
    CopySnapshot,
    RationalDriver,
    RoadInfo,
    body_rk4,
    copy_snapshot,
    pedals_for_force,
    place_neighbours,
)
from ua_sumo.sensors.neighbours import MISSING, NeighbourReading, SensedCar
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, WorldSnapshot
from ua_sumo.vehicle.single_track import (
    SingleTrackParams,
    SingleTrackPlant,
    SingleTrackState,
    rk4_step,
)


def reading(leader=MISSING, follower=MISSING, adj_leader=MISSING, adj_follower=MISSING):
    return NeighbourReading(0.0, 100.0, -1.75, 0.0, 0, leader, follower, adj_leader, adj_follower)


def test_a_copy_behind_the_car_sees_the_leader_further_away():
    lead = SensedCar(0, 30.0, -2.0, 0.0, 4.5, 0, True)
    # The car at s = 100 m at 25 m/s; the copy 10 m behind it.
    own = place_neighbours(reading(lead), 25.0, 90.0, 0, 4.5)
    assert own[0].gap_m == pytest.approx(40.0)
    assert own[0].speed_mps == pytest.approx(23.0)
    assert own[0].vehicle_id == "track0"
    # A copy 40 m ahead of the car has passed that leader: it is now 5.5 m behind the copy.
    own = place_neighbours(reading(lead), 25.0, 140.0, 0, 4.5)
    assert own[0] is None
    assert own[1].gap_m == pytest.approx(140.0 - 2.25 - (100.0 + 2.25 + 30.0 + 4.5))


def test_a_copy_in_the_other_lane_sees_the_cars_of_its_own_lane():
    lead = SensedCar(0, 30.0, 0.0, 0.0, 4.5, 0, True)
    adj = SensedCar(1, 20.0, 0.0, 0.0, 4.5, 1, True)
    own = place_neighbours(reading(lead, adj_leader=adj), 25.0, 100.0, 1, 4.5)
    assert own[0].vehicle_id == "track1" and own[0].gap_m == pytest.approx(20.0)
    assert own[2].vehicle_id == "track0" and own[2].gap_m == pytest.approx(30.0)


@pytest.mark.parametrize("force", [-9000.0, -500.0, 0.0, 1500.0, 2900.0])
def test_pedals_for_force_inverts_the_plant_map(force):
    p = SingleTrackParams()
    plant = SingleTrackPlant(p)
    plant.reset(30.0, 0.0)
    gas, brake = pedals_for_force(force, 30.0, p)
    v0 = plant.state.vx_mps
    out = plant.step(PlantInput(gas, brake, 0.0, 0.0), 0.02)
    # Over 20 ms the speed changes by (F - drag) / m dt up to the drag's change.
    drag = 0.5 * 1.225 * p.drag_area_m2 * v0 * v0
    assert (out.vx_mps - v0) / 0.02 == pytest.approx((force - drag) / p.mass_kg, abs=2e-3)


def test_body_integrator_equals_the_single_track_rk4():
    p = SingleTrackParams()
    s = SingleTrackState(0.0, 0.0, 0.0, 27.0, 0.3, 0.05)
    full = rk4_step(s, 800.0, 0.01, 0.02, p, 0.03)
    body = body_rk4(s, 800.0, 0.01, 0.02, p, 0.03)
    for a, b in ((full.vx_mps, body.vx_mps), (full.vy_mps, body.vy_mps)):
        assert a == pytest.approx(b, abs=1e-12)
    assert full.yaw_rate_radps == pytest.approx(body.yaw_rate_radps, abs=1e-12)


def test_rational_driver_holds_the_speed_limit_on_a_free_road():
    from ua_sumo.signals import EgoPose
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.observers import TraceRecorder
    from ua_sumo.sim.scripted import LeadTraceWorld

    n = 1000
    world = LeadTraceWorld.free_road(n, 0.02, length_m=3000.0)
    limit = world.road.speed_limit_mps
    start = EgoPose(50.0, world.road.lane_lateral_m(0), 0.0, limit - 5.0)
    stack = EgoStack("ego", SingleTrackPlant(), RationalDriver(), start)
    rec = TraceRecorder(n)
    start_egos(world, [stack])
    run_loop(world, [stack], n, [rec])
    f = rec.frame("ego")
    # The free speed is the estimator's (filled with the limit): reached and held, no overshoot
    # beyond 1 m/s, lane kept.
    assert f.speed_mps.iloc[-1] == pytest.approx(limit, abs=0.3)
    assert f.speed_mps.max() < limit + 1.0
    assert f.lateral_m.sub(world.road.lane_lateral_m(0)).abs().max() < 1e-6
    assert math.isfinite(f.accel_pedal_cmd.sum()) and np.all(f.brake_pedal_cmd >= 0)


def _copies_in_step(steps, grade, curvature, lead_speed, start_speed):
    """Two copies on the same inputs, one with the compiled step, one with the Python one."""
    from ua_sumo.detect.rational import MeasuredState, RationalCopy, RoadInfo

    road = RoadInfo(grade, curvature, 30.0, 3.5)
    copies = (RationalCopy(), RationalCopy())
    m = MeasuredState(100.0, -1.75, 0.01, start_speed, 0.0, 0.0)
    out = ([], [])
    for k in range(steps):
        t = k * 0.02
        lead = SensedCar(0, 25.0 - 0.2 * t, lead_speed - start_speed, 0.0, 4.5, 0, True)
        nb = reading(lead)
        for i, c in enumerate(copies):
            if k % 150 == 0:
                c.reset_to(t, m, 0.0, nb, road, accel_mps2=0.3 if k else None)
            pose = c.step(t, nb, start_speed, road) if i == 0 else c.step_reference(
                t, nb, start_speed, road)  # fmt: skip
            b = c.body
            out[i].append(
                (
                    pose.s_m,
                    pose.lateral_m,
                    pose.heading_rad,
                    pose.speed_mps,
                    b.vx_mps,
                    b.vy_mps,
                    b.yaw_rate_radps,
                    c.accel_mps2,
                )
            )
    return np.array(out[0]), np.array(out[1])


@pytest.mark.parametrize(
    "grade, curvature, lead_speed, start_speed",
    [(0.04, 0.002, 20.0, 27.0), (-0.03, -0.004, 0.0, 3.0), (0.0, 0.0, 30.0, 25.0)],
)
def test_compiled_copy_step_equals_the_python_step_bit_for_bit(
    grade, curvature, lead_speed, start_speed
):
    fast, ref = _copies_in_step(400, grade, curvature, lead_speed, start_speed)
    assert np.array_equal(fast, ref)
    # The run is not trivial: the copy changes speed (and, behind a stopped car, stops).
    assert np.ptp(fast[:, 3]) > 0.5


def test_the_copys_snapshot_has_the_fields_of_a_world_snapshot():
    # The copy's named tuple stands in for WorldSnapshot: the same names in the same order,
    # and copy_snapshot fills them as the WorldSnapshot the copy built before.
    from dataclasses import fields

    assert CopySnapshot._fields == tuple(f.name for f in fields(WorldSnapshot))
    pose = EgoPose(120.0, 1.6, 0.01, 27.0)
    road = RoadInfo(0.03, 0.002, 33.0, 3.6)
    nbs = (
        Neighbour("track1", 30.0, 25.0, 0.1, 1, 4.5),
        None,
        Neighbour("track2", 12.0, 29.0, -0.2, 0, 4.6),
        Neighbour("track3", 8.0, 26.0, 0.0, 0, 4.4),
    )
    snap = copy_snapshot(4.2, pose, -0.3, 1, road, nbs)
    ref = WorldSnapshot(4.2, "rational", pose, -0.3, 1, 0.03, 0.002, 33.0, 3.6, nbs[0], None, 0,
                        nbs[2], nbs[3], 27.0, 1)  # fmt: skip
    assert type(snap) is CopySnapshot
    assert tuple(snap) == tuple(getattr(ref, f.name) for f in fields(WorldSnapshot))
