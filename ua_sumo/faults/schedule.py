"""When faults act: event schedules, drawn from a seeded generator or written by hand.

Section 2.3.3: "The error was finally programmed to last for three seconds every time. Since the
error was added randomly, the real duration of the error was a multiple of three seconds." The
reading implemented here: time after ``start_s`` is cut into 3-s blocks; each block carries the
error with probability ``block_probability``, independently; a run of consecutive error blocks is
one UA event (so its duration is a multiple of 3 s) with one magnitude drawn uniformly from
[``magnitude_min``, ``magnitude_max``) ("The range of this error is between zero and fifty",
i.e. 0 to 0.5 of pedal travel).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

_TIME_EPS_S = 1e-9
"""Tolerance on time comparisons, far below the 0.02-s step, so that an event of 3 s covers
exactly 150 steps even when the runner accumulates its clock by repeated addition."""


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")


@dataclass(frozen=True, slots=True)
class FaultEvent:
    """One scheduled fault window."""

    event_id: int
    """Number of the event in its schedule, 0, 1, ... in order of onset."""
    onset_s: float
    """Episode time at which the fault starts [s]."""
    duration_s: float
    """How long the fault acts [s]."""
    magnitude: float
    """Size of the error in the unit of the fault that plays it (pedal fraction for eq. 2.16
    and 2.17, m/s for eq. 2.14)."""

    @property
    def end_s(self) -> float:
        """First time after the event [s]."""
        return self.onset_s + self.duration_s

    def covers(self, time_s: float) -> bool:
        """Whether the fault acts at ``time_s`` (onset inclusive, end exclusive)."""
        return self.onset_s - _TIME_EPS_S <= time_s < self.end_s - _TIME_EPS_S


@dataclass(frozen=True, slots=True)
class FaultSchedule:
    """Non-overlapping fault events sorted by onset."""

    events: tuple[FaultEvent, ...] = ()

    def __post_init__(self) -> None:
        for i, ev in enumerate(self.events):
            _check_finite(f"event {i} onset_s", ev.onset_s)
            _check_finite(f"event {i} duration_s", ev.duration_s)
            _check_finite(f"event {i} magnitude", ev.magnitude)
            if ev.duration_s <= 0:
                raise ValueError(f"event {i} has duration {ev.duration_s} s; it must be > 0")
            if ev.event_id != i:
                raise ValueError(f"event {i} has event_id {ev.event_id}; ids must be 0, 1, ...")
            if i and ev.onset_s < self.events[i - 1].end_s - _TIME_EPS_S:
                raise ValueError(f"event {i} starts before event {i - 1} ends (overlap)")

    @staticmethod
    def from_windows(windows: list[tuple[float, float, float]]) -> FaultSchedule:
        """Build from ``(onset_s, duration_s, magnitude)`` triples in order of onset."""
        return FaultSchedule(
            tuple(FaultEvent(i, on, dur, mag) for i, (on, dur, mag) in enumerate(windows))
        )

    def event_at(self, time_s: float) -> FaultEvent | None:
        """The event acting at ``time_s``, or None."""
        onsets = [ev.onset_s - _TIME_EPS_S for ev in self.events]
        i = bisect.bisect_right(onsets, time_s) - 1
        if i >= 0 and self.events[i].covers(time_s):
            return self.events[i]
        return None

    @property
    def total_duration_s(self) -> float:
        """Summed duration of all events [s]."""
        return sum(ev.duration_s for ev in self.events)


@dataclass(frozen=True, slots=True)
class BlockScheduleParams:
    """Random UA schedule in 3-s blocks (section 2.3.3)."""

    block_s: float = 3.0
    """Length of one error block; events last a multiple of it (section 2.3.3) [s]."""
    block_probability: float = 0.3
    """Chance that a block carries the error [-]. Not given in the dissertation: 0.3 yields about
    2.4 events per 33-s episode of 11 blocks, close to the 67 errors in 27 test cars of
    Table 2.4 (2.5 per car)."""
    magnitude_min: float = 0.0
    """Lower bound of the uniform magnitude draw (GP_err from 0, section 2.3.3) [unit of the
    fault]."""
    magnitude_max: float = 0.5
    """Upper bound of the uniform magnitude draw (GP_err up to 50 % of travel) [unit of the
    fault]."""
    start_s: float = 0.0
    """Time of the first block (a fault-free lead-in before it) [s]."""
    horizon_s: float = 600.0
    """The schedule covers [start_s, horizon_s); no error after it [s]."""

    def __post_init__(self) -> None:
        for name in ("block_s", "block_probability", "magnitude_min", "magnitude_max"):
            _check_finite(name, getattr(self, name))
        _check_finite("start_s", self.start_s)
        _check_finite("horizon_s", self.horizon_s)
        if self.block_s <= 0:
            raise ValueError(f"block_s must be > 0, got {self.block_s}")
        if not 0.0 <= self.block_probability <= 1.0:
            raise ValueError(f"block_probability must be in [0, 1], got {self.block_probability}")
        if self.magnitude_max < self.magnitude_min:
            raise ValueError(
                f"magnitude_max {self.magnitude_max} is below magnitude_min {self.magnitude_min}"
            )
        if self.horizon_s < self.start_s:
            raise ValueError(f"horizon_s {self.horizon_s} is before start_s {self.start_s}")

    @property
    def n_blocks(self) -> int:
        """Number of whole blocks in [start_s, horizon_s)."""
        return math.floor((self.horizon_s - self.start_s) / self.block_s + _TIME_EPS_S)


def draw_block_schedule(rng: np.random.Generator, params: BlockScheduleParams) -> FaultSchedule:
    """Draw the random 3-s block schedule of section 2.3.3.

    Two uniforms are drawn per block, row by row, so a longer horizon extends a schedule
    without changing its beginning (same seed, same first events)."""
    u = rng.random((params.n_blocks, 2))
    on = u[:, 0] < params.block_probability
    span = params.magnitude_max - params.magnitude_min
    windows: list[tuple[float, float, float]] = []
    k = 0
    while k < params.n_blocks:
        if not on[k]:
            k += 1
            continue
        first = k
        while k < params.n_blocks and on[k]:
            k += 1
        onset = params.start_s + first * params.block_s
        windows.append(
            (onset, (k - first) * params.block_s, params.magnitude_min + span * u[first, 1])
        )
    return FaultSchedule.from_windows(windows)


def square_wave_schedule(
    amplitude: float = 0.5,
    period_s: float = 15.0,
    on_s: float = 3.0,
    start_s: float = 5.0,
    horizon_s: float = 600.0,
) -> FaultSchedule:
    """A periodic square-wave error: ``amplitude`` for ``on_s`` every ``period_s`` from
    ``start_s`` until ``horizon_s`` (section 2.5.2: "The error was a square wave whose amplitude
    was fifty", i.e. 0.5 of pedal travel; period and width are not given there)."""
    for name, value in (("period_s", period_s), ("on_s", on_s), ("start_s", start_s)):
        _check_finite(name, value)
    if not 0 < on_s < period_s:
        raise ValueError(f"need 0 < on_s < period_s, got on_s={on_s}, period_s={period_s}")
    n = max(0, math.floor((horizon_s - start_s - on_s) / period_s + _TIME_EPS_S) + 1)
    return FaultSchedule.from_windows([(start_s + k * period_s, on_s, amplitude) for k in range(n)])
