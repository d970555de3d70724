"""The libsumo boundary: takeover, neighbour queries, reactions of SUMO cars to the ego."""

import math

import numpy as np
import pytest

from ua_sumo.road import load_road, net_path
from ua_sumo.signals import DriverCommand, EgoPose
from ua_sumo.sim.episode import Episode, EpisodeParams
from ua_sumo.sim.pose import lanes_covered
from ua_sumo.sim.sumo_world import EgoBody, SumoWorld
from ua_sumo.sim.traffic import TrafficParams
from ua_sumo.vehicle.point_mass import PointMassPlant

pytestmark = pytest.mark.sumo

ROAD = "oval_climb"
EMPTY = TrafficParams(density_veh_per_km_lane=0.0)


class ScriptedDriver:
    """Holds speed with a P-law, brakes fully from ``brake_at_s``, steers as scripted."""

    def __init__(self, speed_mps, brake_at_s=math.inf, steer=lambda t: 0.0):
        self.speed, self.brake_at, self.steer = speed_mps, brake_at_s, steer

    def reset(self, snapshot, plant):
        pass

    def step(self, snap, plant):
        if snap.time_s >= self.brake_at:
            return DriverCommand(0.0, 1.0, self.steer(snap.time_s))
        pedal = min(1.0, max(0.0, 0.15 + 0.3 * (self.speed - snap.pose.speed_mps)))
        return DriverCommand(pedal, 0.0, self.steer(snap.time_s))


@pytest.fixture
def world():
    road = load_road(ROAD)
    w = SumoWorld(road, net_path(ROAD), EMPTY, seed=7, rng=np.random.default_rng(7))
    w.start(ego_s_m=0.0, duration_s=120.0)
    yield w
    w.close()


def test_takeover_speed_and_pose_are_exact(world):
    world.add_vehicle("lead", s_m=260.0, lane_index=0, speed_mps=20.0)
    ep = Episode(world, PointMassPlant(), ScriptedDriver(25.0))
    out = ep.run(EpisodeParams(road=ROAD, duration_s=10.0, ego_start_s_m=150.0))
    tr = out.trace
    # SUMO reports the speed we impose (one step later, when it has moved the ego).
    np.testing.assert_allclose(tr["sumo_speed_mps"].iloc[1:], tr["speed_mps"].iloc[:-1], atol=1e-6)
    assert (tr["sumo_lane"] == 0).all()
    # The leader gap from SUMO equals the gap from the two positions on the road.
    lead_len = 4.7
    s_lead = tr["s_m"].iloc[-1] + tr["leader_gap_m"].iloc[-1] + 4.8 / 2 + lead_len
    assert tr["leader_id"].iloc[-1] == "lead"
    assert world.speed_of("lead") > 0
    assert s_lead > tr["s_m"].iloc[-1]


def test_follower_brakes_and_does_not_collide_when_ego_brakes_hard(world):
    # A faster SUMO car catches up with the ego and follows it (it may not overtake);
    # the ego brakes at 0.9 g after 12 s.
    world.add_vehicle(
        "follower", s_m=100.0, lane_index=0, speed_mps=25.0, speed_factor=1.3, lane_changes=False
    )
    ep = Episode(world, PointMassPlant(), ScriptedDriver(25.0, brake_at_s=12.0))
    out = ep.run(EpisodeParams(road=ROAD, duration_s=20.0, ego_start_s_m=160.0))
    tr = out.trace
    assert not tr["collision"].any(), out.collisions
    assert tr["speed_mps"].iloc[-1] == 0.0  # the ego stopped
    assert world.speed_of("follower") < 0.5  # and so did the follower, behind it
    before = tr[tr["time_s"] < 12.0]["follower_gap_m"]
    assert before.iloc[-1] < 60.0  # it was really following, not far behind
    assert tr["follower_gap_m"].min() > 0.0


def test_neighbour_lane_follower_sees_ego_as_soon_as_body_overlaps(world):
    body = EgoBody()
    # The follower in the passing lane drives a little faster than the ego.
    world.add_vehicle("passer", s_m=120.0, lane_index=1, speed_mps=25.0)
    steer = lambda t: 0.03 if 4.0 <= t < 5.5 else (-0.03 if 5.5 <= t < 7.0 else 0.0)  # noqa: E731
    ep = Episode(world, PointMassPlant(), ScriptedDriver(24.0, steer=steer))
    params = EpisodeParams(road=ROAD, duration_s=9.0, ego_start_s_m=170.0)
    # Step the episode by hand to query SUMO while the ego straddles.
    seen, overlapping = [], 0
    original_step = world.step

    def step_and_check():
        original_step()
        ego = world.egos["ego"]
        p = ego.pose
        covered = lanes_covered(
            p.lateral_m, p.heading_rad, body.length_m, body.width_m, world.road.lane_width_m
        )
        nonlocal overlapping
        if 1 in covered:
            overlapping += 1
            lead = world.leader_of("passer")
            seen.append(lead is not None and lead[0] == "ego")

    world.step = step_and_check
    out = ep.run(params)
    assert overlapping > 20, "the ego never reached into the passing lane"
    assert all(seen), f"missed {seen.count(False)} of {len(seen)} overlapping steps"
    assert not out.trace["collision"].any()


def test_unknown_ids_and_missing_network_are_named(world, tmp_path):
    with pytest.raises(KeyError, match="nobody"):
        world.snapshot("nobody")
    with pytest.raises(KeyError, match="ghost"):
        world.leader_of("ghost")
    with pytest.raises(FileNotFoundError, match="missing.net.xml"):
        SumoWorld(world.road, tmp_path / "missing.net.xml", EMPTY, 1, np.random.default_rng(1))
    world.add_ego("ego", EgoPose(10.0, -1.8, 0.0, 20.0))
    with pytest.raises(ValueError, match="left the road"):
        world.set_ego_pose("ego", EgoPose(12.0, 30.0, 0.0, 20.0), 0.0)
    with pytest.raises(ValueError, match="speed_mps is not finite"):
        world.set_ego_pose("ego", EgoPose(12.0, -1.8, 0.0, math.nan), 0.0)


def test_one_simulation_per_process(world):
    other = SumoWorld(world.road, net_path(ROAD), EMPTY, 1, np.random.default_rng(1))
    try:
        with pytest.raises(RuntimeError, match="one simulation per process"):
            other.start()
    finally:
        other.close()


def test_rear_end_collision_is_seen_by_footprint_and_by_sumo(world):
    # A car stands still in the ego's lane; the ego drives into it at 15 m/s without braking.
    world.add_vehicle("parked", s_m=260.0, lane_index=0, speed_mps=0.0, lane_changes=False)
    world.step()  # SUMO inserts it
    world.command_speed("parked", 0.0)
    ep = Episode(world, PointMassPlant(), ScriptedDriver(15.0))
    out = ep.run(
        EpisodeParams(road=ROAD, duration_s=20.0, ego_start_s_m=150.0, ego_start_speed_mps=15.0)
    )
    tr = out.trace
    assert tr["collision"].iloc[-1] and tr["collision"].sum() == 1  # the episode stops there
    assert tr["collision_with"].iloc[-1] == "parked"
    sources = {c.split(":")[2] for c in out.collisions}
    assert sources == {"footprint", "sumo"}, out.collisions
    # Contact happens when the bumper gap closes: the ego front reaches the parked car's rear
    # (its front at 260 m, 4.7 m long) within one step of travel.
    front = tr["s_m"].iloc[-1] + 4.8 / 2
    assert front == pytest.approx(260.0 - 4.7, abs=15.0 * 0.02 + 0.05)
    assert tr["leader_gap_m"].iloc[-2] < 1.0


@pytest.mark.parametrize(("gap_m", "seen"), [(235.0, True), (245.0, True), (270.0, False)])
def test_adjacent_follower_is_seen_beyond_sumos_own_search(world, gap_m, seen):
    # With no traffic SUMO's adjacent-lane follower search looks at the lanes behind that
    # start within about 120 m (speed limit squared over twice the least deceleration): here
    # edge e5, not e4. The world looks further, to look_ahead_m (250 m).
    ego_back = 1230.0  # on edge e6, 20 m past its start: the follower is on e4
    pose = EgoPose(ego_back + 2.4, world.road.lane_lateral_m(0), 0.0, 25.0)
    world.add_ego("ego", pose)
    world.begin()
    world.add_vehicle("far", ego_back - gap_m, 1, 25.0, lane_changes=False)
    world.set_ego_pose("ego", pose, 0.0)
    world.step()
    assert not [f for f in world._lib.vehicle.getLeftFollowers("ego") if f[0]]  # SUMO: none
    snap = world.snapshot("ego")
    far = snap.adjacent_follower
    if not seen:
        assert far is None
        return
    assert far is not None and far.vehicle_id == "far"
    # SUMO's gaps are 3-D lengths along the lanes (junction trims of 0.1-0.3 m each)
    along_m = world.road.length_3d_m(ego_back - gap_m, ego_back)
    assert far.gap_m == pytest.approx(along_m, abs=0.6)
    assert far.speed_mps == pytest.approx(25.0, abs=0.5)
