"""The plan of an experiment: episode index -> its parameters, split columns and seeds.

Everything here is a pure function of (config, index), computed in O(1) per episode, so any
executor on any machine gives episode i the same inputs whatever the scheduling.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

from ua_sumo.experiment.config import ExperimentConfig
from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds


def seeds_of(config: ExperimentConfig, index: int) -> EpisodeSeeds:
    """Episode ``index``'s seeds: the ``index``-th child of the experiment's SeedSequence."""
    return EpisodeSeeds.of_episode(config.experiment.seed, index)


@lru_cache(maxsize=64)
def style_driver_index(population_seed: int, style: str, k: int) -> int:
    """Population index of the ``k``-th driver of pedal ``style`` ("smooth" or "frequent")."""
    from ua_sumo.drivers.population import draw_humans

    n = 4 * (k + 1) + 16
    for _ in range(20):
        found = [i for i, h in enumerate(draw_humans(population_seed, n)) if h.style.value == style]
        if len(found) > k:
            return found[k]
        n *= 2
    raise ValueError(f"population {population_seed} has fewer than {k + 1} {style} drivers")


def episode_for(config: ExperimentConfig, index: int) -> tuple[EpisodeParams, dict]:
    """Episode ``index``'s parameters (road rotation, shared drivers) and its split columns
    (``trial_id``, ``driver_id``, ``road``; empty without ``experiment.trials_per_driver``)."""
    run, ep = config.experiment, config.episode
    road = run.roads[index % len(run.roads)] if run.roads else ep.road
    if not run.trials_per_driver:
        return dataclasses.replace(ep, road=road), {}
    driver = index // run.trials_per_driver
    pop_index = (
        driver
        if run.driver_style == "any"
        else style_driver_index(ep.driver_population_seed, run.driver_style, driver)
    )
    params = dataclasses.replace(ep, road=road, driver_index=pop_index)
    return params, {"trial_id": index, "driver_id": driver, "road": road}
