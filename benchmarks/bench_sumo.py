"""Steps per second of bare SUMO against the ego loop, same traffic, same simulated time.

Each case runs in its own fresh process (libsumo is one simulation per process), one after the
other, so the machine load is as alike as it gets; the figures that matter are the ratios
against bare SUMO in the same run, not the absolute rates.

    python benchmarks/bench_sumo.py [--duration 60] [--density 8] [--road oval_climb]
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

CASES = {
    "bare SUMO (traffic only)": None,
    "ego loop: point mass + IDM stand-ins": ("point_mass", "simple"),
    "ego loop: full vehicle + IDM driver": ("vehicle", "simple"),
    "ego loop: full vehicle + human driver": ("vehicle", "human"),
    "complete default episode (run_episode)": "complete",
}
"""``complete``: what ``python -m ua_sumo.experiment`` runs per episode (human driver, competitor
answers, default faults, sensors, the trace observer), with per-phase times of the loop."""


def run_case(
    case: tuple[str, str] | str | None, road_name: str, duration_s: float, density: float, seed: int
) -> tuple[int, float, dict[str, float]]:
    import numpy as np

    from ua_sumo.kernels import warm_all
    from ua_sumo.road import load_road, net_path
    from ua_sumo.sim.episode import (
        Episode,
        EpisodeParams,
        EpisodeSeeds,
        make_driver,
        run_episode,
    )
    from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
    from ua_sumo.sim.traffic import TrafficParams
    from ua_sumo.vehicle import make_plant

    warm_all()  # load the numba kernels outside the timed loop, as a pool worker has
    road = load_road(road_name)
    traffic = TrafficParams(density_veh_per_km_lane=density)
    params = EpisodeParams(road=road_name, duration_s=duration_s, stop_on_collision=False)
    if case == "complete":
        seeds = EpisodeSeeds.of_episode(seed, 0)
        out = run_episode(params, traffic, SumoParams(), seeds, road=road, profile=True)
        return len(out.trace), out.wall_s, out.phase_s
    world = SumoWorld(
        road, net_path(road_name), traffic, seed, np.random.default_rng(seed), SumoParams()
    )
    with world:
        world.start(ego_s_m=params.ego_start_s_m, duration_s=duration_s)
        n = round(duration_s / world.params.step_s)
        if case is None:
            t0 = time.perf_counter()
            for _ in range(n):
                world.step()
            return n, time.perf_counter() - t0, {}
        plant, driver = case
        episode = Episode(
            world, make_plant(plant), make_driver(driver, np.random.default_rng(seed))
        )
        trace = episode.run(params)
        return len(trace.trace), trace.wall_s, {}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per case")
    ap.add_argument("--density", type=float, default=8.0, help="vehicles per km per lane")
    ap.add_argument("--road", default="oval_climb")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="rounds of all cases, interleaved; medians are reported",
    )
    args = ap.parse_args()
    # Interleaved rounds: the machine's speed drifts, so each round's ratios compare cases run
    # back to back, and the median over rounds damps the drift.
    per_step: dict[str, list[float]] = {name: [] for name in CASES}
    phases: list[dict[str, float]] = []
    for _ in range(args.rounds):
        for name, case in CASES.items():
            with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                n, wall, phase_s = pool.submit(
                    run_case, case, args.road, args.duration, args.density, args.seed
                ).result()
            per_step[name].append(wall / n)
            if phase_s:
                phases.append({k: v / n for k, v in phase_s.items()})
    bare = per_step[next(iter(CASES))]
    print(
        f"\nroad {args.road}, {args.density:g} veh/km/lane, {args.duration:g} s simulated, "
        f"step 0.02 s, sublane model, median of {args.rounds} interleaved rounds"
    )
    print(f"{'case':42s} {'steps/s':>9s} {'x real time':>11s} {'cost vs bare':>13s}")
    for name, times in per_step.items():
        per = statistics.median(times)
        ratio = statistics.median(t / b for t, b in zip(times, bare, strict=True))
        print(f"{name:42s} {1 / per:9.0f} {0.02 / per:11.1f} {ratio:12.2f}x")
    if phases:
        print("\ncomplete default episode, microseconds per tick by loop phase (median):")
        for phase in phases[0]:
            us = statistics.median(p[phase] for p in phases) * 1e6
            print(f"  {phase:12s} {us:8.1f}")


if __name__ == "__main__":
    main()
