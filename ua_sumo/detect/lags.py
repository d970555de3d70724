"""Engine and brake time lags tau_e, tau_b of section 2.4.2, measured on a plant.

"Though tau_e and tau_b vary in different operating environments, their ranges are relatively
small. Rough estimates of average tau_e and tau_b are enough." The estimate here is the one a
test engineer would make on a car: drive at a steady speed, step one pedal, and read the time
the longitudinal acceleration takes to cover 63 % of its change (the time constant of a
first-order response; for a pure first-order lag it is exactly tau). The change is measured
against the acceleration just before the step and the extreme reached within ``window_s``
(speed, and with it drag and gearing, drifts slowly after the step, so the extreme of the first
second or two stands for the final value). Several step sizes are averaged.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ua_sumo.components import Plant
from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput


@dataclass(frozen=True, slots=True)
class LagEstimate:
    """Time lags read from pedal step responses."""

    engine_lag_s: float
    """tau_e: mean 63 % time of the acceleration after a gas-pedal step [s]."""
    brake_lag_s: float
    """tau_b: mean 63 % time after a brake-pedal step [s]."""
    engine_steps_s: tuple[float, ...]
    """The 63 % time of each gas step [s]."""
    brake_steps_s: tuple[float, ...]
    """The 63 % time of each brake step [s]."""


def step_response_time(
    plant: Plant,
    speed_mps: float,
    hold_s: float,
    window_s: float,
    before: PlantInput,
    after: PlantInput,
    fraction: float = 0.632,
) -> float:
    """Time from a step of the plant input to ``fraction`` of the acceleration change [s].

    The plant is reset at ``speed_mps`` on a flat road, driven with ``before`` for ``hold_s``
    and then with ``after``; the change is taken to the extreme within ``window_s``."""
    out = plant.reset(speed_mps, 0.0)
    for _ in range(round(hold_s / STEP_S)):
        out = plant.step(before, STEP_S)
    a0 = out.long_accel_mps2
    n = round(window_s / STEP_S)
    acc = np.empty(n)
    for i in range(n):
        acc[i] = plant.step(after, STEP_S).long_accel_mps2
    change = acc - a0
    peak = int(np.argmax(np.abs(change)))
    target = fraction * change[peak]
    crossed = np.nonzero(np.abs(change[: peak + 1]) >= abs(target))[0]
    i = int(crossed[0])
    # Linear interpolation between the two steps around the crossing; sample i ends at (i+1) dt.
    prev = change[i - 1] if i > 0 else 0.0
    frac = (target - prev) / (change[i] - prev) if change[i] != prev else 1.0
    return (i + frac) * STEP_S


def estimate_lags(
    make: Callable[[], Plant],
    speed_mps: float = 15.0,
    gas_steps: Sequence[tuple[float, float]] = ((0.15, 0.25), (0.15, 0.3), (0.2, 0.3)),
    brake_steps: Sequence[float] = (0.1, 0.2, 0.3),
    hold_s: float = 4.0,
    window_s: float = 2.0,
) -> LagEstimate:
    """tau_e and tau_b from gas-pedal steps (from, to) and brake steps from coasting (0 -> b)."""

    def inp(gas: float, brake: float) -> PlantInput:
        return PlantInput(accel_pedal=gas, brake_pedal=brake, steering_wheel_rad=0.0, grade=0.0)

    engine = tuple(
        step_response_time(make(), speed_mps, hold_s, window_s, inp(g0, 0.0), inp(g1, 0.0))
        for g0, g1 in gas_steps
    )
    brake = tuple(
        step_response_time(make(), speed_mps, hold_s, window_s, inp(0.0, 0.0), inp(0.0, b))
        for b in brake_steps
    )
    return LagEstimate(float(np.mean(engine)), float(np.mean(brake)), engine, brake)
