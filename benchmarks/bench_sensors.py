"""The sensor suite's cost per 50 Hz step, not a test.

    python benchmarks/bench_sensors.py [--rounds 15]
    python benchmarks/bench_sensors.py --against TREE [--rounds 15]

Steps a ``SensorSuite`` with the default settings (eight bus channels, three oversampled ten
times, the GPS at every tick, the grade estimate) through 3000 plant outputs of a car speeding
up on a rolling road, with the driver's pedals on six ticks in seven, and times with the
thread's CPU time (``time.thread_time``; on a shared machine wall time measures waiting) after
one untimed round: the median and the minimum over rounds per step.

``--against TREE`` (an earlier checkout, e.g. ``git worktree add``) runs this script once on
TREE's package and once on this one's per round (``benchmarks/paired.py``: one process each,
the order alternating) and prints before -> after with the median and range of after / before.
The digest of the readings (every value, flag and oversampled sample) is printed for both: the
same digest is the same readings.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import statistics
import time
from pathlib import Path

import numpy as np

N_STEPS = 3000


def _inputs() -> tuple[list, list]:
    from ua_sumo.signals import DriverCommand, PlantOutput

    outputs, commands = [], []
    for k in range(N_STEPS):
        t = 0.02 * k
        v = 15.0 + 0.002 * k
        vz = 0.6 * math.sin(0.2 * t)
        outputs.append(PlantOutput(
            0.3, 0.32 + 0.05 * math.sin(t), 0.0, 0.02 * math.sin(0.5 * t), 2000.0 + 0.3 * k,
            v, 0.01 * math.sin(0.3 * t), 0.4 * math.sin(0.7 * t), v, 0.05 * math.sin(t), vz, 3,
            100.0,
        ))  # fmt: skip
        commands.append(DriverCommand(0.3, 0.0, 0.0) if k % 7 else None)
    return outputs, commands


def measure(rounds: int) -> dict:
    from ua_sumo.sensors import SensorSuite

    outputs, commands = _inputs()
    suite = SensorSuite()
    readings: list = []

    def run() -> float:
        suite.reset(np.random.default_rng(7))
        step = suite.step
        readings.clear()
        keep = readings.append
        t0 = time.thread_time()
        for k in range(N_STEPS):
            keep(step(0.02 * (k + 1), outputs[k], commands[k]))
        return (time.thread_time() - t0) / N_STEPS * 1e6

    run()
    times = [run() for _ in range(rounds)]
    h = hashlib.sha256()
    for r in readings:
        h.update(np.array(r.trace_values(), dtype=float).tobytes())
        h.update(r.oversampled.tobytes())
    return {"times": {"sensor suite step": times}, "digest": h.hexdigest()[:16]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--against", type=Path, default=None, help="an earlier checkout")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args()
    if args.against is not None:
        from paired import paired_runs, print_ratios

        runs = paired_runs(__file__, args.against.resolve(), args.rounds,
                           lambda label: ["--rounds", "5", "--json"])  # fmt: skip
        for label in ("before", "after"):
            print(f"{label} digest: {sorted({r['digest'] for r in runs[label]})}")
        print(f"CPU time per step, {args.rounds} rounds of one process per tree (each the "
              "median of 5), alternating")  # fmt: skip
        print_ratios(runs, lambda run, name: statistics.median(run["times"][name]), 20, 2)
        ratios = [statistics.median(a["times"]["sensor suite step"])
                  / statistics.median(b["times"]["sensor suite step"])
                  for a, b in zip(runs["after"], runs["before"], strict=True)]  # fmt: skip
        print(f"  min ratio {min(ratios):.2f}")
        return 0
    result = measure(args.rounds)
    if args.json:
        import ua_sumo

        print(json.dumps({"package": str(Path(ua_sumo.__file__).parent), **result}))
        return 0
    t = result["times"]["sensor suite step"]
    print(f"sensor suite step: median {statistics.median(t):.2f} us, min {min(t):.2f} us "
          f"({args.rounds} rounds); digest {result['digest']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
