"""Background traffic in SUMO: density, passing-lane use with return, drifting desired speeds."""

import numpy as np
import pytest

from ua_sumo.road import load_road, net_path
from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
from ua_sumo.sim.traffic import TrafficParams

pytestmark = pytest.mark.sumo


def test_traffic_overtakes_on_the_passing_lane_and_returns():
    road = load_road("flat_hill")
    params = TrafficParams(
        density_veh_per_km_lane=8.0, passing_lane_share=0.2, speed_drift_time_s=20.0
    )
    # Coarse steps: this test looks at minutes of traffic, not at the ego.
    world = SumoWorld(
        road,
        net_path("flat_hill"),
        params,
        seed=3,
        rng=np.random.default_rng(3),
        sumo=SumoParams(step_s=0.1),
    )
    with world:
        plan = world.start(ego_s_m=0.0, duration_s=400.0)
        first = world.background_states()
        assert len(first) == len(plan) == round(8.0 * road.length_m / 1000 * 2)
        factors0 = {vid: f for vid, (_, _, f) in first.items()}
        entered = {}
        stints, shares = [], []
        for k in range(round(300 / 0.1)):
            world.step()
            if k % 10:
                continue
            states = world.background_states()
            shares.append(np.mean([lane for lane, _, _ in states.values()]))
            for vid, (lane, _, _) in states.items():
                if lane == 1 and vid not in entered:
                    entered[vid] = k
                elif lane == 0 and vid in entered:
                    stints.append((k - entered.pop(vid)) * 0.1)
        last = world.background_states()
    # Vehicles overtake on the passing lane and return to the inner lane.
    assert len(stints) >= 50, f"only {len(stints)} completed passes in 5 minutes"
    assert np.median(stints) < 40.0, f"median time in the passing lane {np.median(stints):.0f} s"
    assert np.mean(shares[60:]) < 0.4  # keep-right duty: most traffic uses the inner lane
    # Desired speeds drifted (OU process), within their bounds.
    drift = np.array([last[v][2] - factors0[v] for v in last])
    assert np.std(drift) > 0.03
    assert all(params.min_speed_factor <= f <= params.max_speed_factor for _, _, f in last.values())
    speeds = np.array([s for _, s, _ in last.values()])
    assert 0.6 * road.speed_limit_mps < np.median(speeds) < 1.2 * road.speed_limit_mps


def test_insertion_speed_is_capped_by_the_slowest_vehicle():
    # twisty_rolling's limit is 29 m/s: a 0.6 speed factor allows only 17.4 m/s, below the
    # default insertion speed of 20 m/s, and SUMO refuses a vehicle inserted faster than that.
    road = load_road("twisty_rolling")
    params = TrafficParams(density_veh_per_km_lane=1.0, min_speed_factor=0.6, max_speed_factor=0.6)
    world = SumoWorld(
        road, net_path("twisty_rolling"), params, seed=1, rng=np.random.default_rng(1)
    )
    with world:
        plan = world.start(ego_s_m=0.0, duration_s=10.0)
        states = world.background_states()
    assert len(states) == len(plan) == 22
    assert max(s for _, s, _ in states.values()) <= 0.6 * road.speed_limit_mps
