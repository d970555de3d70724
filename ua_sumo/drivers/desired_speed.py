"""Estimate of the driver's desired speed (section 3.3.3, eq. 3.30-3.31, Fig. 3.16).

A fixed-size queue remembers the car's speed every ``sample_period_s`` (eq. 3.30: V(t-3),
V(t-6), ..., V(t-30), so ten samples three seconds apart); the estimate is the queue's mean
(eq. 3.31). At the start the queue is filled with the speed limit. Fig. 3.16 decides what a
sample does:

* free driving (the model is not in car-following mode): enqueue the newest speed once;
* car following, model and driver agree on the lane: leave the queue alone (the car's speed then
  says nothing about the desired speed);
* car following, model and driver disagree about a lane change: enqueue the newest speed
  ``multi_enqueue`` times, dropping as many of the oldest, so the mean converges faster.

The driver's following headway is estimated the same way (our addition; the dissertation's
model follows at eq. 3.9's fixed t0 = 3 s): a queue of the car's measured time headways to its
own-lane leader, sampled while the car follows steadily, its mean the estimate
(``HeadwayParams``, ``update_headway``).

The model-based detector's copy runs both updates compiled (``detect._rational_kernel``, the
queues as arrays, the means as Python's ``sum``); its lockstep tests fail when these change alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class DesiredSpeedParams:
    """Parameters of the desired-speed estimator."""

    queue_size: int = 10
    """N of eq. 3.31: number of remembered speeds (eq. 3.30 lists ten) [-]."""
    sample_period_s: float = 3.0
    """Time between remembered speeds (eq. 3.30) [s]."""
    multi_enqueue: int = 3
    """Copies of the newest speed enqueued when model and driver disagree (Fig. 3.16) [-]."""

    def __post_init__(self) -> None:
        if self.queue_size < 1 or self.multi_enqueue < 1:
            raise ValueError(
                f"queue_size and multi_enqueue must be >= 1, got "
                f"{self.queue_size}, {self.multi_enqueue}"
            )
        if not (math.isfinite(self.sample_period_s) and self.sample_period_s > 0):
            raise ValueError(f"sample_period_s must be > 0, got {self.sample_period_s}")


@dataclass(frozen=True, slots=True)
class DesiredSpeedState:
    """The queue of eq. 3.30 (oldest first) and the time of the next sample."""

    queue: tuple[float, ...]
    next_sample_s: float
    _mean: float = field(init=False, repr=False, compare=False)
    """The queue's mean, computed once (the 50 Hz loop reads it several times a step, the
    queue changes once per sample period)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_mean", sum(self.queue) / len(self.queue))

    @property
    def estimate_mps(self) -> float:
        """Eq. 3.31: the mean of the queue [m/s]."""
        return self._mean

    def due(self, time_s: float) -> bool:
        """Whether a sample is due at ``time_s`` (the updates return the state unchanged
        until then; 1 ns of slack for sums of sample periods)."""
        return not time_s < self.next_sample_s - 1e-9


def initial_desired_speed(
    speed_limit_mps: float, params: DesiredSpeedParams = DesiredSpeedParams(), time_s: float = 0.0
) -> DesiredSpeedState:
    """A queue filled with the speed limit (no earlier speeds are known)."""
    if not (math.isfinite(speed_limit_mps) and speed_limit_mps > 0):
        raise ValueError(f"speed_limit_mps must be finite and > 0, got {speed_limit_mps}")
    return DesiredSpeedState(
        (speed_limit_mps,) * params.queue_size, time_s + params.sample_period_s
    )


def update_desired_speed(
    state: DesiredSpeedState,
    params: DesiredSpeedParams,
    time_s: float,
    speed_mps: float,
    following: bool,
    disagrees: bool = False,
) -> DesiredSpeedState:
    """Fig. 3.16 at ``time_s``: sample the speed if a sample is due, else return ``state``.

    ``following`` is the model's car-following mode; ``disagrees`` says that the model and the
    driver differ about changing lanes (``LateralDecision.model_disagrees``).
    """
    if not (math.isfinite(time_s) and math.isfinite(speed_mps)):
        raise ValueError(f"time_s and speed_mps must be finite, got {time_s}, {speed_mps}")
    if not state.due(time_s):
        return state
    next_sample = state.next_sample_s + params.sample_period_s
    if following and not disagrees:
        copies = 0
    else:
        copies = params.multi_enqueue if following else 1
    copies = min(copies, params.queue_size)
    queue = _enqueue(state.queue, max(speed_mps, 0.0), copies)
    return DesiredSpeedState(queue, next_sample)


def _enqueue(queue: tuple[float, ...], value: float, copies: int) -> tuple[float, ...]:
    """The fixed-size queue of eq. 3.30 with ``value`` added ``copies`` times at the rear and as
    many of the oldest removed at the front."""
    return queue[copies:] + (value,) * copies


@dataclass(frozen=True, slots=True)
class HeadwayParams:
    """The estimate of the driver's own following headway, made like eq. 3.30-3.31 (our
    addition: the rational model of eq. 3.9 keeps t0 = 3 s, while drivers follow at 1-2.5 s,
    ``drivers.population``). A copy that keeps 3 s behind a leader the driver follows at 1.5 s
    falls behind whenever a leader appears, and brakes hard where the driver does not."""

    queue_size: int = 10
    """Remembered headways [-]."""
    sample_period_s: float = 1.0
    """Time between samples: shorter than eq. 3.30's 3 s, because a driver follows in spells of
    seconds to tens of seconds and the estimate should settle within one (10 s) [s]."""
    initial_s: float = 1.4
    """The queue's first content, the prior before the driver is seen following (as the speed
    queue starts at the limit): the population's mean time gap
    (``drivers.population.PopulationParams.desired_time_headway_s``: observed drivers keep
    1-2 s). Measured against eq. 3.9's 3 s as the prior in the model report [s]."""
    following_below_s: float = 3.0
    """A sample is taken only when the car's headway is below this (eq. 3.9's t0: farther, the
    car is not following) ... [s]"""
    steady_range_rate_mps: float = 1.0
    """... and its leader's range rate is within +-this (closing in or falling back is not the
    driver's chosen headway) [m/s]."""
    min_headway_s: float = 0.5
    """Samples are floored at this (a cut-in's momentary gap is no preference) [s]."""

    def __post_init__(self) -> None:
        if self.queue_size < 1:
            raise ValueError(f"HeadwayParams.queue_size must be >= 1, got {self.queue_size}")
        for name in ("sample_period_s", "initial_s", "following_below_s", "steady_range_rate_mps",
                     "min_headway_s"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"HeadwayParams.{name} must be finite and > 0, got {v}")


def initial_headway(params: HeadwayParams, time_s: float = 0.0) -> DesiredSpeedState:
    """The headway queue (a ``DesiredSpeedState`` of headways) filled with ``initial_s``."""
    return DesiredSpeedState(
        (params.initial_s,) * params.queue_size, time_s + params.sample_period_s
    )


def update_headway(
    state: DesiredSpeedState,
    params: HeadwayParams,
    time_s: float,
    headway_s: float,
    range_rate_mps: float,
) -> DesiredSpeedState:
    """Sample the car's measured time headway ``headway_s`` to its own-lane leader (inf or NaN:
    none seen) if a sample is due; it enters the queue only while the car follows steadily.
    ``estimate_mps`` of the result is then the estimated headway [s]."""
    if not math.isfinite(time_s):
        raise ValueError(f"time_s must be finite, got {time_s}")
    if not state.due(time_s):
        return state
    next_sample = state.next_sample_s + params.sample_period_s
    queue = state.queue
    steady = math.isfinite(range_rate_mps) and abs(range_rate_mps) <= params.steady_range_rate_mps
    if steady and headway_s < params.following_below_s:  # False for NaN
        queue = _enqueue(queue, max(headway_s, params.min_headway_s), 1)
    return DesiredSpeedState(queue, next_sample)
