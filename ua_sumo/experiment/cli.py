"""``python -m ua_sumo.experiment``: run, validate and describe experiments.

A run resolves and validates the config, opens the store (lock, fingerprint, resume checks),
runs the missing episodes on the chosen executor and writes a summary. SIGINT and SIGTERM stop
it cleanly: the finished episodes stay, a summary of them is written, no worker is left behind,
and a later run of the same command runs only what is missing.
"""

from __future__ import annotations

import argparse
import json
import platform
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from ua_sumo.config import ConfigError, to_toml
from ua_sumo.experiment.config import ExperimentConfig, embedded_default, resolve_config
from ua_sumo.experiment.executors import Executor, available_cores, make_executor, prepare
from ua_sumo.experiment.store import Store, StoreError
from ua_sumo.experiment.worker import EpisodeFiles

PROJECT_ROOT = Path(__file__).resolve().parent.parent.parent

SEED_RULE = (
    "episode i: numpy.random.SeedSequence(seed, spawn_key=(i,)) spawns 5 children "
    "(sumo, traffic, driver, faults, sensors), each reduced to its first 31-bit state word"
)


class Stopped(BaseException):
    """The run was asked to stop (SIGINT or SIGTERM). A ``BaseException``, like
    ``KeyboardInterrupt``, so that no episode's error handling takes it for a failure."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into ``Stopped`` while a run is under way."""

    def handler(signum: int, frame: object) -> None:
        raise Stopped(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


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


class RunResult:
    """What a run left: the summary of every episode, and how it ended."""

    def __init__(self, summary: pd.DataFrame, stopped: Stopped | None, executor: str) -> None:
        self.summary = summary
        self.stopped = stopped
        self.executor = executor


def run_experiment(
    config: ExperimentConfig,
    out_dir: Path,
    progress: bool = True,
    replace: bool = False,
    executor: Executor | None = None,
    say=print,
) -> RunResult:
    """Run every missing episode of ``config`` into ``out_dir``."""
    from importlib.metadata import version

    from tqdm import tqdm

    n = config.experiment.episodes
    t0 = time.perf_counter()
    with Store(out_dir, config, replace) as store:
        info = {
            "experiment": config.experiment.name,
            "seed": config.experiment.seed,
            "episodes": n,
            "episode_seeds": SEED_RULE,
            "git_revision": git_revision(),
            "sumo_version": version("eclipse-sumo"),
            "libsumo_version": version("libsumo"),
            "python": platform.python_version(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        store.write_run_info(info)
        rows: list[dict] = []
        todo: list[int] = []
        for i in range(n):
            kept = store.finished(i)
            if kept is None:
                todo.append(i)
            else:
                rows.append(kept)
        for redo in store.redone:
            say(f"episode {redo.index}: {redo.reason}; running it again")
        stopped = None
        executor = executor or make_executor(config, len(todo))
        if todo:
            t_warm = time.perf_counter()
            if progress:
                say(
                    "preparing the compiled kernels and the drivers' car model (a fresh "
                    "checkout builds them once, then they load from disk) ..."
                )
            # A cold compile shares the cores (forked processes; not beside Ray's threads).
            prepare(config, workers=available_cores() if executor.name != "ray" else 1)
            if progress:
                say(f"ready in {time.perf_counter() - t_warm:.1f} s")
        bar = tqdm(
            total=n, initial=len(rows), unit="episode", disable=not progress,
            desc=f"{config.experiment.name} [{executor.name} x{executor.workers}]",
        )  # fmt: skip
        view = config.experiment.spawn_viewer
        results = executor.run(config, todo)
        try:
            with stop_on_signals():
                for result in results:
                    if isinstance(result, EpisodeFiles):
                        path = store.commit(result)
                        rows.append({**result.row, "wall_s": result.wall_s})
                        if view and result.index in config.experiment.record:
                            from ua_sumo.viz.recording import open_viewer

                            open_viewer(path.with_suffix(".rrd"))
                    else:
                        name = store.fail(result)
                        rows.append(
                            {"episode": result.index, "status": "failed", "error": name,
                             "cause": result.cause, "wall_s": result.wall_s}
                        )  # fmt: skip
                    bar.update()
        except Stopped as e:
            stopped = e
        finally:
            results.close()
            executor.close()
            bar.close()
        summary = store.write_summary(rows)
        if len(summary) and summary["status"].str.startswith("ok").any():
            from ua_sumo.datasets.card import write_datacard

            write_datacard(out_dir)  # from the files themselves, after every run
        info.update(
            wall_s=time.perf_counter() - t0,
            executor=executor.name,
            workers=executor.workers,
            finished=int(summary["status"].str.startswith("ok").sum()) if len(summary) else 0,
            stopped_by=None if stopped is None else str(stopped),
        )
        store.write_run_info(info)
    return RunResult(summary, stopped, executor.name)


def print_summary(result: RunResult, out_dir: Path, wall_s: float, n: int) -> None:
    summary = result.summary
    ok = summary[summary["status"].str.startswith("ok")] if len(summary) else summary
    head = f"\n{len(ok)}/{n} episodes ok in {wall_s:.1f} s wall -> {out_dir}"
    if result.stopped is not None:
        head += f" (stopped by {result.stopped}: the finished ones are kept; run again to go on)"
    print(head)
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
        for name in [c[: -len("_detected")] for c in ok.columns if c.endswith("_detected")]:
            found = ok[f"{name}_detected"]
            n_found = int(found.sum())
            mean = (ok[f"{name}_reaction_s"] * found).sum() / n_found if n_found else None
            delays = f"{mean:.2f} s" if mean is not None else "n/a"
            hours = ok["normal_driving_h"].sum()
            false = int(ok[f"{name}_false_alarms"].sum())
            print(
                f"  detector {name}: {n_found}/{int(ok['ua_events'].sum())} UA events "
                f"warned, mean reaction {delays}; {false} false alarms in "
                f"{hours * 60:.1f} min of normal driving"
                + (f" ({false / hours:.1f}/h)" if hours > 0 else "")
            )
        print(
            f"  real-time factor of the loop {ok['loop_real_time_factor'].mean():.1f}x per worker"
        )
    if len(summary):
        for _, row in summary[~summary["status"].str.startswith("ok")].iterrows():
            print(
                f"  episode {row['episode']} FAILED ({row.get('cause', '')}): "
                f"see {Path(out_dir) / 'episodes' / str(row.get('error', ''))}"
            )


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"seeds are >= 0, got {value}")
    return value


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
    run.add_argument("--seed", type=_seed, help="experiment seed, >= 0 (experiment.seed)")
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
        "--executor",
        choices=["auto", "serial", "pool", "ray"],
        help="who runs the episodes (experiment.executor)",
    )
    run.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run on Ray: 'auto' (the running cluster, else a local one), 'local', or an address",
    )
    run.add_argument(
        "--replace",
        action="store_true",
        help="the output folder holds another config's episodes: delete them and run this one",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override any config value, nested tables by dots, e.g. --set sensors.gps.rate_hz=5",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    val = sub.add_parser("validate", help="check a config file and print it resolved")
    val.add_argument("config", type=Path)
    val.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    sub.add_parser("default-config", help="print the default configuration as TOML")
    sub.add_parser("schema", help="print the trace columns with units")
    return parser


def _overrides(args: argparse.Namespace) -> list[str]:
    overrides = list(args.set)
    flags = {
        "episodes": "experiment.episodes",
        "seed": "experiment.seed",
        "workers": "experiment.workers",
        "duration": "episode.duration_s",
        "road": "episode.road",
        "executor": "experiment.executor",
    }
    for attr, key in flags.items():
        value = getattr(args, attr)
        if value is not None:
            overrides.append(f"{key}={json.dumps(value)}")
    if args.ray is not None:
        overrides += ['experiment.executor="ray"', f"experiment.ray_address={json.dumps(args.ray)}"]
    if args.record is not None:
        overrides.append(f"experiment.record={json.dumps(args.record)}")
    if args.spawn_viewer:
        overrides.append("experiment.spawn_viewer=true")
    return overrides


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("run", "validate", "default-config", "schema", "-h", "--help"):
        argv = ["run", *argv]
    args = build_parser().parse_args(argv)
    try:
        if args.command == "default-config":
            print(to_toml(embedded_default()), end="")
            return 0
        if args.command == "schema":
            from ua_sumo.trace import schema_markdown

            print(schema_markdown())
            return 0
        if args.command == "validate":
            print(to_toml(resolve_config(args.config, args.set)), end="")
            return 0
        config = resolve_config(args.config, _overrides(args))
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out_dir = args.out or Path("outputs") / config.experiment.name
    t0 = time.perf_counter()
    try:
        result = run_experiment(
            config, out_dir, progress=not args.no_progress, replace=args.replace
        )
    except StoreError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        if e.name == "ray":
            print("error: Ray is not installed: pip install 'ua-sumo[ray]'", file=sys.stderr)
            return 2
        raise
    print_summary(result, out_dir, time.perf_counter() - t0, config.experiment.episodes)
    if result.stopped is not None:
        return 128 + result.stopped.signum
    ok = result.summary["status"].str.startswith("ok")
    return 0 if len(result.summary) and ok.all() else 1
