"""``python -m ua_sumo.experiment``: Monte Carlo experiments from TOML configs.

With no arguments it runs the default embedded configuration (a few short episodes with
different seeds in parallel worker processes, since libsumo is one simulation per process) and
writes, into the output folder:

    config.resolved.toml    the full configuration actually used (defaults filled in)
    run.json                experiment seed, per-episode seeds, git revision, SUMO version
    episodes/epNNNN.parquet one trace per episode (schema: ``ua_sumo.trace``)
    episodes/epNNNN.rrd     Rerun recordings of the episodes listed in ``record``
    episodes/epNNNN.oversampled.parquet  oversampled noisy channels (``keep_oversampled``,
                            and every car of the car-following set)
    summary.csv             one row per episode (distance, mean speed, collisions, wall time)
    DATACARD.md, datacard.json  the data card, computed from the episode files
                            (``ua_sumo.datasets.card``)

``[experiment] kind = "car_following"`` runs the SUMO-free car-following set of section 2.2
(``ua_sumo.datasets.car_following``, table ``[car_following]``) instead of SUMO episodes;
``trials_per_driver``, ``roads`` and ``driver_style`` map episodes to shared drivers and roads
and add the split columns ``trial_id``, ``driver_id``, ``road`` to the traces.

An episode whose trace is already in the folder with the same configuration and seeds is not run
again, so an interrupted experiment resumes where it stopped and a failed episode (its error is
written to ``epNNNN.error.txt``) never costs the finished ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from ua_sumo.config import ConfigError, from_mapping, load_toml, to_mapping, to_toml
from ua_sumo.datasets.car_following import CarFollowingParams
from ua_sumo.faults.config import FaultConfig
from ua_sumo.sensors.suite import SensorParams
from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds
from ua_sumo.sim.sumo_world import SumoParams
from ua_sumo.sim.traffic import TrafficParams

PROJECT_ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True, slots=True)
class RunParams:
    """The Monte Carlo run as a whole."""

    name: str = "default"
    """Experiment name (the default output folder is ``outputs/<name>``)."""
    seed: int = 20261214
    """Experiment seed; every episode's seeds are spawned from it (SeedSequence.spawn)."""
    episodes: int = 4
    """Number of episodes."""
    workers: int = 0
    """Worker processes (0: one per available core)."""
    record: tuple[int, ...] = (0,)
    """Indices of the episodes recorded to Rerun ``.rrd`` files."""
    spawn_viewer: bool = False
    """Open the Rerun viewer on each recording (only where a display exists)."""
    kind: Literal["sumo", "car_following"] = "sumo"
    """``sumo``: episodes in SUMO traffic (``ua_sumo.sim.episode``); ``car_following``: the
    longitudinal set of section 2.2 without SUMO (``[car_following]``; ``record`` is ignored)."""
    trials_per_driver: int = 0
    """Trials that share one simulated driver: episode i is driven by driver i // n of the
    population (``episode.driver_population_seed``) and the trace gains ``trial_id``,
    ``driver_id`` and ``road`` (0: every episode as ``[episode]`` says, no split columns)."""
    roads: tuple[str, ...] = ()
    """Roads in rotation: episode i drives ``roads[i % len(roads)]`` (empty: ``episode.road``)."""
    driver_style: Literal["any", "smooth", "frequent"] = "any"
    """With ``trials_per_driver``: driver k is the k-th population driver of this pedal style
    (Fig. 2.11; ``frequent`` for the false-alarm set of Fig. 2.20)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "roads", tuple(self.roads))
        if self.trials_per_driver < 0:
            raise ValueError(
                f"experiment.trials_per_driver must be >= 0, got {self.trials_per_driver}"
            )
        if self.driver_style != "any" and self.trials_per_driver == 0:
            raise ValueError("experiment.driver_style needs experiment.trials_per_driver >= 1")
        for road in self.roads:
            from ua_sumo.road import ROAD_NAMES

            if road not in ROAD_NAMES:
                raise ValueError(
                    f"unknown road {road!r} in experiment.roads; known: {', '.join(ROAD_NAMES)}"
                )
        if self.episodes < 1:
            raise ValueError(f"experiment.episodes must be >= 1, got {self.episodes}")
        if self.workers < 0:
            raise ValueError(f"experiment.workers must be >= 0, got {self.workers}")
        if not self.name or "/" in self.name:
            raise ValueError(f"experiment.name must be a plain name, got {self.name!r}")


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """A whole experiment: one TOML file, one table per section."""

    experiment: RunParams = field(default_factory=RunParams)
    episode: EpisodeParams = field(default_factory=EpisodeParams)
    traffic: TrafficParams = field(default_factory=TrafficParams)
    sumo: SumoParams = field(default_factory=SumoParams)
    faults: FaultConfig = field(default_factory=FaultConfig)
    sensors: SensorParams = field(default_factory=SensorParams)
    car_following: CarFollowingParams = field(default_factory=CarFollowingParams)

    def episode_seeds(self) -> list[EpisodeSeeds]:
        root = np.random.SeedSequence(self.experiment.seed)
        return [EpisodeSeeds.spawn(s) for s in root.spawn(self.experiment.episodes)]

    def fingerprint(self) -> str:
        """Hash of everything that changes an episode's trace (not the run bookkeeping)."""
        sections = ("episode", "traffic", "sumo", "faults", "sensors")
        if self.experiment.kind == "car_following":
            sections = ("car_following", "faults", "sensors")
        relevant = {k: to_mapping(getattr(self, k)) for k in sections}
        relevant["seed"] = self.experiment.seed
        run = self.experiment
        if run.kind != "sumo" or run.trials_per_driver or run.roads or run.driver_style != "any":
            # Only where set, so the fingerprints of plain runs stay what they were.
            relevant["mapping"] = [
                run.kind,
                run.trials_per_driver,
                list(run.roads),
                run.driver_style,
            ]
        text = json.dumps(relevant, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _set_path(data: dict, dotted: str, raw: str) -> None:
    """Apply a ``--set section.key=value`` override; the value is parsed as TOML."""
    import tomllib

    parts = dotted.split(".")
    if len(parts) != 2:
        raise ConfigError(f"--set expects section.key=value, got {dotted!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word is a string
    data.setdefault(parts[0], {})[parts[1]] = value


def resolve_config(path: Path | None, overrides: Sequence[str] = ()) -> ExperimentConfig:
    """Defaults, then the TOML file, then command-line ``section.key=value`` overrides."""
    data: dict = {}
    if path is not None:
        base = load_toml(ExperimentConfig, path)  # validates the file on its own first
        data = to_mapping(base)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects section.key=value, got {item!r}")
        key, raw = item.split("=", 1)
        _set_path(data, key.strip(), raw.strip())
    return from_mapping(ExperimentConfig, data)


# ---------------------------------------------------------------------- one episode (worker)


def _episode_paths(out_dir: Path, index: int) -> tuple[Path, Path, Path]:
    ep = out_dir / "episodes"
    return ep / f"ep{index:04d}.parquet", ep / f"ep{index:04d}.rrd", ep / f"ep{index:04d}.error.txt"


def _oversampled_path(trace_path: Path) -> Path:
    return trace_path.with_name(trace_path.stem + ".oversampled.parquet")


def _trace_config(config: ExperimentConfig) -> dict:
    """The configuration stored in a trace: without the worker count and viewer flag, which
    change no result, so the files of a pool run and a serial run are identical."""
    data = to_mapping(config)
    for key in ("workers", "spawn_viewer"):
        data["experiment"].pop(key)
    return data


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


def run_one(config: ExperimentConfig, index: int, out_dir: Path) -> dict:
    """Run episode ``index`` of ``config`` and write its files; returns its summary row."""
    from ua_sumo.road import load_road
    from ua_sumo.sim.episode import run_episode
    from ua_sumo.trace import write_parquet

    seeds = config.episode_seeds()[index]
    trace_path, rrd_path, err_path = _episode_paths(out_dir, index)
    record = index in config.experiment.record
    t0 = time.perf_counter()
    try:
        if config.experiment.kind == "car_following":
            row = _run_car(config, index, seeds, trace_path, t0)
            err_path.unlink(missing_ok=True)
            return row
        params, split = episode_for(config, index)
        road = load_road(params.road)
        result = run_episode(
            params,
            config.traffic,
            config.sumo,
            seeds,
            faults=config.faults,
            sensors=config.sensors,
            record_vehicles=record,
            road=road,
        )
        meta = {
            "episode": index,
            "seeds": dataclasses.asdict(seeds),
            "fingerprint": config.fingerprint(),
            "config": _trace_config(config),
            "collisions": result.collisions,
            "driver_population_index": params.driver_index,
            **split,
        }
        trace = result.trace
        if split:
            trace = trace.assign(
                trial_id=np.int32(split["trial_id"]),
                driver_id=np.int32(split["driver_id"]),
                road=split["road"],
            )
        write_parquet(trace, trace_path, meta)
        if params.keep_oversampled and result.oversampled is not None:
            write_parquet(result.oversampled, _oversampled_path(trace_path), meta)
        if record:
            from ua_sumo.viz import record_episode

            record_episode(
                rrd_path,
                road,
                result.trace,
                result.vehicles,
                episode_name=f"{config.experiment.name}/ep{index:04d}",
                spawn_viewer=config.experiment.spawn_viewer,
            )
        err_path.unlink(missing_ok=True)
        return summarise(
            index, seeds, result.trace, result.collisions, time.perf_counter() - t0, result.wall_s
        )
    except Exception:
        err_path.write_text(traceback.format_exc())
        return {
            "episode": index,
            "status": "failed",
            "error": err_path.name,
            "wall_s": time.perf_counter() - t0,
        }


def _run_car(
    config: ExperimentConfig, index: int, seeds: EpisodeSeeds, trace_path: Path, t0: float
) -> dict:
    """One car of the car-following set (``experiment.kind = "car_following"``)."""
    from ua_sumo.datasets.car_following import run_car
    from ua_sumo.trace import write_parquet

    result = run_car(
        config.car_following,
        config.faults,
        config.sensors,
        index,
        lead_rng=np.random.default_rng(seeds.traffic),
        fault_rng=np.random.default_rng(seeds.faults),
        sensor_rng=np.random.default_rng(seeds.sensors),
    )
    meta = {
        "episode": index,
        "seeds": dataclasses.asdict(seeds),
        "fingerprint": config.fingerprint(),
        "config": _trace_config(config),
        "lead_source": result.lead.source,
        "lead_offset_s": result.lead.offset_s,
        "lead_trace_source": result.lead.trace.source,
        "collision_steps": result.collisions,
    }
    write_parquet(result.points, trace_path, meta)
    write_parquet(result.oversampled, _oversampled_path(trace_path), meta)
    return summarise_points(index, seeds, result.points, time.perf_counter() - t0)


def summarise_points(index: int, seeds: EpisodeSeeds, points: pd.DataFrame, wall_s: float) -> dict:
    """Summary row of one car of the car-following set."""
    sim_s = float(points["time_s"].iloc[-1]) if len(points) else 0.0
    return {
        "episode": index,
        "status": "ok",
        "steps": len(points),
        "sim_time_s": sim_s,
        "distance_m": float(points["position_m"].iloc[-1]) if len(points) else 0.0,
        "mean_speed_mps": float(points["speed_mps"].mean()) if len(points) else float("nan"),
        "max_speed_mps": float(points["speed_mps"].max()) if len(points) else float("nan"),
        "lane_changes": 0,
        "collisions": int(points["collision"].any()),
        "ua_steps": int(points["ua_active"].sum()),
        "wall_s": wall_s,
        "loop_real_time_factor": (sim_s / wall_s) if wall_s > 0 else float("nan"),
        "seed_sumo": seeds.sumo,
    }


def summarise(
    index: int,
    seeds: EpisodeSeeds,
    trace: pd.DataFrame,
    collisions: list[str],
    wall_s: float,
    loop_s: float,
) -> dict:
    sim_s = float(trace["time_s"].iloc[-1] - trace["time_s"].iloc[0]) if len(trace) else 0.0
    distance = float(trace["s_m"].iloc[-1] - trace["s_m"].iloc[0]) if len(trace) else 0.0
    return {
        "episode": index,
        "status": "ok",
        "steps": len(trace),
        "sim_time_s": round(sim_s + 0.02, 6) if len(trace) else 0.0,
        "distance_m": distance,
        "mean_speed_mps": float(trace["speed_mps"].mean()) if len(trace) else float("nan"),
        "max_speed_mps": float(trace["speed_mps"].max()) if len(trace) else float("nan"),
        "lane_changes": int((trace["lane"].diff().fillna(0) != 0).sum()),
        "collisions": len({c.split(":")[1] for c in collisions}),
        "ua_steps": int(trace["ua_active"].sum()),
        **ua_reactions(trace),
        "wall_s": wall_s,
        "loop_real_time_factor": (sim_s / loop_s) if loop_s > 0 else float("nan"),
        "seed_sumo": seeds.sumo,
    }


def ua_reactions(trace: pd.DataFrame, window_s: float = 3.0) -> dict:
    """UA events of a trace and how the driver met them: an event counts as noticed when the
    driver's reaction leaves ``normal`` between its onset and ``window_s`` after its end; the
    delay is from the onset (the driver's side of eq. 2.30)."""
    ua = trace[trace["ua_active"]]
    delays = []
    for _, event in ua.groupby("fault_event_id"):
        onset, end = float(event["time_s"].iloc[0]), float(event["time_s"].iloc[-1])
        after = trace[(trace["time_s"] >= onset) & (trace["time_s"] <= end + window_s)]
        reacted = after[after["driver_reaction"].isin(["noticed", "shock", "braking"])]
        if len(reacted):
            delays.append(float(reacted["time_s"].iloc[0]) - onset)
    n_events = int(ua["fault_event_id"].nunique())
    return {
        "ua_events": n_events,
        "ua_noticed": len(delays),
        "notice_delay_s": float(np.mean(delays)) if delays else float("nan"),
    }


def _already_done(config: ExperimentConfig, out_dir: Path, index: int) -> dict | None:
    from ua_sumo.trace import read_metadata

    trace_path, rrd_path, _ = _episode_paths(out_dir, index)
    if not trace_path.is_file():
        return None
    car_following = config.experiment.kind == "car_following"
    if not car_following and index in config.experiment.record and not rrd_path.is_file():
        return None
    wants_os = car_following or config.episode.keep_oversampled
    if wants_os and not _oversampled_path(trace_path).is_file():
        return None
    try:
        meta = read_metadata(trace_path)
    except Exception:
        return None
    if meta.get("fingerprint") != config.fingerprint():
        return None
    trace = pd.read_parquet(trace_path)
    seeds = EpisodeSeeds(**meta["seeds"])
    if car_following:
        row = summarise_points(index, seeds, trace, float("nan"))
    else:
        row = summarise(
            index, seeds, trace, list(meta.get("collisions", [])), float("nan"), float("nan")
        )
    row["status"] = "ok (kept)"
    return row


# ---------------------------------------------------------------------- the experiment


def warm_compiled_kernels() -> None:
    """Run the numba kernels (vehicle plant, lane-change game) once so that their on-disk cache
    exists before worker processes start; a fresh checkout compiles them in about 15 s."""
    from ua_sumo.drivers.game import CarState, GameSituation, solve_game
    from ua_sumo.vehicle import Vehicle

    Vehicle().reset(20.0, 0.0)  # the steady start steps the plant
    ego, lead = CarState(0.0, 25.0), CarState(40.0, 20.0)
    solve_game(
        GameSituation(ego, CarState(-20.0, 27.0), CarState(120.0, 28.0), lead, 4.0), 0.0, 0.0
    )


def git_revision() -> str:
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=PROJECT_ROOT,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=PROJECT_ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return rev + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _workers(requested: int, episodes: int) -> int:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(requested or cores or 1, episodes))


def run_experiment(config: ExperimentConfig, out_dir: Path, progress: bool = True) -> pd.DataFrame:
    """Run every episode of ``config`` into ``out_dir``; returns the summary table."""
    from importlib.metadata import version

    from tqdm import tqdm

    out_dir = Path(out_dir)
    (out_dir / "episodes").mkdir(parents=True, exist_ok=True)
    (out_dir / "config.resolved.toml").write_text(to_toml(config))
    seeds = config.episode_seeds()
    run_info = {
        "experiment": config.experiment.name,
        "seed": config.experiment.seed,
        "fingerprint": config.fingerprint(),
        "episode_seeds": [dataclasses.asdict(s) for s in seeds],
        "git_revision": git_revision(),
        "sumo_version": version("eclipse-sumo"),
        "libsumo_version": version("libsumo"),
        "python": platform.python_version(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    (out_dir / "run.json").write_text(json.dumps(run_info, indent=2) + "\n")

    rows: list[dict] = []
    todo = []
    for i in range(config.experiment.episodes):
        kept = _already_done(config, out_dir, i)
        if kept is None:
            todo.append(i)
        else:
            rows.append(kept)
    t0 = time.perf_counter()
    bar = tqdm(
        total=config.experiment.episodes,
        initial=len(rows),
        unit="episode",
        disable=not progress,
        desc=config.experiment.name,
    )
    workers = _workers(config.experiment.workers, max(1, len(todo)))
    if todo and workers == 1:
        for i in todo:
            rows.append(run_one(config, i, out_dir))
            bar.update()
    elif todo:
        warm_compiled_kernels()  # compile once here, not in every worker at once
        # "spawn": every worker starts a clean interpreter with its own libsumo.
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_one, config, i, out_dir): i for i in todo}
            for fut in as_completed(futures):
                try:
                    rows.append(fut.result())
                except Exception as e:  # a worker died (killed, out of memory)
                    rows.append({"episode": futures[fut], "status": "failed", "error": repr(e)})
                bar.update()
    bar.close()
    summary = pd.DataFrame(rows).sort_values("episode").reset_index(drop=True)
    summary.to_csv(out_dir / "summary.csv", index=False)
    run_info["wall_s"] = time.perf_counter() - t0
    if summary["status"].str.startswith("ok").any():
        from ua_sumo.datasets.card import write_datacard

        write_datacard(out_dir)  # from the files themselves, after every run
    run_info["workers"] = workers
    (out_dir / "run.json").write_text(json.dumps(run_info, indent=2) + "\n")
    return summary


def _print_summary(summary: pd.DataFrame, out_dir: Path, wall_s: float) -> None:
    ok = summary[summary["status"].str.startswith("ok")]
    print(f"\n{len(ok)}/{len(summary)} episodes ok in {wall_s:.1f} s wall -> {out_dir}")
    if len(ok):
        print(f"  distance   {ok['distance_m'].sum() / 1000:.2f} km in total")
        print(f"  mean speed {ok['mean_speed_mps'].mean():.2f} m/s")
        print(
            f"  collisions {int(ok['collisions'].sum())} (episodes with one: "
            f"{int((ok['collisions'] > 0).sum())})"
        )
        if "ua_events" in ok and ok["ua_events"].sum() > 0:
            print(
                f"  UA events  {int(ok['ua_events'].sum())}, noticed by the driver "
                f"{int(ok['ua_noticed'].sum())}, mean notice delay "
                f"{ok['notice_delay_s'].mean():.2f} s"
            )
        print(
            f"  real-time factor of the loop {ok['loop_real_time_factor'].mean():.1f}x per worker"
        )
    for _, row in summary[~summary["status"].str.startswith("ok")].iterrows():
        print(f"  episode {row['episode']} FAILED: see episodes/{row.get('error', '')}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m ua_sumo.experiment",
        description="Monte Carlo experiments on the ua-sumo platform. Without a subcommand, "
        "'run' is meant; without a config file, the default embedded configuration.",
    )
    sub = parser.add_subparsers(dest="command")
    run = sub.add_parser("run", help="run an experiment (the default command)")
    run.add_argument(
        "config",
        nargs="?",
        type=Path,
        help="experiment TOML file (default: the embedded default configuration)",
    )
    run.add_argument("--out", type=Path, help="output folder (default: outputs/<experiment.name>)")
    run.add_argument("--episodes", type=int, help="number of episodes (experiment.episodes)")
    run.add_argument("--seed", type=int, help="experiment seed (experiment.seed)")
    run.add_argument("--workers", type=int, help="worker processes, 0 = one per core")
    run.add_argument("--duration", type=float, help="episode length in s (episode.duration_s)")
    run.add_argument("--road", help="road design (episode.road)")
    run.add_argument(
        "--record",
        type=int,
        nargs="*",
        metavar="INDEX",
        help="episode indices to record as Rerun .rrd (none: record nothing)",
    )
    run.add_argument(
        "--spawn-viewer",
        action="store_true",
        help="open the Rerun viewer on each recording (needs a display)",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override any config value, e.g. --set traffic.truck_share=0.2",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    val = sub.add_parser("validate", help="check a config file and print it resolved")
    val.add_argument("config", type=Path)
    val.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    sub.add_parser("default-config", help="print the default configuration as TOML")
    sub.add_parser("schema", help="print the trace columns with units")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("run", "validate", "default-config", "schema", "-h", "--help"):
        argv = ["run", *argv]
    args = build_parser().parse_args(argv)
    try:
        if args.command == "default-config":
            print(to_toml(ExperimentConfig()), end="")
            return 0
        if args.command == "schema":
            from ua_sumo.trace import schema_markdown

            print(schema_markdown())
            return 0
        if args.command == "validate":
            print(to_toml(resolve_config(args.config, args.set)), end="")
            return 0
        overrides = list(args.set)
        flags = {
            "episodes": "experiment.episodes",
            "seed": "experiment.seed",
            "workers": "experiment.workers",
            "duration": "episode.duration_s",
            "road": "episode.road",
        }
        for attr, key in flags.items():
            value = getattr(args, attr)
            if value is not None:
                overrides.append(f"{key}={json.dumps(value)}")
        if args.record is not None:
            overrides.append(f"experiment.record={json.dumps(args.record)}")
        if args.spawn_viewer:
            overrides.append("experiment.spawn_viewer=true")
        config = resolve_config(args.config, overrides)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out_dir = args.out or Path("outputs") / config.experiment.name
    t0 = time.perf_counter()
    summary = run_experiment(config, out_dir, progress=not args.no_progress)
    _print_summary(summary, out_dir, time.perf_counter() - t0)
    return 0 if summary["status"].str.startswith("ok").all() else 1


if __name__ == "__main__":
    sys.exit(main())
