"""Cost per tick of the ego pipeline against bare SUMO, same traffic, same simulated time.

Per traffic size (``--densities``, vehicles per km per lane over both lanes of the road; 4, 8
and 24 on oval_climb are about 70, 140 and 400 vehicles) the cases are:

* bare SUMO: the same world (same seeds, same planned traffic) stepped with no ego;
* the same with about 1.5 MB of Python objects built and dropped between steps, SUMO's step
  timed alone: what our per-tick Python costs SUMO's own step through the caches;
* ego loop, point mass + IDM stand-ins: the cost of driving an ego through SUMO at all;
* ego loop, full vehicle + human driver;
* complete default episode: what ``python -m ua_sumo.experiment`` runs per episode (the
  default config's human driver, competitor answers, faults, sensors, detectors and
  mitigation as configured, the trace observer), Rerun off;
* the same with Rerun on: the vehicle boxes kept while it runs and the ``.rrd`` written after
  it (its cost per tick is the writing time over the ticks);
* complete with detectors and brake assist (``--detectors``, default ``model_based``): the
  default episode with those detectors on and brake assist in the mitigation slot.

Each case runs in its own fresh process (libsumo is one simulation per process) and the cases
are interleaved over rounds, so the ratios against bare SUMO compare runs made back to back;
medians over rounds. The complete cases also give microseconds per tick by loop phase, and
(not in the ratio, as bare SUMO's start is not timed either) what the episode spends outside
the loop: starting SUMO, building the components and the trace frames after the last tick.

    python benchmarks/bench_sumo.py [--duration 30] [--densities 4,8,24] [--rounds 3] [--clock cpu]

``--against TREE`` (an earlier checkout, e.g. a ``git worktree`` of the starting commit) runs
every chosen case with that tree's code and with this one's, each in a fresh process, the two
trees in alternating order round by round, and reports each tree's ratio to its own bare SUMO,
the paired after/before ratio of the pipeline's cost per tick, and the phases side by side.
With ``--no-phases`` the loop runs without its profile laps: under ``--clock cpu`` each of a
tick's 12 laps reads the thread's CPU time, a system call of 2-5 us here that bare SUMO does not
pay, so the ratio is then the pipeline's alone.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

CASES = {
    "bare SUMO (traffic only)": None,
    "bare SUMO + 1.5 MB Python between steps": "churn",
    "ego loop: point mass + IDM stand-ins": ("point_mass", "simple"),
    "ego loop: full vehicle + human driver": ("vehicle", "human"),
    "complete default episode, Rerun off": {"record": False},
    "complete default episode, Rerun on": {"record": True},
    "complete + detectors + brake assist": {"record": False, "detect": True},
}


def _config(road: str, duration_s: float, density: float, detectors: str, detect: bool):
    from ua_sumo.experiment import resolve_config

    sets = [
        f'episode.road="{road}"',
        f"episode.duration_s={duration_s}",
        f"traffic.density_veh_per_km_lane={density}",
        "episode.stop_on_collision=false",
    ]
    if detect:
        kinds = ", ".join(f'"{k}"' for k in detectors.split(",") if k)
        sets += [f"detector.kinds=[{kinds}]", 'mitigation.kind="brake_assist"']
    return resolve_config(None, sets)


def run_case(
    case, road_name: str, duration_s: float, density: float, detectors: str, clock: str = "wall"
) -> tuple[int, float, dict[str, float], int]:
    """(ticks, wall time of the ticks, seconds by phase, vehicles in the world). With
    ``clock="cpu"`` the times are this process's CPU time instead of wall time."""
    import numpy as np

    if clock == "cpu":
        # The loop and this function time with time.perf_counter: in this (fresh, spawned)
        # process let it read the thread's CPU time, which a busy machine inflates far less.
        time.perf_counter = time.thread_time

    from ua_sumo.experiment.executors import prepare
    from ua_sumo.experiment.plan import episode_for, seeds_of
    from ua_sumo.road import load_road, net_path
    from ua_sumo.sim.episode import Episode, make_driver, run_episode
    from ua_sumo.sim.sumo_world import SumoWorld
    from ua_sumo.vehicle import make_plant

    detect = isinstance(case, dict) and case.get("detect", False)
    config = _config(road_name, duration_s, density, detectors, detect)
    prepare(config)  # kernels and car model loaded outside the timed loop, as in a worker
    seeds = seeds_of(config, 0)
    params, _ = episode_for(config, 0)
    road = load_road(road_name)
    if isinstance(case, dict):
        t_episode = time.perf_counter()
        out = run_episode(
            params, config.traffic, config.sumo, seeds, faults=config.faults,
            sensors=config.sensors, record_vehicles=case["record"], road=road, profile=True,
            detectors=config.detector, mitigation=config.mitigation,
        )  # fmt: skip
        phases = dict(out.phase_s)
        # Not in the ratio (bare SUMO's start is not timed either): starting SUMO, building
        # the components, and the trace frames built after the last tick.
        phases["outside loop"] = time.perf_counter() - t_episode - out.wall_s
        if case["record"]:
            import tempfile
            from pathlib import Path

            from ua_sumo.viz import record_episode

            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                record_episode(Path(tmp) / "ep.rrd", road, out.trace, out.vehicles,
                               episode_name="bench")  # fmt: skip
                phases["rerun file"] = time.perf_counter() - t0
        return len(out.trace), out.wall_s + phases.get("rerun file", 0.0), phases, -1
    world = SumoWorld(
        road, net_path(road_name), config.traffic, seeds.sumo,
        np.random.default_rng(seeds.traffic), config.sumo,
    )  # fmt: skip
    with world:
        plan = world.start(ego_s_m=params.ego_start_s_m, duration_s=duration_s)
        n = round(duration_s / world.params.step_s)
        if case is None:
            t0 = time.perf_counter()
            for _ in range(n):
                world.step()
            return n, time.perf_counter() - t0, {}, len(plan)
        if case == "churn":
            # SUMO's own step, timed alone, with Python work between steps that touches about
            # as much memory as a tick of the pipeline (built and dropped): how much dearer the
            # step gets when our Python evicts SUMO's data from the caches.
            spent = 0.0
            for _ in range(n):
                junk = [[float(i), i * 0.5, str(i)] for i in range(8000)]
                del junk
                t0 = time.perf_counter()
                world.step()
                spent += time.perf_counter() - t0
            return n, spent, {}, len(plan)
        plant, driver = case
        episode = Episode(
            world, make_plant(plant), make_driver(driver, np.random.default_rng(seeds.driver))
        )
        trace = episode.run(params)
        return len(trace.trace), trace.wall_s, {}, len(plan)


_ONE_CASE = """
import json, sys
sys.path.insert(0, sys.argv[1])
import bench_sumo
case = bench_sumo.CASES[sys.argv[2]]
if sys.argv[8] == "0":
    # No profile laps: under --clock cpu each lap reads the thread's CPU time (a system call of
    # 2-5 us here, 12 a tick), a cost bare SUMO does not pay.
    import ua_sumo.sim.episode as episode
    plain = episode.run_episode
    episode.run_episode = lambda *a, **k: plain(*a, **{**k, "profile": False})
n, spent, phases, n_veh = bench_sumo.run_case(
    case, sys.argv[3], float(sys.argv[4]), float(sys.argv[5]), sys.argv[6], sys.argv[7]
)
print(json.dumps([n, spent, phases, n_veh]))
"""


def _run_in_tree(tree: Path, name: str, args: argparse.Namespace, density: float) -> tuple:
    """One case in a fresh process with ``tree``'s package and ``tree``'s copy of this script."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    argv = [sys.executable, "-c", _ONE_CASE, str(tree / "benchmarks"), name, args.road,
            str(args.duration), str(density), args.detectors, args.clock,
            "0" if args.no_phases else "1"]  # fmt: skip
    done = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: case {name!r} failed:\n{done.stderr[-2000:]}")
    return tuple(json.loads(done.stdout.strip().splitlines()[-1]))


def against(tree: Path, names: list[str], args: argparse.Namespace, density: float) -> None:
    """Paired rounds of this tree ("after") and ``tree`` ("before"), alternating their order."""
    here = Path(__file__).resolve().parents[1]
    bare = names[0]
    piped = [n for n in names if CASES[n] not in (None, "churn")]
    runs = {"before": [], "after": []}
    for r in range(args.rounds):
        order = (("before", tree), ("after", here))
        for label, root in order if r % 2 == 0 else order[::-1]:
            got = {n: _run_in_tree(root, n, args, density) for n in [bare, *piped]}
            runs[label].append(got)
            cells = ", ".join(
                f"{n.split(', ')[-1] if ', ' in n else n}: {got[n][1] / got[n][0] * 1e6:.0f} us "
                f"({got[n][1] / got[n][0] / (got[bare][1] / got[bare][0]):.2f}x)"
                for n in piped
            )
            print(f"round {r + 1} {label}: bare {got[bare][1] / got[bare][0] * 1e6:.0f} us; "
                  f"{cells}", flush=True)  # fmt: skip
    print(f"\nroad {args.road}, {args.duration:g} s, {density:g} veh/km/lane, {args.clock} time, "
          f"{args.rounds} rounds alternating; before = {tree}")  # fmt: skip

    def per_tick(got: dict, n: str) -> float:
        return got[n][1] / got[n][0]

    for n in piped:
        print(f"\n{n}")
        for label in ("before", "after"):
            ratios = [per_tick(g, n) / per_tick(g, bare) for g in runs[label]]
            ticks = [per_tick(g, n) * 1e6 for g in runs[label]]
            print(f"  {label:6s} vs its bare SUMO: median {statistics.median(ratios):.2f}x "
                  f"(rounds {', '.join(f'{x:.2f}' for x in ratios)}); "
                  f"{statistics.median(ticks):.0f} us per tick")  # fmt: skip
        paired = [per_tick(a, n) / per_tick(b, n)
                  for a, b in zip(runs["after"], runs["before"], strict=True)]  # fmt: skip
        print(f"  after / before, same round: median {statistics.median(paired):.2f} "
              f"({min(paired):.2f}-{max(paired):.2f})")  # fmt: skip
        keys = list(dict.fromkeys(k for g in runs["after"] + runs["before"] for k in g[n][2]))
        print(f"  {'phase, us per tick (median)':28s} {'before':>8s} {'after':>8s}")
        for k in keys:
            med = [statistics.median(g[n][2][k] / g[n][0] * 1e6 for g in runs[lab]
                                     if k in g[n][2]) if any(k in g[n][2] for g in runs[lab])
                   else float("nan") for lab in ("before", "after")]  # fmt: skip
            print(f"  {k:28s} {med[0]:8.1f} {med[1]:8.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds per case")
    ap.add_argument("--densities", default="4,8,24", help="vehicles per km per lane, listed")
    ap.add_argument("--road", default="oval_climb")
    ap.add_argument("--detectors", default="model_based",
                    help="detector kinds of the detector case, comma-separated")  # fmt: skip
    ap.add_argument("--cases", default="",
                    help="only the cases whose names contain this (and the bare ones)")  # fmt: skip
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time the ticks by wall clock or by the process's CPU time (a "
                         "machine shared with other jobs inflates CPU time far less)")  # fmt: skip
    ap.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="rounds of all cases, interleaved; medians are reported",
    )
    ap.add_argument("--no-phases", action="store_true",
                    help="with --against: run the loop without its profile laps (the ratio "
                         "carries no timing cost of its own; no phases)")  # fmt: skip
    ap.add_argument("--against", type=Path, default=None,
                    help="an earlier checkout: paired alternating rounds")  # fmt: skip
    args = ap.parse_args()
    densities = [float(d) for d in args.densities.split(",")]
    names = [n for n in CASES if CASES[n] in (None, "churn") or args.cases in n]
    if args.against is not None:
        tree = args.against.resolve()
        if not (tree / "benchmarks" / "bench_sumo.py").is_file():
            raise SystemExit(f"--against {tree}: no benchmarks/bench_sumo.py there")
        names = [n for n in names if CASES[n] != "churn"]
        for d in densities:
            against(tree, names, args, d)
        return
    # Interleaved rounds: the machine's speed drifts, so each round's ratios compare cases run
    # back to back, and the median over rounds damps the drift.
    per_step = {(d, name): [] for d in densities for name in names}
    phases = {(d, name): [] for d in densities for name in names}
    vehicles = {}
    for _ in range(args.rounds):
        for d in densities:
            for name in names:
                with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                    n, wall, phase_s, n_veh = pool.submit(
                        run_case,
                        CASES[name],
                        args.road,
                        args.duration,
                        d,
                        args.detectors,
                        args.clock,
                    ).result()
                per_step[d, name].append(wall / n)
                if n_veh >= 0:
                    vehicles[d] = n_veh
                if phase_s:
                    phases[d, name].append({k: v / n for k, v in phase_s.items()})
    print(
        f"\nroad {args.road}, {args.duration:g} s simulated, step 0.02 s, sublane model, "
        f"median of {args.rounds} interleaved rounds, {args.clock} time"
    )
    for d in densities:
        bare = per_step[d, names[0]]
        print(f"\n{d:g} veh/km/lane ({vehicles.get(d, '?')} vehicles)")
        print(f"{'case':40s} {'us/tick':>8s} {'steps/s':>8s} {'cost vs bare':>13s}")
        for name in names:
            times = per_step[d, name]
            per = statistics.median(times)
            ratio = statistics.median(t / b for t, b in zip(times, bare, strict=True))
            print(f"{name:40s} {per * 1e6:8.0f} {1 / per:8.0f} {ratio:12.2f}x")
        cased = [name for name in names if phases[d, name]]
        if cased:
            print("  microseconds per tick by loop phase (median):")
            keys = list(dict.fromkeys(k for name in cased for p in phases[d, name] for k in p))
            print(
                f"  {'phase':12s}" + "".join(f" {name.split(', ')[-1][:16]:>16s}" for name in cased)
            )
            for k in keys:
                cells = []
                for name in cased:
                    vals = [p[k] for p in phases[d, name] if k in p]
                    cells.append(f" {statistics.median(vals) * 1e6:16.1f}" if vals else " " * 17)
                print(f"  {k:12s}" + "".join(cells))


if __name__ == "__main__":
    main()
