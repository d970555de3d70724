"""The multilayer sequential detector in the loop's detector slot, and its offline twin.

``SequentialUADetector`` implements ``ua_sumo.components.Detector``: each 50 Hz step it adds the
reading's oversampled samples to the current section; every ``steps_per_point`` steps the section
is complete, smoothed (2.4.1), turned into the point's features (2.24) and pushed through the
chain of 2.4.4. A decision is about the previous point (its peak test needs this one), so on the
steps where a point completes the detector reports ``<name>_decided`` and the warning, score and
time of the point decided about; on the other steps nothing is decided (warning False).
``context["engine_cut"]`` true (brake assist has cut the engine) makes the gas pedal count as
zero (section 2.5.2).

``detect_trace(frame, oversampled, model)`` runs the offline path (whole-trace smoothing and
feature matrix, ``sequential.detect_series``) and lays the decisions out on the trace's rows the
way the online detector reports them; the two agree row for row (tested).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ua_sumo.components import Detection
from ua_sumo.detect.features import OnlineFeatures, point_rows, point_series
from ua_sumo.detect.sequential import ChainState, SequentialModel, detect_series
from ua_sumo.detect.smoothing import OnlineSmoother
from ua_sumo.trace import Column

if TYPE_CHECKING:
    from ua_sumo.sensors.suite import SensorReading
    from ua_sumo.signals import WorldSnapshot

DEFAULT_OVERSAMPLED = ("speed_mps", "yaw_rate_radps", "long_accel_mps2")
"""The order of ``SensorReading.oversampled`` rows with the default ``SensorParams``."""


def detector_columns(name: str) -> tuple[Column, ...]:
    """The detector's trace columns: the first four are the decision; the rest show each
    classifier's output and threshold and the second warning path's statistic and alarm
    (``cusum.ExcessCusum``; for review; NaN where a stage was not consulted)."""
    return (
        Column(f"{name}_decided", "bool", "-", "a time point was decided at this step"),
        Column(f"{name}_warning", "bool", "-", "UA warning about the decided point"),
        Column(f"{name}_score", "f8", "-", "peak-classifier output of the decided point"),
        Column(f"{name}_point_time_s", "f8", "s", "time of the decided point"),
        Column(f"{name}_rise_score", "f8", "-", "rise-classifier output at the newest point"),
        Column(f"{name}_shift_score", "f8", "-", "shift-classifier output of the decided point"),
        Column(f"{name}_rise_threshold", "f8", "-", "rise-classifier threshold"),
        Column(f"{name}_peak_threshold", "f8", "-", "peak-classifier threshold"),
        Column(f"{name}_shift_threshold", "f8", "-", "shift-classifier threshold (NaN: none)"),
        Column(f"{name}_cusum", "f8", "m/s",
               "second path: CUSUM of the residual after the decided point (NaN: none)"),
        Column(f"{name}_cusum_alarm", "bool", "-",
               "second path: the CUSUM reached its threshold at the decided point"),
    )  # fmt: skip


def _thresholds(model: SequentialModel) -> tuple[float, float, float]:
    shift = model.shift.threshold if model.shift is not None else math.nan
    return (model.rise.threshold, model.peak.threshold, shift)


class SequentialUADetector:
    """The trained sequential detector online (``Detector`` protocol)."""

    def __init__(
        self,
        model: SequentialModel,
        name: str = "seqdet",
        steps_per_point: int = 1,
        oversampled_channels: tuple[str, ...] = DEFAULT_OVERSAMPLED,
    ) -> None:
        if steps_per_point < 1:
            raise ValueError("steps_per_point must be >= 1")
        self.model = model
        self.name = name
        self.columns = detector_columns(name)
        self.steps_per_point = steps_per_point
        self._i_speed = oversampled_channels.index("speed_mps")
        self._i_accel = oversampled_channels.index("long_accel_mps2")
        self._keys = tuple(c.name for c in self.columns)
        self._features = OnlineFeatures(model.features)
        self._chain = ChainState(model)
        self._thresholds = _thresholds(model)
        # The reply of the steps that decide nothing, built once (read-only values).
        undecided = (
            False, False, 0.0, math.nan, math.nan, math.nan, *self._thresholds, math.nan, False
        )  # fmt: skip
        self._undecided = Detection(
            False, math.nan, MappingProxyType(dict(zip(self._keys, undecided, strict=True)))
        )
        # A decided step's row before its seven decision values are set.
        self._row = dict(zip(self._keys, (True, *undecided[1:]), strict=True))
        self._smoother: OnlineSmoother | None = None
        self._section: list[np.ndarray] = []
        self._prev_point_time = math.nan

    def reset(self, rng: np.random.Generator) -> None:
        # No randomness: the detector is deterministic given the readings.
        del rng
        self._features.reset()
        self._chain.reset()
        self._smoother = None
        self._section = []
        self._prev_point_time = math.nan

    def step(
        self, reading: SensorReading, snapshot: WorldSnapshot | None, context: Mapping[str, object]
    ) -> Detection:
        del snapshot  # the detector sees only what the sensors report
        # The steps' oversampled samples of the current section, in time order; joined once per
        # point (a step only keeps a reference).
        section = self._section
        section.append(reading.oversampled)
        if len(section) < self.steps_per_point:
            return self._undecided
        block = np.concatenate(section, axis=1) if self.steps_per_point > 1 else section[0]
        self._section = []
        smoother = self._smoother
        if smoother is None:
            smoother = self._smoother = OnlineSmoother(
                block.shape[1], self.model.features.smoothing
            )
        v, a = smoother.push_rows(block, self._i_speed, self._i_accel)
        gp = 0.0 if context.get("engine_cut") else reading.accel_pedal
        rpm = reading.engine_rpm
        features = self._features
        feats = features.push(gp, reading.brake_pedal, rpm, v, a, reading.grade_est_rad)
        out = self._chain.push(feats, features.last_ma, features.last_gear_ratio, v, rpm)
        t_point, self._prev_point_time = self._prev_point_time, reading.time_s
        if out.point < 0:
            return self._undecided
        # The row from a copy of the fixed part (the thresholds): cheaper than zipping keys.
        values = self._row.copy()
        k = self._keys
        values[k[1]] = out.warning
        values[k[2]] = out.score
        values[k[3]] = t_point
        values[k[4]] = out.rise_prob
        values[k[5]] = out.shift_prob
        values[k[9]] = out.cusum
        values[k[10]] = out.cusum_alarm
        return Detection(out.warning, out.score, values)


def detect_trace(
    frame: pd.DataFrame,
    oversampled: pd.DataFrame,
    model: SequentialModel,
    name: str = "seqdet",
    steps_per_point: int = 1,
) -> pd.DataFrame:
    """The detector's columns on every row of a trace, computed offline (same decisions as
    ``SequentialUADetector`` stepping through the same readings). A trace column
    ``engine_cut`` (when present) zeroes the gas pedal like the online context does."""
    series = point_series(frame, oversampled, steps_per_point, model.features.smoothing)
    det = detect_series(series, model)
    rows = point_rows(len(frame), steps_per_point)
    n = len(frame)
    decided = np.zeros(n, dtype=bool)
    warning = np.zeros(n, dtype=bool)
    score = np.zeros(n)
    t_point = np.full(n, np.nan)
    rise = np.full(n, np.nan)
    shift = np.full(n, np.nan)
    # The decision about point j is made at the row of point j + 1.
    at = rows[1:]
    decided[at] = True
    warning[at] = det.warning[:-1]
    score[at] = det.score[:-1]
    t_point[at] = series.time_s[:-1]
    rise[at] = det.rise_prob[1:]
    shift[at] = det.shift_prob[:-1]
    cusum = np.full(n, np.nan)
    cusum_alarm = np.zeros(n, dtype=bool)
    cusum[at] = det.cusum[:-1]
    cusum_alarm[at] = det.cusum_alarm[:-1]
    thr = _thresholds(model)
    values = (decided, warning, score, t_point, rise, shift, *(np.full(n, t) for t in thr),
              cusum, cusum_alarm)  # fmt: skip
    keys = [c.name for c in detector_columns(name)]
    return pd.DataFrame(dict(zip(keys, values, strict=True)), index=frame.index)
