"""Modified Gipps car following (dissertation eq. 1.1, after Gipps 1981 and Lee and Peng).

The follower ``n`` picks its speed one reaction time ``tau`` ahead as the smaller of a free-road
branch and a safe-braking branch:

    V_n(t+tau) = min( v + 2.5 a tau (1 - v/V) sqrt(0.025 + v/V),
                      b tau + sqrt(b^2 tau^2 - b [2 (x_{n-1} - s_{n-1} - x_n) - 2 v tau
                                                  - v_{n-1}^2 / b_hat]) )

Reading of the PDF text (signs are garbled there): ``b`` and ``b_hat`` are *negative*
decelerations in Gipps' convention, so with the positive magnitudes used here, ``B = -b`` and
``B_hat = -b_hat``, the braking branch is

    -B tau + sqrt(B^2 tau^2 + B [2 g - 2 v tau + v_{n-1}^2 / B_hat]),

where ``g = x_{n-1} - s_{n-1} - x_n`` is the spacing left after the leader's effective size
(its length plus a standstill margin). Gipps' original has ``- v tau``; the ``- 2 v tau`` printed in
eq. 1.1 is Lee and Peng's modification: the follower keeps its speed for one more reaction time
before it sees the leader brake. That makes the equilibrium spacing ``2 v tau`` (for
``B = B_hat``), about one car length per 10 mph at ``tau = 0.5 s`` (rule a of section 2.2.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class GippsParams:
    """Parameters of one driver in the modified Gipps model (eq. 1.1)."""

    max_accel_mps2: float = 1.7
    """a_n: the driver's allowable maximum acceleration [m/s^2] (Gipps 1981)."""
    max_decel_mps2: float = 3.4
    """B = -b_n: the driver's allowable maximum deceleration, a magnitude [m/s^2] (Gipps 1981)."""
    leader_decel_estimate_mps2: float = 3.4
    """B_hat = -b_hat: the driver's estimate of the leader's maximum deceleration [m/s^2]."""
    reaction_time_s: float = 0.5
    """tau: reaction time, also the model's update interval [s] (0.5 s gives the safe distance
    of one car length per 10 mph of section 2.2.5 a)."""
    standstill_margin_m: float = 2.0
    """s_{n-1} minus the leader's length: the gap kept at standstill [m]."""
    emergency_decel_mps2: float = 9.0
    """Hardest deceleration the braking branch may ask for, a magnitude [m/s^2]: about what
    the tyres give on dry asphalt (the full vehicle reaches 9.5-9.8 under ABS). ``B`` is the
    deceleration the driver *plans* with; when the leader brakes harder than ``B_hat`` the
    safe-braking branch asks for more than ``B``, and a driver then brakes harder rather than
    run into the leader."""

    def __post_init__(self) -> None:
        if not self.emergency_decel_mps2 >= self.max_decel_mps2:
            raise ValueError(
                f"emergency_decel_mps2 ({self.emergency_decel_mps2}) must be >= max_decel_mps2 "
                f"({self.max_decel_mps2})"
            )
        for name in ("max_accel_mps2", "max_decel_mps2", "leader_decel_estimate_mps2"):
            _require_positive(name, getattr(self, name))
        _require_positive("reaction_time_s", self.reaction_time_s)
        if not math.isfinite(self.standstill_margin_m) or self.standstill_margin_m < 0.0:
            raise ValueError(f"standstill_margin_m must be >= 0, got {self.standstill_margin_m}")


def _require_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")


def _require_finite(**values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")


def free_road_speed_mps(speed_mps: float, desired_speed_mps: float, p: GippsParams) -> float:
    """Free-road branch of eq. 1.1: the speed one reaction time ahead [m/s].

    Above the desired speed the factor ``(1 - v/V)`` turns negative and the branch slows the car
    down towards ``V``; the square root is kept real by clamping ``v/V`` at zero.
    """
    # One test per call at 50 Hz: a sum of finite values is finite (the checks below name the
    # culprit, or pass when only the sum overflowed).
    if not (math.isfinite(speed_mps + desired_speed_mps) and desired_speed_mps > 0.0):
        _require_finite(speed_mps=speed_mps, desired_speed_mps=desired_speed_mps)
        _require_positive("desired_speed_mps", desired_speed_mps)
    ratio = max(speed_mps, 0.0) / desired_speed_mps
    tau = p.reaction_time_s
    return speed_mps + 2.5 * p.max_accel_mps2 * tau * (1.0 - ratio) * math.sqrt(0.025 + ratio)


def braking_speed_mps(
    speed_mps: float, gap_m: float, leader_speed_mps: float, p: GippsParams
) -> float:
    """Safe-braking branch of eq. 1.1 (magnitude form, see the module docstring) [m/s].

    ``gap_m`` is the bumper-to-bumper gap to the leader; the standstill margin is taken off it.
    When the spacing is already unsafe (negative radicand) the answer is 0: brake as hard as
    allowed.
    """
    if not math.isfinite(speed_mps + gap_m + leader_speed_mps):  # one test (see above)
        _require_finite(speed_mps=speed_mps, gap_m=gap_m, leader_speed_mps=leader_speed_mps)
    big_b, tau = p.max_decel_mps2, p.reaction_time_s
    spacing = gap_m - p.standstill_margin_m
    lead = max(leader_speed_mps, 0.0)
    radicand = big_b**2 * tau**2 + big_b * (
        2.0 * spacing - 2.0 * speed_mps * tau + lead**2 / p.leader_decel_estimate_mps2
    )
    if radicand <= 0.0:
        return 0.0
    return max(-big_b * tau + math.sqrt(radicand), 0.0)


def target_speed_mps(
    speed_mps: float,
    desired_speed_mps: float,
    p: GippsParams,
    gap_m: float | None = None,
    leader_speed_mps: float | None = None,
) -> float:
    """V_n(t + tau) of eq. 1.1: the speed the follower aims for one reaction time ahead [m/s].

    Without a leader (``gap_m is None``) only the free-road branch applies.
    """
    free = free_road_speed_mps(speed_mps, desired_speed_mps, p)
    if gap_m is None:
        return max(free, 0.0)
    if leader_speed_mps is None:
        raise ValueError("leader_speed_mps is required when gap_m is given")
    return max(min(free, braking_speed_mps(speed_mps, gap_m, leader_speed_mps, p)), 0.0)


def target_accel_mps2(
    speed_mps: float,
    desired_speed_mps: float,
    p: GippsParams,
    gap_m: float | None = None,
    leader_speed_mps: float | None = None,
) -> float:
    """The acceleration that reaches the eq. 1.1 target speed in one reaction time [m/s^2].

    This is how the model runs at 50 Hz: the target is re-evaluated every step and approached at
    ``(V(t+tau) - v) / tau``. The free-road branch is bounded by the driver's limits ``[-B, a]``;
    when the safe-braking branch is the smaller one, its deceleration is bounded only by
    ``emergency_decel_mps2`` (what the tyres give). Clipping that branch at the comfortable
    ``B`` as well made a follower at equilibrium run into a leader braking at 5 or 8 m/s^2.
    """
    free = max(free_road_speed_mps(speed_mps, desired_speed_mps, p), 0.0)
    floor = -p.max_decel_mps2
    target = free
    if gap_m is not None:
        if leader_speed_mps is None:
            raise ValueError("leader_speed_mps is required when gap_m is given")
        braking = braking_speed_mps(speed_mps, gap_m, leader_speed_mps, p)
        if braking < free:
            target, floor = braking, -p.emergency_decel_mps2
    accel = (target - speed_mps) / p.reaction_time_s
    return float(min(max(accel, floor), p.max_accel_mps2))


def equilibrium_gap_m(speed_mps: float, p: GippsParams) -> float:
    """Bumper gap at which eq. 1.1 holds a follower at the leader's constant speed ``v`` [m].

    Setting ``V(t+tau) = v_{n-1} = v`` in the braking branch and solving for the spacing gives
    ``g = v^2 (1/B - 1/B_hat) / 2 + 2 v tau``, plus the standstill margin.
    """
    v, tau = speed_mps, p.reaction_time_s
    inv = 1.0 / p.max_decel_mps2 - 1.0 / p.leader_decel_estimate_mps2
    return 0.5 * v**2 * inv + 2.0 * v * tau + p.standstill_margin_m


@dataclass(frozen=True, slots=True)
class GippsTrack:
    """State of a virtual Gipps follower: the trajectory X_Gipps that the pedal driver tracks."""

    position_m: float
    """Front-bumper position along the road [m]."""
    speed_mps: float


def advance_track(
    track: GippsTrack,
    dt_s: float,
    desired_speed_mps: float,
    p: GippsParams,
    leader_position_m: float | None = None,
    leader_speed_mps: float | None = None,
    leader_length_m: float = 0.0,
    accel_mps2: float | None = None,
) -> GippsTrack:
    """Advance the virtual Gipps car by ``dt_s`` behind a leader (front position, speed, length).

    ``accel_mps2`` overrides the model's acceleration (a lane-change game's choice, for example).
    The speed never goes negative; the position is integrated with the trapezoidal rule.
    """
    if accel_mps2 is None:
        gap = None
        if leader_position_m is not None:
            gap = leader_position_m - leader_length_m - track.position_m
        accel_mps2 = target_accel_mps2(track.speed_mps, desired_speed_mps, p, gap, leader_speed_mps)
    new_speed = max(track.speed_mps + accel_mps2 * dt_s, 0.0)
    new_pos = track.position_m + 0.5 * (track.speed_mps + new_speed) * dt_s
    return GippsTrack(new_pos, new_speed)
