"""Ramp inputs on the gas pedal, for the third real-time test of section 2.5.2.

"A ramp input was sent to the gas pedal to make sure that the pedal position kept increasing when
the error appeared." ``GasRampDriver`` wraps any driver: at seeded random times it takes over the
accelerator for a ramp, from the driver's own pedal position upwards at a fixed rate, with the
brake released; between ramps the wrapped driver drives. The condition-gated UA of
``ua_sumo.faults.conditions`` (``gas_increasing``) then fires while the pedal rises.

The wrapped driver still sees the car during a ramp, and a human may perceive the ramp's
acceleration as more than its own pedal explains; the ramp ends early when the car gets within
``min_headway_s`` of its leader, so the override never drives it into traffic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ua_sumo.components import Driver
from ua_sumo.signals import DriverCommand, PlantOutput, WorldSnapshot


@dataclass(frozen=True, slots=True)
class GasRampParams:
    """When and how the gas pedal is ramped."""

    mean_interval_s: float = 12.0
    """Mean time between the end of one ramp and the start of the next (exponential) [s]."""
    duration_s: float = 4.0
    """Length of one ramp [s]."""
    rate_per_s: float = 0.06
    """Rise of the pedal during a ramp [1/s] (0.24 of travel over 4 s)."""
    max_pedal: float = 0.8
    """The ramp stops rising here [0, 1]."""
    min_headway_s: float = 1.5
    """A ramp ends early when the time gap to the leader falls below this [s]."""
    start_s: float = 3.0
    """No ramp before this time [s]."""

    def __post_init__(self) -> None:
        for name in ("mean_interval_s", "duration_s", "rate_per_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"GasRampParams.{name} must be > 0")
        if not 0.0 < self.max_pedal <= 1.0:
            raise ValueError("GasRampParams.max_pedal must be in (0, 1]")


class GasRampDriver:
    """A driver whose gas pedal is ramped up at random times (satisfies ``Driver``)."""

    def __init__(self, inner: Driver, params: GasRampParams, rng: np.random.Generator) -> None:
        self.inner = inner
        self.params = params
        self.rng = rng
        self._next_start_s = params.start_s
        self._ramp_start_s = -1.0
        self._ramp_from = 0.0
        self.ramping = False

    def __getattr__(self, name: str):  # last_decision, trace_row, ... of the wrapped driver
        return getattr(self.inner, name)

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        self.inner.reset(snapshot, plant)
        self._next_start_s = snapshot.time_s + self.params.start_s + self._gap()
        self.ramping = False

    def _gap(self) -> float:
        return float(self.rng.exponential(self.params.mean_interval_s))

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        p = self.params
        cmd = self.inner.step(snapshot, plant)
        t = snapshot.time_s
        lead = snapshot.leader
        crowded = lead is not None and lead.gap_m < p.min_headway_s * snapshot.pose.speed_mps
        if not self.ramping and t >= self._next_start_s and not crowded:
            self.ramping = True
            self._ramp_start_s = t
            self._ramp_from = cmd.accel_pedal
        if self.ramping and (t - self._ramp_start_s >= p.duration_s or crowded):
            self.ramping = False
            self._next_start_s = t + self._gap()
        if not self.ramping:
            return cmd
        pedal = min(p.max_pedal, self._ramp_from + p.rate_per_s * (t - self._ramp_start_s))
        return DriverCommand(max(pedal, self._ramp_from), 0.0, cmd.steering_wheel_rad)
