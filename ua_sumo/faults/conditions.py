"""The real-time test conditions of section 2.5.2: square-wave UA at random onsets.

"The error was a square wave whose amplitude was fifty." Each event here is one square pulse of
GP_err = ``amplitude`` (0.5 of pedal travel) for ``duration_s``. Its onset is random, with a
constant rate ``onset_rate_per_s`` while the condition holds, and the pulse runs to its end
whatever the driver does next:

1. ``NO_PEDAL``: "UA only occurred randomly when no pedal was pressed" (Fig. 2.17);
2. ``BRAKE_PRESSED``: "UA was programmed to occur randomly when the brake pedal was pressed.
   The braking force was adjusted to mimic an ineffective brake" (Fig. 2.18); ``condition_fault``
   adds a weak brake (eq. 2.15) for the whole episode;
3. ``GAS_INCREASING``: "UA occurred randomly when the gas pedal position increased [...] A ramp
   input was sent to the gas pedal" (Fig. 2.19); ``pedal_ramp`` gives that input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from ua_sumo.constants import STEP_S
from ua_sumo.faults.base import CompositeFault, Fault
from ua_sumo.faults.labels import NO_FAULT_LABEL
from ua_sumo.faults.triggered import TriggeredFault
from ua_sumo.faults.ua import (
    BrakeFault,
    EngineTorqueMap,
    ProgressiveTorqueMap,
    UaParams,
    apply_ua_error,
)


class UaCondition(StrEnum):
    """When a UA onset is allowed (section 2.5.2)."""

    NO_PEDAL = "no_pedal"
    BRAKE_PRESSED = "brake_pressed"
    GAS_INCREASING = "gas_increasing"


@dataclass(frozen=True, slots=True)
class ConditionUaParams:
    """Parameters of a condition-gated square-wave UA (section 2.5.2)."""

    condition: UaCondition = UaCondition.NO_PEDAL
    """When an onset may happen."""
    amplitude: float = 0.5
    """GP_err of the square wave (section 2.5.2: fifty percent) [0, 1]."""
    duration_s: float = 3.0
    """Width of one pulse (the 3-s error of section 2.3.3) [s]."""
    onset_rate_per_s: float = 0.2
    """Onset rate while the condition holds [1/s] (not in the dissertation: one onset per 5 s
    of qualifying driving on average)."""
    pedal_threshold: float = 0.02
    """A pedal above this position counts as pressed [0, 1]."""
    gas_rate_threshold_per_s: float = 0.01
    """The gas pedal counts as increasing when it rises faster than this [1/s]."""
    start_s: float = 0.0
    """No onset before this time [s]."""
    min_gap_s: float = 3.0
    """Least time from the end of a pulse to the next onset [s]."""
    ua: UaParams = field(default_factory=UaParams)
    """How the error reaches the plant (pedal error of eq. 2.16 by default)."""

    def __post_init__(self) -> None:
        try:
            # Accept the plain names a TOML config carries.
            object.__setattr__(self, "condition", UaCondition(self.condition))
        except ValueError:
            names = [c.value for c in UaCondition]
            raise ValueError(
                f"unknown UA condition {self.condition!r}; use one of {names}"
            ) from None
        if not (math.isfinite(self.amplitude) and 0.0 < self.amplitude <= 1.0):
            raise ValueError(f"amplitude must be in (0, 1], got {self.amplitude}")
        for name in ("duration_s", "onset_rate_per_s", "gas_rate_threshold_per_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ConditionUaParams.{name} must be > 0, got {value}")
        if not 0.0 <= self.pedal_threshold < 1.0:
            raise ValueError(f"pedal_threshold must be in [0, 1), got {self.pedal_threshold}")


class ConditionUaFault(TriggeredFault):
    """Square-wave UA pulses at random onsets while a section 2.5.2 condition holds."""

    def __init__(
        self,
        params: ConditionUaParams | None = None,
        torque_map: EngineTorqueMap | None = None,
    ) -> None:
        self.params = params or ConditionUaParams()
        self.torque_map = torque_map or ProgressiveTorqueMap()
        super().__init__(self.params.start_s, self.params.min_gap_s)
        self._prev: tuple[float, float] | None = None

    def reset(self, rng) -> None:
        super().reset(rng)
        self._prev = None

    def condition_holds(self, time_s: float, accel_pedal: float, brake_pedal: float) -> bool:
        """Whether the condition holds for these pedals (needs the previous step's gas pedal
        for ``GAS_INCREASING``, so it is false on the first step)."""
        p = self.params
        if p.condition is UaCondition.NO_PEDAL:
            return accel_pedal <= p.pedal_threshold and brake_pedal <= p.pedal_threshold
        if p.condition is UaCondition.BRAKE_PRESSED:
            return brake_pedal > p.pedal_threshold
        if self._prev is None or time_s <= self._prev[0]:
            return False
        rate = (accel_pedal - self._prev[1]) / (time_s - self._prev[0])
        return rate > p.gas_rate_threshold_per_s

    def apply(self, time_s, inp, command, plant_prev):
        p = self.params
        dt_s = time_s - self._prev[0] if self._prev is not None else STEP_S
        holds = self.condition_holds(time_s, command.accel_pedal, command.brake_pedal)
        self._prev = (time_s, command.accel_pedal)
        event = self._current_event(time_s)
        # Draw only where an onset can happen, so the stream depends on the inputs alone.
        if event is None and holds and self._can_start(time_s):
            if self.rng.random() < -math.expm1(-p.onset_rate_per_s * dt_s):
                event = self._start(time_s, p.duration_s, p.amplitude)
        if event is None:
            return inp, NO_FAULT_LABEL
        return apply_ua_error(
            inp, event.magnitude, event.event_id, p.ua, self.torque_map, plant_prev
        )


def condition_fault(
    params: ConditionUaParams, brake_effectiveness: float = 0.5
) -> ConditionUaFault | CompositeFault:
    """The fault of one section 2.5.2 test: for ``BRAKE_PRESSED`` the UA comes with a brake
    of ``brake_effectiveness`` (eq. 2.15's one half by default) over the whole episode."""
    ua: Fault = ConditionUaFault(params)
    if params.condition is UaCondition.BRAKE_PRESSED:
        return CompositeFault([ua, BrakeFault(brake_effectiveness)])
    return ua


def pedal_ramp(
    time_s: float,
    start_s: float = 2.0,
    rate_per_s: float = 0.05,
    initial: float = 0.0,
    final: float = 1.0,
) -> float:
    """Gas-pedal ramp input of the third test of section 2.5.2: ``initial`` until ``start_s``,
    then rising at ``rate_per_s`` until ``final`` [0, 1]."""
    if not (0.0 <= initial <= final <= 1.0):
        raise ValueError(f"need 0 <= initial <= final <= 1, got {initial}, {final}")
    if not (math.isfinite(rate_per_s) and rate_per_s > 0):
        raise ValueError(f"rate_per_s must be > 0, got {rate_per_s}")
    return min(final, initial + rate_per_s * max(0.0, time_s - start_s))
