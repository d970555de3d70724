"""Per-step cost of the model-based UA detector (ua_sumo.detect.model_based), not a test.

    python benchmarks/bench_model_based.py [--rounds 5] [--seconds 60]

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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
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
