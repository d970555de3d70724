"""The world the loop runs the egos in: the SUMO world and the scripted worlds implement it.

The loop (``ua_sumo.sim.loop``) knows a world only through this interface, so SUMO episodes and
the SUMO-free scripted runs (a lead car replaying a speed trace for the car-following data sets)
go through the same 50 Hz tick. Nothing here imports libsumo.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from ua_sumo.road import Road
from ua_sumo.signals import EgoPose, WorldSnapshot


@dataclass(frozen=True, slots=True)
class EgoBody:
    """What a world needs to know of an ego vehicle's body."""

    length_m: float = 4.8
    """Overall length (Table 2.1 wheelbase 2.675 m plus overhangs) [m]."""
    width_m: float = 1.8
    """Overall width [m]."""
    max_decel_mps2: float = 9.0
    """The ego's real maximum braking: SUMO's followers keep their distance based on it
    [m/s^2]."""
    min_gap_m: float = 2.5
    """SUMO's standstill gap of the ego's vehicle type [m]."""


@dataclass(frozen=True, slots=True)
class Collision:
    """A contact between an ego and another vehicle."""

    time_s: float
    ego_id: str
    other_id: str
    source: str
    """``sumo`` (SUMO's collision list), ``footprint`` (our true-pose overlap check) or
    ``scripted`` (a scripted world's gap check)."""


VehicleBox = tuple[float, float, float, float, float, float]
"""Centre x, y, z [m], heading ccw from +x [rad], length and width [m] of a vehicle."""


class World(Protocol):
    """A world with any number of externally driven egos, stepped once per tick."""

    road: Road
    """The road the egos drive on (its frame turns poses into positions)."""
    step_s: float
    """Length of one tick [s]."""
    time_s: float
    """Time at the end of the last step [s]."""

    def add_ego(self, ego_id: str, pose: EgoPose, body: EgoBody) -> None:
        """Place an ego (it takes part from the next ``step`` on)."""
        ...

    def begin(self) -> None:
        """Make the added egos part of the world before the first tick (SUMO inserts them
        with one step)."""
        ...

    def snapshots(self) -> dict[str, WorldSnapshot]:
        """Every ego's view of the world at the start of the tick (other egos included as
        neighbours), taken before anything moves."""
        ...

    def set_poses(self, poses: Mapping[str, tuple[EgoPose, float]]) -> None:
        """The egos' new poses and longitudinal accelerations [m/s^2] (effective at ``step``)."""
        ...

    def step(self) -> None:
        """Advance the world by one tick."""
        ...

    def collisions(self, ego_id: str) -> list[Collision]:
        """The ego's contacts after the last step."""
        ...

    def vehicle_boxes(self) -> dict[str, VehicleBox]:
        """Every vehicle's box (for recordings)."""
        ...
