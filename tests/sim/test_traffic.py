"""Background-traffic planning and the desired-speed drift."""

import numpy as np
import pytest

from ua_sumo.sim.traffic import TrafficParams, drift_speed_factors, plan_vehicles


def test_density_gives_vehicle_counts_per_lane_and_clearance():
    params = TrafficParams(density_veh_per_km_lane=10.0, passing_lane_share=0.3)
    plan = plan_vehicles(params, 8000.0, ego_s_m=500.0, rng=np.random.default_rng(3))
    assert len(plan) == 160  # 10 / km / lane x 8 km x 2 lanes
    assert sum(v.lane_index == 1 for v in plan) == 48
    for v in plan:
        d = (v.s_m - 500.0) % 8000.0
        assert params.ego_clearance_m * 0.8 <= d <= 8000.0 - params.ego_clearance_m * 0.8
    trucks = sum(v.vclass == "truck" for v in plan)
    assert 5 <= trucks <= 30  # 10 % of 160, binomial spread


def test_plan_is_seeded():
    params = TrafficParams()
    a = plan_vehicles(params, 8000.0, 0.0, np.random.default_rng(1))
    b = plan_vehicles(params, 8000.0, 0.0, np.random.default_rng(1))
    c = plan_vehicles(params, 8000.0, 0.0, np.random.default_rng(2))
    assert a == b and a != c


def test_too_dense_traffic_is_refused():
    with pytest.raises(ValueError, match="too dense"):
        plan_vehicles(
            TrafficParams(density_veh_per_km_lane=60.0), 5000.0, 0.0, np.random.default_rng(0)
        )
    with pytest.raises(ValueError, match="truck_share"):
        TrafficParams(truck_share=1.5)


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
