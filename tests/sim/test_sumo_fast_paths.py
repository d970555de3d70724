"""The libsumo boundary's fast paths answer what the plain getters answer, bit for bit.

A scripted ego weaves between the lanes (straddling the boundary for a third of the time)
faster than dense traffic, so neighbours enter and leave the look-ahead, the far-follower
search runs, and the ego touches other cars. Every tick compares the subscribed values, the
snapshot and the contacts against SUMO's public getters.
"""

import math

import numpy as np
import pytest

from ua_sumo.road import load_road, net_path
from ua_sumo.signals import EgoPose, Neighbour, WorldSnapshot
from ua_sumo.sim import sumo_world
from ua_sumo.sim.pose import boxes_overlap, rectangle_corners
from ua_sumo.sim.sumo_world import SumoWorld
from ua_sumo.sim.traffic import TrafficParams

pytestmark = pytest.mark.sumo

ROAD = "oval_climb"
DENSE = TrafficParams(density_veh_per_km_lane=24.0)
TICKS = 900


def _pose(k: int, dt: float) -> EgoPose:
    """27 m/s along the road, the centre swinging between the two lane centres every 6 s."""
    t = k * dt
    w = 2.0 * math.pi / 6.0
    lateral = -1.8 * math.cos(w * t)
    heading = math.atan2(1.8 * w * math.sin(w * t), 27.0)
    return EgoPose(300.0 + 27.0 * t, lateral, heading, 27.0)


def _getters(world: SumoWorld, ego_id: str) -> tuple:
    """The ego's values asked one by one through libsumo's public API."""
    v, look = world._lib.vehicle, world.params.look_ahead_m
    leader = v.getLeader(ego_id, look) or ("", -1.0)  # the public getter says None for none
    return (
        v.getSpeed(ego_id), v.getLaneIndex(ego_id), v.getRoadID(ego_id),
        v.getLanePosition(ego_id), leader, v.getFollower(ego_id, look),
    )  # fmt: skip


def _footprint_contacts(world: SumoWorld, ego_id: str) -> set[str]:
    """Every vehicle whose box overlaps the ego's true box, from the public getters alone."""
    v = world._lib.vehicle
    ego = world.egos[ego_id]
    p, b = ego.pose, ego.body
    x, y, _, h, _, _ = world.road.frame_at(p.s_m, p.lateral_m)
    mine = rectangle_corners(x, y, h + p.heading_rad, b.length_m, b.width_m)
    out = set()
    for vid in v.getIDList():
        if vid == ego_id:
            continue
        xf, yf = v.getPosition(vid)
        hv = math.radians(90.0 - v.getAngle(vid))
        length, width = v.getLength(vid), v.getWidth(vid)
        xc, yc = xf - 0.5 * length * math.cos(hv), yf - 0.5 * length * math.sin(hv)
        if boxes_overlap(mine, rectangle_corners(xc, yc, hv, length, width)):
            out.add(vid)
    return out


def _public_boxes(world: SumoWorld) -> dict:
    """``vehicle_boxes`` from the public getters alone, four of them a vehicle."""
    v = world._lib.vehicle
    out = {}
    for vid in v.getIDList():
        x, y, z = v.getPosition3D(vid)
        heading = math.radians(90.0 - v.getAngle(vid))
        length = v.getLength(vid)
        out[vid] = (x - 0.5 * length * math.cos(heading), y - 0.5 * length * math.sin(heading),
                    z, heading, length, v.getWidth(vid))  # fmt: skip
    return out


def _reference_snapshot(world: SumoWorld, ego_id: str) -> WorldSnapshot:
    """The snapshot as the plain getters give it: the neighbour queries one by one through
    libsumo's public API, with the far-follower walk over the lanes behind (the oracle)."""
    v, lane_api = world._lib.vehicle, world._lib.lane
    look, road = world.params.look_ahead_m, world.road
    p = world.egos[ego_id].pose

    def neighbour(vid, gap):
        return Neighbour(vid, gap, v.getSpeed(vid), v.getAcceleration(vid),
                         v.getLaneIndex(vid), v.getLength(vid))  # fmt: skip

    def far_follower(lane):
        k = world._edge_index.get(v.getRoadID(ego_id))
        if k is None:
            return []
        back = v.getLanePosition(ego_id) - v.getLength(ego_id)
        edges, n, accum = road.edge_ids, len(road.edge_ids), 0.0
        for i in range(1, n):
            if accum + back > look:
                break
            edge, prev = edges[(k - i + 1) % n], f"{edges[(k - i) % n]}_{lane}"
            for link in lane_api.getLinks(prev):
                if link[0] == f"{edge}_{lane}" and link[4]:
                    accum += lane_api.getLength(link[4])
                    inside = [(v.getLanePosition(u), u) for u in
                              lane_api.getLastStepVehicleIDs(link[4]) if u != ego_id]  # fmt: skip
                    if inside:
                        pos, vid = max(inside, key=lambda t: t[0])
                        return [(vid, accum - pos + back - v.getMinGap(vid))]
            accum += lane_api.getLength(prev)
            found = [(v.getLanePosition(u), u) for u in lane_api.getLastStepVehicleIDs(prev)
                     if u != ego_id]  # fmt: skip
            side = 1.0 if lane == 1 else -1.0
            found += [(v.getLanePosition(u), u) for u in
                      lane_api.getLastStepVehicleIDs(f"{prev[:-2]}_{1 - lane}")
                      if u != ego_id and side * v.getLateralLanePosition(u) + 0.5 * v.getWidth(u)
                      > 0.5 * road.lane_width_m]  # fmt: skip
            if found:
                pos, vid = max(found, key=lambda t: t[0])
                return [(vid, accum - pos + back - v.getMinGap(vid))]
        return []

    def leader_follower(sumo_lane, lane):
        if lane == sumo_lane:
            lead, fol = v.getLeader(ego_id, look), v.getFollower(ego_id, look)
            lead = [lead] if lead and lead[0] else []
            fol = [fol] if fol and fol[0] else []
        elif lane > sumo_lane:
            lead, fol = v.getLeftLeaders(ego_id), v.getLeftFollowers(ego_id)
        else:
            lead, fol = v.getRightLeaders(ego_id), v.getRightFollowers(ego_id)
        fol = [t for t in fol if t[0]] or far_follower(lane)
        leader = follower = None
        if lead and min(lead, key=lambda t: t[1])[1] < look:
            vid, gap = min(lead, key=lambda t: t[1])
            leader = neighbour(vid, gap + v.getMinGap(ego_id))
        if fol and min(fol, key=lambda t: t[1])[1] < look:
            vid, gap = min(fol, key=lambda t: t[1])
            follower = neighbour(vid, gap + v.getMinGap(vid))
        return leader, follower

    lane = road.lane_of(p.lateral_m)
    sumo_lane = v.getLaneIndex(ego_id)
    leader, follower = leader_follower(sumo_lane, lane)
    adj_leader, adj_follower = leader_follower(sumo_lane, 1 - lane)
    g = road.grade_at(p.s_m)
    return WorldSnapshot(
        world.time_s, ego_id, p, world.egos[ego_id].accel_mps2, lane, float(g),
        float(road.curvature_at(p.s_m)), road.speed_limit_mps, road.lane_width_m, leader,
        follower, 1 - lane, adj_leader, adj_follower, v.getSpeed(ego_id), sumo_lane,
    )  # fmt: skip


def _sumo_followers(world: SumoWorld, snap: WorldSnapshot) -> list:
    """What SUMO's own search finds behind the ego in the snapshot's adjacent lane."""
    v, lane, sumo_lane = world._lib.vehicle, snap.adjacent_lane_index, snap.sumo_lane_index
    if lane == sumo_lane:
        found = [v.getFollower(snap.ego_id, world.params.look_ahead_m)]
    elif lane > sumo_lane:
        found = v.getLeftFollowers(snap.ego_id)
    else:
        found = v.getRightFollowers(snap.ego_id)
    return [f for f in found if f[0]]


@pytest.fixture(scope="module", params=[8.0, 24.0], ids=["8_per_km", "24_per_km"])
def weave(request):
    """Per tick: subscribed values, getter values, both snapshots, contacts both ways."""
    road = load_road(ROAD)
    traffic = TrafficParams(density_veh_per_km_lane=request.param)
    world = SumoWorld(road, net_path(ROAD), traffic, seed=3, rng=np.random.default_rng(3))
    rows = []
    with world:
        world.start(ego_s_m=300.0, duration_s=TICKS * 0.02 + 5.0)
        world.add_ego("ego", _pose(0, world.step_s))
        world.begin()
        for k in range(1, TICKS + 1):
            assert world._fresh
            fast = world._ego_values("ego")
            snap = world.snapshot("ego")
            world._fresh = False  # what the snapshot answers when SUMO was sent something
            slow_values = world._ego_values("ego")
            slow = world.snapshot("ego")
            world._fresh = True
            rows.append(
                {
                    "fast": fast,
                    "public": _getters(world, "ego"),
                    "slow_values": slow_values,
                    "snap": snap,
                    "slow": slow,
                    "reference": _reference_snapshot(world, "ego"),
                    "time": (world.time_s, world._lib.simulation.getTime()),
                    "contacts": {c.other_id for c in world.collisions("ego")
                                 if c.source == "footprint"},
                    "contacts_ref": _footprint_contacts(world, "ego"),
                    "sumo_adjacent_followers": _sumo_followers(world, snap),
                    "density": request.param,
                    "boxes": (world.vehicle_boxes(), _public_boxes(world)) if k % 30 == 1 else None,
                    "subscribed": (
                        set(world._nb_subs),
                        set(world._lib.vehicle.getAllSubscriptionResults()),
                    ),
                }
            )  # fmt: skip
            world.set_ego_pose("ego", _pose(k, world.step_s), 0.0)
            world.step()
    return rows


def test_the_weave_covers_straddles_new_neighbours_and_contacts(weave):
    straddles = sum(r["snap"].lane_index != r["snap"].sumo_lane_index for r in weave)
    leaders = {r["snap"].leader.vehicle_id for r in weave if r["snap"].leader is not None}
    adjacent = {
        r["snap"].adjacent_follower.vehicle_id
        for r in weave
        if r["snap"].adjacent_follower is not None
    }
    contacts = sum(bool(r["contacts_ref"]) for r in weave)
    # A follower SUMO's own searches did not find: the walk over the lanes behind found it.
    walked = sum(
        r["snap"].adjacent_follower is not None and not r["sumo_adjacent_followers"] for r in weave
    )
    assert straddles > 20
    assert len(leaders) >= 3 and len(adjacent) >= 3
    if weave[0]["density"] >= 24.0:  # the ego weaves through the queue and touches cars
        assert contacts > 5
    else:  # sparse: the adjacent follower is often beyond SUMO's own search
        assert walked > 20


def test_subscribed_ego_values_equal_the_getters_every_tick(weave):
    for k, r in enumerate(weave):
        assert r["fast"] == r["public"], k
        assert r["slow_values"] == r["public"], k


def test_snapshot_from_subscriptions_equals_the_getters_snapshot(weave):
    for k, r in enumerate(weave):
        assert r["snap"] == r["slow"], k


def test_snapshot_equals_the_plain_getters_oracle(weave):
    """Grade and curvature come from the road's own interpolation, the rest from SUMO."""
    for k, r in enumerate(weave):
        assert r["snap"] == r["reference"], k


def test_neighbour_subscriptions_end_when_they_are_no_longer_neighbours(weave):
    """SUMO keeps exactly the ego's and the recent neighbours' subscriptions: each of them
    costs SUMO's step, so they must not pile up as the ego passes car after car."""
    seen = set()
    for r in weave:
        ours, sumos = r["subscribed"]
        assert sumos == ours | {"ego"}
        assert len(ours) <= 12
        seen |= ours
    if weave[0]["density"] >= 24.0:  # the ego passes cars: some were neighbours, no longer are
        assert len(seen - weave[-1]["subscribed"][0]) >= 3


def test_vehicle_boxes_equal_the_public_getters(weave):
    """The Rerun box table's sizes from the type cache: the same values in the same order."""
    checked = [r["boxes"] for r in weave if r["boxes"] is not None]
    assert len(checked) == TICKS // 30
    for fast, public in checked:
        assert list(fast.items()) == list(public.items())
    assert "ego" in checked[-1][0] and len(checked[-1][0]) > 100


def test_counted_time_is_sumos_clock(weave):
    for r in weave:
        assert r["time"][0] == r["time"][1]


def test_contacts_equal_the_exact_box_test_over_all_vehicles(weave):
    for k, r in enumerate(weave):
        assert r["contacts"] == r["contacts_ref"], k


def test_a_stale_subscription_is_not_read_after_a_command():
    """After anything is sent to SUMO the snapshot asks the getters; after a step it reads the
    subscription again (a fake subscription shows which path answered)."""
    road = load_road(ROAD)
    empty = TrafficParams(density_veh_per_km_lane=0.0)
    world = SumoWorld(road, net_path(ROAD), empty, seed=1, rng=np.random.default_rng(1))
    with world:
        world.start(ego_s_m=100.0, duration_s=30.0)
        world.add_ego("ego", EgoPose(100.0, -1.8, 0.0, 20.0))
        world.begin()
        world.snapshot("ego")  # subscribes
        world.set_ego_pose("ego", EgoPose(100.4, -1.8, 0.0, 20.0), 0.0)
        world.step()
        true_speed = world.snapshot("ego").sumo_speed_mps
        fake = {
            sumo_world._VAR_SPEED: 99.0,
            sumo_world._VAR_LANE_INDEX: 0,
            sumo_world._VAR_ROAD_ID: world.egos["ego"].route_edges[0],
            sumo_world._VAR_LANEPOSITION: 50.0,
            sumo_world._VAR_LEADER: ("", -1.0),
            sumo_world._VAR_FOLLOWER: ("", -1.0),
        }
        world._c.subscription = lambda vid: fake
        assert world.snapshot("ego").sumo_speed_mps == 99.0  # fresh: the subscription
        for command in (
            lambda: world.set_ego_pose("ego", EgoPose(100.8, -1.8, 0.0, 20.0), 0.0),
            lambda: world.add_vehicle("late", s_m=400.0, lane_index=1, speed_mps=10.0),
        ):
            world.step()
            assert world.snapshot("ego").sumo_speed_mps == 99.0
            command()
            assert world.snapshot("ego").sumo_speed_mps == pytest.approx(true_speed, abs=1.0)


def test_direct_calls_equal_libsumos_public_api():
    road = load_road(ROAD)
    world = SumoWorld(road, net_path(ROAD), DENSE, seed=5, rng=np.random.default_rng(5))
    with world:
        world.start(ego_s_m=300.0, duration_s=30.0)
        world.add_ego("ego", EgoPose(300.0, -1.8, 0.0, 25.0))
        world.begin()
        for k in range(1, 101):
            world.set_ego_pose("ego", EgoPose(300.0 + 0.5 * k, -1.8, 0.0, 25.0), 0.0)
            world.step()
        c, v = world._c, world._lib.vehicle
        for vid in v.getIDList()[:40]:
            assert c.speed(vid) == v.getSpeed(vid)
            assert c.accel(vid) == v.getAcceleration(vid)
            assert c.lane_index(vid) == v.getLaneIndex(vid)
            assert c.road_id(vid) == v.getRoadID(vid)
            assert c.lane_pos(vid) == v.getLanePosition(vid)
            assert c.lateral_lane_pos(vid) == v.getLateralLanePosition(vid)
            assert c.follower(vid, 250.0) == v.getFollower(vid, 250.0)
            assert c.leader(vid, 250.0) == (v.getLeader(vid, 250.0) or ("", -1.0))
        mode = sumo_world
        assert c.neighbors("ego", mode._LEFT_FOLLOWERS) == v.getLeftFollowers("ego")
        assert c.neighbors("ego", mode._LEFT_LEADERS) == v.getLeftLeaders("ego")
        assert c.neighbors("ego", mode._RIGHT_FOLLOWERS) == v.getRightFollowers("ego")
        assert c.neighbors("ego", mode._RIGHT_LEADERS) == v.getRightLeaders("ego")
        lane = v.getLaneID("ego")
        assert c.lane_vehicles(lane) == world._lib.lane.getLastStepVehicleIDs(lane)


def test_variable_ids_are_libsumos():
    import libsumo

    tc = libsumo.constants
    assert (sumo_world._VAR_SPEED, sumo_world._VAR_ROAD_ID) == (tc.VAR_SPEED, tc.VAR_ROAD_ID)
    assert (sumo_world._VAR_LANE_INDEX, sumo_world._VAR_LANEPOSITION) == (
        tc.VAR_LANE_INDEX,
        tc.VAR_LANEPOSITION,
    )
    assert (sumo_world._VAR_LEADER, sumo_world._VAR_FOLLOWER) == (tc.VAR_LEADER, tc.VAR_FOLLOWER)
    assert (sumo_world._VAR_POSITION, sumo_world._VAR_ANGLE) == (tc.VAR_POSITION, tc.VAR_ANGLE)


@pytest.mark.parametrize("front_on_edge_m", [20.0, 140.0, 185.0])
@pytest.mark.parametrize(("gap_m", "seen"), [(240.0, True), (247.0, True), (262.0, False)])
def test_the_short_rolling_route_still_shows_a_leader_within_the_look_ahead(
    front_on_edge_m, gap_m, seen
):
    """The ego's route reaches just past the leader search's 250 m, from wherever its front is
    on its edge: a leader 240-247 m ahead, two edges on, is found; one 262 m ahead is not."""
    road = load_road(ROAD)
    empty = TrafficParams(density_veh_per_km_lane=0.0)
    world = SumoWorld(road, net_path(ROAD), empty, seed=2, rng=np.random.default_rng(2))
    with world:
        world.start(ego_s_m=0.0, duration_s=60.0)
        front = road.edges[5].start_s_m + front_on_edge_m
        pose = EgoPose(front - 2.4, road.lane_lateral_m(0), 0.0, 20.0)
        world.add_ego("ego", pose)
        world.begin()
        # Its back gap_m ahead of the ego's front along the road (cars are 4.7 m long).
        world.add_vehicle("lead", front + gap_m + 4.7, 0, 0.0, lane_changes=False)
        for _ in range(3):
            world.set_ego_pose("ego", pose, 0.0)
            world.step()
        ego = world.egos["ego"]
        assert len(ego.route_edges) <= 3
        route_m = sum(road.edges[world._edge_index[e]].length_m for e in ego.route_edges)
        assert route_m - front_on_edge_m >= world.params.look_ahead_m
        leader = world.snapshot("ego").leader
        if not seen:
            assert leader is None
            return
        assert leader is not None and leader.vehicle_id == "lead"
        assert leader.gap_m == pytest.approx(road.length_3d_m(front, front + gap_m), abs=0.8)


def test_the_kept_set_of_vehicles_is_getidlist_through_departures_and_arrivals():
    """The set behind ``command_speed``, ``release`` and ``speed_of`` equals
    ``vehicle.getIDList()`` after every step: crossing cars that depart during the run and
    leave the open road at its end, an ego added between steps, and the set dropped when
    unused and built again."""
    from ua_sumo.sim.stop_sign import CrossingTrafficParams, plan_crossing
    from ua_sumo.sim.sumo_world import lane_lengths_m

    road, net = load_road("stop_sign"), net_path("stop_sign")
    plan = plan_crossing(CrossingTrafficParams(), 60.0, np.random.default_rng([1, 2]),
                         lane_lengths_m(net))  # fmt: skip
    empty = TrafficParams(density_veh_per_km_lane=0.0)
    world = SumoWorld(road, net, empty, 1, np.random.default_rng(1), crossing=plan)
    departed = arrived = 0
    with world:
        world.start(duration_s=60.0)
        assert not world._exists("ego")
        world.add_ego("ego", EgoPose(50.0, -1.8, 0.0, 0.0))
        assert world._exists("ego")  # listed before its first step
        world.begin()
        before = set(world._lib.vehicle.getIDList())
        for k in range(3000):
            world.set_ego_pose("ego", EgoPose(50.0, -1.8, 0.0, 0.0), 0.0)
            world.step()
            ids = set(world._lib.vehicle.getIDList())
            departed += len(ids - before)
            arrived += len(before - ids)
            before = ids
            if 1000 <= k < 1300:
                # Unasked for 6 s: the set is dropped (and built again after).
                assert world._live is None or k < 1000 + 2000 // 20 + 1, k
                continue
            some = sorted(ids - {"ego"})
            if some:
                assert world.speed_of(some[0]) == world._lib.vehicle.getSpeed(some[0])
            assert world._live == ids, k
        assert world._live is not None
    assert departed >= 8 and arrived >= 2


def test_commands_to_vehicles_that_do_not_exist_yet_or_any_more_are_refused():
    road = load_road(ROAD)
    world = SumoWorld(road, net_path(ROAD), TrafficParams(density_veh_per_km_lane=0.0), 1,
                      np.random.default_rng(1))  # fmt: skip
    with world:
        world.start(ego_s_m=100.0, duration_s=30.0)
        world.add_ego("ego", EgoPose(100.0, -1.8, 0.0, 20.0))
        world.begin()
        assert world._exists("ego")
        world.add_vehicle("late", s_m=400.0, lane_index=1, speed_mps=10.0)
        # Not inserted before the next step: getIDList does not list it, and neither do we.
        with pytest.raises(KeyError):
            world.command_speed("late", 5.0)
        with pytest.raises(KeyError):
            world.speed_of("late")
        world.release("late")  # a no-op, as before
        with pytest.raises(KeyError):
            world.command_speed("ego", 5.0)  # an ego is no background vehicle
        world.step()
        world.command_speed("late", 5.0)
        for _ in range(150):
            world.step()
        assert world.speed_of("late") == pytest.approx(5.0, abs=0.01)
        world.release("late")
        with pytest.raises(KeyError):
            world.speed_of("nobody")
        assert world._live == set(world._lib.vehicle.getIDList())
