"""Per-episode overhead of each executor and the parallel efficiency on this machine.

The same short SUMO episodes (default config) run through the serial executor, the local pool
with 1 and 2 workers, and a local Ray instance with 1 and 2 actors. Overhead per episode is the
executor's wall time less the episodes' own compute (each result's ``wall_s``), over the
number of episodes; parallel efficiency is the episodes per second with 2 workers over twice
those with 1. Cases are interleaved over rounds and medians reported (the machine is shared).

    python benchmarks/bench_executors.py [--episodes 8] [--duration 10] [--rounds 2]
"""

from __future__ import annotations

import argparse
import statistics
import time

from ua_sumo.experiment import resolve_config
from ua_sumo.experiment.executors import (
    PoolExecutor,
    RayExecutor,
    SerialExecutor,
    warm_kernels,
)
from ua_sumo.experiment.worker import EpisodeFiles


def run(executor, config, n: int) -> tuple[float, float]:
    """(wall time, summed episode compute) of ``n`` episodes."""
    t0 = time.perf_counter()
    compute = 0.0
    for result in executor.run(config, range(n)):
        if not isinstance(result, EpisodeFiles):
            raise RuntimeError(f"episode {result.index} failed: {result.cause}")
        compute += result.wall_s
    wall = time.perf_counter() - t0
    executor.close()
    return wall, compute


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per episode")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args()
    config = resolve_config(
        None, [f"experiment.episodes={args.episodes}", f"episode.duration_s={args.duration}",
               "experiment.record=[]"]
    )  # fmt: skip
    warm_kernels()
    cases = {
        "serial": lambda: SerialExecutor(),
        "pool x1": lambda: PoolExecutor(1),
        "pool x2": lambda: PoolExecutor(2),
    }
    if not args.no_ray:
        cases["ray x1"] = lambda: RayExecutor("local", 1)
        cases["ray x2"] = lambda: RayExecutor("local", 2)
    walls: dict[str, list[float]] = {k: [] for k in cases}
    overheads: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.rounds):
        for name, make in cases.items():
            t0 = time.perf_counter()
            executor = make()
            start = time.perf_counter() - t0
            wall, compute = run(executor, config, args.episodes)
            workers = executor.workers
            walls[name].append(wall + start)
            overheads[name].append((workers * (wall + start) - compute) / args.episodes)
    print(
        f"\n{args.episodes} default episodes of {args.duration:g} s, median of {args.rounds} "
        "interleaved rounds"
    )
    print(f"{'executor':10s} {'wall s':>8s} {'episodes/s':>11s} {'overhead s/episode':>19s}")
    for name in cases:
        w = statistics.median(walls[name])
        o = statistics.median(overheads[name])
        print(f"{name:10s} {w:8.1f} {args.episodes / w:11.3f} {o:19.2f}")
    for kind in ("pool", "ray"):
        if f"{kind} x1" in walls:
            eff = statistics.median(
                a / (2 * b) for a, b in zip(walls[f"{kind} x1"], walls[f"{kind} x2"], strict=True)
            )
            print(f"parallel efficiency {kind}: {eff:.2f} (2 workers against twice 1)")


if __name__ == "__main__":
    main()
