"""The ``[faults]`` table of an experiment: which fault an episode carries, built from flat keys.

One flat dataclass (TOML-friendly: strings, numbers, booleans) selects and parameterises every
fault the platform knows; ``build_fault`` turns it into the ``Fault`` component of the loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ua_sumo.faults.base import CompositeFault, Fault, NoFault
from ua_sumo.faults.combined import CombinedFault, CombinedFaultParams
from ua_sumo.faults.conditions import ConditionUaParams, condition_fault
from ua_sumo.faults.schedule import BlockScheduleParams, square_wave_schedule
from ua_sumo.faults.ua import BrakeFault, ScheduledUaFault, UaParams

FaultChoice = Literal[
    "none",
    "ua_blocks",
    "ua_square",
    "combined",
    "no_pedal",
    "brake_pressed",
    "gas_increasing",
    "weak_brake",
]


@dataclass(frozen=True, slots=True)
class FaultConfig:
    """Which fault an episode carries and its parameters (units as in ``ua_sumo.faults``)."""

    kind: FaultChoice = "none"
    """``none``; ``ua_blocks``: random 3-s blocks (section 2.3.3); ``ua_square``: square wave
    (section 2.5.2); ``combined``: UA with a lost brake on a brake press (Fig. 2.8);
    ``no_pedal`` / ``brake_pressed`` / ``gas_increasing``: the three conditions of section
    2.5.2; ``weak_brake``: halved brake torque only (eq. 2.15)."""
    mechanism: Literal["ua_pedal", "ua_torque", "ua_wheel_speed"] = "ua_pedal"
    """How UA reaches the car: pedal error (2.16), engine torque (2.17), wheel speed (2.14)."""
    start_s: float = 5.0
    """No fault before this time [s]."""
    block_s: float = 3.0
    """Length of one UA block (ua_blocks) [s]."""
    block_probability: float = 0.3
    """Chance that a block carries UA (ua_blocks) [-]."""
    magnitude_min: float = 0.0
    """Least UA magnitude GP_err, fraction of pedal travel [0, 1]."""
    magnitude_max: float = 0.5
    """Largest UA magnitude GP_err (50 % of travel, section 2.3.3) [0, 1]."""
    square_amplitude: float = 0.5
    """GP_err of the square wave (ua_square and the conditions) [0, 1]."""
    square_period_s: float = 15.0
    """Period of the square wave (ua_square) [s]."""
    square_on_s: float = 3.0
    """Width of one pulse [s]."""
    condition_onset_rate_per_s: float = 0.2
    """Onset rate while a section 2.5.2 condition holds [1/s]."""
    brake_effectiveness: float = 0.5
    """Factor on the brake torque for weak_brake, brake_pressed and with_weak_brake [-]."""
    with_weak_brake: bool = False
    """Add a weak brake (eq. 2.15) over the whole episode to the chosen UA fault."""
    combined_trigger_probability: float = 0.5
    """Chance that a brake press sets off the combined fault [-]."""
    combined_ua_phase_s: float = 1.5
    """Combined fault: UA with zero brake torque while the driver brakes (Fig. 2.8) [s]."""
    combined_hesitation_s: float = 1.5
    """Combined fault: the driver's hesitation, the fault still acting (Fig. 2.8) [s]."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.magnitude_min <= self.magnitude_max <= 1.0:
            raise ValueError("faults.magnitude_min <= magnitude_max must lie in [0, 1]")
        if not 0.0 <= self.brake_effectiveness <= 1.0:
            raise ValueError("faults.brake_effectiveness must be in [0, 1]")


def build_fault(cfg: FaultConfig, horizon_s: float) -> Fault:
    """The fault component for one episode of ``horizon_s`` seconds."""
    ua = UaParams(mechanism=cfg.mechanism)
    fault: Fault
    if cfg.kind == "none":
        fault = NoFault()
    elif cfg.kind == "ua_blocks":
        fault = ScheduledUaFault(
            BlockScheduleParams(
                block_s=cfg.block_s,
                block_probability=cfg.block_probability,
                magnitude_min=cfg.magnitude_min,
                magnitude_max=cfg.magnitude_max,
                start_s=cfg.start_s,
                horizon_s=horizon_s,
            ),
            ua,
        )
    elif cfg.kind == "ua_square":
        fault = ScheduledUaFault(
            square_wave_schedule(
                cfg.square_amplitude, cfg.square_period_s, cfg.square_on_s, cfg.start_s, horizon_s
            ),
            ua,
        )
    elif cfg.kind == "combined":
        fault = CombinedFault(
            CombinedFaultParams(
                trigger_probability=cfg.combined_trigger_probability,
                ua_phase_s=cfg.combined_ua_phase_s,
                hesitation_s=cfg.combined_hesitation_s,
                magnitude_min=cfg.magnitude_min,
                magnitude_max=cfg.magnitude_max,
                start_s=cfg.start_s,
                ua=ua,
            )
        )
    elif cfg.kind == "weak_brake":
        fault = BrakeFault(cfg.brake_effectiveness)
    else:
        fault = condition_fault(
            ConditionUaParams(
                condition=cfg.kind,
                amplitude=cfg.square_amplitude,
                duration_s=cfg.square_on_s,
                onset_rate_per_s=cfg.condition_onset_rate_per_s,
                start_s=cfg.start_s,
                ua=ua,
            ),
            brake_effectiveness=cfg.brake_effectiveness,
        )
    if cfg.with_weak_brake and cfg.kind not in ("weak_brake", "brake_pressed", "none"):
        fault = CompositeFault([fault, BrakeFault(cfg.brake_effectiveness)])
    return fault
