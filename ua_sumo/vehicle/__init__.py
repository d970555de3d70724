"""Ego-vehicle plants: the full FWD sedan model and the simplified single-track model (§3.2)."""

from ua_sumo.vehicle.params import VehicleParams, midsize_sedan
from ua_sumo.vehicle.plant import EnergyLedger, Vehicle, VehicleState

__all__ = ["EnergyLedger", "Vehicle", "VehicleParams", "VehicleState", "midsize_sedan"]
