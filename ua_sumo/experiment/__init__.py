"""``python -m ua_sumo.experiment``: Monte Carlo experiments from TOML configs.

An experiment is plan -> worker -> store -> executor:

    config.py     the config (one TOML table per parameter dataclass), overrides, validation,
                  the fingerprint of everything a trace depends on
    plan.py       episode index -> its parameters, split columns and seeds (O(1) each)
    worker.py     ``simulate(config, index)``: one episode as data, writing nothing;
                  ``episode_files``: its files as bytes, or the failure
    store.py      the output folder: lock, atomic writes, manifests with checksums, resume
    executors.py  serial, the local process pool, Ray: they only map indices to results
    cli.py        the command line

With no arguments it runs the default embedded configuration (a few short episodes in parallel
worker processes) and writes into ``outputs/default``: ``config.resolved.toml``, ``run.json``,
``summary.csv``, ``episodes/epNNNN.parquet`` (schema: ``ua_sumo.trace``; a multi-ego episode also
``epNNNN.<ego>.parquet``), ``.oversampled.parquet`` where kept, ``.rrd`` recordings of the
episodes in ``record``, ``epNNNN.done.json`` manifests, and the data card (``DATACARD.md``,
``datacard.json``, ``ua_sumo.datasets.card``). ``[experiment] kind = "car_following"`` runs the
SUMO-free car-following set of section 2.2 instead.
"""

from ua_sumo.experiment.cli import main, run_experiment
from ua_sumo.experiment.config import (
    FINGERPRINT_EXCLUDED,
    ExperimentConfig,
    RunParams,
    resolve_config,
    validate,
)
from ua_sumo.experiment.plan import episode_for, seeds_of, style_driver_index
from ua_sumo.experiment.worker import simulate, ua_reactions

__all__ = [
    "FINGERPRINT_EXCLUDED",
    "ExperimentConfig",
    "RunParams",
    "episode_for",
    "main",
    "resolve_config",
    "run_experiment",
    "seeds_of",
    "simulate",
    "style_driver_index",
    "ua_reactions",
    "validate",
]
