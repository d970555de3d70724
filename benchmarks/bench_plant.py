"""Cost of one 50 Hz plant step (sub-steps included), full model and single-track model.

Run: ``python benchmarks/bench_plant.py [--steps N]``. Prints microseconds per step and the
real-time factor on one core. The first call compiles the numba kernel (cached on disk).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle.single_track import SingleTrackPlant


def bench(plant, steps: int) -> float:
    """Mean wall time of ``plant.step`` [s] over a drive with throttle, steering and braking."""
    plant.reset(15.0, 0.02)
    inputs = [
        PlantInput(0.3 + 0.2 * ((i // 200) % 2), 0.2 * ((i // 500) % 2 == 1), 0.2, 0.02)
        for i in range(1000)
    ]
    plant.step(inputs[0], STEP_S)  # warm-up / compile
    t0 = time.perf_counter()
    for i in range(steps):
        plant.step(inputs[i % 1000], STEP_S)
    return (time.perf_counter() - t0) / steps


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args(argv)
    for name, plant in (("full", Vehicle()), ("single-track", SingleTrackPlant())):
        t = bench(plant, args.steps)
        print(f"{name:13s} {t * 1e6:8.1f} us/step  {STEP_S / t:8.0f}x real time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
