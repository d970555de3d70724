"""Ego-vehicle plants: the full FWD sedan model, the simplified single-track model (§3.2) and
the point-mass stand-in."""

from ua_sumo.components import Plant
from ua_sumo.vehicle.params import VehicleParams, midsize_sedan
from ua_sumo.vehicle.plant import EnergyLedger, Vehicle, VehicleState

PLANT_NAMES = ("vehicle", "point_mass")


def make_plant(name: str) -> Plant:
    """A plant by its config name: ``vehicle`` (the full model) or ``point_mass``."""
    if name == "vehicle":
        return Vehicle()
    if name == "point_mass":
        from ua_sumo.vehicle.point_mass import PointMassPlant

        return PointMassPlant()
    raise ValueError(f"unknown plant {name!r}; known: {', '.join(PLANT_NAMES)}")


__all__ = [
    "PLANT_NAMES",
    "EnergyLedger",
    "Vehicle",
    "VehicleParams",
    "VehicleState",
    "make_plant",
    "midsize_sedan",
]
