"""Features of section 2.4.2 (eq. 2.20-2.24) on the detector's time points.

* Modified acceleration (2.20): MA = a_x - V_y omega + g sin(theta_slope). Our accelerometer
  channel already reports dV_x/dt - V_y omega (``PlantOutput.long_accel_mps2``: the body's
  longitudinal acceleration without a gravity component), i.e. the first two terms together, so
  MA = meas_long_accel + g sin(theta) with theta the GPS grade estimate of eq. 2.21 that the
  sensors give (``meas_grade_est_rad``, uphill positive). Reading of the garbled 2.21: theta =
  atan(V_z / sqrt(V_x^2 + V_y^2)) with V_z up positive, so that a climb has a positive slope and
  MA is the acceleration the tyre forces would give on a flat road.
* V^2, proportional to the aerodynamic drag (2.22), no wind.
* The driver's pedals delayed by the engine lag tau_e and the brake lag tau_b (2.24); the delays
  are in seconds and fall between points in general: linear interpolation between the two
  neighbouring points (online from the stored past points, the same arithmetic).
* The gear ratio GR = RPM / V (2.23), with the speed floored at ``gear_ratio_min_speed_mps`` so
  that a standstill does not give an infinite ratio.

The feature vector of point t (2.24), tau the time between two successive points:
GP_d(t - tau_e - j s tau) and BP_d(t - tau_b - j s tau), j = 0..2; V^2(t - j s tau), j = 0..2;
MA(t - j s tau), j = 0..3; then (``gear_ratio_taps``, our addition for the shift-shock classifier
of 2.4.4) GR(t - j s tau). s = ``tap_spacing_points`` is 1 in 2.24 (1-s points); at 0.1-s points
taps a few points apart let the same number of values reach back the second over which the
powertrain answers a pedal (our choice; the dissertation does not give its simulator tap spacing).

Beyond 2.24 (ours; off by default, on for the 0.1-s points of ``train.params_for_interval``): inputs
of the expected-acceleration network only (``sequential``, names in
:data:`EXPECTED_ONLY_PREFIXES`; the classifiers keep the 2.24 vector). Measured on the held-out
trials of the simulator set, the residual MA - MA_hat is model error, not sensor noise (MA's own
error against the plant's true MA has sigma 0.05 m/s^2; the residual 0.20), and most of it sits
within 0.5 s of gear shifts and after gas-pedal changes. What the physics says the 2.24 taps do
not give:

* ``lagged_pedal_taps``: each pedal through the first-order lag whose time constant is tau_e
  (gas) or tau_b (brake), y_k = y_{k-1} + (1 - exp(-tau / tau_lag)) (x_k - y_{k-1}), y_0 = x_0.
  ``lags.estimate_lags`` reads tau as the 63 % time of a step, the time constant of a first-order
  response: the filtered pedal is the throttle (or line pressure) that response implies, a
  weighted pedal history of the right length instead of three samples of it.
* ``rpm_taps``: the engine speed, the other axis of the engine's torque map (fuel cut and
  friction with the pedal released, full-load torque with it pressed).
* ``dense_gear_ratio_taps``: GR at every one of the last points (1 .. n back): a shift moves the
  ratio over about 0.5 s with a torque dip whose phase the 0.3-s-spaced taps do not resolve.

Default lags: ``ua_sumo.detect.lags.estimate_lags`` on the full ``Vehicle`` (step responses of the
gas and brake pedal at 15 m/s: the time to 63 % of the acceleration change) gives the values
below; the tests re-measure them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ua_sumo.constants import GRAVITY_MPS2
from ua_sumo.detect import _features_kernel as _fk
from ua_sumo.detect.smoothing import SmoothingParams, smooth_sections
from ua_sumo.vehicle._jit import compiled_entry

OVERSAMPLED_CHANNELS = ("speed_mps", "long_accel_mps2")
"""Oversampled channels the features use (smoothed by section 2.4.1)."""

EXPECTED_ONLY_PREFIXES = ("gpf_lag", "bpf_lag", "rpm_lag", "grp_lag")
"""Name prefixes of the features only the expected-acceleration network reads (ours)."""


@dataclass(frozen=True, slots=True)
class FeatureParams:
    """Delays and taps of the feature vector (2.24)."""

    point_interval_s: float = 1.0
    """tau: time between two successive points [s] (1 s in the car-following set)."""
    engine_lag_s: float = 0.16
    """tau_e: engine time lag [s] (``estimate_lags`` on the full vehicle: 0.14-0.20 s over three
    gas steps at 15 m/s, mean 0.16 s)."""
    brake_lag_s: float = 0.1
    """tau_b: brake time lag [s] (``estimate_lags`` on the full vehicle: 0.100-0.109 s)."""
    pedal_taps: int = 3
    """Delayed values of each pedal (2.24: 3) [-]."""
    speed_taps: int = 3
    """Values of V^2 (2.24: 3) [-]."""
    ma_taps: int = 4
    """Values of MA (2.24: 4; the FNN test of Fig. 2.13 asks for >= 3) [-]."""
    gear_ratio_taps: int = 2
    """Values of GR (2.23), 0 for the plain set of 2.24 [-]."""
    gear_ratio_min_speed_mps: float = 1.0
    """Speed floor in GR = RPM / V [m/s]."""
    tap_spacing_points: int = 1
    """Points between two successive taps of every feature (2.24: 1) [-]."""
    lagged_pedal_taps: int = 0
    """Taps (``tap_spacing_points`` apart) of each pedal through its first-order lag tau_e /
    tau_b (ours, expected-acceleration input; 0: none) [-]."""
    rpm_taps: int = 0
    """Taps of the engine speed (ours, expected-acceleration input; 0: none) [-]."""
    dense_gear_ratio_taps: int = 0
    """GR at each of the last n points, 1 .. n back (ours, expected-acceleration input) [-]."""
    smoothing: SmoothingParams = field(default_factory=SmoothingParams)
    """The smoothing unit of the oversampled channels."""

    def __post_init__(self) -> None:
        for name in ("point_interval_s", "gear_ratio_min_speed_mps"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FeatureParams.{name} must be > 0")
        for name in ("engine_lag_s", "brake_lag_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"FeatureParams.{name} must be >= 0")
        if min(self.pedal_taps, self.speed_taps, self.ma_taps) < 1 or self.gear_ratio_taps < 0:
            raise ValueError("feature taps must be >= 1 (gear_ratio_taps >= 0)")
        for name in ("lagged_pedal_taps", "rpm_taps", "dense_gear_ratio_taps"):
            if getattr(self, name) < 0:
                raise ValueError(f"FeatureParams.{name} must be >= 0")
        if self.dense_gear_ratio_taps and not self.gear_ratio_taps:
            raise ValueError("dense_gear_ratio_taps needs gear_ratio_taps >= 1 (GR of the point)")
        if self.tap_spacing_points < 1:
            raise ValueError("FeatureParams.tap_spacing_points must be >= 1")

    @property
    def names(self) -> tuple[str, ...]:
        """Feature names in vector order."""
        out = [f"gp_d_lag{j}" for j in range(self.pedal_taps)]
        out += [f"bp_d_lag{j}" for j in range(self.pedal_taps)]
        out += [f"v2_lag{j}" for j in range(self.speed_taps)]
        out += [f"ma_lag{j}" for j in range(self.ma_taps)]
        out += [f"gr_lag{j}" for j in range(self.gear_ratio_taps)]
        out += [f"gpf_lag{j}" for j in range(self.lagged_pedal_taps)]
        out += [f"bpf_lag{j}" for j in range(self.lagged_pedal_taps)]
        out += [f"rpm_lag{j}" for j in range(self.rpm_taps)]
        out += [f"grp_lag{j}" for j in range(1, self.dense_gear_ratio_taps + 1)]
        return tuple(out)

    def lag_gains(self) -> tuple[float, float]:
        """Per-point gains 1 - exp(-tau / tau_lag) of the gas and brake lag filters (1 at a
        zero lag: the pedal itself) [-]."""
        tau = self.point_interval_s
        return tuple(
            1.0 - math.exp(-tau / lag) if lag > 0 else 1.0
            for lag in (self.engine_lag_s, self.brake_lag_s)
        )  # type: ignore[return-value]

    def history_points(self) -> int:
        """Past points (besides the current) the vector reaches back to [-]."""
        tau = self.point_interval_s
        sp = self.tap_spacing_points
        reach = [
            self.engine_lag_s / tau + sp * (self.pedal_taps - 1),
            self.brake_lag_s / tau + sp * (self.pedal_taps - 1),
            sp * (self.speed_taps - 1),
            sp * (self.ma_taps - 1),
            sp * max(self.gear_ratio_taps - 1, 0),
            sp * max(self.lagged_pedal_taps - 1, 0),
            sp * max(self.rpm_taps - 1, 0),
            self.dense_gear_ratio_taps,
        ]
        return math.floor(max(reach)) + 1


def modified_acceleration(long_accel_mps2: float, grade_rad: float) -> float:
    """MA of eq. 2.20 from the accelerometer channel (which holds a_x - V_y omega) [m/s^2]."""
    return long_accel_mps2 + GRAVITY_MPS2 * math.sin(grade_rad)


def gear_ratio(engine_rpm: float, speed_mps: float, min_speed_mps: float) -> float:
    """GR of eq. 2.23 [rpm / (m/s)]."""
    return engine_rpm / max(speed_mps, min_speed_mps)


def lag_filter(x: np.ndarray, gain: float) -> np.ndarray:
    """First-order lag of a point series: y_k = y_{k-1} + gain (x_k - y_{k-1}), y_0 = x_0."""
    out = np.empty(len(x))
    y = float(x[0]) if len(x) else 0.0
    for i, v in enumerate(x.tolist()):
        y = y + gain * (v - y)
        out[i] = y
    return out


def _split_delay(lag_s: float, tau_s: float) -> tuple[int, float]:
    """A delay in points as whole points k and the fraction f between point k and k + 1."""
    d = lag_s / tau_s
    k = math.floor(d + 1e-12)
    return k, max(d - k, 0.0)


def _interp(near: float, far: float, frac: float) -> float:
    """Value a fraction ``frac`` of the way from the nearer to the farther past point."""
    return near + frac * (far - near)


# ------------------------------------------------------------------------- points of a trace


@dataclass(frozen=True, slots=True)
class PointSeries:
    """One trial at the detector's time points (arrays of one length)."""

    time_s: np.ndarray
    gp: np.ndarray
    """Driver's gas pedal GP_d (zero where the engine was cut) [0, 1]."""
    bp: np.ndarray
    """Driver's brake pedal BP_d [0, 1]."""
    engine_rpm: np.ndarray
    speed_mps: np.ndarray
    """Smoothed speed (section 2.4.1; the value of the section's centre) [m/s]."""
    long_accel_mps2: np.ndarray
    """Smoothed accelerometer channel [m/s^2]."""
    grade_rad: np.ndarray
    """GPS grade estimate (2.21) [rad]."""
    ua: np.ndarray
    """Label: UA acted in the point's interval (False when unknown)."""
    magnitude: np.ndarray
    """Fault magnitude of the point (0 when none)."""

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def ma(self) -> np.ndarray:
        """Modified acceleration (2.20) [m/s^2]."""
        return np.array(
            [
                modified_acceleration(a, g)
                for a, g in zip(self.long_accel_mps2, self.grade_rad, strict=True)
            ]
        )


def oversampled_block(oversampled: pd.DataFrame, channel: str) -> np.ndarray:
    """The ``<channel>_os<k>`` columns of an oversampled table as (rows, samples)."""
    cols = [c for c in oversampled.columns if c.startswith(f"{channel}_os")]
    if not cols:
        raise ValueError(f"no oversampled columns for {channel!r}")
    cols.sort(key=lambda c: int(c.rsplit("_os", 1)[1]))
    return oversampled[cols].to_numpy(dtype=float)


def point_rows(n_rows: int, rows_per_point: int) -> np.ndarray:
    """Row index of each point: the last row of every complete group of ``rows_per_point``."""
    return np.arange(rows_per_point - 1, n_rows, rows_per_point)


def point_series(
    frame: pd.DataFrame,
    oversampled: pd.DataFrame,
    rows_per_point: int = 1,
    smoothing: SmoothingParams | None = None,
) -> PointSeries:
    """The points of one trace: every ``rows_per_point``-th row, with the oversampled samples of
    the rows since the previous point as its section, smoothed (2.4.1)."""
    if len(frame) != len(oversampled):
        raise ValueError("frame and oversampled table must have one row per step")
    rows = point_rows(len(frame), rows_per_point)
    n_pts = len(rows)

    def sections(channel: str) -> np.ndarray:
        block = oversampled_block(oversampled, channel)[: n_pts * rows_per_point]
        return block.reshape(n_pts, -1)

    speed = smooth_sections(sections("speed_mps"), smoothing)
    accel = smooth_sections(sections("long_accel_mps2"), smoothing)
    gp = frame["meas_accel_pedal"].to_numpy(float)[rows]
    if "engine_cut" in frame:
        gp = np.where(frame["engine_cut"].to_numpy(bool)[rows], 0.0, gp)
    ua_rows = frame["ua_active"].to_numpy(bool) if "ua_active" in frame else None
    if ua_rows is not None:
        ua = ua_rows[: n_pts * rows_per_point].reshape(n_pts, -1).any(axis=1)
    else:
        ua = np.zeros(n_pts, dtype=bool)
    mag = (
        frame["fault_magnitude"].to_numpy(float)[: n_pts * rows_per_point].reshape(n_pts, -1)
        if "fault_magnitude" in frame
        else np.zeros((n_pts, 1))
    )
    return PointSeries(
        time_s=frame["time_s"].to_numpy(float)[rows],
        gp=gp,
        bp=frame["meas_brake_pedal"].to_numpy(float)[rows],
        engine_rpm=frame["meas_engine_rpm"].to_numpy(float)[rows],
        speed_mps=speed,
        long_accel_mps2=accel,
        grade_rad=frame["meas_grade_est_rad"].to_numpy(float)[rows],
        ua=ua,
        magnitude=np.nanmax(np.where(np.isfinite(mag), mag, 0.0), axis=1),
    )


# ------------------------------------------------------------------------------ the vector


def _delayed(x: np.ndarray, lag_s: float, tau_s: float) -> np.ndarray:
    """x(t - lag) at every point by linear interpolation between points; NaN before the start."""
    k, f = _split_delay(lag_s, tau_s)
    out = np.full(len(x), np.nan)
    for i in range(k + 1, len(x)):
        out[i] = _interp(x[i - k], x[i - k - 1], f)
    if f == 0.0 and k < len(x):
        out[k] = x[0]
    return out


def _shift(x: np.ndarray, j: int) -> np.ndarray:
    out = np.full(len(x), np.nan)
    out[j:] = x[: len(x) - j] if j else x
    return out


def feature_matrix(series: PointSeries, params: FeatureParams) -> np.ndarray:
    """Feature vectors (2.24) of every point, shape (points, features); NaN rows where the
    history is too short or a value is invalid."""
    p = params
    tau = p.point_interval_s
    sp = p.tap_spacing_points
    cols: list[np.ndarray] = []
    for x, lag in ((series.gp, p.engine_lag_s), (series.bp, p.brake_lag_s)):
        for j in range(p.pedal_taps):
            cols.append(_delayed(x, lag + j * sp * tau, tau))
    v2 = series.speed_mps * series.speed_mps
    cols += [_shift(v2, j * sp) for j in range(p.speed_taps)]
    ma = series.ma
    cols += [_shift(ma, j * sp) for j in range(p.ma_taps)]
    floor = p.gear_ratio_min_speed_mps
    gr = np.array(
        [gear_ratio(r, v, floor) for r, v in zip(series.engine_rpm, series.speed_mps, strict=True)]
    )
    cols += [_shift(gr, j * sp) for j in range(p.gear_ratio_taps)]
    if p.lagged_pedal_taps:
        for x, gain in zip((series.gp, series.bp), p.lag_gains(), strict=True):
            y = lag_filter(x, gain)
            cols += [_shift(y, j * sp) for j in range(p.lagged_pedal_taps)]
    cols += [_shift(series.engine_rpm.astype(float), j * sp) for j in range(p.rpm_taps)]
    cols += [_shift(gr, j) for j in range(1, p.dense_gear_ratio_taps + 1)]
    return np.column_stack(cols)


_push_entry = None
"""The features kernel's machine-code entry for ``OnlineFeatures.push``'s argument types."""


def _push_kernel():
    """``_features_kernel.push_point``'s entry (``compiled_entry``) for the one signature
    ``OnlineFeatures.push`` calls it with (nine floats, an int, float64 and int64 arrays), at
    the first call. Kept in the module, so that the features pickle and copy as before."""
    global _push_entry
    if _push_entry is None:
        _push_entry = compiled_entry(_fk.push_point, _fk.example_args())
    return _push_entry


class OnlineFeatures:
    """The same vector point by point from the stored past points (state: the last points).

    The per-point arithmetic runs in one compiled call (``_features_kernel.push_point``) on a
    fixed history of the last points; the vector is the same, bit for bit, as the offline
    ``feature_matrix`` (tested)."""

    def __init__(self, params: FeatureParams) -> None:
        self.params = params
        p = params
        tau = p.point_interval_s
        sp = p.tap_spacing_points
        # One row per output value, in vector order: (history row, points back, pedal tap?)
        # and the pedal taps' interpolation fractions, fixed by the parameters.
        table: list[tuple[int, int, int]] = []
        fracs: list[float] = []
        for row, lag in ((0, p.engine_lag_s), (1, p.brake_lag_s)):
            for j in range(p.pedal_taps):
                k, f = _split_delay(lag + j * sp * tau, tau)
                table.append((row, k, 1))
                fracs.append(f)
        # V^2, MA, GR, then the expected-only inputs (lagged pedals, RPM, GR at every point
        # back), as (history row, taps).
        sources = [(2, p.speed_taps), (3, p.ma_taps), (4, p.gear_ratio_taps),
                   (5, p.lagged_pedal_taps), (6, p.lagged_pedal_taps), (7, p.rpm_taps)]  # fmt: skip
        taps = [(h, tuple(j * sp for j in range(n))) for h, n in sources]
        taps.append((4, tuple(range(1, p.dense_gear_ratio_taps + 1))))
        for row, backs in taps:
            for back in backs:
                table.append((row, back, 0))
                fracs.append(0.0)
        self._table = np.ascontiguousarray(np.array(table, dtype=np.int64).reshape(-1, 3))
        self._fracs = np.ascontiguousarray(np.array(fracs, dtype=np.float64))
        self._width = len(table)
        self._gains = tuple(float(g) for g in p.lag_gains())
        self._gr_floor = float(p.gear_ratio_min_speed_mps)
        self._keep = params.history_points() + 2
        self._hist = np.full((_fk.N_SOURCES, self._keep), math.nan)
        self._n = 0
        self._last_ma = self._last_gr = math.nan

    def reset(self) -> None:
        self._hist.fill(math.nan)
        self._n = 0
        self._last_ma = self._last_gr = math.nan

    @property
    def last_ma(self) -> float:
        """MA of the last pushed point [m/s^2]."""
        if not self._n:
            raise IndexError("no point pushed yet")
        return self._last_ma

    @property
    def last_gear_ratio(self) -> float:
        """GR of the last pushed point [rpm / (m/s)]."""
        if not self._n:
            raise IndexError("no point pushed yet")
        return self._last_gr

    def push(
        self, gp: float, bp: float, engine_rpm: float, speed_mps: float, long_accel: float,
        grade_rad: float,
    ) -> np.ndarray:  # fmt: skip
        """Add one point (its smoothed values); its feature vector (NaN where too early)."""
        # modified_acceleration and gear_ratio written out (Python's max(speed, floor): the
        # floor only where it is greater), the same floats (tested against feature_matrix).
        ma = long_accel + GRAVITY_MPS2 * math.sin(grade_rad)
        floor = self._gr_floor
        gr = engine_rpm / (floor if floor > speed_mps else speed_mps)
        n = self._n + 1
        if n > self._keep:
            n = self._keep
        self._n = n
        self._last_ma = ma
        self._last_gr = gr
        out = np.empty(self._width)
        push = _push_entry or _push_kernel()
        g0, g1 = self._gains
        push(gp, bp, speed_mps, ma, gr, engine_rpm, g0, g1, n, self._hist, self._table,
             self._fracs, out)  # fmt: skip
        return out
