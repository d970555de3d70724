"""Per-step cost of the model-based UA detector (ua_sumo.detect.model_based), not a test.

    python benchmarks/bench_model_based.py [--rounds 5] [--seconds 60]
    python benchmarks/bench_model_based.py --episode outputs/model_based/episodes/X.parquet

With ``--episode`` (an episode of ``python -m ua_sumo.detect.model_report``, SUMO traffic on a
circuit) the detector's core (``ModelBasedCore``: the copy and eq. 3.32-3.35, not the sensor)
is replayed over the episode's recorded inputs, built beforehand, and the step is broken down
by replacing one part at a time with a stub that returns what it returned in the full run:
the lateral driver (lane-change decisions, the game, steering), the rational driver's whole
decision (lateral, ACC, desired speed and headway, the force), and the copy's whole step
(decision, neighbours and snapshot, the car). The differences are the parts' costs.

Drives the human driver on the full vehicle behind a lead with a slow speed wave on the scripted
road (50 Hz, no SUMO), records what the detector's ``step`` receives (the sensor reading and the
world snapshot), then replays those inputs through fresh detectors: the default one (the copy's
car stepped by the compiled kernel) and the same detector with the copy's plain-Python step
(``RationalCopy.step_reference``, the code before the kernel). Both give identical columns
(checked here, tested in tests/detect/test_rational.py). Prints the median over interleaved
rounds of the process's CPU time per step (``time.process_time``: on a shared machine wall time
mostly measures waiting) and the ratio; the issue's target is 50 us per step on one core.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from contextlib import contextmanager

import numpy as np


def record(seconds: float, seed: int = 0) -> list[tuple[object, object]]:
    """The (reading, snapshot) pairs the model-based detector gets over one scripted drive."""
    from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams
    from ua_sumo.sensors.suite import SensorSuite
    from ua_sumo.signals import EgoPose
    from ua_sumo.sim.episode import make_driver
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.scripted import LeadTraceWorld
    from ua_sumo.vehicle import make_plant

    step = 0.02
    n = round(seconds / step)
    t = np.arange(n + 1) * step
    v = 24.0 + 3.0 * np.sin(2.0 * math.pi * t / 15.0)
    x = 80.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * step)])
    world = LeadTraceWorld(x, v, 4.5, step)
    inputs: list[tuple[object, object]] = []
    inner = ModelBasedDetector(ModelBasedParams())
    inner.reset(np.random.default_rng(1))

    class Recorder:
        name, columns = inner.name, inner.columns

        def reset(self, rng):
            inner.reset(rng)

        def step(self, reading, snapshot, context):
            inputs.append((reading, snapshot))
            return inner.step(reading, snapshot, context)

    suite = SensorSuite()
    suite.reset(np.random.default_rng(seed))
    driver = make_driver("human", np.random.default_rng(seed))
    start = EgoPose(20.0, world.road.lane_lateral_m(0), 0.0, 24.0)
    stack = EgoStack("ego", make_plant("vehicle"), driver, start, sensors=suite,
                     detectors=(Recorder(),))  # fmt: skip
    start_egos(world, [stack])
    run_loop(world, [stack], n, (), stop_on_collision=False)
    return inputs


@contextmanager
def python_copy_step():
    """The copy stepped in plain Python (the reference of the compiled kernel)."""
    from ua_sumo.detect.rational import RationalCopy

    fast = RationalCopy.step
    RationalCopy.step = RationalCopy.step_reference
    try:
        yield
    finally:
        RationalCopy.step = fast


def replay(inputs) -> tuple[float, list[tuple]]:
    """CPU seconds per step of a fresh detector over ``inputs``, and its outputs."""
    from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams

    det = ModelBasedDetector(ModelBasedParams())
    det.reset(np.random.default_rng(1))
    out = []
    t0 = time.process_time()
    for reading, snapshot in inputs:
        d = det.step(reading, snapshot, {})
        out.append((d.warning, d.score, d.values["mbdet_dfx_m"], d.values["mbdet_q"]))
    return (time.process_time() - t0) / len(inputs), out


def episode_inputs(path: str) -> list:
    """The core's ``StepInput`` of every step of a recorded model-report episode."""
    import pandas as pd

    from ua_sumo.detect import model_based as mb

    rows: list = []
    original = mb.ModelBasedCore.step

    def record_input(self, x):
        rows.append(x)
        return original(self, x)

    mb.ModelBasedCore.step = record_input
    try:
        mb.detect_trace(pd.read_parquet(path))
    finally:
        mb.ModelBasedCore.step = original
    return rows


@contextmanager
def stubbed(cls, name: str, log: list | None):
    """``cls.name`` replaced by a stub replaying ``log`` (the full run's returns, in order);
    with ``log`` None, the real method, its returns appended to a new log (yielded)."""
    real = getattr(cls, name)
    out: list = []
    if log is None:

        def method(self, *a, **k):
            r = real(self, *a, **k)
            out.append(r)
            return r
    else:
        it = iter(log)

        def method(self, *a, **k):
            return next(it)

    setattr(cls, name, method)
    try:
        yield out
    finally:
        setattr(cls, name, real)


def breakdown(path: str, rounds: int) -> int:
    from ua_sumo.detect.model_based import ModelBasedCore, ModelBasedParams
    from ua_sumo.detect.rational import RationalCopy, RationalModel
    from ua_sumo.drivers.lane_change import LateralDriver

    inputs = episode_inputs(path)
    parts = (("lateral driver", LateralDriver, "step"), ("rational decision", RationalModel,
             "decide"), ("copy step", RationalCopy, "step"))  # fmt: skip

    def run(stub=None) -> float:
        core = ModelBasedCore(ModelBasedParams())
        t0 = time.process_time()
        for x in inputs:
            core.step(x)
        return (time.process_time() - t0) / len(inputs)

    logs = {}
    for label, cls, name in parts:  # the full run's returns, for the stubs
        with stubbed(cls, name, None) as log:
            run()
        logs[label] = log
    times: dict[str, list[float]] = {"full": [], **{p[0]: [] for p in parts}}
    for _ in range(rounds):
        times["full"].append(run())
        for label, cls, name in parts:
            with stubbed(cls, name, logs[label]):
                times[label].append(run())
    full = statistics.median(times["full"]) * 1e6
    print(f"model-based core over {path}: {len(inputs)} steps, {rounds} interleaved rounds, "
          "CPU time per step (median):")  # fmt: skip
    print(f"  whole core step             : {full:8.1f} us")
    for label, *_ in parts:
        rest = statistics.median(times[label]) * 1e6
        print(f"  {label + ' (its cost)':28s}: {full - rest:8.1f} us  ({(full - rest) / full:.0%})")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--episode", default="", help="break the core down on a recorded episode")
    args = ap.parse_args()
    if args.episode:
        return breakdown(args.episode, args.rounds)
    inputs = record(args.seconds)
    replay(inputs[:100])  # compile and warm up
    fast, slow = [], []
    for _ in range(args.rounds):
        dt, out_fast = replay(inputs)
        fast.append(dt)
        with python_copy_step():
            dt, out_slow = replay(inputs)
        slow.append(dt)
        same = all(a == b for a, b in zip(out_fast, out_slow, strict=True))
        if not same:
            raise SystemExit("the compiled and the Python copy gave different outputs")
    f, s = statistics.median(fast) * 1e6, statistics.median(slow) * 1e6
    print(f"model-based detector, {len(inputs)} steps, {args.rounds} interleaved rounds, "
          f"CPU time per step (median):")  # fmt: skip
    print(f"  compiled copy step : {f:8.1f} us")
    print(f"  Python copy step   : {s:8.1f} us")
    print(f"  ratio              : {f / s:8.3f} (identical outputs: yes)")
    print("  target             :     50.0 us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
