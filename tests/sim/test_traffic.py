"""Background-traffic planning and the desired-speed drift."""

import numpy as np
import pytest

from ua_sumo.sim.traffic import TrafficParams, drift_speed_factors, plan_vehicles


def test_density_gives_vehicle_counts_per_lane_and_clearance():
    params = TrafficParams(density_veh_per_km_lane=10.0, passing_lane_share=0.3)
    plan = plan_vehicles(
        params, 8000.0, ego_s_m=500.0, rng=np.random.default_rng(3), speed_limit_mps=33.0
    )
    assert len(plan) == 160  # 10 / km / lane x 8 km x 2 lanes
    assert sum(v.lane_index == 1 for v in plan) == 48
    for v in plan:
        d = (v.s_m - 500.0) % 8000.0
        assert params.ego_clearance_m * 0.8 <= d <= 8000.0 - params.ego_clearance_m * 0.8
    trucks = sum(v.vclass == "truck" for v in plan)
    assert 5 <= trucks <= 30  # 10 % of 160, binomial spread


def test_plan_is_seeded():
    params = TrafficParams()
    a = plan_vehicles(params, 8000.0, 0.0, np.random.default_rng(1), speed_limit_mps=33.0)
    b = plan_vehicles(params, 8000.0, 0.0, np.random.default_rng(1), speed_limit_mps=33.0)
    c = plan_vehicles(params, 8000.0, 0.0, np.random.default_rng(2), speed_limit_mps=33.0)
    assert a == b and a != c


def test_traffic_above_jam_density_is_refused_with_the_limit_named():
    with pytest.raises(ValueError, match=r"above the jam density 125\.3/km/lane"):
        plan_vehicles(
            TrafficParams(density_veh_per_km_lane=130.0),
            5000.0,
            0.0,
            np.random.default_rng(0),
            speed_limit_mps=33.0,
        )
    with pytest.raises(ValueError, match="truck_share"):
        TrafficParams(truck_share=1.5)
    with pytest.raises(ValueError, match="car_follow_model"):
        TrafficParams(car_follow_model="IDM")


def test_insertion_speed_is_capped_by_the_slowest_vehicle_and_the_config():
    # twisty_rolling's limit is 29 m/s: a 0.6 speed factor allows only 17.4 m/s, below the
    # default insertion speed of 20 m/s, and SUMO refuses a vehicle inserted faster than that.
    slow = TrafficParams(density_veh_per_km_lane=2.0, min_speed_factor=0.6, max_speed_factor=0.6)
    plan = plan_vehicles(slow, 10_000.0, 0.0, np.random.default_rng(4), speed_limit_mps=29.0)
    speeds = {v.speed_mps for v in plan}
    assert len(speeds) == 1 and speeds.pop() == pytest.approx(0.98 * 0.6 * 29.0)
    free = TrafficParams(density_veh_per_km_lane=2.0, truck_share=0.0, min_speed_factor=0.9)
    plan = plan_vehicles(free, 10_000.0, 0.0, np.random.default_rng(4), speed_limit_mps=29.0)
    assert {v.speed_mps for v in plan} == {20.0}


def test_speed_drift_has_the_stated_stationary_sd_and_correlation_time():
    params = TrafficParams(
        speed_drift_sd=0.05, speed_drift_time_s=30.0, max_speed_factor=9.0, min_speed_factor=-9.0
    )
    rng = np.random.default_rng(11)
    base = np.full(4000, 1.0)
    f = base.copy()
    history = []
    for _ in range(300):  # 300 s at 1 s updates
        f = drift_speed_factors(f, base, params, 1.0, rng)
        history.append(f.copy())
    h = np.array(history)
    assert h[-1].std() == pytest.approx(0.05, rel=0.06)
    assert h[-1].mean() == pytest.approx(1.0, abs=0.005)
    lag = 30
    x, y = h[100] - 1.0, h[100 + lag] - 1.0
    corr = float((x * y).mean() / (x.std() * y.std()))
    assert corr == pytest.approx(np.exp(-lag / 30.0), abs=0.05)
