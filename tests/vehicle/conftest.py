"""Shared drive helpers for the vehicle tests."""

from __future__ import annotations

import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle


def _drive(vehicle: Vehicle, inp: PlantInput, seconds: float, until=None):
    """Step ``vehicle`` under constant ``inp``; stop early when ``until(output)`` is true."""
    out = None
    for _ in range(round(seconds / STEP_S)):
        out = vehicle.step(inp, STEP_S)
        if until is not None and until(out):
            break
    return out


@pytest.fixture(scope="session")
def car() -> Vehicle:
    return Vehicle()


@pytest.fixture(scope="session")
def drive():
    """``drive(vehicle, inp, seconds, until=None)``: constant input, optional early stop."""
    return _drive
