"""The combined fault of Fig. 2.8: UA with a lost brake, set off by a brake press.

Section 2.2.6: "When the driver presses the brake pedal, there is a sudden increase in
acceleration. At the same time, the driver loses control of the brake so that the real brake
torque is zero. The next part simulates the hesitation of the driver experiencing UA. There is
neither brake input nor throttle input for a short period of time [...]. Finally, everything goes
back to normal."

Reading implemented here (the vehicle side; the driver's reaction belongs to the driver model):
a press of the brake pedal (a rising edge past ``brake_threshold``) starts an event with
probability ``trigger_probability``. For ``ua_phase_s`` the UA error acts and the brake torque is
zero (phase ``UA_BRAKE_LOST``); for the following ``hesitation_s`` the error and the lost brake go
on while the driver is expected to release both pedals (phase ``HESITATION``, in the label for
the driver model to act on); then everything is back to normal. The dissertation gives no
durations; the defaults make the event 3 s long, as the UA blocks of section 2.3.3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ua_sumo.faults.labels import NO_FAULT_LABEL, CombinedPhase, FaultKind
from ua_sumo.faults.triggered import TriggeredFault
from ua_sumo.faults.ua import EngineTorqueMap, ProgressiveTorqueMap, UaParams, apply_ua_error


@dataclass(frozen=True, slots=True)
class CombinedFaultParams:
    """Parameters of the combined fault (Fig. 2.8)."""

    brake_threshold: float = 0.05
    """Brake pedal position above which the pedal counts as pressed [0, 1]."""
    trigger_probability: float = 0.5
    """Chance that a brake press sets the fault off [-] (not in the dissertation)."""
    ua_phase_s: float = 1.5
    """Duration of the UA with zero brake torque while the driver brakes [s]."""
    hesitation_s: float = 1.5
    """Duration of the driver's hesitation, the fault still acting [s]."""
    magnitude_min: float = 0.0
    """Lower bound of the uniform GP_err draw (section 2.3.3) [0, 1]."""
    magnitude_max: float = 0.5
    """Upper bound of the uniform GP_err draw (50 % of travel, section 2.3.3) [0, 1]."""
    brake_effectiveness: float = 0.0
    """Factor on the brake torque during the event (Fig. 2.8: "the real brake torque is
    zero") [-]."""
    start_s: float = 0.0
    """No event before this time [s]."""
    min_gap_s: float = 3.0
    """Least time from the end of an event to the next onset [s]."""
    ua: UaParams = field(default_factory=UaParams)
    """How the UA error reaches the plant (pedal error of eq. 2.16 by default)."""

    def __post_init__(self) -> None:
        for name in ("brake_threshold", "trigger_probability", "brake_effectiveness"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"CombinedFaultParams.{name} must be in [0, 1], got {value}")
        if not (0.0 <= self.magnitude_min <= self.magnitude_max <= 1.0):
            raise ValueError(
                f"need 0 <= magnitude_min <= magnitude_max <= 1, got "
                f"{self.magnitude_min}, {self.magnitude_max}"
            )
        for name in ("ua_phase_s", "hesitation_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"CombinedFaultParams.{name} must be >= 0, got {value}")
        if self.duration_s <= 0:
            raise ValueError("the combined fault needs ua_phase_s + hesitation_s > 0")

    @property
    def duration_s(self) -> float:
        """Whole event, UA phase plus hesitation [s]."""
        return self.ua_phase_s + self.hesitation_s


class CombinedFault(TriggeredFault):
    """UA + lost brake on a brake press, then hesitation, then normal (Fig. 2.8)."""

    def __init__(
        self,
        params: CombinedFaultParams | None = None,
        torque_map: EngineTorqueMap | None = None,
    ) -> None:
        self.params = params or CombinedFaultParams()
        self.torque_map = torque_map or ProgressiveTorqueMap()
        super().__init__(self.params.start_s, self.params.min_gap_s)
        self._was_pressed = False

    def reset(self, rng) -> None:
        super().reset(rng)
        self._was_pressed = False

    def apply(self, time_s, inp, command, plant_prev):
        p = self.params
        pressed = command.brake_pedal > p.brake_threshold
        event = self._current_event(time_s)
        if event is None and pressed and not self._was_pressed and self._can_start(time_s):
            u_trigger, u_magnitude = self.rng.random(2)
            if u_trigger < p.trigger_probability:
                magnitude = p.magnitude_min + (p.magnitude_max - p.magnitude_min) * u_magnitude
                event = self._start(time_s, p.duration_s, float(magnitude))
        self._was_pressed = pressed
        if event is None:
            return inp, NO_FAULT_LABEL
        phase = (
            CombinedPhase.UA_BRAKE_LOST
            if time_s < event.onset_s + p.ua_phase_s - 1e-9
            else CombinedPhase.HESITATION
        )
        inp, label = apply_ua_error(
            inp,
            event.magnitude,
            event.event_id,
            p.ua,
            self.torque_map,
            plant_prev,
            kind=FaultKind.COMBINED,
        )
        inp = replace(inp, brake_effectiveness=inp.brake_effectiveness * p.brake_effectiveness)
        label = replace(
            label,
            brake_fault_active=True,
            brake_effectiveness=p.brake_effectiveness,
            combined_phase=phase,
        )
        return inp, label
