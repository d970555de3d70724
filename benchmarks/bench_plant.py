"""Cost of one 50 Hz plant step (sub-steps included), full model and single-track model.

Run: ``python benchmarks/bench_plant.py [--steps N] [--rounds R] [--clock cpu]``. Prints
microseconds per step (median over rounds, the models interleaved) and the real-time factor on
one core. For the full vehicle it also splits the step: the compiled kernel called directly
(``_kernel.advance``, its ``n_sub`` sub-steps), the same call with no sub-step (the price of
calling it: numba's argument unboxing and the per-step set-up), and the Python around it
(input check and copy, ``PlantOutput``). The first call compiles the numba kernel (cached on
disk).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence

from ua_sumo.constants import STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle import _kernel as k
from ua_sumo.vehicle.single_track import SingleTrackPlant


def _inputs() -> list[PlantInput]:
    """A drive with throttle, steering and braking."""
    return [
        PlantInput(0.3 + 0.2 * ((i // 200) % 2), 0.2 * ((i // 500) % 2 == 1), 0.2, 0.02)
        for i in range(1000)
    ]


def bench(plant, steps: int, clock=time.perf_counter) -> float:
    """Mean time of ``plant.step`` [s] over the drive of ``_inputs``."""
    plant.reset(15.0, 0.02)
    inputs = _inputs()
    plant.step(inputs[0], STEP_S)  # warm-up / compile
    t0 = clock()
    for i in range(steps):
        plant.step(inputs[i % 1000], STEP_S)
    return (clock() - t0) / steps


def kernel_parts(steps: int, clock=time.perf_counter) -> dict[str, float]:
    """The full vehicle's step split: the kernel alone, the kernel with no sub-step (the call
    itself), and the rest of ``Vehicle.step`` (Python) [s per step]."""
    car = Vehicle()
    car.reset(15.0, 0.02)
    inputs = _inputs()
    car.step(inputs[0], STEP_S)
    n_sub = round(STEP_S / car.params.substep_s)
    h = car.params.substep_s
    u = (0.3, 0.0, 0.2, 0.02, 0.0, 0.0, 1.0, 0.0, 1.0)  # the PlantInput fields, in order
    t0 = clock()
    for i in range(steps):
        car.step(inputs[i % 1000], STEP_S)
    t1 = clock()
    for _ in range(steps):
        k.advance(car._work, car._model, n_sub, h, *u)
    t2 = clock()
    for _ in range(steps):
        k.advance(car._work, car._model, 0, h, *u)
    t3 = clock()
    whole, kernel, call = (t1 - t0) / steps, (t2 - t1) / steps, (t3 - t2) / steps
    return {"step": whole, "kernel": kernel, "kernel call": call, "python": whole - kernel}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds; medians")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall clock, or this thread's CPU time (a shared machine inflates "
                             "it far less)")  # fmt: skip
    args = parser.parse_args(argv)
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    plants = (("full", Vehicle()), ("single-track", SingleTrackPlant()))
    times: dict[str, list[float]] = {name: [] for name, _ in plants}
    parts: list[dict[str, float]] = []
    for _ in range(args.rounds):
        for name, plant in plants:
            times[name].append(bench(plant, args.steps, clock))
        parts.append(kernel_parts(args.steps, clock))
    print(f"median of {args.rounds} round(s), {args.steps} steps each, {args.clock} time")
    for name, ts in times.items():
        t = statistics.median(ts)
        print(f"{name:13s} {t * 1e6:8.1f} us/step  {STEP_S / t:8.0f}x real time")
    print("full vehicle, step split (us/step):")
    for key in parts[0]:
        print(f"  {key:12s} {statistics.median(p[key] for p in parts) * 1e6:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
