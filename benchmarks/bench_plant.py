"""Cost of one 50 Hz plant step (sub-steps included), full model and single-track model.

Run: ``python benchmarks/bench_plant.py [--steps N] [--rounds R] [--clock cpu]``. Prints
microseconds per step (median over rounds, the models interleaved) and the real-time factor on
one core. For the full vehicle it also splits the step: the compiled kernel called directly
(``_kernel.advance``, its ``n_sub`` sub-steps), the same call with no sub-step (the price of
calling it: numba's argument unboxing and the per-step set-up), and the Python around it
(input check and copy, ``PlantOutput``). The first call compiles the numba kernel (cached on
disk).

``--against TREE`` (an earlier checkout, e.g. ``git worktree add``) compares code: each round
runs this script once on TREE's package and once on this one's (``PYTHONPATH``, one process
each, the order alternating, CPU time of the thread), and prints each part of the full
vehicle's step before -> after with the median and range over rounds of after / before; it also
checks that both trees' steps gave the same state and outputs bit for bit over the drive.

``--substep-error 0.002,0.004`` instead measures what a longer sub-step would cost in accuracy:
each hard case (``hard_cases``: launches, an ABS stop, stop-and-go, a slalom, the wheel-speed
fault, a random drive) is driven with the default sub-step (the reference) and each longer one,
and the table gives the largest and RMS difference over the 50 Hz samples of speed, distance,
longitudinal acceleration, yaw rate, engine speed and tyre slip, and the samples in another
gear ("diverged": the run went to NaN).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import statistics
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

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
    itself and the per-call set-up), and the rest of ``Vehicle.step`` (Python) [s per step]."""
    car = Vehicle()
    car.reset(15.0, 0.02)
    inputs = _inputs()
    car.step(inputs[0], STEP_S)
    n_sub = round(STEP_S / car.params.substep_s)
    h = car.params.substep_s
    u = (0.3, 0.0, 0.2, 0.02, 0.0, 0.0, 1.0, 0.0, 1.0)  # the PlantInput fields, in order
    # The kernel as the step calls it: its compiled entry where the plant keeps one (no type
    # dispatch), the dispatcher in older trees.
    advance = getattr(car, "_advance", k.advance)
    t0 = clock()
    for i in range(steps):
        car.step(inputs[i % 1000], STEP_S)
    t1 = clock()
    for _ in range(steps):
        advance(car._work, car._model, n_sub, h, *u)
    t2 = clock()
    for _ in range(steps):
        advance(car._work, car._model, 0, h, *u)
    t3 = clock()
    whole, kernel, call = (t1 - t0) / steps, (t2 - t1) / steps, (t3 - t2) / steps
    return {"step": whole, "kernel": kernel, "kernel call": call, "python": whole - kernel}


def hard_cases() -> dict[str, tuple[float, float, str, list[PlantInput]]]:
    """Input scripts where the sub-step matters most: (start speed, grade, lever, inputs)."""
    rng = np.random.default_rng(3)
    drive, a, b, st = [], 0.3, 0.0, 0.0
    for i in range(3000):  # smooth random pedals and steering, brake phases, a rolling grade
        a = min(max(a + rng.normal(0, 0.03), 0.0), 1.0)
        b = min(max(b + rng.normal(0, 0.03), 0.0), 1.0) if i % 500 > 350 else 0.0
        st = 0.98 * st + rng.normal(0, 0.05)
        drive.append(PlantInput(a if b == 0 else 0.0, b, st, 0.03 * math.sin(i / 300)))
    stop_go = []
    for _ in range(6):
        stop_go += [PlantInput(0.45, 0.0, 0.0, 0.02)] * 200 + [
            PlantInput(0.0, 0.4, 0.0, 0.02)
        ] * 200
    return {
        "launch, full throttle": (0.0, 0.0, "D", [PlantInput(1.0, 0.0, 0.0, 0.0)] * 1000),
        "launch up 8 %": (0.0, 0.08, "D", [PlantInput(0.5, 0.0, 0.0, 0.08)] * 750),
        "ABS stop from 30 m/s": (30.0, 0.0, "D", [PlantInput(0.0, 1.0, 0.0, 0.0)] * 400),
        "stop-and-go": (0.0, 0.02, "D", stop_go),
        "slalom at 15 m/s": (15.0, 0.0, "D", [
            PlantInput(0.3, 0.0, 1.5 * math.sin(math.pi * i * STEP_S), 0.0) for i in range(600)
        ]),
        "wheel-speed UA at 5 m/s": (5.0, 0.0, "D", [
            PlantInput(0.1, 0.0, 0.0, 0.0, drive_wheel_speed_offset_mps=0.1 * (50 <= i < 400))
            for i in range(500)
        ]),
        "random drive": (8.0, 0.0, "D", drive),
    }  # fmt: skip


_ERROR_COLUMNS = ("speed m/s", "dist m", "accel m/s2", "yaw rad/s", "rpm", "slip")


def _samples(substep_s: float, v0: float, grade: float, lever: str, inputs) -> np.ndarray:
    car = Vehicle(dataclasses.replace(Vehicle().params, substep_s=substep_s))
    car.reset(v0, grade, lever)
    rows = []
    for inp in inputs:
        o = car.step(inp, STEP_S)
        x = car.state
        rows.append([o.speed_mps, x.distance_m, o.long_accel_mps2, o.yaw_rate_radps,
                     o.engine_rpm, *x.tyre_slip, o.gear])  # fmt: skip
    return np.array(rows)


def substep_error(substeps_s: Sequence[float]) -> None:
    """Print the error table of ``--substep-error`` (module docstring)."""
    ref_h = Vehicle().params.substep_s
    print(f"difference from the {ref_h * 1e3:g}-ms reference over the 50 Hz samples: max / RMS")
    print(f"{'sub-step':>8s} {'case':24s}" + "".join(f" {c:>17s}" for c in _ERROR_COLUMNS)
          + "  gear")  # fmt: skip
    for name, (v0, grade, lever, inputs) in hard_cases().items():
        ref = _samples(ref_h, v0, grade, lever, inputs)
        for h in substeps_s:
            e = _samples(h, v0, grade, lever, inputs) - ref
            if not np.all(np.isfinite(e)):
                print(f"{h * 1e3:6.2g}ms {name:24s} diverged")
                continue
            cols = [e[:, j] for j in range(5)] + [e[:, 5:9].ravel()]
            cells = "".join(
                f" {np.abs(c).max():8.3g}/{np.sqrt(np.mean(c * c)):<8.3g}" for c in cols
            )
            print(f"{h * 1e3:6.2g}ms {name:24s}{cells}  {int(np.sum(e[:, 9] != 0))}")


def digest(steps: int) -> str:
    """Hash of the full vehicle's state and outputs at every step of the benchmark's drive."""
    car = Vehicle()
    car.reset(15.0, 0.02)
    inputs = _inputs()
    h = hashlib.sha256()
    for i in range(steps):
        o = car.step(inputs[i % 1000], STEP_S)
        h.update(car._work.tobytes())
        h.update(np.array([o.engine_rpm, o.speed_mps, o.vz_mps, o.brake_torque_nm, *o.tyre_fx_n,
                           *o.tyre_fy_n, *o.tyre_fz_n, *o.wheel_torque_nm]).tobytes())  # fmt: skip
    return h.hexdigest()


def against(tree: Path, steps: int, rounds: int) -> int:
    """Paired rounds against ``tree`` (``paired``: one process per tree and round, the order
    alternating)."""
    from paired import paired_runs, print_ratios

    runs = paired_runs(__file__, tree, rounds, lambda _: ["--json", "--steps", str(steps)])
    print(f"full vehicle, CPU time per 50 Hz step, {steps} steps a process, median of {rounds} "
          "rounds (one process per tree and round, alternating); ratio = median over rounds of "
          "after / before (range)")  # fmt: skip
    print_ratios(runs, lambda run, name: run["times"][name] * 1e6, 12)
    same = len({run["digest"] for run in runs["before"] + runs["after"]}) == 1
    print(f"  state and outputs over the drive: {'identical' if same else 'DIFFERENT'}")
    return 0 if same else 1


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds; medians")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="wall clock, or this thread's CPU time (a shared machine inflates "
                             "it far less)")  # fmt: skip
    parser.add_argument("--substep-error", default="",
                        help="comma-separated sub-steps [s]: print their error against the "
                             "default sub-step on the hard cases instead of timing")  # fmt: skip
    parser.add_argument(
        "--against", type=Path, default=None, help="an earlier checkout: paired rounds, CPU time"
    )
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.substep_error:
        substep_error([float(h) for h in args.substep_error.split(",")])
        return 0
    if args.against is not None:
        if not (args.against / "ua_sumo" / "vehicle" / "_kernel.py").is_file():
            raise SystemExit(f"--against {args.against}: no ua_sumo package there")
        return against(args.against.resolve(), args.steps, args.rounds)
    if args.json:  # one round of the full vehicle's split in CPU time, for ``against``
        import ua_sumo

        kernel_parts(200, time.thread_time)  # warm-up: compile or load, first touches
        parts = kernel_parts(args.steps, time.thread_time)
        print(json.dumps({"package": str(Path(ua_sumo.__file__).parent), "times": parts,
                          "digest": digest(1000)}))  # fmt: skip
        return 0
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    plants = (("full", Vehicle()), ("single-track", SingleTrackPlant()))
    times: dict[str, list[float]] = {name: [] for name, _ in plants}
    parts: list[dict[str, float]] = []
    for _ in range(args.rounds):
        for name, plant in plants:
            times[name].append(bench(plant, args.steps, clock))
        parts.append(kernel_parts(args.steps, clock))
    # The least of the rounds too: the machine's spells (another tenant on the core) slow a
    # whole round by up to 2x, so the least is the step's cost on a free core.
    print(f"median of {args.rounds} round(s), {args.steps} steps each, {args.clock} time")
    for name, ts in times.items():
        t = statistics.median(ts)
        print(f"{name:13s} {t * 1e6:8.1f} us/step  {STEP_S / t:8.0f}x real time  "
              f"(least of the rounds {min(ts) * 1e6:.1f} us)")  # fmt: skip
    print("full vehicle, step split (us/step):")
    for key in parts[0]:
        print(f"  {key:12s} {statistics.median(p[key] for p in parts) * 1e6:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
