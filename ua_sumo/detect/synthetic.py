"""Scripted drives on the full vehicle for checks of the detector (no SUMO, no driver model).

A seeded pedal program of segments of 1.5-5 s: launches from standstill, gas holds and ramps,
coasting, brake presses from light to hard, stops held with the brake (stop-and-go). UA of eq.
2.16 comes from ``ua_sumo.faults`` (blocks of ``block_s`` with a random magnitude) between the
driver's pedals and the plant; the sensor suite measures the plant at 50 Hz with its noise and
oversampling. The result has the columns of an episode trace that the detector reads
(``time_s``, the ``meas_*`` channels, the ground-truth labels) and the oversampled table in the
data sets' layout (``<channel>_os<k>``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ua_sumo.constants import STEP_S
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.sensors.suite import SensorParams, SensorReading, SensorSuite
from ua_sumo.signals import DriverCommand
from ua_sumo.vehicle import make_plant


@dataclass(frozen=True, slots=True)
class ScriptedDrive:
    """One scripted drive."""

    duration_s: float = 120.0
    """Length of the drive [s]."""
    ua: bool = True
    """Inject UA blocks (False: the same pedals, no fault)."""
    block_s: float = 3.0
    """UA block length (section 2.3.3: 3 s) [s]."""
    block_probability: float = 0.12
    """Chance that a block carries UA [-]."""
    magnitude_min: float = 0.2
    magnitude_max: float = 0.5
    """Range of GP_err (2.16) [fraction of travel]."""
    plant: str = "vehicle"


def _pedal_program(rng: np.random.Generator, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Target gas and brake pedal per step (segments; the speed is not known in advance, so
    hard braking and stops come from the segment kinds and holds)."""
    gas = np.zeros(n_steps)
    brake = np.zeros(n_steps)
    k = 0
    while k < n_steps:
        n = int(rng.uniform(1.5, 5.0) / STEP_S)
        kind = rng.choice(["launch", "hold", "ramp", "coast", "brake", "hard_brake", "stop"],
                          p=[0.15, 0.25, 0.15, 0.1, 0.15, 0.08, 0.12])  # fmt: skip
        seg = slice(k, min(k + n, n_steps))
        m = seg.stop - seg.start
        if kind == "launch":
            gas[seg] = rng.uniform(0.3, 0.7)
        elif kind == "hold":
            gas[seg] = rng.uniform(0.05, 0.4)
        elif kind == "ramp":
            gas[seg] = np.linspace(rng.uniform(0.0, 0.2), rng.uniform(0.3, 0.6), m)
        elif kind == "brake":
            brake[seg] = rng.uniform(0.1, 0.35)
        elif kind == "hard_brake":
            brake[seg] = rng.uniform(0.5, 0.9)
        elif kind == "stop":
            brake[seg] = 0.4
        k = seg.stop
    return gas, brake


def _rate_limit(target: np.ndarray, max_per_step: float) -> np.ndarray:
    out = np.empty_like(target)
    v = 0.0
    for i, t in enumerate(target):
        v += float(np.clip(t - v, -max_per_step, max_per_step))
        out[i] = v
    return out


def scripted_drive(
    drive: ScriptedDrive,
    seed: int,
    sensors: SensorParams | None = None,
    readings: list[SensorReading] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The 50 Hz trace (detector's columns) and the oversampled table of one drive; each
    step's ``SensorReading`` is appended to ``readings`` when given (to drive a detector)."""
    pedal_rng, fault_rng, sensor_rng = np.random.default_rng(seed).spawn(3)
    n = round(drive.duration_s / STEP_S)
    gas, brake = _pedal_program(pedal_rng, n)
    # A foot moves a pedal over about 0.3 s.
    gas, brake = _rate_limit(gas, STEP_S / 0.3), _rate_limit(brake, STEP_S / 0.3)
    fc = FaultConfig(
        kind="ua_blocks" if drive.ua else "none",
        block_s=drive.block_s,
        block_probability=drive.block_probability,
        magnitude_min=drive.magnitude_min,
        magnitude_max=drive.magnitude_max,
    )
    fault = build_fault(fc, horizon_s=drive.duration_s)
    fault.reset(fault_rng)
    sp = sensors or SensorParams()
    suite = SensorSuite(sp)
    suite.reset(sensor_rng)
    # Through the one loop: the pedal program replayed open loop on a free straight road.
    from ua_sumo.signals import EgoPose
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.scripted import LeadTraceWorld, ReplayDriver

    def command_at(time_s: float) -> DriverCommand:
        k = min(round(time_s / STEP_S), n - 1)
        return DriverCommand(float(gas[k]), float(brake[k]), 0.0)

    world = LeadTraceWorld.free_road(n, STEP_S, length_m=n * STEP_S * 45.0 + 200.0)
    start = EgoPose(50.0, world.road.lane_lateral_m(0), 0.0, 0.0)
    stack = EgoStack(
        "ego", make_plant(drive.plant), ReplayDriver(command_at), start, fault=fault, sensors=suite
    )
    rows = []
    over = np.empty((n, len(sp.oversampled_channels), sp.oversample_factor))

    class Rows:
        def start(self, world, stacks) -> None:
            pass

        def step(self, steps) -> None:
            e = steps["ego"]
            over[e.step] = e.reading.oversampled
            if readings is not None:
                readings.append(e.reading)
            out = e.output
            rows.append(
                {
                    "time_s": e.time_s,  # the reading's own time stamp
                    "speed_mps": out.speed_mps,
                    "accel_mps2": out.long_accel_mps2,
                    "gear": out.gear,
                    **e.label.as_row(),
                    **e.reading.as_row(),
                }
            )

    start_egos(world, [stack])
    run_loop(world, [stack], n, [Rows()], stop_on_collision=False)
    frame = pd.DataFrame(rows)
    cols = [f"{c}_os{j}" for c in sp.oversampled_channels for j in range(sp.oversample_factor)]
    return frame, pd.DataFrame(over.reshape(n, -1), columns=cols)
