"""Shared helpers of the fault tests: drive a fault through a scripted episode."""

from collections.abc import Callable

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.faults import Fault, FaultLabel
from ua_sumo.signals import DriverCommand, PlantInput


def drive_fault(
    fault: Fault,
    command_at: Callable[[float], DriverCommand],
    seconds: float,
    seed: int = 0,
    grade: float = 0.0,
) -> tuple[list[float], list[PlantInput], list[FaultLabel]]:
    """Reset ``fault`` with ``seed`` and step it for ``seconds`` at 50 Hz, the clock
    accumulated by addition as a runner does."""
    fault.reset(np.random.default_rng(seed))
    times, inputs, labels = [], [], []
    t = 0.0
    for _ in range(round(seconds / STEP_S)):
        inp, label = fault.step(t, command_at(t), None, grade)
        times.append(t)
        inputs.append(inp)
        labels.append(label)
        t += STEP_S
    return times, inputs, labels


def drive_plant(plant, fault: Fault, command_at, seconds: float, speed_mps: float, seed=0):
    """Longitudinal accelerations of ``plant`` driven through ``fault`` on a flat road."""
    out = plant.reset(speed_mps, 0.0)
    fault.reset(np.random.default_rng(seed))
    accels = []
    for k in range(round(seconds / STEP_S)):
        inp, _ = fault.step(k * STEP_S, command_at(k * STEP_S), out, 0.0)
        out = plant.step(inp, STEP_S)
        accels.append(out.long_accel_mps2)
    return np.array(accels)


@pytest.fixture
def drive():
    return drive_fault


@pytest.fixture
def drive_car():
    return drive_plant
