"""Ground-truth labels that the fault layer writes for every 50 Hz step.

The detectors of the dissertation learn from per-time-point labels ("If UA happens at this time
point, the label of this point is one", section 2.4.2) and are scored per error event (eq.
2.18, 2.30). A ``FaultLabel`` therefore carries both: ``ua_active`` for the point label and
``ua_event_id`` to group the points of one error.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class FaultKind(StrEnum):
    """How a UA error reaches the vehicle."""

    NONE = "none"
    UA_PEDAL = "ua_pedal"
    """Gas-pedal error GP_real = min(GP_d + GP_err, GP_max) (eq. 2.16)."""
    UA_TORQUE = "ua_torque"
    """The same error expressed as an engine-torque offset T_error (eq. 2.17)."""
    UA_WHEEL_SPEED = "ua_wheel_speed"
    """Instantaneous increase of the drive-wheel speed (eq. 2.14)."""
    COMBINED = "combined"
    """UA with a lost brake, triggered by a brake press (Fig. 2.8)."""
    BRAKE = "brake"
    """Weak brake alone, no UA (eq. 2.15)."""


class CombinedPhase(StrEnum):
    """Phase of the combined fault of Fig. 2.8 (``NONE`` outside an event)."""

    NONE = "none"
    UA_BRAKE_LOST = "ua_brake_lost"
    """The driver has pressed the brake: sudden acceleration, zero brake torque."""
    HESITATION = "hesitation"
    """The driver is expected to be shocked: neither brake nor throttle input (Fig. 2.8)."""


@dataclass(frozen=True, slots=True)
class FaultLabel:
    """Ground truth of the fault layer for one step."""

    ua_active: bool = False
    """A UA error acts on the vehicle in this step (the point label of section 2.4.2)."""
    ua_kind: FaultKind = FaultKind.NONE
    """Mechanism of the active UA error (``NONE`` when ``ua_active`` is false)."""
    ua_event_id: int = -1
    """Number of the UA event this step belongs to, 0, 1, ... in order of onset (-1: none)."""
    ua_gp_error: float = 0.0
    """Scheduled gas-pedal error GP_err (eq. 2.16/2.17), fraction of pedal travel [0, 1]."""
    ua_engine_torque_offset_nm: float = 0.0
    """Engine-torque error T_error applied (eq. 2.17) [N m]."""
    ua_drive_wheel_speed_offset_mps: float = 0.0
    """Drive-wheel speed increase applied (eq. 2.14) [m/s]."""
    brake_fault_active: bool = False
    """The friction brake is weakened or lost in this step (eq. 2.15, Fig. 2.8)."""
    brake_effectiveness: float = 1.0
    """Factor on the friction-brake torque (1 normal, 0.5 halved, 0 lost) [-]."""
    combined_phase: CombinedPhase = CombinedPhase.NONE
    """Phase of the combined fault of Fig. 2.8."""

    @property
    def magnitude(self) -> float:
        """Size of the active UA error in its kind's unit: pedal fraction for ``UA_PEDAL``,
        ``UA_TORQUE`` and ``COMBINED``, m/s for ``UA_WHEEL_SPEED``, 0 when none is active."""
        if self.ua_kind is FaultKind.UA_WHEEL_SPEED:
            return self.ua_drive_wheel_speed_offset_mps
        return self.ua_gp_error if self.ua_active else 0.0

    def as_row(self) -> dict[str, bool | int | float | str]:
        """Trace columns: the schema's ``ua_active``, ``fault_kind``, ``fault_magnitude`` and
        ``fault_event_id``, then the details (enums as their string values).

        ``fault_kind`` is the UA kind; with a weak brake and no UA it is ``brake`` and
        ``fault_magnitude`` the brake effectiveness."""
        brake_only = self.brake_fault_active and not self.ua_active
        return {
            "ua_active": self.ua_active,
            "fault_kind": str(FaultKind.BRAKE if brake_only else self.ua_kind),
            "fault_magnitude": self.brake_effectiveness if brake_only else self.magnitude,
            "fault_event_id": self.ua_event_id,
            "ua_gp_error": self.ua_gp_error,
            "ua_engine_torque_offset_nm": self.ua_engine_torque_offset_nm,
            "ua_drive_wheel_speed_offset_mps": self.ua_drive_wheel_speed_offset_mps,
            "brake_fault_active": self.brake_fault_active,
            "brake_effectiveness": self.brake_effectiveness,
            "combined_phase": str(self.combined_phase),
        }


NO_FAULT_LABEL = FaultLabel()
"""The label of a step without any fault."""
