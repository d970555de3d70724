"""Traffic at every density in SUMO: the equilibrium against SUMO's own car-following model, and
insertion near jam density on all three circuits without a collision."""

import numpy as np
import pytest

from ua_sumo.road import CIRCUIT_NAMES, load_road, net_path
from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
from ua_sumo.sim.traffic import (
    CAR,
    TRUCK,
    TrafficParams,
    equilibrium_speed_mps,
    jam_density_veh_per_km_lane,
)

pytestmark = pytest.mark.sumo

AT_80 = 0.8 * jam_density_veh_per_km_lane(TrafficParams())  # 100.3 /km/lane


def _world(road_name, params, step_s=0.1, seed=5, lateral_m=1.8):
    return SumoWorld(
        load_road(road_name),
        net_path(road_name),
        params,
        seed=seed,
        rng=np.random.default_rng(seed),
        sumo=SumoParams(step_s=step_s, lateral_resolution_m=lateral_m),
    )


def test_equilibrium_speed_is_the_fixed_point_of_sumos_follow_speed():
    world = _world("oval_climb", TrafficParams(density_veh_per_km_lane=0.0))
    with world:
        world.start(ego_s_m=0.0, duration_s=10.0)
        world.add_vehicle("car", 1000.0, 0, 10.0)
        world.add_vehicle("truck", 3000.0, 0, 10.0, vclass="truck")
        world.step()
        lib = world._lib
        for vid, cls in (("car", CAR), ("truck", TRUCK)):
            for leader_decel in (CAR.comfort_decel_mps2, TRUCK.comfort_decel_mps2, 9.0):
                for gap in (0.5, 4.0, 12.0):
                    lo, hi = 0.0, 40.0
                    for _ in range(40):  # SUMO's safe speed at v stays >= v up to the fixed point
                        mid = 0.5 * (lo + hi)
                        safe = lib.vehicle.getFollowSpeed(vid, mid, gap, mid, leader_decel)
                        lo, hi = (mid, hi) if safe >= mid - 1e-9 else (lo, mid)
                    ours = equilibrium_speed_mps(gap, cls, leader_decel)
                    assert ours == pytest.approx(lo, rel=0.01, abs=0.01), (vid, leader_decel, gap)


@pytest.mark.parametrize("road_name", CIRCUIT_NAMES)
def test_insertion_at_80_percent_of_jam_density(road_name):
    road = load_road(road_name)
    with _world(road_name, TrafficParams(density_veh_per_km_lane=AT_80)) as world:
        plan = world.start(ego_s_m=100.0, duration_s=60.0)
        assert len(plan) == round(AT_80 * road.length_m / 1000 * 2)
        states = world.background_states()
        assert len(states) == len(plan)  # every vehicle inserted
        planned = {v.vehicle_id: v.speed_mps for v in plan}
        # A queue at 100 /km/lane: about 2 m/s (1000/100.3 - 7.98 m of jam spacing per second).
        assert 1.5 < np.median(list(planned.values())) < 2.2
        speeds = np.array([states[v][1] - planned[v] for v in planned])
        assert np.all(np.abs(speeds) < 0.5)  # inserted at the planned speed (one step of change)
        contacts = 0
        for _ in range(50):
            world.step()
            contacts += world._lib.simulation.getCollidingVehiclesNumber()
        assert contacts == 0


def test_start_refuses_a_density_above_jam_before_sumo_starts():
    world = _world("oval_climb", TrafficParams(density_veh_per_km_lane=140.0))
    with pytest.raises(ValueError, match=r"above the jam density 125\.3/km/lane"), world:
        world.start()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("lateral_m", "model"),
    [(1.8, "KraussPS"), (-1.0, "Krauss")],
    ids=["default-settings", "no-sublane-krauss"],
)
def test_80_percent_of_jam_density_holds_ten_minutes_without_a_collision(lateral_m, model):
    # 1,700 vehicles for 6,000 steps: about 7 minutes each on the project's 2-core machine.
    # Plain Krauss keeps the same safe gap as KraussPS; the sublane model is off in the second.
    road_name = "oval_climb"
    params = TrafficParams(density_veh_per_km_lane=AT_80, car_follow_model=model)
    with _world(road_name, params, seed=8, lateral_m=lateral_m) as world:
        plan = world.start(ego_s_m=100.0, duration_s=620.0)
        contacts, moved = 0, []
        for k in range(round(600 / 0.1)):
            world.step()
            contacts += world._lib.simulation.getCollidingVehiclesNumber()
            if k % 600 == 0:
                moved.append(np.mean([s for _, s, _ in world.background_states().values()]))
        assert len(world.background_states()) == len(plan)  # nobody teleported away
    assert contacts == 0
    # The queue keeps creeping at about its equilibrium speed, not frozen, not dissolved.
    assert 0.5 < np.mean(moved) < 3.0
