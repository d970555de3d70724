"""The interfaces of the components that the episode runner wires together.

Each component keeps its evolving state explicit and takes its randomness from a
``numpy.random.Generator`` handed to it at construction or reset; none imports SUMO.
"""

from __future__ import annotations

from typing import Protocol

from ua_sumo.signals import DriverCommand, PlantInput, PlantOutput, WorldSnapshot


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
