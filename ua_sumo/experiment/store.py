"""The store: it owns an experiment's output folder and is the only code that writes there.

    config.resolved.toml      the whole resolved config
    run.json                  experiment seed, fingerprint, how seeds derive, git revision, SUMO
    summary.csv               one row per episode
    episodes/epNNNN.*         an episode's files (Parquet traces, ``.rrd`` recording)
    episodes/epNNNN.done.json its manifest, written last: fingerprint, every file's size and
                              SHA-256, the summary row
    episodes/epNNNN.error.txt the traceback of a failed episode
    .lock                     held (flock) while a run writes into the folder

Every file is written to a temporary name and renamed into place, so a kill at any moment
leaves either the old state or the new one. An episode counts as done only when its manifest
names the config's fingerprint and every file it lists is there with the recorded size and
checksum; a damaged or missing file makes the episode run again, and the store says which.
A folder that holds another config's episodes is refused, naming both, unless the run is asked
to replace them.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ua_sumo.config import to_toml
from ua_sumo.experiment.config import ExperimentConfig, config_differences
from ua_sumo.experiment.worker import EpisodeFailure, EpisodeFiles, episode_stem


class StoreError(RuntimeError):
    """The output folder cannot be used; the message says why in one line."""


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


@dataclass(frozen=True, slots=True)
class Redo:
    """An episode found unfinished or damaged on resume, and why."""

    index: int
    reason: str


class Store:
    """The output folder of one config. Use as a context manager: it holds the lock."""

    def __init__(self, root: Path, config: ExperimentConfig, replace: bool = False) -> None:
        self.root = Path(root)
        self.episodes_dir = self.root / "episodes"
        self.config = config
        self.fingerprint = config.fingerprint()
        self.replace = replace
        self._lock_file = None
        self.redone: list[Redo] = []

    # ------------------------------------------------------------------ opening

    def __enter__(self) -> Store:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        try:
            self.episodes_dir.mkdir(parents=True, exist_ok=True)
            probe = self.root / f".probe.{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as e:
            raise StoreError(f"output folder {self.root} cannot be written: {e.strerror}") from e
        lock = open(self.root / ".lock", "a+")  # noqa: SIM115 (held until close)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            lock.seek(0)
            holder = lock.read().strip() or "another process"
            lock.close()
            if e.errno in (errno.EAGAIN, errno.EACCES):
                raise StoreError(
                    f"output folder {self.root} is in use by another run ({holder}); "
                    "wait for it or choose another --out"
                ) from e
            raise
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()} since {time.strftime('%Y-%m-%dT%H:%M:%S')}\n")
        lock.flush()
        self._lock_file = lock
        try:
            self._check_config()
            self.discard_partials()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self._lock_file is not None:
            fcntl.flock(self._lock_file, fcntl.LOCK_UN)
            self._lock_file.close()
            self._lock_file = None

    def _stored_configs(self) -> dict[str, dict]:
        """Fingerprint -> trace config of what the folder holds (run.json and manifests)."""
        found: dict[str, dict] = {}
        run = self.root / "run.json"
        if run.is_file():
            try:
                info = json.loads(run.read_text())
                found[info["fingerprint"]] = info.get("config", {})
            except (ValueError, KeyError, OSError):
                pass
        for done in sorted(self.episodes_dir.glob("ep*.done.json")):
            try:
                info = json.loads(done.read_text())
                found.setdefault(info["fingerprint"], info.get("config", {}))
            except (ValueError, KeyError, OSError):
                continue
        return found

    def _check_config(self) -> None:
        others = {fp: c for fp, c in self._stored_configs().items() if fp != self.fingerprint}
        if not others:
            return
        if not self.replace:
            fp, old = next(iter(others.items()))
            diff = config_differences(old, self.config.trace_config())
            shown = ", ".join(diff[:5]) + (" ..." if len(diff) > 5 else "")
            name = old.get("experiment", {}).get("kind", "?")
            raise StoreError(
                f"output folder {self.root} holds episodes of another config (fingerprint {fp}, "
                f"kind {name}) than this one ({self.fingerprint}, experiment "
                f"{self.config.experiment.name!r}); they differ in: {shown or 'unknown keys'}. "
                "Use another --out, or --replace to delete the old episodes"
            )
        for path in self.episodes_dir.iterdir():
            if path.is_file():
                path.unlink()
        for name in ("summary.csv", "DATACARD.md", "datacard.json"):
            (self.root / name).unlink(missing_ok=True)

    # ------------------------------------------------------------------ run files

    def write_run_info(self, info: dict) -> None:
        """``config.resolved.toml`` and ``run.json`` (with the fingerprint and trace config)."""
        _atomic_write(self.root / "config.resolved.toml", to_toml(self.config).encode())
        info = {**info, "fingerprint": self.fingerprint, "config": self.config.trace_config()}
        _atomic_write(self.root / "run.json", (json.dumps(info, indent=2) + "\n").encode())

    def write_summary(self, rows: list[dict]) -> pd.DataFrame:
        summary = pd.DataFrame(rows)
        if len(summary):
            summary = summary.sort_values("episode").reset_index(drop=True)
        _atomic_write(self.root / "summary.csv", summary.to_csv(index=False).encode())
        return summary

    # ------------------------------------------------------------------ episodes

    def expected_files(self, index: int) -> list[str]:
        """Files a finished episode must have (the recording only where it is asked for)."""
        stem = episode_stem(index)
        names = [f"{stem}.parquet"]
        run = self.config.experiment
        if run.kind == "car_following" or self.config.episode.keep_oversampled:
            names.append(f"{stem}.oversampled.parquet")
        if run.kind == "sumo" and index in run.record:
            names.append(f"{stem}.rrd")
        return names

    def finished(self, index: int) -> dict | None:
        """The summary row of a finished, intact episode, or None (the reason of a damaged
        one is kept in ``redone``)."""
        stem = episode_stem(index)
        done = self.episodes_dir / f"{stem}.done.json"
        if not done.is_file():
            return None
        try:
            info = json.loads(done.read_text())
            files = info["files"]
            row = info["row"]
        except (ValueError, KeyError, OSError):
            self.redone.append(Redo(index, f"{done.name} is unreadable"))
            return None
        if info.get("fingerprint") != self.fingerprint:
            return None  # replaced folder contents of another config never get here
        for name in self.expected_files(index):
            if name not in files:
                self.redone.append(Redo(index, f"{name} was not made in the earlier run"))
                return None
        for name, want in files.items():
            path = self.episodes_dir / name
            try:
                data = path.read_bytes()
            except OSError:
                self.redone.append(Redo(index, f"{name} is missing"))
                return None
            if len(data) != want["bytes"] or sha256(data) != want["sha256"]:
                self.redone.append(Redo(index, f"{name} is damaged (checksum differs)"))
                return None
        return {**row, "status": "ok (kept)"}

    def commit(self, result: EpisodeFiles) -> Path:
        """Write a finished episode: its files, then its manifest (last, atomically)."""
        stem = episode_stem(result.index)
        manifest = {}
        for name, data in result.files.items():
            _atomic_write(self.episodes_dir / name, data)
            manifest[name] = {"bytes": len(data), "sha256": sha256(data)}
        done = {
            "fingerprint": self.fingerprint,
            "config": self.config.trace_config(),
            "files": manifest,
            "row": result.row,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        _atomic_write(self.episodes_dir / f"{stem}.done.json", json.dumps(done).encode())
        (self.episodes_dir / f"{stem}.error.txt").unlink(missing_ok=True)
        return self.episodes_dir / f"{stem}.parquet"

    def fail(self, failure: EpisodeFailure) -> str:
        """Keep a failed episode's traceback; returns the error file's name."""
        stem = episode_stem(failure.index)
        (self.episodes_dir / f"{stem}.done.json").unlink(missing_ok=True)
        name = f"{stem}.error.txt"
        _atomic_write(self.episodes_dir / name, failure.error.encode())
        return name

    def discard_partials(self) -> None:
        """Remove temporary files a killed run left behind."""
        for path in self.episodes_dir.glob(".*.part"):
            path.unlink(missing_ok=True)
