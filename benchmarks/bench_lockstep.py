"""The pipeline's cost against bare SUMO with the machine's noise paired out: cases in lockstep.

These shared machines slow a CPU down by about 2x for spells of a fraction of a second to many
seconds (another tenant on the same physical core), per CPU and at random. Cases run one after
the other in fresh processes (``bench_sumo.py``) each meet their own spells, so their ratio
spreads by as much as the spells do (1.9-2.6x for the same code). Here every case runs at once
in its own process, all pinned to one CPU, and they take turns: each runs ``--slice`` ticks
while the others wait, round after round, the order rotating. Turn j of every case covers the
same simulated interval (same seeds, same traffic) and runs within a few hundred milliseconds
of the others' turn j, so a spell falls on all of them alike; the ratio of each turn to bare
SUMO's turn j (median over turns, with its quartiles) is the cost of the code alone.

Cases (``--cases``, each one of ``bench_sumo.CASES`` run by that tree's ``bench_sumo.run_case``, so
with ``--against`` the earlier tree runs its own code the same way), beside bare SUMO: ``pm``, an
ego of point mass and IDM stand-ins (the loop's own floor: snapshot, pose written, contacts,
trace); ``human``, the full vehicle and the human driver; ``complete``, the default episode with
Rerun off (what ``python -m ua_sumo.experiment`` runs per episode: the default config's human
driver, competitor, faults, sensors, detector, mitigation and trace observer); ``rerun``, the same
with Rerun on (the vehicle boxes kept every tick; writing the ``.rrd`` after the last tick is not
in a turn: ``bench_sumo.py`` times it); ``detectors``, the complete episode with the
``--detectors`` kinds and brake assist. The loops run without their
profile laps. A turn's time is its process's CPU time (``time.process_time``):
while one case runs the others block on a pipe and spend none.

    python benchmarks/bench_lockstep.py [--duration 60] [--densities 4,8,24] [--slice 25]
        [--cases pm,human,complete,rerun,detectors] [--detectors model_based] [--against TREE]
        [--split] [--cpu N]

``--against TREE`` adds TREE's run of every case to the same lockstep, so the after / before
ratio of every turn is paired too. ``--split`` also times ``SumoWorld.step`` alone.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BARE = "bare SUMO (traffic only)"
CASES = {
    "pm": "ego loop: point mass + IDM stand-ins",
    "human": "ego loop: full vehicle + human driver",
    "complete": "complete default episode, Rerun off",
    "rerun": "complete default episode, Rerun on",
    "detectors": "complete + detectors + brake assist",
}
"""``--cases`` keys and the ``bench_sumo.CASES`` each runs."""

# One case in its own process: pinned to the CPU given, it waits for its turn at every
# ``slice``-th world step (bare SUMO and the episode both step through SumoWorld.step) and
# reports the CPU time of the turn just run. Setup (SUMO's start, the kernels) runs before the
# first turn; the trace frames built after the last full turn are not timed.
_CHILD = """
import os, sys, time
bench_dir, name, road, duration, density, detectors, cpu, n_slice, rfd, wfd, split = sys.argv[1:12]
os.sched_setaffinity(0, {int(cpu)})
sys.path.insert(0, bench_dir)
import bench_sumo
import ua_sumo.sim.episode as episode
from ua_sumo.sim.sumo_world import SumoWorld
plain = episode.run_episode
episode.run_episode = lambda *a, **k: plain(*a, **{**k, "profile": False})
go, out = os.fdopen(int(rfd), "r"), os.fdopen(int(wfd), "w")
n_slice, step, turn = int(n_slice), SumoWorld.step, {"n": 0, "t": None, "world": 0.0}
clock = time.process_time
def stepped(self):
    if turn["t"] is None:
        go.readline()
        turn["t"] = clock()
    if split == "1":
        t0 = clock()
        step(self)
        turn["world"] += clock() - t0
    else:
        step(self)
    turn["n"] += 1
    if turn["n"] % n_slice == 0:
        out.write(f"{clock() - turn['t']!r} {turn['world']!r}\\n")
        out.flush()
        go.readline()
        turn["t"], turn["world"] = clock(), 0.0
SumoWorld.step = stepped
bench_sumo.run_case(bench_sumo.CASES[name], road, float(duration), float(density), detectors)
out.write("end\\n")
out.flush()
"""


class Case:
    """One case's process and the CPU time of each of its turns [s]."""

    def __init__(self, label: str, tree: Path, name: str, args: argparse.Namespace, density):
        self.label, self.turns, self.world, self.done = label, [], [], False
        go_r, go_w = os.pipe()
        out_r, out_w = os.pipe()
        argv = [sys.executable, "-c", _CHILD, str(tree / "benchmarks"), name, args.road,
                str(args.duration), str(density), args.detectors, str(args.cpu),
                str(args.slice), str(go_r), str(out_w), "1" if args.split else "0"]  # fmt: skip
        # Its stderr goes to a file: SUMO's warnings could fill a pipe and stall the turns.
        self.err = tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(
            argv, cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)}, pass_fds=(go_r, out_w),
            stdout=subprocess.DEVNULL, stderr=self.err, text=True,
        )  # fmt: skip
        os.close(go_r)
        os.close(out_w)
        self.go, self.out = os.fdopen(go_w, "w"), os.fdopen(out_r, "r")

    def turn(self) -> None:
        """Let it run one turn; keep its time, or note that it has finished."""
        self.go.write("go\n")
        self.go.flush()
        line = self.out.readline().strip()
        if line in ("end", ""):
            self.done = True
            if self.proc.wait() != 0:
                self.err.seek(0)
                raise SystemExit(f"{self.label} failed:\n{self.err.read()[-3000:]}")
        else:
            total, world = line.split()
            self.turns.append(float(total))
            self.world.append(float(world))


def paired(a: list[float], b: list[float]) -> tuple[float, float, float]:
    """Quartiles (q1, median, q3) of the turn-by-turn ratios a[j] / b[j]."""
    q = statistics.quantiles([x / y for x, y in zip(a, b, strict=True)], n=4, method="inclusive")
    return q[0], q[1], q[2]


def lockstep(cases: list[Case]) -> None:
    """Turns until every case has finished, the order rotating by one each round."""
    r = 0
    while not all(c.done for c in cases):
        k = r % len(cases)
        for c in cases[k:] + cases[:k]:
            if not c.done:
                c.turn()
        r += 1


def report(cases: list[Case], args: argparse.Namespace, density: float) -> None:
    by = {c.label: c for c in cases}
    bare = by["bare"]
    n = min(len(c.turns) for c in cases)
    per_tick = 1e6 / args.slice
    print(f"\n{density:g} veh/km/lane: {n} turns of {args.slice} ticks each, CPU {args.cpu}")
    print(f"  {'case':34s} {'us/tick (median turn)':>22s} {'/ bare, per turn: q1 median q3':>32s}")
    for c in cases:
        ticks = statistics.median(c.turns[:n]) * per_tick
        if c is bare:
            print(f"  {c.label:34s} {ticks:22.0f}")
            continue
        q1, med, q3 = paired(c.turns[:n], bare.turns[:n])
        total = sum(c.turns[:n]) / sum(bare.turns[:n])
        print(f"  {c.label:34s} {ticks:22.0f} {q1:10.2f} {med:6.2f} {q3:6.2f}"
              f"   (sum of turns {total:.2f})")  # fmt: skip
    for name in CASES:
        if f"{name} before" in by:
            after, before = by[f"{name} after"].turns[:n], by[f"{name} before"].turns[:n]
            q1, med, q3 = paired(after, before)
            print(f"  {name}: after / before, per turn: median {med:.3f} (q1 {q1:.3f}, "
                  f"q3 {q3:.3f}); sum of turns {sum(after) / sum(before):.3f}")  # fmt: skip
    if args.split:
        # SumoWorld.step timed alone in every case: SUMO's step (and the traffic's speed drift)
        # inside the pipeline against bare SUMO's, and everything else per tick.
        print(f"  {'SumoWorld.step / bare, per turn':34s} {'q1 median q3':>22s} "
              f"{'rest of the tick, us':>22s}")  # fmt: skip
        for c in cases:
            if c is bare:
                continue
            q1, med, q3 = paired(c.world[:n], bare.world[:n])
            rest = (
                statistics.median(t - w for t, w in zip(c.turns[:n], c.world[:n], strict=True))
                * per_tick
            )
            print(f"  {c.label:34s} {q1:10.2f} {med:5.2f} {q3:5.2f} {rest:22.0f}")
    spread = sorted(t * per_tick for t in bare.turns[:n])
    print(f"  bare SUMO's turns ranged {spread[0]:.0f}-{spread[-1]:.0f} us/tick (the spells)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per case")
    ap.add_argument("--densities", default="4,8,24", help="vehicles per km per lane, listed")
    ap.add_argument("--road", default="oval_climb")
    ap.add_argument("--slice", type=int, default=25, help="ticks per turn")
    ap.add_argument(
        "--cases",
        default="complete",
        help=f"comma-separated, of {', '.join(CASES)} (bare SUMO always runs)",
    )
    ap.add_argument("--detectors", default="model_based",
                    help="detector kinds of the detectors case, comma-separated")  # fmt: skip
    ap.add_argument("--against", type=Path, default=None,
                    help="an earlier checkout whose episodes join the lockstep")  # fmt: skip
    ap.add_argument("--split", action="store_true",
                    help="also time SumoWorld.step alone in every case (two clock reads a "
                         "tick, in the ratios too)")  # fmt: skip
    ap.add_argument("--cpu", type=int, default=max(os.sched_getaffinity(0)),
                    help="the CPU every case is pinned to")  # fmt: skip
    args = ap.parse_args()
    keys = [k for k in args.cases.split(",") if k]
    unknown = [k for k in keys if k not in CASES]
    if unknown or not keys:
        raise SystemExit(f"--cases {args.cases!r}: choose from {', '.join(CASES)}")
    if args.slice < 1:
        raise SystemExit(f"--slice must be at least 1 tick, got {args.slice}")
    if args.cpu not in os.sched_getaffinity(0):
        raise SystemExit(f"--cpu {args.cpu}: not one of this process's CPUs")
    here = Path(__file__).resolve().parents[1]
    trees = [("after", here)]
    if args.against is not None:
        tree = args.against.resolve()
        if not (tree / "benchmarks" / "bench_sumo.py").is_file():
            raise SystemExit(f"--against {tree}: no benchmarks/bench_sumo.py there")
        trees.insert(0, ("before", tree))
    for d in (float(x) for x in args.densities.split(",")):
        cases = [Case("bare", here, BARE, args, d)]
        for key in keys:
            for side, tree in trees:
                suffix = f" {side}" if len(trees) > 1 else ""
                cases.append(Case(f"{key}{suffix}", tree, CASES[key], args, d))
        lockstep(cases)
        report(cases, args, d)
    print(f"\nroad {args.road}, {args.duration:g} s simulated per case, step 0.02 s; detectors "
          f"case: {args.detectors} and brake assist")  # fmt: skip


if __name__ == "__main__":
    main()
