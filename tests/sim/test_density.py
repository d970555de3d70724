"""Traffic at every density: jam density, the Krauss equilibrium, and the start plan from free
flow to a standing queue (pure planning code, no SUMO)."""

import math

import numpy as np
import pytest

from ua_sumo.sim.traffic import (
    CAR,
    TRUCK,
    EgoSlot,
    TrafficParams,
    critical_density_veh_per_km_lane,
    equilibrium_flow_veh_per_h_lane,
    equilibrium_gap_m,
    equilibrium_speed_mps,
    jam_density_veh_per_km_lane,
    plan_vehicles,
)

_CLASSES = {"car": CAR, "truck": TRUCK}
ROAD_M = 8469.9  # oval_climb
LIMIT = 33.0


EGO = EgoSlot()


def lane_ring(plan, lane, ego_s_m, road_m, ego=EGO):
    """Classes and net gaps (SUMO's measure: leader's back to follower's front less the
    follower's minGap) of one lane, in order from the ego's slot: gaps[0] is the ego's own gap
    ahead, gaps[-1] that of the vehicle behind the ego."""
    cars = sorted(
        (v for v in plan if v.lane_index == lane), key=lambda v: (v.s_m - ego_s_m) % road_m
    )
    fronts = np.array([(v.s_m - ego_s_m) % road_m for v in cars])
    classes = [_CLASSES[v.vclass] for v in cars]
    lengths = np.array([c.length_m for c in classes])
    min_gaps = np.array([c.min_gap_m for c in classes])
    gaps = [fronts[0] - lengths[0] - 0.5 * ego.length_m - ego.min_gap_m]
    gaps += list(fronts[1:] - lengths[1:] - fronts[:-1] - min_gaps[:-1])
    gaps.append(road_m - 0.5 * ego.length_m - fronts[-1] - min_gaps[-1])
    return classes, np.array(gaps), cars


def test_jam_density_is_set_by_lengths_and_minimum_gaps():
    # Cars 4.7 m + 2.5 m, trucks 12 m + 3 m: 1000 / 7.2 and 1000 / (0.9 * 7.2 + 0.1 * 15).
    assert jam_density_veh_per_km_lane(TrafficParams(truck_share=0.0)) == pytest.approx(
        138.89, 1e-4
    )
    assert jam_density_veh_per_km_lane(TrafficParams()) == pytest.approx(125.31, 1e-4)
    assert jam_density_veh_per_km_lane(TrafficParams(truck_share=1.0)) == pytest.approx(66.67, 1e-4)


def test_krauss_equilibrium_gap_and_speed():
    # Equal or weaker leader braking: the gap is one reaction time of driving, g = v tau.
    assert equilibrium_gap_m(20.0, CAR, CAR.comfort_decel_mps2) == pytest.approx(20.0)
    assert equilibrium_gap_m(20.0, CAR, TRUCK.comfort_decel_mps2) == pytest.approx(20.0)
    # A truck (4.0 m/s^2) behind a car (4.5 m/s^2) also keeps the difference in stopping
    # distance: 10 m of gap hold 8.899 m/s (libsumo's getFollowSpeed fixed point: 8.899).
    assert equilibrium_speed_mps(10.0, TRUCK, CAR.comfort_decel_mps2) == pytest.approx(8.899, 1e-3)
    for gap in (0.5, 3.0, 17.0, 60.0):
        v = equilibrium_speed_mps(gap, TRUCK, CAR.comfort_decel_mps2)
        assert equilibrium_gap_m(v, TRUCK, CAR.comfort_decel_mps2) == pytest.approx(gap)
    assert equilibrium_speed_mps(0.0, CAR, 4.5) == 0.0


def test_triangular_fundamental_diagram_limits():
    p = TrafficParams(truck_share=0.0)
    # Free branch: q = rho v_free; capacity at rho_c = 1 / (v_free tau + l) = 1 / 40.2 m.
    assert equilibrium_flow_veh_per_h_lane(10.0, p, LIMIT) == pytest.approx(10 * 33 * 3.6)
    rho_c = critical_density_veh_per_km_lane(p, LIMIT)
    assert rho_c == pytest.approx(1000 / 40.2)
    assert equilibrium_flow_veh_per_h_lane(rho_c, p, LIMIT) == pytest.approx(2955.2, 1e-3)
    # Congested branch q = (1 - rho l) / tau falls to zero at the jam density.
    assert equilibrium_flow_veh_per_h_lane(100.0, p, LIMIT) == pytest.approx(3600 * 0.28)
    assert equilibrium_flow_veh_per_h_lane(1000 / 7.2, p, LIMIT) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("density", [2.0, 8.0, 25.0, 40.0, 70.0, 100.0, 120.0])
def test_plan_keeps_every_gap_at_or_above_the_equilibrium_gap_of_its_speed(density):
    params = TrafficParams(density_veh_per_km_lane=density)
    ego_s = 1234.0
    plan = plan_vehicles(params, ROAD_M, ego_s, np.random.default_rng(7), speed_limit_mps=LIMIT)
    assert len(plan) == round(density * ROAD_M / 1000 * 2)
    for lane in (0, 1):
        classes, gaps, cars = lane_ring(plan, lane, ego_s, ROAD_M)
        speed = cars[0].speed_mps
        assert all(v.speed_mps == speed for v in cars)  # one speed per lane
        decels = [c.comfort_decel_mps2 for c in classes]
        need = [equilibrium_gap_m(speed, CAR, decels[0])]  # the ego (a car) behind the first
        need += [
            equilibrium_gap_m(speed, c, d) for c, d in zip(classes, decels[1:] + [9.0], strict=True)
        ]
        assert np.all(gaps >= np.array(need) + 0.1 - 1e-6)
        if speed < params.insert_speed_mps * 0.999:
            # Under the cap the speed is the ring's equilibrium: no slack is left.
            assert float(np.sum(gaps - np.array(need))) == pytest.approx(0.1 * len(gaps), abs=0.01)


def test_insertion_speed_follows_the_density_of_cars_alone():
    # Cars only: n cars plus the ego's slot fill the lane with gaps g = v tau, but for the car
    # behind the ego, which credits it with 9 m/s^2 of braking: (n + 1) v + v^2 / 18 = room,
    # room = L - n 7.2 - 7.3 - 0.1 (n + 1) (the congested branch).
    speeds = []
    for density in (30.0, 50.0, 80.0, 100.0, 110.0):
        params = TrafficParams(density_veh_per_km_lane=density, truck_share=0.0)
        plan = plan_vehicles(params, ROAD_M, 0.0, np.random.default_rng(1), speed_limit_mps=LIMIT)
        for lane in (0, 1):
            n = sum(v.lane_index == lane for v in plan)
            room = ROAD_M - n * 7.2 - 7.3 - 0.1 * (n + 1)
            a = 0.5 * (1 / 4.5 - 1 / 9.0)
            expected = (-(n + 1) + math.sqrt((n + 1) ** 2 + 4 * a * room)) / (2 * a)
            got = next(v.speed_mps for v in plan if v.lane_index == lane)
            assert got == pytest.approx(min(expected, 20.0), rel=1e-9)
        speeds.append(plan[0].speed_mps)
    # 80/km/lane: 12.5 m per car, 7.2 + 0.1 m taken, v near 5.2 m/s (the ego slot costs a bit).
    assert speeds[0] == 20.0 and speeds[2] == pytest.approx(5.2, abs=0.05)
    assert all(a > b for a, b in zip(speeds[:-1], speeds[1:], strict=True))


def test_ego_gets_its_clearance_in_light_traffic_and_a_queue_slot_in_dense_traffic():
    ego_s = 500.0
    light = plan_vehicles(
        TrafficParams(density_veh_per_km_lane=8.0),
        ROAD_M,
        ego_s,
        np.random.default_rng(2),
        speed_limit_mps=LIMIT,
    )
    for lane in (0, 1):
        _, _, cars = lane_ring(light, lane, ego_s, ROAD_M)
        assert (cars[0].s_m - ego_s) % ROAD_M >= 80.0 - 1e-6
        assert ROAD_M - (cars[-1].s_m - ego_s) % ROAD_M >= 80.0 - 1e-6
    dense = plan_vehicles(
        TrafficParams(density_veh_per_km_lane=90.0),
        ROAD_M,
        ego_s,
        np.random.default_rng(2),
        speed_limit_mps=LIMIT,
    )
    for lane in (0, 1):
        classes, gaps, cars = lane_ring(dense, lane, ego_s, ROAD_M)
        v = cars[0].speed_mps
        # The ego's gaps are its equilibrium gaps, like everyone's (plus the 0.1 m margin);
        # the follower behind credits the ego with its 9 m/s^2 of braking.
        ahead = equilibrium_gap_m(v, CAR, classes[0].comfort_decel_mps2) + 0.1
        behind = equilibrium_gap_m(v, classes[-1], 9.0) + 0.1
        assert gaps[0] == pytest.approx(ahead, abs=0.01)
        assert gaps[-1] == pytest.approx(behind, abs=0.01)
        assert gaps[0] < 10.0  # no 80 m hole in a queue


def test_lanes_fill_alike_above_the_critical_density():
    light = plan_vehicles(
        TrafficParams(density_veh_per_km_lane=8.0),
        ROAD_M,
        0.0,
        np.random.default_rng(3),
        speed_limit_mps=LIMIT,
    )
    assert sum(v.lane_index == 1 for v in light) == round(0.35 * len(light))
    dense = plan_vehicles(
        TrafficParams(density_veh_per_km_lane=60.0),
        ROAD_M,
        0.0,
        np.random.default_rng(3),
        speed_limit_mps=LIMIT,
    )
    n1 = sum(v.lane_index == 1 for v in dense)
    assert abs(len(dense) - 2 * n1) <= 1


def test_a_draw_that_does_not_fit_is_refused_naming_the_jam_density():
    # At the jam density itself the ego's slot leaves no room for the last car.
    with pytest.raises(ValueError, match=r"does not fit.*jam density 138\.9/km/lane"):
        plan_vehicles(
            TrafficParams(density_veh_per_km_lane=1000 / 7.2, truck_share=0.0),
            ROAD_M,
            0.0,
            np.random.default_rng(0),
            speed_limit_mps=LIMIT,
        )
    # Just under it the queue stands still, the margins shrunk to share the room left.
    plan = plan_vehicles(
        TrafficParams(density_veh_per_km_lane=0.99 * 1000 / 7.2, truck_share=0.0),
        ROAD_M,
        0.0,
        np.random.default_rng(0),
        speed_limit_mps=LIMIT,
    )
    assert max(v.speed_mps for v in plan) == 0.0
    for lane in (0, 1):
        _, gaps, _ = lane_ring(plan, lane, 0.0, ROAD_M)
        assert gaps.min() > 0.05 and np.ptp(gaps) < 1e-6
