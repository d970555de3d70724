"""Shared helpers of the fault tests: drive a fault through a scripted episode."""

from collections.abc import Callable

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.faults import Fault, FaultLabel
from ua_sumo.signals import DriverCommand, EgoPose, PlantInput
from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
from ua_sumo.sim.scripted import LeadTraceWorld, ReplayDriver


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
    """Longitudinal accelerations of ``plant`` driven through ``fault`` on a flat free road,
    through the episode loop (``ua_sumo.sim.loop``) with a replayed command."""
    n = round(seconds / STEP_S)
    world = LeadTraceWorld.free_road(n, STEP_S)
    fault.reset(np.random.default_rng(seed))
    start = EgoPose(100.0, world.road.lane_lateral_m(0), 0.0, speed_mps)
    stack = EgoStack("ego", plant, ReplayDriver(command_at), start, fault=fault)
    accels = []

    class Accels:
        def start(self, world, stacks):
            pass

        def step(self, steps):
            accels.append(steps["ego"].output.long_accel_mps2)

    start_egos(world, [stack])
    run_loop(world, [stack], n, [Accels()])
    return np.array(accels)


@pytest.fixture
def drive():
    return drive_fault


@pytest.fixture
def drive_car():
    return drive_plant
