"""The interfaces of the components that the episode runner wires together.

Each component keeps its evolving state explicit and takes its randomness from a
``numpy.random.Generator`` handed to it at construction or reset; none imports SUMO.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ua_sumo.signals import DriverCommand, PlantInput, PlantOutput, WorldSnapshot

if TYPE_CHECKING:
    from ua_sumo.sensors.suite import SensorReading
    from ua_sumo.trace import Column


class Plant(Protocol):
    """The ego vehicle: integrates its dynamics over one 50 Hz step."""

    def reset(self, speed_mps: float, grade: float) -> PlantOutput:
        """Start at steady ``speed_mps`` on a road of ``grade``; return the initial output."""
        ...

    def step(self, inp: PlantInput, dt_s: float) -> PlantOutput:
        """Advance by ``dt_s`` (sub-stepping inside as needed) and return the new output."""
        ...


class Driver(Protocol):
    """The ego's driver: reads the world and the car, returns the controls."""

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None: ...

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand: ...


# --------------------------------------------------------------------------- slots of the loop


@dataclass(frozen=True, slots=True)
class Detection:
    """What a detector says at one 50 Hz step.

    ``warning`` is the decision (UA detected now); ``score`` its continuous value (the higher,
    the more UA-like); ``values`` the detector's own trace columns, keyed by the names it
    declares in ``Detector.columns`` (floats or bools)."""

    warning: bool = False
    score: float = float("nan")
    values: Mapping[str, float | bool] = field(default_factory=dict)


NO_DETECTION = Detection()


class Detector(Protocol):
    """A UA detector in the loop's detector slot (one instance per ego).

    Online, ``step`` sees the tick's sensor reading (never SUMO's truth beyond what a sensor
    reports) and the world snapshot of the tick; ``context`` carries what the ego's own systems
    know (for example ``engine_cut``: brake assist has cut the engine, so the detector takes the
    gas pedal as zero, section 2.5.2). Offline, the same maths runs over a whole trace with
    identical decisions (each detector module provides that function beside the class)."""

    name: str
    """Prefix of its trace columns and its key in the loop's detection map."""
    columns: tuple[Column, ...]
    """The trace columns it adds (``ua_sumo.trace.Column``), named ``<name>_...``."""

    def reset(self, rng: np.random.Generator) -> None: ...

    def step(
        self, reading: SensorReading, snapshot: WorldSnapshot, context: Mapping[str, object]
    ) -> Detection: ...


class Mitigation(Protocol):
    """The loop's mitigation slot (brake assist, section 2.5.2): it turns the faulted
    ``PlantInput`` into the one the plant receives. It sees the detections of the previous
    tick (the detectors run after the plant), the driver's own command and the last plant
    output; it declares its trace columns like a detector."""

    name: str
    columns: tuple[Column, ...]

    def reset(self, rng: np.random.Generator) -> None: ...

    def step(
        self,
        plant_input: PlantInput,
        command: DriverCommand,
        last_detections: Mapping[str, Detection],
        last_output: PlantOutput,
    ) -> tuple[PlantInput, Mapping[str, float | bool]]:
        """The plant input to use and this step's values of ``columns``."""
        ...
