"""Steering PID and lane-change timing (eq. 3.11) on the kinematic bicycle."""

import math

import numpy as np
import pytest

from ua_sumo.drivers.steering import (
    SteeringParams,
    SteeringState,
    kinematic_bicycle_step,
    lane_change_time_left_s,
    steering_kernel_params,
    steering_step,
    steering_step_compiled,
)

P = SteeringParams()
LW = 3.5
DT = 0.02


def _run(y0, target, v=25.0, seconds=12.0, curvature=0.0):
    st = SteeringState(reference_m=y0)
    y, psi = y0, 0.0
    ys, sws = [], []
    for _ in range(int(seconds / DT)):
        sw, st = steering_step(st, P, target, y, psi, v, curvature, LW, DT)
        y, psi = kinematic_bicycle_step(y, psi, v, sw, P, DT, curvature)
        ys.append(y)
        sws.append(sw)
    return np.array(ys), np.array(sws)


def test_t_cl_is_3_11():
    assert lane_change_time_left_s(LW, LW, 4.0) == pytest.approx(4.0)
    assert lane_change_time_left_s(0.25 * LW, LW, 4.0) == pytest.approx(1.0)


@pytest.mark.parametrize("v", [15.0, 30.0])
def test_lane_change_reaches_target_in_about_t_s(v):
    ys, _ = _run(-LW / 2, LW / 2, v)
    t = np.arange(ys.size) * DT
    arrive = t[np.flatnonzero(np.abs(ys - LW / 2) < 0.2)[0]]
    assert P.lane_change_duration_s - 0.5 < arrive < P.lane_change_duration_s + 2.0
    assert ys.max() - LW / 2 < 0.35  # small overshoot
    assert abs(ys[-1] - LW / 2) < 0.02


def test_mirror_symmetry():
    y_left, sw_left = _run(-LW / 2, LW / 2)
    y_right, sw_right = _run(LW / 2, -LW / 2)
    np.testing.assert_allclose(y_left, -y_right, atol=1e-9)
    np.testing.assert_allclose(sw_left, -sw_right, atol=1e-9)


def test_on_target_straight_road_no_steering():
    ys, sws = _run(-LW / 2, -LW / 2, seconds=2.0)
    assert np.abs(sws).max() == 0.0 and np.abs(ys + LW / 2).max() == 0.0


def test_curve_feedforward_holds_lane():
    # A left curve of 500 m radius at 25 m/s: the steady-state steering ratio (L + K_us v^2)
    # kappa of the driver's own car model keeps it on its centre.
    ys, sws = _run(-LW / 2, -LW / 2, seconds=5.0, curvature=1 / 500)
    assert np.abs(ys + LW / 2).max() < 0.05
    expected = P.steering_ratio * (P.wheelbase_m + P.understeer_gradient_radpmps2 * 25.0**2) / 500
    assert sws[-1] == pytest.approx(expected, rel=0.02)


def test_bad_input_raises():
    with pytest.raises(ValueError, match="lateral_m"):
        steering_step(SteeringState(0.0), P, 0.0, float("nan"), 0.0, 20.0, 0.0, LW, DT)
    with pytest.raises(ValueError, match="steering_ratio"):
        SteeringParams(steering_ratio=0.0)


def _random_steering_cases(n, seed=0):
    """States and inputs over the whole range the driver meets: lane changes (targets a lane
    away), large errors, the integral at and past its limit, standstill and reversing speeds,
    and lateral rates that saturate the wheel."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        integral = rng.choice([P.integral_limit_ms, -P.integral_limit_ms, rng.normal(0, 1.5)])
        state = SteeringState(rng.normal(0, 2), float(integral), rng.normal(0, 2), rng.normal(0, 1))
        speed = float(rng.choice([rng.uniform(0, 45), 0.0, -2.0, P.min_design_speed_mps]))
        rate = rng.normal(0, 1) * (20.0 if k % 5 == 0 else 1.0)
        inputs = (float(rng.choice([-1.75, 1.75, 1.8])), rng.normal(0, 2), rng.normal(0, 0.1),
                  speed, rng.normal(0, 0.01), float(rng.choice([3.5, 3.6])), DT, rate)  # fmt: skip
        yield state, inputs


def test_compiled_steering_equals_the_python_step_bit_for_bit():
    # The lateral driver (the ego's human and the model-based copy) steers by the compiled
    # step; steering_step is its reference, term for term.
    k = steering_kernel_params(P)
    saturated = 0
    for state, inputs in _random_steering_cases(5000):
        sw, new = steering_step(state, P, *inputs)
        fields = (state.reference_m, state.integral_ms, state.path_m, state.path_rate_mps)
        sw_c, new_c = steering_step_compiled(fields, k, *inputs)
        assert sw_c == sw
        assert new_c == (new.reference_m, new.integral_ms, new.path_m, new.path_rate_mps)
        saturated += abs(sw) == P.max_steering_wheel_rad
    assert 100 < saturated < 4900  # both branches of the anti-windup were met


def test_compiled_steering_rejects_bad_input_by_name():
    k = steering_kernel_params(P)
    with pytest.raises(ValueError, match="lateral_m"):
        steering_step_compiled((0.0,) * 4, k, 0.0, float("nan"), 0.0, 20.0, 0.0, LW, DT, 0.0)
    with pytest.raises(ValueError, match="lateral_rate_mps"):
        steering_step_compiled((0.0,) * 4, k, 0.0, 0.0, 0.0, 20.0, 0.0, LW, DT, float("inf"))
    with pytest.raises(ValueError, match="dt_s"):
        steering_step_compiled((0.0,) * 4, k, 0.0, 0.0, 0.0, 20.0, 0.0, LW, 0.0, 0.0)
    # Finite values whose sum overflows are no error.
    big = 1e308
    sw, _ = steering_step_compiled((0.0,) * 4, k, big, big, 0.0, 20.0, 0.0, LW, DT, 0.0)
    assert math.isfinite(sw)
