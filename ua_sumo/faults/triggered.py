"""UA events whose onset depends on what the driver does.

Two families share the bookkeeping here: the combined fault of Fig. 2.8 (``combined.py``),
triggered by a brake press, and the test conditions of section 2.5.2 (``conditions.py``). Draws
from the generator happen only at moments where a trigger can fire, so the same seed and the
same driver inputs give the same events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ua_sumo.faults.base import Fault

_TIME_EPS_S = 1e-9


@dataclass(frozen=True, slots=True)
class ActiveEvent:
    """A triggered event in progress."""

    event_id: int
    onset_s: float
    duration_s: float
    magnitude: float

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s


class TriggeredFault(Fault):
    """Base of faults that start an event when a trigger fires: keeps the event in progress,
    numbers events 0, 1, ..., and enforces a fault-free lead-in and a gap between events."""

    def __init__(self, start_s: float, min_gap_s: float) -> None:
        for name, value in (("start_s", start_s), ("min_gap_s", min_gap_s)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        self.start_s = start_s
        self.min_gap_s = min_gap_s
        self._rng: np.random.Generator | None = None
        self._event: ActiveEvent | None = None
        self._n_events = 0
        self._last_end_s = -math.inf

    @property
    def rng(self) -> np.random.Generator:
        if self._rng is None:
            raise RuntimeError(f"{type(self).__name__} needs reset(rng) before step")
        return self._rng

    @property
    def n_events(self) -> int:
        """Events started so far in this episode."""
        return self._n_events

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._event = None
        self._n_events = 0
        self._last_end_s = -math.inf

    def _current_event(self, time_s: float) -> ActiveEvent | None:
        """The event acting at ``time_s`` after ending an expired one."""
        if self._event is not None and time_s >= self._event.end_s - _TIME_EPS_S:
            self._last_end_s = self._event.end_s
            self._event = None
        return self._event

    def _can_start(self, time_s: float) -> bool:
        return (
            self._event is None
            and time_s >= self.start_s - _TIME_EPS_S
            and time_s >= self._last_end_s + self.min_gap_s - _TIME_EPS_S
        )

    def _start(self, time_s: float, duration_s: float, magnitude: float) -> ActiveEvent:
        self._event = ActiveEvent(self._n_events, time_s, duration_s, magnitude)
        self._n_events += 1
        return self._event
