"""Cost per tick of bare SUMO traffic at high density, and what the SUMO settings change.

Bare SUMO (no ego) on the longest circuit at 40 and 100 vehicles per km per lane, started from
the equilibrium plan of ``ua_sumo.sim.traffic``, each case in its own fresh process (libsumo is
one simulation per process), cases interleaved over rounds; medians are printed. A tick is one
SUMO step of the episode loop (0.02 s by default); the background drivers decide every 0.2 s.

    python benchmarks/bench_density.py [--road twisty_rolling] [--densities 40 100]
        [--duration 10] [--rounds 1]

Measured on the project's 2-core machine (3 rounds, another SUMO run beside it, so read the
ratios): at 40 veh/km/lane (861 vehicles) 32 ms per tick with the default settings, 28 with
plain Krauss, 20 without sublanes; at 100 veh/km/lane (2,152 vehicles) 92, 70 and 52 ms. Bare
SUMO at 8 veh/km/lane costs about 0.25 ms per tick: the cost per vehicle grows with density.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

SETTINGS = {
    "default (sublane 1.8 m, KraussPS)": (1.8, "KraussPS"),
    "sublane 1.8 m, Krauss": (1.8, "Krauss"),
    "no sublane, KraussPS": (-1.0, "KraussPS"),
}
"""Lateral resolution [m] (-1: sublane model off) and background car-following model."""


def run_case(
    road_name: str,
    density: float,
    lateral_m: float,
    model: str,
    duration_s: float,
    warmup_s: float,
    seed: int,
) -> tuple[int, int, float]:
    """(vehicles, ticks, wall seconds) of ``duration_s`` of bare SUMO after ``warmup_s``."""
    import numpy as np

    from ua_sumo.road import load_road, net_path
    from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
    from ua_sumo.sim.traffic import TrafficParams

    road = load_road(road_name)
    traffic = TrafficParams(density_veh_per_km_lane=density, car_follow_model=model)
    sumo = SumoParams(lateral_resolution_m=lateral_m)
    world = SumoWorld(road, net_path(road_name), traffic, seed, np.random.default_rng(seed), sumo)
    with world:
        plan = world.start(ego_s_m=100.0, duration_s=warmup_s + duration_s + 5.0)
        for _ in range(round(warmup_s / sumo.step_s)):
            world.step()
        n = round(duration_s / sumo.step_s)
        t0 = time.perf_counter()
        for _ in range(n):
            world.step()
        return len(plan), n, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--road", default="twisty_rolling")
    ap.add_argument("--densities", type=float, nargs="+", default=[40.0, 100.0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds timed")
    ap.add_argument("--warmup", type=float, default=2.0, help="simulated seconds untimed")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--settings",
        nargs="+",
        choices=range(len(SETTINGS)),
        type=int,
        default=None,
        help="indices of the settings to run (default: all)",
    )
    args = ap.parse_args()
    names = list(SETTINGS)
    chosen = [names[i] for i in args.settings] if args.settings else names
    ms: dict[tuple[float, str], list[float]] = {}
    count: dict[float, int] = {}
    for _ in range(args.rounds):
        for density in args.densities:
            for name in chosen:
                lateral, model = SETTINGS[name]
                with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                    n_veh, n, wall = pool.submit(
                        run_case,
                        args.road,
                        density,
                        lateral,
                        model,
                        args.duration,
                        args.warmup,
                        args.seed,
                    ).result()
                count[density] = n_veh
                ms.setdefault((density, name), []).append(1e3 * wall / n)
    print(
        f"bare SUMO on {args.road}, {args.duration:.0f} s simulated per case after "
        f"{args.warmup:.0f} s, step 0.02 s, median of {args.rounds} round(s)"
    )
    print("| density [veh/km/lane] | vehicles | settings | ms per tick | x real time |")
    print("|---|---|---|---|---|")
    for density in args.densities:
        for name in chosen:
            m = statistics.median(ms[(density, name)])
            print(f"| {density:.0f} | {count[density]} | {name} | {m:.2f} | {20.0 / m:.2f} |")


if __name__ == "__main__":
    main()
