"""Cost of the lane-change game's calls per 50 Hz step, on seeded lane-change situations.

Run: ``python benchmarks/bench_competitor.py [--situations N] [--rounds R] [--seed S]``.
Prints microseconds per call (CPU time of this thread, the least over interleaved rounds: a
shared machine's load inflates wall time) of what one tick costs while a lane change is under
way:

* the SUMO competitor's answer (``CompetitorPolicy.accel``: eq. 3.28 from the cars, one call
  into the compiled kernel), once per tick per encounter;
* the ego's game (``build_matrices`` + ``solve_game``, eq. 3.27-3.28), once per tick while the
  ego negotiates, the solve alone (``solve_game`` on matrices built once), and its prediction
  of C's answer from the same matrices;
* C's payoff terms for the estimate of eq. 3.29 (twice per tick);

and the time ``ua_sumo.kernels.warm_all`` takes to load every kernel (compiled on the first
run of a fresh checkout, loaded from numba's disk cache afterwards).

``--against TREE`` (an earlier checkout, e.g. ``git worktree add``) compares code: paired rounds
(``paired``: one process per tree and round, the order alternating), each call's time before ->
after with the median and range over rounds of after / before, and whether both trees gave
the same solutions, answers and payoff terms bit for bit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ua_sumo.drivers.game import (
    CarState,
    GameParams,
    GameSituation,
    build_matrices,
    competitor_answer,
    competitor_payoff_terms,
    solve_game,
)
from ua_sumo.drivers.lane_change import CompetitorPolicy


def situations(n: int, rng: np.random.Generator) -> list[tuple[GameSituation, float]]:
    """Lane changes as SUMO traffic presents them: the ego between B ahead in its lane and C
    behind in the target lane (A ahead of C), speeds from a queue to a free road, and the
    lateral distance still to go; with the competitor's aggressiveness q."""
    out = []
    for _ in range(n):
        v = rng.uniform(2.0, 33.0)
        ego = CarState(0.0, v, rng.uniform(-1.5, 1.0), 4.8)
        comp = CarState(-rng.uniform(5.0, 60.0), max(v + rng.normal(0.0, 3.0), 0.0),
                        rng.uniform(-1.5, 1.0), rng.uniform(4.0, 12.0))  # fmt: skip
        a_car = CarState(rng.uniform(8.0, 150.0), max(v + rng.normal(1.0, 3.0), 0.0))
        b_car = CarState(rng.uniform(8.0, 80.0), max(v - rng.uniform(0.0, 6.0), 0.0))
        t_cl = rng.uniform(0.5, 4.0)
        out.append((GameSituation(ego, comp, a_car, b_car, t_cl), float(rng.normal())))
    return out


def _per_call_us(fn: Callable[[], int], rounds: list[float]) -> None:
    t0 = time.thread_time()
    calls = fn()
    rounds.append((time.thread_time() - t0) / calls * 1e6)


def against(tree: Path, n: int, seed: int, rounds: int) -> int:
    """Paired rounds against ``tree``; 0 when both trees' outputs are identical."""
    from paired import paired_runs, print_ratios

    args = ["--json", "--situations", str(n), "--seed", str(seed), "--rounds", "3"]
    runs = paired_runs(__file__, tree, rounds, lambda _: args)
    print(f"CPU time per call, least of 3 passes over {n} situations a process, median of "
          f"{rounds} rounds (one process per tree and round, alternating); ratio = median over "
          "rounds of after / before (range)")  # fmt: skip
    print_ratios(runs, lambda run, name: run["times"][name], 45)
    same = len({run["digest"] for run in runs["before"] + runs["after"]}) == 1
    print(f"  solutions, answers and terms: {'identical' if same else 'DIFFERENT'}")
    return 0 if same else 1


def digest(sits: list, p) -> str:
    """A hash of every output the benchmark's calls give (bit for bit)."""
    h = hashlib.sha256()
    for s, q in sits:
        m = build_matrices(s, p)
        sol = solve_game(m, 0.0, q, p, prefer_change=True)
        c = s.competitor
        pol = CompetitorPolicy(q, p)
        h.update(repr((sol, competitor_answer(m, s.ego.accel_mps2, True, q, p, 0.0),
                       competitor_payoff_terms(m, s.ego.accel_mps2, True, 0.3, p),
                       pol.accel(c, s.ego, True, 1.8, 3.6, s.target_leader, s.origin_leader),
                       )).encode())  # fmt: skip
    return h.hexdigest()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--situations", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seed", type=int, default=13)
    parser.add_argument(
        "--against", type=Path, default=None, help="an earlier checkout: paired rounds, CPU time"
    )
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.against is not None:
        if not (args.against / "ua_sumo" / "drivers" / "game.py").is_file():
            raise SystemExit(f"--against {args.against}: no ua_sumo package there")
        return against(args.against.resolve(), args.situations, args.seed, args.rounds)

    from ua_sumo.kernels import warm_all

    t0 = time.perf_counter()
    warm_all()
    warm_s = time.perf_counter() - t0
    p = GameParams()
    sits = situations(args.situations, np.random.default_rng(args.seed))
    to_go_m, lane_m = 1.8, 3.6
    policies = [(CompetitorPolicy(q, p), sit) for sit, q in sits]
    matrices = [build_matrices(sit, p) for sit, _ in sits]

    def competitor() -> int:
        for pol, s in policies:
            c = s.competitor
            assert c is not None
            pol.accel(c, s.ego, True, to_go_m, lane_m, s.target_leader, s.origin_leader)
        return len(policies)

    def ego_game() -> int:
        for s, q in sits:
            solve_game(build_matrices(s, p), 0.0, q, p, prefer_change=True)
        return len(sits)

    def solve_only() -> int:
        for m, (_, q) in zip(matrices, sits, strict=True):
            solve_game(m, 0.0, q, p, prefer_change=True)
        return len(sits)

    def prediction() -> int:
        for m, (s, q) in zip(matrices, sits, strict=True):
            competitor_answer(m, s.ego.accel_mps2, True, q, p, 0.0)
        return len(sits)

    def terms() -> int:
        for m, (s, _) in zip(matrices, sits, strict=True):
            competitor_payoff_terms(m, s.ego.accel_mps2, True, 0.3, p)
        return len(sits)

    cases = {
        "competitor answer (CompetitorPolicy.accel)": competitor,
        "ego game (build_matrices + solve_game)": ego_game,
        "solve alone (solve_game on matrices)": solve_only,
        "ego's prediction of C (from matrices)": prediction,
        "payoff terms for eq. 3.29": terms,
    }
    per_call: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, fn in cases.items():
            _per_call_us(fn, per_call[name])
    if args.json:  # one process's figures, for ``against``
        import ua_sumo

        times = {name: min(r) for name, r in per_call.items()}
        print(json.dumps({"package": str(Path(ua_sumo.__file__).parent), "times": times,
                          "digest": digest(sits, p)}))  # fmt: skip
        return 0
    print(f"warm_all: {warm_s:.2f} s (wall)")
    for name, rounds in per_call.items():
        print(f"{name:45s} {min(rounds):8.1f} us/call (median {np.median(rounds):.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
