"""Cost per tick of bare SUMO traffic at high density, and what the SUMO settings change.

Bare SUMO (no ego) on the longest circuit at 40 and 100 vehicles per km per lane, started from
the equilibrium plan of ``ua_sumo.sim.traffic``, each case in its own fresh process (libsumo is
one simulation per process), cases interleaved over rounds; medians are printed. A tick is one
SUMO step of the episode loop (0.02 s by default); the background drivers decide every 0.2 s.

    python benchmarks/bench_density.py [--road twisty_rolling] [--densities 40 100]
        [--duration 10] [--rounds 1] [--settings 0] [--episode]

``--episode`` also times a whole episode in the same traffic (human driver on the full vehicle,
default sensors, no fault; the ego starts at its queue's speed), next to bare SUMO.

Measured on the project's 2-core machine (3 rounds, another SUMO run beside it, so read the
ratios): at 40 veh/km/lane (861 vehicles) 32 ms per tick with the default settings, 28 with
plain Krauss, 20 without sublanes; at 100 veh/km/lane (2,152 vehicles) 92, 70 and 52 ms. Bare
SUMO at 8 veh/km/lane costs about 0.25 ms per tick: the cost per vehicle grows with density.
With the drivers' imperfection held 1 s (``TrafficParams.imperfection_step_s``) and the
episode beside bare SUMO (``--duration 4 --warmup 1 --settings 0 --episode --rounds 2``, the
machine shared with a dozen other processes, so read the ratios): at 40 veh/km/lane bare SUMO
40 ms per tick, the episode 57 (1.4x); at 100 veh/km/lane 140 and 152 ms (1.1x). In dense
traffic SUMO's own step is most of an episode's cost.
On a quieter machine (load 1-3, same command with ``--rounds 3``): at 40 veh/km/lane bare
SUMO 6.2 ms per tick, the episode 7.4 (1.20x); at 100 veh/km/lane 17.6 and 21.6 ms (1.23x).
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


def run_episode_case(
    road_name: str, density: float, duration_s: float, seed: int
) -> tuple[int, int, float]:
    """(vehicles, ticks, wall seconds of the loop) of one episode in the same traffic: the human
    driver on the full vehicle, no fault, the default sensors and settings."""
    from ua_sumo.road import load_road
    from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds, run_episode
    from ua_sumo.sim.sumo_world import SumoParams
    from ua_sumo.sim.traffic import (
        CAR,
        TrafficParams,
        equilibrium_speed_mps,
        jam_density_veh_per_km_lane,
        jam_spacing_m,
    )

    traffic = TrafficParams(density_veh_per_km_lane=density, insert_speed_mps=15.0)
    # The ego starts at about its queue's speed (the plan's equilibrium for the spacing).
    gap = 1000.0 / density - jam_spacing_m(CAR)
    speed = min(15.0, equilibrium_speed_mps(gap, CAR, CAR.comfort_decel_mps2))
    params = EpisodeParams(road=road_name, duration_s=duration_s, ego_start_speed_mps=speed)
    result = run_episode(params, traffic, SumoParams(), EpisodeSeeds.of_episode(seed, 0))
    n = len(result.trace)
    length_km = load_road(road_name).length_m / 1000.0
    assert density < jam_density_veh_per_km_lane(traffic)
    return round(density * length_km * 2), n, result.wall_s


EPISODE = "episode: human driver, full vehicle, sensors (default settings)"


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
    ap.add_argument(
        "--episode",
        action="store_true",
        help="also time a whole episode (human driver, full vehicle) in the same traffic",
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
            if args.episode:
                with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
                    _, n, wall = pool.submit(
                        run_episode_case, args.road, density, args.duration, args.seed
                    ).result()
                ms.setdefault((density, EPISODE), []).append(1e3 * wall / n)
    print(
        f"bare SUMO on {args.road}, {args.duration:.0f} s simulated per case after "
        f"{args.warmup:.0f} s, step 0.02 s, median of {args.rounds} round(s)"
    )
    print("| density [veh/km/lane] | vehicles | settings | ms per tick | x real time |")
    print("|---|---|---|---|---|")
    for density in args.densities:
        for name in chosen + ([EPISODE] if args.episode else []):
            m = statistics.median(ms[(density, name)])
            print(f"| {density:.0f} | {count[density]} | {name} | {m:.2f} | {20.0 / m:.2f} |")


if __name__ == "__main__":
    main()
