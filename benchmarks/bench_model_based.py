"""Per-step cost of the model-based UA detector (ua_sumo.detect.model_based), not a test.

    python benchmarks/bench_model_based.py [--rounds 5] [--seconds 60]
    python benchmarks/bench_model_based.py --episode outputs/model_based/episodes/X.parquet
    python benchmarks/bench_model_based.py --against TREE [--rounds 5] [--seconds 20]
                                           [--episode X.parquet]

With ``--episode`` (an episode of ``python -m ua_sumo.detect.model_report``, SUMO traffic on a
circuit) the detector's core (``ModelBasedCore``: the copy and eq. 3.32-3.35, not the sensor)
is replayed over the episode's recorded inputs, built beforehand: the compiled core
(``detect._rational_kernel``) beside the Python core, whose step is broken down by replacing
one part at a time with a stub that returns what it returned in the full run: the lateral
driver (lane-change decisions, the game, steering), the rational driver's whole decision
(lateral, ACC, desired speed and headway, the force), and the copy's whole step (decision,
neighbours and snapshot, the car). The differences are the parts' costs.

Without ``--episode``: drives the human driver on the full vehicle behind a lead with a slow
speed wave on the scripted road (50 Hz, no SUMO), records what the detector's ``step`` receives
(the sensor reading and the world snapshot), then replays those inputs through fresh
detectors: the default one (the compiled core), the Python core (``compiled=False``, the
reference) and the Python core with the copy's car stepped in Python
(``RationalCopy.step_reference``). All give identical outputs (checked here, tested in
tests/detect/test_rational_kernel.py). Prints the median over interleaved rounds of the
process's CPU time per step (``time.process_time``: on a shared machine wall time mostly
measures waiting) and the ratios; the issue's target is 50 us per step on one core.

``--against TREE`` (an earlier checkout of the project, e.g. ``git worktree add``) compares code:
each round runs this script once on TREE's package and once on this one's (``PYTHONPATH``, one
process each, the order alternating). Each process times, after an untimed warm-up round, the
detector's step inside the loop (the scripted drive's ``run_loop``, each call timed), the same
steps replayed through a fresh detector and, with ``--episode``, the core replayed over the
episode's recorded inputs. It prints each case before -> after with the median and range over
rounds of after / before, and checks that both trees gave the same outputs bit for bit: every
value of every step's ``Detection`` (the trace columns) and the core's every output.

Measured with ``--against`` the session's starting commit d821a07, 4 rounds of 20 s, with the
episode ``normal_oval_climb_00_20261216_75`` of the model report, at a load of 1-3 on 2 cores
(the core's whole step compiled, ``detect._rational_kernel``):

    case                                       before -> after     ratio (range)
    detector step in the loop (scripted drive) 150.1 ->  73.9 us   0.48 (0.31-0.52)
    detector step replayed (scripted drive)    135.7 ->  56.8 us   0.38 (0.35-0.44)
    core step replayed (episode)                57.6 ->  13.0 us   0.25 (0.18-0.28)

Outputs identical in both trees. At a load of 6 (5 rounds, without the episode): 0.74
(0.44-0.80) in the loop, 0.39 (0.35-0.46) replayed. The Python core's parts on that episode
(``--episode``, 3 rounds, load 5): lateral driver 30 us, rational decision 47 us, copy step 65
of its 70 us; the compiled core 17.6 us there.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import math
import statistics
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def record(
    seconds: float, seed: int = 0, in_loop: list | None = None
) -> list[tuple[object, object]]:
    """The (reading, snapshot) pairs the model-based detector gets over one scripted drive;
    ``in_loop`` (a list) gets the CPU seconds of each of the detector's steps in the loop."""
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
            if in_loop is None:
                return inner.step(reading, snapshot, context)
            t0 = time.process_time()
            d = inner.step(reading, snapshot, context)
            in_loop.append(time.process_time() - t0)
            return d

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


def replay(inputs, everything: bool = False, compiled: bool | None = None):
    """CPU seconds per step of a fresh detector over ``inputs``, and its outputs (with
    ``everything``, each step's warning, score and all its values); ``compiled``: the core's
    kernel or its Python reference (None: the default, also for a tree without the choice)."""
    from ua_sumo.detect.model_based import ModelBasedDetector, ModelBasedParams

    kw = {} if compiled is None else {"compiled": compiled}
    det = ModelBasedDetector(ModelBasedParams(), **kw)
    det.reset(np.random.default_rng(1))
    out = []
    t0 = time.process_time()
    for reading, snapshot in inputs:
        d = det.step(reading, snapshot, {})
        if everything:
            out.append((d.warning, d.score, *d.values.items()))
        else:
            out.append((d.warning, d.score, d.values["mbdet_dfx_m"], d.values["mbdet_q"]))
    return (time.process_time() - t0) / len(inputs), out


def digest(rows) -> str:
    """SHA-256 of the exact ``repr`` of every value (floats to the last bit, NaN included)."""
    h = hashlib.sha256()
    for row in rows:
        h.update(repr(row).encode())
    return h.hexdigest()


def core_replay(inputs, compiled: bool | None = None) -> tuple[float, list[tuple]]:
    """CPU seconds per step of a fresh ``ModelBasedCore`` over recorded ``StepInput``s."""
    from ua_sumo.detect.model_based import ModelBasedCore, ModelBasedParams

    core = ModelBasedCore(ModelBasedParams(), *(() if compiled is None else (compiled,)))
    t0 = time.process_time()
    out = [core.step(x) for x in inputs]
    return (time.process_time() - t0) / len(inputs), out


def _settle() -> None:
    """Collect, then freeze what lives (recorded inputs, earlier outputs) out of the garbage
    collector's scans: without it one of a few rounds took 2-3 times as long in either tree."""
    gc.collect()
    gc.freeze()


def one_process(seconds: float, episode: str, rounds: int) -> dict:
    """This tree's times (us per step, one per round after a warm-up) and output digests."""
    times: dict[str, list[float]] = {"detector step in the loop (scripted drive)": [],
                                     "detector step replayed (scripted drive)": []}  # fmt: skip
    digests = {}
    ep_inputs = episode_inputs(episode) if episode else None
    if ep_inputs is not None:
        times["core step replayed (episode)"] = []
    for r in range(rounds + 1):  # round 0: compiled kernels loaded, caches warm
        in_loop: list[float] = []
        _settle()
        inputs = record(seconds, in_loop=in_loop)
        _settle()
        dt, out = replay(inputs, everything=True)
        digests["detector outputs (scripted drive)"] = digest(out)
        if ep_inputs is not None:
            _settle()
            dt_core, out_core = core_replay(ep_inputs)
            digests["core outputs (episode)"] = digest(out_core)
        if r == 0:
            continue
        times["detector step in the loop (scripted drive)"].append(statistics.fmean(in_loop) * 1e6)
        times["detector step replayed (scripted drive)"].append(dt * 1e6)
        if ep_inputs is not None:
            times["core step replayed (episode)"].append(dt_core * 1e6)
    import ua_sumo

    return {"package": str(Path(ua_sumo.__file__).parent), "times": times, "digests": digests}


def against(tree: Path, seconds: float, episode: str, rounds: int) -> int:
    """Paired rounds against ``tree`` (``paired``: one process per tree and round, the order
    alternating)."""
    from paired import paired_runs, print_ratios

    args = ["--json", "--rounds", "1", "--seconds", str(seconds)]
    if episode:
        args += ["--episode", str(Path(episode).resolve())]
    runs = paired_runs(__file__, tree, rounds, lambda _: args)
    print(f"CPU time per step, median of {rounds} rounds, one process per tree and round, "
          "alternating; ratio = median over rounds of after / before (range)")  # fmt: skip
    print_ratios(runs, lambda run, name: run["times"][name][0], 44)
    same = True
    for name in runs["after"][0]["digests"]:
        values = {run["digests"][name] for run in runs["before"] + runs["after"]}
        print(f"  {name}: {'identical' if len(values) == 1 else 'DIFFERENT'} in both trees")
        same = same and len(values) == 1
    print("  target: 50 us per step on one core")
    return 0 if same else 1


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
    """The compiled core against the Python core on an episode, and the Python core's parts
    (each replaced by a stub replaying its returns; the difference is its cost)."""
    from ua_sumo.detect.model_based import ModelBasedCore, ModelBasedParams
    from ua_sumo.detect.rational import RationalCopy, RationalModel
    from ua_sumo.drivers.lane_change import LateralDriver

    inputs = episode_inputs(path)
    parts = (("lateral driver", LateralDriver, "step"), ("rational decision", RationalModel,
             "decide"), ("copy step", RationalCopy, "step"))  # fmt: skip

    def run(compiled=False) -> float:
        core = ModelBasedCore(ModelBasedParams(), compiled)
        t0 = time.process_time()
        for x in inputs:
            core.step(x)
        return (time.process_time() - t0) / len(inputs)

    logs = {}
    for label, cls, name in parts:  # the full run's returns, for the stubs
        with stubbed(cls, name, None) as log:
            run()
        logs[label] = log
    run(True)  # the kernel loaded
    times: dict[str, list[float]] = {"compiled": [], "full": [], **{p[0]: [] for p in parts}}
    for _ in range(rounds):
        times["compiled"].append(run(True))
        times["full"].append(run())
        for label, cls, name in parts:
            with stubbed(cls, name, logs[label]):
                times[label].append(run())
    full = statistics.median(times["full"]) * 1e6
    fast = statistics.median(times["compiled"]) * 1e6
    print(f"model-based core over {path}: {len(inputs)} steps, {rounds} interleaved rounds, "
          "CPU time per step (median):")  # fmt: skip
    print(f"  compiled core step          : {fast:8.1f} us  ({fast / full:.2f} of Python's)")
    print(f"  Python core step            : {full:8.1f} us")
    for label, *_ in parts:
        rest = statistics.median(times[label]) * 1e6
        print(f"  {label + ' (its cost)':28s}: {full - rest:8.1f} us  ({(full - rest) / full:.0%})")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--episode", default="", help="break the core down on a recorded episode")
    ap.add_argument("--against", type=Path, default=None,
                    help="an earlier checkout: before/after in paired rounds")  # fmt: skip
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rounds < 1 or not args.seconds > 0:
        raise SystemExit("--rounds must be >= 1 and --seconds > 0")
    if args.episode and not Path(args.episode).is_file():
        raise SystemExit(f"--episode {args.episode}: no such file")
    if args.json:
        print(json.dumps(one_process(args.seconds, args.episode, args.rounds)))
        return 0
    if args.against is not None:
        if not (args.against / "ua_sumo" / "detect" / "model_based.py").is_file():
            raise SystemExit(f"--against {args.against}: no ua_sumo package there")
        return against(args.against.resolve(), args.seconds, args.episode, args.rounds)
    if args.episode:
        return breakdown(args.episode, args.rounds)
    inputs = record(args.seconds)
    for compiled in (True, False):
        replay(inputs[:100], compiled=compiled)  # compile and warm up
    cases = {"compiled core": [], "Python core": [], "Python core, Python car step": []}
    outs = {}
    for _ in range(args.rounds):
        for label in cases:
            if label.endswith("car step"):
                with python_copy_step():
                    dt, outs[label] = replay(inputs, everything=True, compiled=False)
            else:
                dt, outs[label] = replay(inputs, everything=True, compiled=label[0] == "c")
            cases[label].append(dt)
        first = outs["compiled core"]
        if any(repr(o) != repr(first) for o in outs.values()):
            raise SystemExit("the compiled and the Python cores gave different outputs")
    print(f"model-based detector, {len(inputs)} steps, {args.rounds} interleaved rounds, "
          f"CPU time per step (median), identical outputs:")  # fmt: skip
    base = statistics.median(cases["Python core"])
    for label, dts in cases.items():
        t = statistics.median(dts)
        print(f"  {label:30s}: {t * 1e6:8.1f} us  ({t / base:.2f})")
    print("  target                        :     50.0 us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
