"""The pedal driver of section 2.2.5 (rules a-f): one foot, two pedals, PID throttle.

Rules, as implemented:

a) Safe distance: one car length per 10 mph (``safe_distance_m``).
b) Never both pedals: one foot (``Foot``) is on the accelerator, on the brake, or on its way.
c) Within the safe distance the driver brakes if closing in on the leader, else lifts off the
   accelerator and lets the car coast (``following_demand``).
d) Moving the foot between the pedals takes ``pedal_switch_s`` (about 0.6 s); meanwhile neither
   pedal is pressed.
e) Brake position ``1 - exp(-theta)`` (eq. 2.10) with ``theta = (V_following - V_lead) /
   headway`` (eq. 2.11, in 1/s).
f) Throttle by the discrete PID of eq. 2.12 on the position error of eq. 2.13 against a reference
   trajectory (the Gipps car of Fig. 2.5). Eq. 2.12 steps from ``t`` to ``t + tau``: the driver
   revises the pedal once per reaction time ``tau`` and holds it in between. With that period the
   velocity form ``du = K1 e + K2 de + K3 d(de/dt)`` is a PID with integral gain ``K1 / tau``,
   proportional gain ``K2`` and derivative gain ``K3``. The error rate ``de/dt`` is the speed
   difference to the reference, which the driver sees directly.

The foot follows the commanded positions with a first-order lag (``pedal_lag_s``): small for a
driver who changes the pedal often, larger for a smooth one (Fig. 2.11).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from ua_sumo.constants import MPH_TO_MPS


class Foot(enum.Enum):
    """Where the driver's right foot is."""

    ACCEL = "accel"
    TO_BRAKE = "to_brake"
    BRAKE = "brake"
    TO_ACCEL = "to_accel"


# The members as module constants: an Enum member read from its class costs about ten plain
# attribute reads in Python 3.11, and ``_moved`` tests the foot up to eight times a step.
_ACCEL, _TO_BRAKE, _BRAKE, _TO_ACCEL = Foot.ACCEL, Foot.TO_BRAKE, Foot.BRAKE, Foot.TO_ACCEL


@dataclass(frozen=True, slots=True)
class PedalParams:
    """Parameters of the pedal driver (section 2.2.5)."""

    reaction_time_s: float = 0.5
    """tau of eq. 2.12: the interval at which the driver revises the pedals [s]."""
    k1_per_m: float = 0.02
    """K1 of eq. 2.12, throttle per metre of position error per revision [1/m]."""
    k2_per_m: float = 0.23
    """K2 of eq. 2.12, throttle per metre of change of the error [1/m]."""
    k3_s_per_m: float = 0.45
    """K3 of eq. 2.12, throttle per m/s of change of the error rate [s/m]."""
    pedal_switch_s: float = 0.6
    """Time to move the foot between the pedals (rule d) [s]."""
    car_length_m: float = 4.5
    """Car length of the safe-distance rule (rule a) [m]."""
    standstill_gap_m: float = 2.0
    """Gap added to rule a so that the driver still brakes when creeping up at low speed [m]
    (rule a alone shrinks to zero at standstill)."""
    pedal_lag_s: float = 0.15
    """Time constant of the foot reaching the commanded pedal position [s]."""
    throttle_to_leave_brake: float = 0.02
    """Throttle demand that makes the foot leave a released brake pedal [0, 1]."""
    brake_decel_per_pedal_mps2: float = 30.0
    """A linear brake model, deceleration per unit brake pedal [m/s^2] (the full vehicle: about
    3.1 m/s^2 at 0.1). Only ``full_brake_pedal`` uses it: both drivers now take their brake
    model from the ``CarModel`` measured on the plant they drive
    (``ua_sumo.drivers.car_model``)."""
    full_brake_decel_mps2: float = 9.5
    """Deceleration of full braking (the tyres' limit, about 0.97 g on dry asphalt), for
    ``full_brake_pedal`` [m/s^2]."""
    comfort_decel_mps2: float = 3.0
    """Largest deceleration the driver uses to get back onto its intended trajectory; harder
    braking comes only from a closing leader (eq. 2.10-2.11) or a UA reaction [m/s^2]."""
    reference_brake_time_s: float = 1.5
    """The automatic driver brakes towards its reference: it loses its surplus speed over the
    reference in about this time [s]."""
    reference_brake_gain_1ps2: float = 0.08
    """... and this deceleration per metre it is ahead of the reference [1/s^2]."""
    max_reference_offset_m: float = 10.0
    """The automatic driver keeps its reference (the Gipps car) within this distance of the car:
    a reference far ahead (after rule c has kept the foot off) wound the PID up to full
    throttle [m]."""
    max_drive_accel_mps2: float = 2.0
    """Most acceleration a driver asks of its car in normal driving: the throttle is capped at
    the pedal that gives it (by the driver's model of its car). Without the cap the PID, after
    rule c had kept the foot off behind a faster car, floored the accelerator [m/s^2]."""
    brake_engage_mps2: float = 0.25
    """The foot moves to the brake only when the wanted acceleration is this far below
    coasting (rule d makes each change of pedal cost 0.6 s, so a driver does not change for
    less) [m/s^2]."""

    def __post_init__(self) -> None:
        for name in (
            "reaction_time_s",
            "car_length_m",
            "pedal_lag_s",
            "brake_decel_per_pedal_mps2",
            "comfort_decel_mps2",
            "full_brake_decel_mps2",
            "reference_brake_time_s",
            "max_reference_offset_m",
            "max_drive_accel_mps2",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"PedalParams.{name} must be finite and > 0, got {value}")
        for name in (
            "k1_per_m",
            "k2_per_m",
            "k3_s_per_m",
            "pedal_switch_s",
            "standstill_gap_m",
            "reference_brake_gain_1ps2",
            "brake_engage_mps2",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"PedalParams.{name} must be finite and >= 0, got {value}")

    @property
    def full_brake_pedal(self) -> float:
        """Brake pedal that gives full braking by the driver's model of its brakes [0, 1]."""
        return min(1.0, self.full_brake_decel_mps2 / self.brake_decel_per_pedal_mps2)

    @property
    def integral_gain(self) -> float:
        """Equivalent continuous integral gain K1 / tau [1/(m s)]."""
        return self.k1_per_m / self.reaction_time_s


def safe_distance_m(
    speed_mps: float, car_length_m: float = 4.5, standstill_gap_m: float = 0.0
) -> float:
    """Rule a: one car length per 10 mph of the follower's speed, plus a standstill gap [m]."""
    return standstill_gap_m + car_length_m * max(speed_mps, 0.0) / (10.0 * MPH_TO_MPS)


def brake_theta(following_speed_mps: float, lead_speed_mps: float, headway_m: float) -> float:
    """Eq. 2.11: theta = (V_following - V_lead) / distance headway [1/s]; 0 when opening."""
    if not all(map(math.isfinite, (following_speed_mps, lead_speed_mps, headway_m))):
        raise ValueError(
            f"brake_theta needs finite inputs, got {following_speed_mps}, "
            f"{lead_speed_mps}, {headway_m}"
        )
    closing = following_speed_mps - lead_speed_mps
    if closing <= 0.0:
        return 0.0
    # A headway at or below zero is a collision: brake fully.
    return math.inf if headway_m <= 0.0 else closing / headway_m


def brake_position(theta: float) -> float:
    """Eq. 2.10: brake pedal position 1 - exp(-theta), a fraction in [0, 1)."""
    if math.isnan(theta) or theta < 0.0:
        raise ValueError(f"theta must be >= 0, got {theta}")
    return -math.expm1(-theta)


class PedalDemand(NamedTuple):
    """What rule c asks of the foot this revision (an immutable named tuple: a revision builds
    several, and a frozen dataclass costs several times as much to build)."""

    theta: float = 0.0
    """Brake demand of eq. 2.11 [1/s]; 0 means no braking."""
    lift: bool = False
    """Keep off the accelerator (rule c, not closing but within the safe distance)."""
    brake_pedal: float = 0.0
    """A brake position asked for directly (e.g. a comfortable deceleration the driver turned
    into a pedal by what it knows of its car) [0, 1]; the larger of it and eq. 2.10 wins."""


NO_DEMAND = PedalDemand()
"""Nothing asked of the foot (``pedal_step``'s default demand)."""


def following_demand(
    speed_mps: float, lead_speed_mps: float, gap_m: float, p: PedalParams
) -> PedalDemand:
    """Rule c against a leader ``gap_m`` ahead (bumper to bumper)."""
    if gap_m > safe_distance_m(speed_mps, p.car_length_m, p.standstill_gap_m):
        return PedalDemand()
    theta = brake_theta(speed_mps, lead_speed_mps, gap_m)
    return PedalDemand(theta=theta, lift=True)


def rule_c_pedal_demand(
    speed_mps: float, lead_speed_mps: float, gap_m: float, p: PedalParams, full_brake_pedal: float
) -> PedalDemand:
    """Rule c with eq. 2.10's brake position read as a fraction of the pedal travel that brakes
    the car fully (``full_brake_pedal``, the ABS limit of the car the driver knows).

    On the full vehicle the ABS limit comes at about 0.4 of the travel, so ``1 - exp(-theta)``
    of the whole travel made every closing within the safe distance a full stop: behind a gentle
    stop-and-go leader the car swung between throttle and -9.7 m/s^2."""
    rule_c = following_demand(speed_mps, lead_speed_mps, gap_m, p)
    pedal = full_brake_pedal * brake_position(rule_c.theta) if rule_c.theta > 0.0 else 0.0
    return PedalDemand(lift=rule_c.lift, brake_pedal=pedal)


class CarKnowledge(Protocol):
    """What a driver knows of its car (``ua_sumo.drivers.car_model.CarModel``)."""

    def coast_accel_mps2(self, speed_mps: float, grade: float) -> float: ...

    def brake_pedal_for(self, decel_mps2: float, speed_mps: float) -> float: ...


def brake_demand_for(
    accel_mps2: float, speed_mps: float, grade: float, car: CarKnowledge
) -> PedalDemand:
    """The brake pedal that gives the acceleration ``accel_mps2`` (< coasting) in all: what
    coasting on ``grade`` does not give, through the driver's model of its car; lift off."""
    missing = car.coast_accel_mps2(speed_mps, grade) - accel_mps2
    if missing <= 0.0:
        return PedalDemand()
    return PedalDemand(lift=True, brake_pedal=car.brake_pedal_for(missing, speed_mps))


class CarPedalMap(Protocol):
    """The accelerator side of ``ua_sumo.drivers.car_model.CarModel``."""

    def pedal_for_share(self, share: float, speed_mps: float, grade: float) -> float: ...

    def pedal_for_accel(self, accel_mps2: float, speed_mps: float, grade: float) -> float: ...


def pedal_map_for(
    car: CarPedalMap, speed_mps: float, grade: float, p: PedalParams
) -> Callable[[float], float]:
    """Eq. 2.12's ``u`` as a share of the car's pull, turned into an accelerator position by the
    driver's model of its car, at most the pedal that gives ``max_drive_accel_mps2``."""

    def press(u: float) -> float:
        cap = car.pedal_for_accel(p.max_drive_accel_mps2, speed_mps, grade)
        return min(car.pedal_for_share(u, speed_mps, grade), cap)

    # Called only at a revision (every reaction time), so the lookups are not paid each step.
    return press


def combine(*demands: PedalDemand) -> PedalDemand:
    """The strongest of several demands (the largest theta, lift if any asks for it)."""
    return PedalDemand(
        max(d.theta for d in demands),
        any(d.lift for d in demands),
        max(d.brake_pedal for d in demands),
    )


class PedalState(NamedTuple):
    """Explicit state of the pedal driver (an immutable named tuple: one is built every 50 Hz
    step, and a frozen dataclass of ten fields costs several times as much to build)."""

    foot: Foot = Foot.ACCEL
    switch_left_s: float = 0.0
    """Time left until the foot reaches the other pedal [s]."""
    throttle_cmd: float = 0.0
    """u of eq. 2.12, the throttle the driver means to hold [0, 1]."""
    throttle_held: float = 0.0
    """The throttle the foot aims at until the next revision: u plus pedal noise [0, 1]."""
    brake_cmd: float = 0.0
    """Brake position the driver means to hold (eq. 2.10) [0, 1]."""
    accel_pedal: float = 0.0
    """Accelerator pedal position reached by the foot [0, 1]."""
    brake_pedal: float = 0.0
    """Brake pedal position reached by the foot [0, 1]."""
    prev_error_m: float = 0.0
    """error(t) of eq. 2.12 at the last revision [m]."""
    prev_error_rate_mps: float = 0.0
    """derror(t)/dt at the last revision [m/s]."""
    since_revision_s: float = math.inf
    """Time since the last revision; infinite forces one at the first step [s]."""


def initial_state(
    throttle: float = 0.0, error_m: float = 0.0, error_rate_mps: float = 0.0
) -> PedalState:
    """A foot on the accelerator holding ``throttle``."""
    return PedalState(
        throttle_cmd=throttle,
        throttle_held=throttle,
        accel_pedal=throttle,
        prev_error_m=error_m,
        prev_error_rate_mps=error_rate_mps,
    )


def move_foot(
    s: PedalState, p: PedalParams, dt_s: float, throttle_target: float, brake_target: float
) -> PedalState:
    """Advance the foot towards the wanted pedal by ``dt_s`` (rules b and d, pedal lag).

    A brake demand always wins over a throttle demand. The pedal being left is released with
    the pedal lag and set to exactly zero when the foot reaches the other pedal, so the two are
    never pressed at once.
    """
    return _moved(
        s, p, dt_s, throttle_target, brake_target, s.throttle_cmd, s.throttle_held, s.brake_cmd,
        s.prev_error_m, s.prev_error_rate_mps, s.since_revision_s,
    )  # fmt: skip


def _moved(
    s: PedalState,
    p: PedalParams,
    dt_s: float,
    throttle_target: float,
    brake_target: float,
    throttle_cmd: float,
    throttle_held: float,
    brake_cmd: float,
    prev_error_m: float,
    prev_error_rate_mps: float,
    since_revision_s: float,
) -> PedalState:
    """``move_foot`` from the foot and pedals of ``s``, building the next state in one go with
    the given revision fields (the loop runs this every tick: one constructor call instead of
    ``dataclasses.replace``, which costs several times more)."""
    foot, left = s.foot, max(s.switch_left_s - dt_s, 0.0)
    if foot is _ACCEL and brake_target > 0.0:
        foot, left = _TO_BRAKE, p.pedal_switch_s
    elif foot is _BRAKE and brake_target <= 0.0 and throttle_target > p.throttle_to_leave_brake:
        foot, left = _TO_ACCEL, p.pedal_switch_s
    elif foot is _TO_BRAKE and left <= 0.0:
        foot = _BRAKE
    elif foot is _TO_ACCEL and left <= 0.0:
        foot = _ACCEL
    alpha = -math.expm1(-dt_s / p.pedal_lag_s)
    accel_goal = throttle_target if foot is _ACCEL else 0.0
    brake_goal = brake_target if foot is _BRAKE else 0.0
    accel = s.accel_pedal + (accel_goal - s.accel_pedal) * alpha
    brake = s.brake_pedal + (brake_goal - s.brake_pedal) * alpha
    if foot is _BRAKE:
        accel = 0.0
    if foot is _ACCEL:
        brake = 0.0
    return PedalState(
        foot, left, throttle_cmd, throttle_held, brake_cmd, accel, brake, prev_error_m,
        prev_error_rate_mps, since_revision_s,
    )  # fmt: skip


def revision_due(s: PedalState, p: PedalParams, dt_s: float) -> bool:
    """Whether ``pedal_step`` revises the pedals this step (once per reaction time). Only a
    revision reads the demands and the pedal map, so a caller may skip building them when
    this is false."""
    # The tolerance keeps float round-off from skipping a revision at exactly tau.
    return s.since_revision_s + dt_s >= p.reaction_time_s - 1e-9


def pedal_step(
    s: PedalState,
    p: PedalParams,
    dt_s: float,
    error_m: float,
    error_rate_mps: float,
    demand: PedalDemand = NO_DEMAND,
    throttle_jitter: float = 0.0,
    pedal_map: Callable[[float], float] | None = None,
) -> PedalState:
    """One step of the pedal driver.

    ``error_m`` is eq. 2.13 (reference position minus own position), ``error_rate_mps`` its time
    derivative (reference speed minus own speed); ``demand`` is rule c. Once every reaction time
    the driver revises the throttle by eq. 2.12 and the brake by eq. 2.10; ``throttle_jitter``
    (pedal noise of the "human") is added to the throttle held until the next revision.
    ``pedal_map`` turns eq. 2.12's ``u`` into the accelerator position at each revision (a
    driver's knowledge of its car's pedal map, ``CarModel.pedal_for_share``: ``u`` is then the
    share of the car's pull); without it the position is ``u`` itself.
    """
    if not (math.isfinite(error_m) and math.isfinite(error_rate_mps)):
        raise ValueError(f"pedal error must be finite, got {error_m}, {error_rate_mps}")
    if not dt_s > 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    since = s.since_revision_s + dt_s
    if not revision_due(s, p, dt_s):
        return _moved(
            s, p, dt_s, s.throttle_held, s.brake_cmd, s.throttle_cmd, s.throttle_held,
            s.brake_cmd, s.prev_error_m, s.prev_error_rate_mps, since,
        )  # fmt: skip
    du = (
        p.k1_per_m * error_m
        + p.k2_per_m * (error_m - s.prev_error_m)
        + p.k3_s_per_m * (error_rate_mps - s.prev_error_rate_mps)
    )
    throttle = 0.0 if demand.lift else min(max(s.throttle_cmd + du, 0.0), 1.0)
    held = min(max(throttle + throttle_jitter, 0.0), 1.0)
    # Pedal noise goes into the held pedal only, so it does not accumulate in u.
    held = held if pedal_map is None else pedal_map(held)
    brake = max(
        brake_position(demand.theta) if demand.theta > 0.0 else 0.0,
        min(max(demand.brake_pedal, 0.0), 1.0),
    )
    return _moved(
        s, p, dt_s, held, brake, throttle, held, brake, error_m, error_rate_mps, 0.0
    )  # fmt: skip
