"""ACC-like longitudinal driver model (section 3.3.1, eq. 3.9, Fig. 3.4-3.5).

Upper controller: picks the mode and the desired speed.

* Mode (Fig. 3.4): with the time headway TH of eq. 3.9, the model enters car following when
  TH < t0 and goes back to free driving only when TH > t0 + t_eps (hysteresis), or when no
  leader is within the look-ahead.
* Free driving: the desired speed is the (estimated) desired speed of the driver (section
  3.3.3).
* Car following: the desired speed keeps the three-second rule: ``v_lead + k_gap (gap - t0 v)``,
  so that in steady following the gap is ``t0 v`` and TH = t0 = 3 s.

TH is measured on the bumper-to-bumper gap. Eq. 3.9 writes positions; with SUMO's front-bumper
positions that headway is longer by the leader's length over the speed, so keeping the bumper
TH at 3 s keeps eq. 3.9's TH above 3 s.

Lower controller (Fig. 3.5): a discrete PID on the speed error that sets the longitudinal tyre
force ``F_x = m a`` (the input of the vehicle model 3.1-3.8), mapped to pedals by the force the
car can give at full accelerator and full brake.

``acc_step`` is written out in two kernels, operation for operation: the human driver's
(``drivers._human_kernel``) and the model-based detector's copy (``detect._rational_kernel``);
their lockstep tests fail when this one changes alone.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

from ua_sumo.constants import GRAVITY_MPS2


class Mode(enum.Enum):
    """Driving mode of Fig. 3.4."""

    FREE = "free"
    FOLLOWING = "following"


# The members as module constants: an Enum member read from its class costs about ten plain
# attribute reads in Python 3.11, and ``acc_step`` (50 Hz) tests the mode several times.
_FREE, _FOLLOWING = Mode.FREE, Mode.FOLLOWING


@dataclass(frozen=True, slots=True)
class AccParams:
    """Parameters of the ACC-like model."""

    t0_s: float = 3.0
    """t0 of Fig. 3.4: desired time headway, three-second rule [s]."""
    t_eps_s: float = 0.5
    """t_epsilon of Fig. 3.4: hysteresis added to t0 before leaving car following [s]."""
    lookahead_m: float = 200.0
    """A leader further ahead than this is ignored (free driving) [m]."""
    gap_gain_per_s: float = 0.2
    """Desired-speed correction per metre of gap error in car following [1/s]."""
    kp_per_s: float = 0.8
    """Lower PID: acceleration per m/s of speed error [1/s]."""
    ki_per_s2: float = 0.08
    """Lower PID: acceleration per m of integrated speed error [1/s^2]."""
    kd: float = 0.0
    """Lower PID: acceleration per m/s^2 of speed-error rate [-]."""
    max_accel_mps2: float = 2.0
    """Largest commanded acceleration [m/s^2]."""
    max_decel_mps2: float = 6.0
    """Largest commanded deceleration, a magnitude [m/s^2] (the game's a_min = -6)."""
    mass_kg: float = 1450.0
    """Vehicle mass m (Table 2.1) [kg]."""
    max_drive_force_n: float = 6000.0
    """Drive force at full accelerator, for the pedal map [N]."""
    max_brake_force_n: float = 0.9 * 1450.0 * GRAVITY_MPS2
    """Brake force at full brake pedal, for the pedal map [N] (about 0.9 g)."""

    def __post_init__(self) -> None:
        for name in ("t0_s", "lookahead_m", "mass_kg", "max_drive_force_n", "max_brake_force_n"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"AccParams.{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.t_eps_s) and self.t_eps_s >= 0):
            raise ValueError(f"AccParams.t_eps_s must be >= 0, got {self.t_eps_s}")


def time_headway_s(gap_m: float, speed_mps: float) -> float:
    """Eq. 3.9: gap over the follower's speed [s]; infinite at standstill with a gap."""
    if not (math.isfinite(gap_m) and math.isfinite(speed_mps)):
        raise ValueError(f"gap_m and speed_mps must be finite, got {gap_m}, {speed_mps}")
    if speed_mps <= 1e-6:
        return math.inf if gap_m > 0 else 0.0
    return gap_m / speed_mps


def next_mode(mode: Mode, headway_s: float, p: AccParams) -> Mode:
    """Fig. 3.4: enter following below t0, leave above t0 + t_eps."""
    if mode is Mode.FREE:
        return Mode.FOLLOWING if headway_s < p.t0_s else Mode.FREE
    return Mode.FREE if headway_s > p.t0_s + p.t_eps_s else Mode.FOLLOWING


def upper_desired_speed_mps(
    mode: Mode,
    free_speed_mps: float,
    speed_mps: float,
    gap_m: float | None,
    leader_speed_mps: float | None,
    p: AccParams,
    headway_s: float | None = None,
) -> float:
    """The upper controller's desired speed in ``mode`` [m/s]; in car following it keeps the
    gap ``headway_s * v`` (default t0: the three-second rule)."""
    if mode is Mode.FREE or gap_m is None or leader_speed_mps is None:
        return free_speed_mps
    th = p.t0_s if headway_s is None else headway_s
    follow = leader_speed_mps + p.gap_gain_per_s * (gap_m - th * speed_mps)
    return min(max(follow, 0.0), free_speed_mps)


class AccState(NamedTuple):
    """Explicit state of the ACC-like model (an immutable named tuple: one is built every
    50 Hz step, in a third of a frozen dataclass's time)."""

    mode: Mode = Mode.FREE
    integral_m: float = 0.0
    """Integrated speed error of the lower PID [m]."""
    prev_error_mps: float = 0.0


class AccOutput(NamedTuple):
    """What the ACC-like model decides this step (an immutable named tuple: one is built every
    50 Hz step, in a third of a frozen dataclass's time)."""

    mode: Mode
    desired_speed_mps: float
    accel_mps2: float
    """Commanded acceleration [m/s^2]."""
    force_n: float
    """Longitudinal tyre force F_x of eq. 3.2 [N]."""
    accel_pedal: float
    brake_pedal: float


_new_tuple = tuple.__new__


def force_to_pedals(force_n: float, p: AccParams) -> tuple[float, float]:
    """Static pedal map: one pedal at a time, fractions of full travel."""
    if force_n >= 0.0:
        return min(force_n / p.max_drive_force_n, 1.0), 0.0
    return 0.0, min(-force_n / p.max_brake_force_n, 1.0)


def acc_step(
    state: AccState,
    p: AccParams,
    dt_s: float,
    speed_mps: float,
    free_speed_mps: float,
    gap_m: float | None = None,
    leader_speed_mps: float | None = None,
    headway_s: float | None = None,
) -> tuple[AccState, AccOutput]:
    """One step of the upper and lower controllers. ``headway_s``: the time headway kept in
    car following (default t0; the mode's thresholds stay t0 and t0 + t_eps of Fig. 3.4)."""
    if not (math.isfinite(speed_mps) and math.isfinite(free_speed_mps)):
        raise ValueError(f"speeds must be finite, got {speed_mps}, {free_speed_mps}")
    # time_headway_s, next_mode, upper_desired_speed_mps and force_to_pedals written out
    # (the same operations; this runs every 50 Hz step of every driver).
    if gap_m is not None and gap_m > p.lookahead_m:
        gap_m = leader_speed_mps = None
    mode = state.mode
    if gap_m is None:
        if mode is _FOLLOWING:
            mode = _FREE  # infinite headway
    else:
        headway = time_headway_s(gap_m, speed_mps)
        if mode is _FREE:
            mode = _FOLLOWING if headway < p.t0_s else _FREE
        else:
            mode = _FREE if headway > p.t0_s + p.t_eps_s else _FOLLOWING
    if mode is _FREE or gap_m is None or leader_speed_mps is None:
        desired = free_speed_mps
    else:
        th = p.t0_s if headway_s is None else headway_s
        follow = leader_speed_mps + p.gap_gain_per_s * (gap_m - th * speed_mps)
        desired = min(max(follow, 0.0), free_speed_mps)
    error = desired - speed_mps
    accel_raw = p.kp_per_s * error + p.ki_per_s2 * state.integral_m
    accel_raw += p.kd * (error - state.prev_error_mps) / dt_s
    accel = min(max(accel_raw, -p.max_decel_mps2), p.max_accel_mps2)
    # Anti-windup: integrate only while the command is not saturated against the error.
    saturated = accel != accel_raw and (accel_raw > 0) == (error > 0)
    integral = state.integral_m if saturated else state.integral_m + error * dt_s
    force = p.mass_kg * accel
    if force >= 0.0:
        accel_pedal, brake_pedal = min(force / p.max_drive_force_n, 1.0), 0.0
    else:
        accel_pedal, brake_pedal = 0.0, min(-force / p.max_brake_force_n, 1.0)
    # Every field, straight through tuple.__new__ (the named tuples' own __new__ is one more
    # Python call each, per tick of every driver).
    new_state = _new_tuple(AccState, (mode, integral, error))
    return new_state, _new_tuple(AccOutput, (mode, desired, accel, force, accel_pedal, brake_pedal))
