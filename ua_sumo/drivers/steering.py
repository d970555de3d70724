"""Steering by PID on the lateral position error, with heading damping (section 3.3.2, Fig. 3.6).

Reference. The lane-change reference of eq. 3.11 moves towards the target lane centre at the
constant rate LW / T_s, so the time left in a lane change is T_cl = y_s T_s / LW (y_s the
lateral distance still to go). A driver does not follow the corners of that ramp: the path it
steers along is the ramp passed through a critically damped second-order filter (bandwidth
``path_frequency_radps``). Its impulse response t exp(-w_f t) is never negative, so a monotone
ramp gives a monotone path that ends on the target without overshoot, and its acceleration is
known for the feed-forward.

Control law. With the lateral acceleration a_y that the car should have relative to the lane,

    a_y = v^2 kappa + y''_path + w^2 e + 2 zeta w e' + w_i^3 * int e,
    e = y_path - y,  e' = y'_path - y'   (y' = v_x sin psi + v_y cos psi, the drift the
                                          driver sees against the lane markings)

the road-wheel angle is delta = (L / v^2 + K_us) a_y: the steady-state steering of a car of
wheelbase L and understeer gradient K_us (kinematic bicycle for K_us = 0). The error then
obeys e'' + 2 zeta w e' + w^2 e = 0 (plus a slow integral for what the model misses), the
same at every speed. Road-wheel angle becomes the steering-wheel angle through the steering
ratio. Defaults match the full vehicle (``ua_sumo.vehicle``): wheelbase 2.675 m = L_F 1.07 +
L_R 1.605 (Table 2.1), steering ratio 16, K_us measured on it (see the field).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ua_sumo.vehicle._jit import njit


@dataclass(frozen=True, slots=True)
class SteeringParams:
    """Lateral PID driver."""

    natural_frequency_radps: float = 1.2
    """w: bandwidth of the lateral-error loop [rad/s]."""
    damping_ratio: float = 0.9
    """zeta: damping of the lateral-error loop (heading damping) [-]."""
    integral_frequency_radps: float = 0.5
    """w_i: strength of the integral action, w_i^3 multiplies int e [rad/s]."""
    integral_limit_ms: float = 2.0
    """Anti-windup bound on int e [m s]."""
    path_frequency_radps: float = 2.0
    """w_f: bandwidth of the critically damped filter that rounds the ramp of eq. 3.11 into
    the path the driver steers along (lag 2 / w_f = 1 s) [rad/s]."""
    steering_ratio: float = 16.0
    """Steering-wheel angle per road-wheel angle (the full vehicle's ``BodyParams``) [-]."""
    wheelbase_m: float = 2.675
    """L = L_F + L_R (Table 2.1) [m]."""
    understeer_gradient_radpmps2: float = 1.05e-3
    """K_us: extra road-wheel angle per lateral acceleration that the driver has learnt of its
    car [rad/(m/s^2)]; 1.00e-3 to 1.15e-3 measured on the full vehicle at 20-30 m/s and
    0.4-2.3 m/s^2 (tests/drivers/test_steering.py)."""
    max_steering_wheel_rad: float = 8.0
    """Lock-to-centre steering-wheel angle (about 1.3 turns) [rad]."""
    min_design_speed_mps: float = 3.0
    """Below this the gains stop growing as 1 / v^2 [m/s]."""
    lane_change_duration_s: float = 4.0
    """T_s of eq. 3.11: duration of the reference ramp of a complete lane change (assumed;
    naturalistic lane changes take about 4-6 s, the path adds about 1 s) [s]."""

    def __post_init__(self) -> None:
        for name in (
            "natural_frequency_radps",
            "damping_ratio",
            "path_frequency_radps",
            "steering_ratio",
            "wheelbase_m",
            "max_steering_wheel_rad",
            "min_design_speed_mps",
            "lane_change_duration_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SteeringParams.{name} must be positive, got {v}")
        if self.integral_frequency_radps < 0 or self.integral_limit_ms < 0:
            raise ValueError("integral gains and limits must be >= 0")
        if not (math.isfinite(self.understeer_gradient_radpmps2)):
            raise ValueError("SteeringParams.understeer_gradient_radpmps2 must be finite")

    def steer_per_lateral_accel(self, speed_mps: float) -> float:
        """Road-wheel angle per lateral acceleration in steady cornering, L / v^2 + K_us
        [rad/(m/s^2)] (floored speed, so standstill gives a finite gain)."""
        v = max(abs(speed_mps), self.min_design_speed_mps)
        return self.wheelbase_m / (v * v) + self.understeer_gradient_radpmps2


def steering_params_for(
    steering_ratio: float, wheelbase_m: float, base: SteeringParams | None = None
) -> SteeringParams:
    """The driver's steering for a car of this steering ratio and wheelbase (take both from
    the plant's parameters, e.g. ``VehicleParams().body``)."""
    return replace(base or SteeringParams(), steering_ratio=steering_ratio, wheelbase_m=wheelbase_m)


@dataclass(frozen=True, slots=True)
class SteeringState:
    """Explicit state of the steering loop."""

    reference_m: float
    """Lateral reference of eq. 3.11: moves towards the target at LW / T_s [m]."""
    integral_ms: float = 0.0
    """Integral of the lateral error [m s]."""
    path_m: float = math.nan
    """Path the driver steers along: the reference through the rounding filter (NaN: start
    on the reference) [m]."""
    path_rate_mps: float = 0.0
    """Lateral speed of that path [m/s]."""

    def __post_init__(self) -> None:
        if not math.isfinite(self.reference_m):
            raise ValueError(f"SteeringState.reference_m must be finite, got {self.reference_m}")
        if math.isnan(self.path_m):
            object.__setattr__(self, "path_m", self.reference_m)


def lane_change_time_left_s(distance_to_go_m: float, lane_width_m: float, t_s: float) -> float:
    """T_cl of eq. 3.11: T_cl = y_s T_s / LW, y_s the lateral distance still to go."""
    if not (lane_width_m > 0 and math.isfinite(distance_to_go_m)):
        raise ValueError(f"bad lane width {lane_width_m} or distance {distance_to_go_m}")
    return abs(distance_to_go_m) * t_s / lane_width_m


def steering_step(
    state: SteeringState,
    params: SteeringParams,
    target_m: float,
    lateral_m: float,
    heading_rad: float,
    speed_mps: float,
    curvature_1pm: float,
    lane_width_m: float,
    dt_s: float,
    lateral_rate_mps: float | None = None,
) -> tuple[float, SteeringState]:
    """One step of the steering driver: returns (steering-wheel angle [rad], new state).

    ``target_m`` is the lateral position of the target lane centre, ``lateral_m`` and
    ``heading_rad`` the car's pose relative to the road (left and counter-clockwise positive).
    ``lateral_rate_mps`` is the car's lateral speed relative to the lane (with the body's side
    slip, ``v_x sin psi + v_y cos psi``); without it, ``speed_mps sin psi`` (no side slip).
    """
    for name, v in (
        ("target_m", target_m),
        ("lateral_m", lateral_m),
        ("heading_rad", heading_rad),
        ("speed_mps", speed_mps),
        ("curvature_1pm", curvature_1pm),
    ):
        if not math.isfinite(v):
            raise ValueError(f"steering_step: {name} must be finite, got {v}")
    if lateral_rate_mps is None:
        lateral_rate_mps = speed_mps * math.sin(heading_rad)
    elif not math.isfinite(lateral_rate_mps):
        raise ValueError(f"steering_step: lateral_rate_mps must be finite, got {lateral_rate_mps}")
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    rate = lane_width_m / params.lane_change_duration_s
    step = target_m - state.reference_m
    ref = state.reference_m + max(-rate * dt_s, min(rate * dt_s, step))
    # Critically damped rounding of the ramp (semi-implicit Euler, stable for w_f dt << 1).
    wf = params.path_frequency_radps
    path_acc = wf * wf * (ref - state.path_m) - 2.0 * wf * state.path_rate_mps
    path_rate = state.path_rate_mps + path_acc * dt_s
    path = state.path_m + path_rate * dt_s
    e = path - lateral_m
    e_dot = path_rate - lateral_rate_mps
    w, z, wi = params.natural_frequency_radps, params.damping_ratio, params.integral_frequency_radps
    lim = params.integral_limit_ms
    integral = max(-lim, min(lim, state.integral_ms + e * dt_s))
    v = max(abs(speed_mps), params.min_design_speed_mps)
    lateral_accel = (
        v * v * curvature_1pm + path_acc + w * w * e + 2.0 * z * w * e_dot + wi**3 * integral
    )
    sw = params.steering_ratio * params.steer_per_lateral_accel(v) * lateral_accel
    sw_max = params.max_steering_wheel_rad
    if abs(sw) > sw_max:
        # Saturated: hold the integral (anti-windup).
        sw = math.copysign(sw_max, sw)
        integral = state.integral_ms
    new = SteeringState(ref, integral, path, path_rate)
    return sw, new


def steering_kernel_params(params: SteeringParams) -> np.ndarray:
    """The constants ``_steering_kernel`` reads, in its order (``w_i^3`` computed here by
    Python's ``**``, as ``steering_step`` does, so the product is the same to the bit)."""
    p = params
    return np.array([
        p.lane_change_duration_s, p.path_frequency_radps, p.natural_frequency_radps,
        p.damping_ratio, p.integral_frequency_radps**3, p.integral_limit_ms,
        p.min_design_speed_mps, p.steering_ratio, p.wheelbase_m, p.understeer_gradient_radpmps2,
        p.max_steering_wheel_rad,
    ])  # fmt: skip


def steering_step_compiled(
    state: tuple[float, float, float, float],
    k: np.ndarray,
    target_m: float,
    lateral_m: float,
    heading_rad: float,
    speed_mps: float,
    curvature_1pm: float,
    lane_width_m: float,
    dt_s: float,
    lateral_rate_mps: float,
) -> tuple[float, tuple[float, float, float, float]]:
    """``steering_step`` compiled, for the 50 Hz loop, without building a ``SteeringState``:
    ``state`` holds its fields in order (reference, integral, path, path rate), ``k`` is
    ``steering_kernel_params(params)``. Returns (steering-wheel angle [rad], the new state's
    four fields). The same operations in the same order as ``steering_step`` (the
    reference; equal to the bit, tests/drivers/test_steering.py), with its checks of the inputs
    (a sum of finite values is finite, so one test covers them all)."""
    if not math.isfinite(
        target_m + lateral_m + heading_rad + speed_mps + curvature_1pm + lateral_rate_mps
    ):
        # Name the culprit (or go on, when only the sum overflowed).
        named = (("target_m", target_m), ("lateral_m", lateral_m), ("heading_rad", heading_rad),
                 ("speed_mps", speed_mps), ("curvature_1pm", curvature_1pm),
                 ("lateral_rate_mps", lateral_rate_mps))  # fmt: skip
        for name, v in named:
            if not math.isfinite(v):
                raise ValueError(f"steering_step: {name} must be finite, got {v}")
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    ref, integral, path, path_rate = state
    return _steering_kernel(
        float(ref), float(integral), float(path), float(path_rate), k, float(target_m),
        float(lateral_m), float(speed_mps), float(curvature_1pm), float(lane_width_m),
        float(dt_s), float(lateral_rate_mps),
    )  # fmt: skip


@njit
def _steering_kernel(
    ref0, int0, path0, rate0, k, target, y, speed, kappa, lw, dt, rate_y
):  # pragma: no cover
    # steering_step's body term for term; Python's min(a, b) is b if b < a else a and
    # max(a, b) is b if b > a else a (written out so that even signed zeros agree).
    rate = lw / k[0]
    step = target - ref0
    hi = rate * dt
    lo = -rate * dt
    inner = step if step < hi else hi
    ref = ref0 + (inner if inner > lo else lo)
    wf = k[1]
    path_acc = wf * wf * (ref - path0) - 2.0 * wf * rate0
    path_rate = rate0 + path_acc * dt
    path = path0 + path_rate * dt
    e = path - y
    e_dot = path_rate - rate_y
    w, z, wi3, lim = k[2], k[3], k[4], k[5]
    acc_i = int0 + e * dt
    inner = acc_i if acc_i < lim else lim
    integral = inner if inner > -lim else -lim
    a_speed = abs(speed)
    v = k[6] if k[6] > a_speed else a_speed
    lateral_accel = v * v * kappa + path_acc + w * w * e + 2.0 * z * w * e_dot + wi3 * integral
    a_v = abs(v)
    vf = k[6] if k[6] > a_v else a_v
    gain = k[8] / (vf * vf) + k[9]
    sw = k[7] * gain * lateral_accel
    sw_max = k[10]
    if abs(sw) > sw_max:
        sw = math.copysign(sw_max, sw)
        integral = int0
    return sw, (ref, integral, path, path_rate)


def kinematic_bicycle_step(
    lateral_m: float,
    heading_rad: float,
    speed_mps: float,
    steering_wheel_rad: float,
    params: SteeringParams,
    dt_s: float,
    curvature_1pm: float = 0.0,
) -> tuple[float, float]:
    """Advance the lateral pose of a bicycle by ``dt_s`` (for predictions and tests).

    The yaw rate is the steady-state answer of a car of understeer gradient K_us,
    r = v delta / (L + K_us v^2) (the kinematic bicycle for K_us = 0), so the driver's own model
    of its car. Returns (lateral_m, heading_rad) relative to a road of constant
    ``curvature_1pm``.
    """
    delta = steering_wheel_rad / params.steering_ratio
    v2 = speed_mps * speed_mps
    yaw_rate = (
        speed_mps
        * math.tan(delta)
        / (params.wheelbase_m + params.understeer_gradient_radpmps2 * v2)
    )
    heading = heading_rad + (yaw_rate - speed_mps * curvature_1pm) * dt_s
    lateral = lateral_m + speed_mps * math.sin(heading) * dt_s
    return lateral, heading
