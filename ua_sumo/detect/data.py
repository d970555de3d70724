"""Reading the labelled data sets into the detector's points.

A data set folder (``python -m ua_sumo.experiment ...``) holds ``episodes/epNNNN.parquet`` (one row
per step or per time point) and ``epNNNN.oversampled.parquet`` (the noisy channels oversampled,
columns ``<channel>_os<k>``, one row per row of the trace).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ua_sumo.detect.features import FeatureParams, PointSeries, feature_matrix, point_series


@dataclass(frozen=True, slots=True)
class Trial:
    """One episode of a data set."""

    trial_id: int
    driver_id: int
    frame: pd.DataFrame
    oversampled: pd.DataFrame


def load_trials(folder: str | Path) -> list[Trial]:
    """Every episode of a data set folder, in episode order."""
    root = Path(folder)
    ep_dir = root / "episodes" if (root / "episodes").is_dir() else root
    trials = []
    for i, path in enumerate(sorted(ep_dir.glob("ep[0-9]*[0-9].parquet"))):
        frame = pd.read_parquet(path)
        os_path = path.with_name(path.stem + ".oversampled.parquet")
        if not os_path.exists():
            raise FileNotFoundError(f"{os_path.name} is missing beside {path.name}")
        over = pd.read_parquet(os_path)
        trial = int(frame["trial_id"].iloc[0]) if "trial_id" in frame else i
        driver = int(frame["driver_id"].iloc[0]) if "driver_id" in frame else trial
        trials.append(Trial(trial, driver, frame, over))
    if not trials:
        raise FileNotFoundError(f"no episodes in {root}")
    return trials


def row_interval_s(frame: pd.DataFrame) -> float:
    """Time between two rows of a trace [s] (to the nanosecond: time stamps are sums of
    steps and differ from whole multiples in the last bits)."""
    t = frame["time_s"].to_numpy(float)
    return round(float(np.median(np.diff(t))), 9)


@dataclass(frozen=True, slots=True)
class PointTable:
    """All points of a set of trials, stacked (arrays of one length)."""

    trial: np.ndarray
    driver: np.ndarray
    time_s: np.ndarray
    features: np.ndarray
    """(points, features), NaN rows where the history is too short."""
    ma: np.ndarray
    gear_ratio: np.ndarray
    ua: np.ndarray
    magnitude: np.ndarray
    series: tuple[PointSeries, ...]

    def select(self, trials: np.ndarray) -> PointTable:
        """The points of the given trial ids."""
        keep = np.isin(self.trial, trials)
        chosen = set(np.asarray(trials).tolist())
        series = tuple(
            s for s, t in zip(self.series, self._trial_ids(), strict=True) if t in chosen
        )
        return PointTable(
            self.trial[keep],
            self.driver[keep],
            self.time_s[keep],
            self.features[keep],
            self.ma[keep],
            self.gear_ratio[keep],
            self.ua[keep],
            self.magnitude[keep],
            series,
        )

    def _trial_ids(self) -> list[int]:
        _, first = np.unique(self.trial, return_index=True)
        return [int(t) for t in self.trial[np.sort(first)]]


def point_table(trials: list[Trial], params: FeatureParams, rows_per_point: int = 1) -> PointTable:
    """Smoothed points and features of every trial (the offline path of the detector)."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in PointTable.__slots__ if k != "series"}
    series_all = []
    for tr in trials:
        s = point_series(tr.frame, tr.oversampled, rows_per_point, params.smoothing)
        series_all.append(s)
        feats = feature_matrix(s, params)
        n = len(s)
        parts["trial"].append(np.full(n, tr.trial_id))
        parts["driver"].append(np.full(n, tr.driver_id))
        parts["time_s"].append(s.time_s)
        parts["features"].append(feats)
        parts["ma"].append(s.ma)
        gr_col = params.names.index("gr_lag0") if params.gear_ratio_taps else None
        parts["gear_ratio"].append(feats[:, gr_col] if gr_col is not None else np.full(n, np.nan))
        parts["ua"].append(s.ua)
        parts["magnitude"].append(s.magnitude)
    return PointTable(**{k: np.concatenate(v) for k, v in parts.items()}, series=tuple(series_all))


def split_trials(
    trial_ids: np.ndarray, n_train: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """A random split of the trial ids: ``n_train`` for training, the rest for the test."""
    ids = np.unique(trial_ids)
    if not 0 < n_train < len(ids):
        raise ValueError(f"cannot train on {n_train} of {len(ids)} trials")
    perm = rng.permutation(ids)
    return np.sort(perm[:n_train]), np.sort(perm[n_train:])
