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


@pytest.fixture
def drive():
    return drive_fault
