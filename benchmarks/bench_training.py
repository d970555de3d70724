"""Training time of the sequential detector per protocol (issue 10, item 9), not a test.

    python benchmarks/bench_training.py [--simulator DIR] [--car-following DIR] [--epochs 400]
        [--protocols split,lodo,loro,style,cf]

Runs the first fold of each protocol exactly as its command does (``sim_protocol.run_folds``
with ``max_folds=1``; ``protocol.run_protocol`` with one repeat and no extras) and times, in the
process's CPU time and in wall time, the call to ``train_sequential`` inside it (the three
classifiers, the expected-acceleration network, the threshold choices) and the whole fold
(training, then scoring the test trials online with both threshold choices). Training runs on
one torch thread (``train_sequential`` sets it, for reproducible weights), so CPU time is what a
fold costs a core; a protocol's folds are independent, so its total is the fold count times that.
Loading the data set and building its points is timed apart (once per command).

The figures depend on the machine and its load: wall time counts waiting, CPU time does not.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

FOLDS = {"split": 5, "lodo": 20, "loro": 3, "style": 1, "cf": 30}
"""Folds of each protocol's command at its defaults (cf: 30 repeats of the 63/27 car split)."""


@dataclass
class Timed:
    cpu_s: float = 0.0
    wall_s: float = 0.0
    points: int = 0


def _clock() -> tuple[float, float]:
    return time.process_time(), time.perf_counter()


def _timing(module, record: Timed) -> Callable[[], None]:
    """Wrap ``module.train_sequential`` to add its time to ``record``; returns the undo."""
    real = module.train_sequential

    def timed(series, features, chain, tp):
        c0, w0 = _clock()
        out = real(series, features, chain, tp)
        c1, w1 = _clock()
        record.cpu_s += c1 - c0
        record.wall_s += w1 - w0
        record.points += sum(len(s) for s in series)
        return out

    module.train_sequential = timed
    return lambda: setattr(module, "train_sequential", real)


def sim_fold(data: Path, kind: str, epochs: int) -> tuple[Timed, Timed, float]:
    from ua_sumo.detect import sim_protocol

    setup = sim_protocol.Setup(data, epochs=epochs)
    c0 = time.process_time()
    sim_protocol._load(setup)
    load_cpu = time.process_time() - c0
    train, fold = Timed(), Timed()
    undo = _timing(sim_protocol, train)
    try:
        c0, w0 = _clock()
        sim_protocol.run_folds(setup, kind, repeats=1, max_folds=1)
        c1, w1 = _clock()
    finally:
        undo()
    # run_folds loads the set again inside the fold's time: take that off.
    fold.cpu_s, fold.wall_s, fold.points = c1 - c0 - load_cpu, w1 - w0, train.points
    return train, fold, load_cpu


def cf_fold(data: Path, epochs: int) -> tuple[Timed, Timed]:
    from ua_sumo.detect import protocol

    train, fold = Timed(), Timed()
    undo = _timing(protocol, train)
    try:
        c0, w0 = _clock()
        protocol.run_protocol(data, 1, 63, 0, epochs, extras=False)
        c1, w1 = _clock()
    finally:
        undo()
    fold.cpu_s, fold.wall_s, fold.points = c1 - c0, w1 - w0, train.points
    return train, fold


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--simulator", type=Path, default=Path("outputs/datasets/simulator"))
    ap.add_argument(
        "--car-following", type=Path, default=Path("outputs/datasets/car_following_independent")
    )
    ap.add_argument("--epochs", type=int, default=400)
    ap.add_argument("--protocols", default="split,lodo,loro,style,cf")
    args = ap.parse_args()
    kinds = [k.strip() for k in args.protocols.split(",") if k.strip()]
    unknown = sorted(set(kinds) - set(FOLDS))
    if unknown:
        raise SystemExit(f"unknown protocol(s) {unknown}; known: {sorted(FOLDS)}")
    for kind, folder in (("sim", args.simulator), ("cf", args.car_following)):
        wanted = ("cf" in kinds) if kind == "cf" else any(k != "cf" for k in kinds)
        if wanted and not folder.is_dir():
            raise SystemExit(f"data set folder {folder} not found (make it with ua_sumo.datasets)")

    print(f"{'protocol':<8} {'folds':>5} {'train points':>12} {'train cpu s':>11} "
          f"{'train wall s':>12} {'fold cpu s':>10} {'protocol cpu min':>16}")  # fmt: skip
    for kind in kinds:
        if kind == "cf":
            train, fold = cf_fold(args.car_following, args.epochs)
            load = ""
        else:
            train, fold, load_cpu = sim_fold(args.simulator, kind, args.epochs)
            load = f"   (loading the set: {load_cpu:.1f} s cpu)"
        total_min = FOLDS[kind] * fold.cpu_s / 60.0
        print(f"{kind:<8} {FOLDS[kind]:>5} {train.points:>12} {train.cpu_s:>11.1f} "
              f"{train.wall_s:>12.1f} {fold.cpu_s:>10.1f} {total_min:>16.1f}{load}",
              flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
