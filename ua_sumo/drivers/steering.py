"""Steering by PID on the lateral position error, with heading damping (section 3.3.2, Fig. 3.6).

The driver tracks a lateral reference that moves towards the target lane centre at the constant
rate LW / T_s, so the time left in a lane change is exactly T_cl = y_s T_s / LW (eq. 3.11,
y_s = lateral distance still to go). The loop is designed on the kinematic bicycle
(small angles): y'' = v^2 delta / L. With

    delta = L kappa + (L / v^2) (w^2 e + 2 zeta w e' + w_i^3 * int e),
    e = y_ref - y,  e' = y'_ref - v sin(psi)

the error obeys e'' + 2 zeta w e' + w^2 e = 0 (plus a slow integral for a steady bias), the
same at every speed; the e' term is the heading damping. Road-wheel angle delta becomes the
steering-wheel angle through the steering ratio. Wheelbase 2.675 m = L_F 1.07 + L_R 1.605
(Table 2.1); steering ratio 16 (assumed, typical for a mid-size car).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace


@dataclass(frozen=True, slots=True)
class SteeringParams:
    """Lateral PID driver."""

    natural_frequency_radps: float = 1.2
    """w: bandwidth of the lateral-error loop [rad/s]."""
    damping_ratio: float = 0.9
    """zeta: damping of the lateral-error loop (heading damping) [-]."""
    integral_frequency_radps: float = 0.3
    """w_i: strength of the integral action, w_i^3 multiplies int e [rad/s]."""
    integral_limit_ms: float = 2.0
    """Anti-windup bound on int e [m s]."""
    steering_ratio: float = 16.0
    """Steering-wheel angle per road-wheel angle (assumed) [-]."""
    wheelbase_m: float = 2.675
    """L = L_F + L_R (Table 2.1) [m]."""
    max_steering_wheel_rad: float = 8.0
    """Lock-to-centre steering-wheel angle (about 1.3 turns) [rad]."""
    min_design_speed_mps: float = 3.0
    """Below this the gains stop growing as 1 / v^2 [m/s]."""
    lane_change_duration_s: float = 4.0
    """T_s of eq. 3.11: duration of a complete lane change (assumed; naturalistic lane changes
    take about 4-6 s) [s]."""

    def __post_init__(self) -> None:
        for name in (
            "natural_frequency_radps",
            "damping_ratio",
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


@dataclass(frozen=True, slots=True)
class SteeringState:
    """Explicit state of the steering loop."""

    reference_m: float
    """Lateral reference the driver steers to (moves towards the target) [m]."""
    integral_ms: float = 0.0
    """Integral of the lateral error [m s]."""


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
) -> tuple[float, SteeringState]:
    """One step of the steering driver: returns (steering-wheel angle [rad], new state).

    ``target_m`` is the lateral position of the target lane centre, ``lateral_m`` and
    ``heading_rad`` the car's pose relative to the road (left and counter-clockwise positive).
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
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    rate = lane_width_m / params.lane_change_duration_s
    step = target_m - state.reference_m
    move = max(-rate * dt_s, min(rate * dt_s, step))
    ref = state.reference_m + move
    ref_rate = move / dt_s
    e = ref - lateral_m
    e_dot = ref_rate - speed_mps * math.sin(heading_rad)
    lim = params.integral_limit_ms
    integral = max(-lim, min(lim, state.integral_ms + e * dt_s))
    w, z, wi = params.natural_frequency_radps, params.damping_ratio, params.integral_frequency_radps
    v = max(abs(speed_mps), params.min_design_speed_mps)
    wheel = params.wheelbase_m * curvature_1pm + params.wheelbase_m / v**2 * (
        w * w * e + 2.0 * z * w * e_dot + wi**3 * integral
    )
    sw = params.steering_ratio * wheel
    sw_max = params.max_steering_wheel_rad
    sw = max(-sw_max, min(sw_max, sw))
    return sw, replace(state, reference_m=ref, integral_ms=integral)


def kinematic_bicycle_step(
    lateral_m: float,
    heading_rad: float,
    speed_mps: float,
    steering_wheel_rad: float,
    params: SteeringParams,
    dt_s: float,
    curvature_1pm: float = 0.0,
) -> tuple[float, float]:
    """Advance the lateral pose of a kinematic bicycle by ``dt_s`` (for predictions and tests).

    Returns (lateral_m, heading_rad) relative to a road of constant ``curvature_1pm``.
    """
    delta = steering_wheel_rad / params.steering_ratio
    yaw_rate = speed_mps * math.tan(delta) / params.wheelbase_m
    heading = heading_rad + (yaw_rate - speed_mps * curvature_1pm) * dt_s
    lateral = lateral_m + speed_mps * math.sin(heading) * dt_s
    return lateral, heading
