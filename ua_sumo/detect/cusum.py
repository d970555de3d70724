"""The limit to approach: an optimal sequential test when the fault's size is known.

If the detector knew what acceleration the driver's pedals imply, the residual

    r_t = MA_t - MA_hat(pedals, speed)_t

would be zero-mean noise (sigma) in normal driving and shift by a known delta when UA of a known
magnitude starts. For a known change in the mean of i.i.d. Gaussian noise, Page's CUSUM on the
log-likelihood ratio is optimal in Lorden's minimax sense (Moustakides 1986):

    z_t = (delta / sigma^2) (r_t - delta / 2),   S_t = max(0, S_{t-1} + z_t),   alarm at S_t >= h.

Its average run lengths have Siegmund's approximation (corrected diffusion, rho = 0.583):
with Delta = delta / sigma and b = h + 2 rho Delta,

    ARL_0 ~ (e^b - b - 1) / (Delta^2 / 2)          (no change: time to a false alarm)
    ARL_1 ~ (e^-b + b - 1) / (Delta^2 / 2)         (change from the start: detection delay)

and no procedure with ARL_0 >= gamma has a worst-case delay below about log(gamma) / KL, KL =
Delta^2 / 2 the Kullback-Leibler information per sample (Lorden 1971). A data-driven detector
that sees the same channels cannot beat this delay at the same false-alarm rate; how far it stays
from it is the room left.

``PedalModel`` is the MA_hat: a least-squares fit of MA on the pedal and speed features of normal
points (the linear part of what the pedals imply; an honest stand-in, not the plant's inverse).

Counting false alarms as a detector in the loop would: the CUSUM restarts from zero after every
alarm (``alarm_indices``), so over a long stretch of normal driving the alarms form a renewal
process and their rate per sample tends to 1 / ARL_0 (``alarm_rate``). ``alarms_over_thresholds``
runs one CUSUM per threshold of a grid over the same residual at once, which is how the report
(``ua_sumo.detect.limit``) finds the threshold that gives a detector's own false-alarm count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RHO = 0.583
"""Siegmund's overshoot constant for Gaussian increments (rho = -zeta(1/2)/sqrt(2 pi))."""


@dataclass(frozen=True, slots=True)
class CusumParams:
    """A CUSUM for a mean shift of known size."""

    delta: float
    """The shift of the residual's mean the test looks for [residual unit]."""
    sigma: float
    """Standard deviation of the residual's noise [residual unit]."""
    h: float
    """Alarm threshold on the log-likelihood-ratio statistic [-]."""

    def __post_init__(self) -> None:
        if not (self.delta != 0 and self.sigma > 0 and self.h > 0):
            raise ValueError("CusumParams needs delta != 0, sigma > 0, h > 0")

    @property
    def snr(self) -> float:
        """Delta = |delta| / sigma [-]."""
        return abs(self.delta) / self.sigma


def cusum(residual: np.ndarray, p: CusumParams) -> tuple[np.ndarray, int]:
    """The statistic S_t over a residual series and the first alarm index (-1: none)."""
    r = np.asarray(residual, dtype=float)
    k = p.delta / p.sigma**2
    s = np.empty(len(r))
    acc = 0.0
    alarm = -1
    for t, v in enumerate(r):
        acc = max(0.0, acc + k * (v - 0.5 * p.delta))
        s[t] = acc
        if alarm < 0 and acc >= p.h:
            alarm = t
    return s, alarm


def alarm_indices(residual: np.ndarray, p: CusumParams) -> np.ndarray:
    """Every alarm of a CUSUM that restarts from zero after each alarm (NaN residuals add
    nothing: the statistic holds its value)."""
    return np.nonzero(alarms_over_thresholds(residual, p.delta, p.sigma, np.array([p.h]))[:, 0])[0]


def alarms_over_thresholds(
    residual: np.ndarray, delta: float, sigma: float, thresholds: np.ndarray
) -> np.ndarray:
    """Alarm flags (samples, thresholds) of restarting CUSUMs, one per threshold, on one
    residual series."""
    if not (delta != 0 and sigma > 0):
        raise ValueError("alarms_over_thresholds needs delta != 0 and sigma > 0")
    h = np.asarray(thresholds, dtype=float)
    if h.ndim != 1 or not np.all(h > 0):
        raise ValueError("thresholds must be a 1-D array of positive values")
    k = delta / sigma**2
    z = np.nan_to_num(k * (np.asarray(residual, dtype=float) - 0.5 * delta), nan=0.0)
    out = np.zeros((len(z), len(h)), dtype=bool)
    if len(h) == 1:  # one threshold: plain floats, several times faster than 1-element arrays
        acc, hh = 0.0, float(h[0])
        for t, v in enumerate(z.tolist()):
            acc = max(0.0, acc + v)
            if acc >= hh:
                out[t, 0] = True
                acc = 0.0
        return out
    s = np.zeros(len(h))
    for t, v in enumerate(z):
        s = np.maximum(0.0, s + v)
        hit = s >= h
        out[t] = hit
        s[hit] = 0.0
    return out


def alarm_rate(p: CusumParams, n_samples: int, rng: np.random.Generator) -> float:
    """Alarms per sample of a restarting CUSUM on ``n_samples`` of fault-free Gaussian noise."""
    r = p.sigma * rng.standard_normal(n_samples)
    return len(alarm_indices(r, p)) / n_samples


def run_lengths(
    p: CusumParams, shift: float, n_runs: int, rng: np.random.Generator, max_steps: int = 100_000
) -> np.ndarray:
    """Run lengths (samples to the first alarm, counting the alarm sample) of ``n_runs`` CUSUMs
    on Gaussian residuals of mean ``shift`` from the first sample; all runs side by side."""
    k = p.delta / p.sigma**2
    s = np.zeros(n_runs)
    length = np.zeros(n_runs, dtype=np.int64)
    alive = np.ones(n_runs, dtype=bool)
    for t in range(1, max_steps + 1):
        idx = np.nonzero(alive)[0]
        if not len(idx):
            break
        r = shift + p.sigma * rng.standard_normal(len(idx))
        s[idx] = np.maximum(0.0, s[idx] + k * (r - 0.5 * p.delta))
        hit = s[idx] >= p.h
        length[idx[hit]] = t
        alive[idx[hit]] = False
    length[alive] = max_steps
    return length


def siegmund_arl0(p: CusumParams) -> float:
    """Average run length without a change (Siegmund) [samples]."""
    d = p.snr
    b = p.h + 2 * RHO * d
    return (math.exp(b) - b - 1.0) / (0.5 * d * d)


def siegmund_arl1(p: CusumParams) -> float:
    """Average detection delay for a change at the start (Siegmund) [samples]."""
    d = p.snr
    b = p.h + 2 * RHO * d
    return (math.exp(-b) + b - 1.0) / (0.5 * d * d)


def lorden_delay_bound(arl0: float, snr: float) -> float:
    """Asymptotic lower bound log(ARL_0) / KL on the worst-case delay of any test [samples]."""
    return math.log(arl0) / (0.5 * snr * snr)


def threshold_for_arl0(target: float, snr: float) -> float:
    """The h whose Siegmund ARL_0 equals ``target`` (bisection)."""
    lo, hi = 1e-6, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if siegmund_arl0(CusumParams(snr, 1.0, mid)) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True, slots=True)
class PedalModel:
    """MA_hat = X beta on the pedal / speed features (least squares on normal points)."""

    columns: tuple[int, ...]
    """Columns of the feature vector used [-]."""
    beta: np.ndarray
    """Intercept first, then one coefficient per column."""
    sigma: float
    """Residual standard deviation on the fitting points [m/s^2]."""

    def predict(self, features: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(features)[:, list(self.columns)]
        return self.beta[0] + x @ self.beta[1:]


def fit_pedal_model(features: np.ndarray, ma: np.ndarray, columns: tuple[int, ...]) -> PedalModel:
    """Fit MA on the given feature columns over rows where everything is finite."""
    x = np.asarray(features, dtype=float)[:, list(columns)]
    y = np.asarray(ma, dtype=float)
    ok = np.all(np.isfinite(x), axis=1) & np.isfinite(y)
    a = np.column_stack([np.ones(ok.sum()), x[ok]])
    beta, *_ = np.linalg.lstsq(a, y[ok], rcond=None)
    res = y[ok] - a @ beta
    return PedalModel(tuple(columns), beta, float(np.std(res)))


class ExcessCusum:
    """The cascade's second warning path (``SequentialParams.cusum_drift_mps2``): a one-sided
    CUSUM with a drift on the residual r = MA - MA_hat of its own expected-acceleration network,

        S_j = max(0, S_{j-1} + (r_j - k) tau),   alarm at S_j >= h, then S_j = 0,

    Page's statistic with the reference value k in place of delta / 2 and scaled by tau: S is
    the speed [m/s] the driver's pedals do not explain, gained beyond k per second, so a fault
    that adds a modest acceleration a > k for as long as the gas is held alarms after about
    h / (a - k) seconds, where the cascade's rise and peak classifiers need a rise and a peak.
    With ``gas_min`` set, S grows only while the delayed gas pedal GP_d is above it and is 0
    elsewhere (a fault felt while the driver presses the gas is what the cascade misses most;
    braking and coasting it already finds).

    With ``brake_max`` set, S is 0 while the delayed brake pedal BP_d is above it: MA_hat is
    the deceleration a sound brake gives for BP_d, so a brake that works less well than the
    training cars' (a worn or hot brake; eq. 2.15's reduced effectiveness) leaves a positive
    residual for as long as the driver brakes, the same sign and size as a modest UA, and
    summing it is a false alarm at every longer stop (on the real-time weak-brake set, 45 with
    the path against 4 without). UA while braking is left to the peak path, which finds it
    there (it fights the driver's brake and shows as a rise and a peak). A residual that is
    not known (NaN) leaves S as it is. ``alarm_flags`` is the same recursion over a whole
    series for several thresholds at once (the threshold choice on the validation trials);
    the two agree bit for bit."""

    __slots__ = ("drift", "h", "gas_min", "brake_max", "tau", "s")

    def __init__(
        self, drift: float, h: float, gas_min: float | None, tau: float,
        brake_max: float | None = None,
    ) -> None:  # fmt: skip
        self.drift, self.h, self.gas_min, self.tau = drift, h, gas_min, tau
        self.brake_max = brake_max
        self.s = 0.0

    def push(self, r: float, gas: float, brake: float = 0.0) -> bool:
        """Point j's residual r [m/s^2], GP_d and BP_d [-]; whether S_j reaches h (S
        restarts)."""
        g, b = self.gas_min, self.brake_max
        if (g is not None and not gas > g) or (b is not None and brake > b):
            self.s = 0.0
            return False
        if r != r:  # NaN: nothing known about this point
            return False
        acc = self.s + (r - self.drift) * self.tau
        if acc < 0.0:
            acc = 0.0
        if acc >= self.h:
            self.s = 0.0
            return True
        self.s = acc
        return False


def alarm_flags(
    residual: np.ndarray, gas: np.ndarray, drift: float, thresholds: np.ndarray,
    gas_min: float | None, tau: float, brake: np.ndarray | None = None,
    brake_max: float | None = None,
) -> np.ndarray:  # fmt: skip
    """``ExcessCusum`` alarms (points, thresholds) over one series, one CUSUM per threshold
    (``brake``: BP_d per point, needed with ``brake_max``)."""
    h = np.asarray(thresholds, dtype=float)
    if h.ndim != 1 or not np.all(h > 0):
        raise ValueError("thresholds must be a 1-D array of positive values")
    r = np.asarray(residual, dtype=float)
    z = (r - drift) * tau
    known = np.isfinite(r)
    on = np.ones(len(r), dtype=bool) if gas_min is None else np.asarray(gas, float) > gas_min
    if brake_max is not None:
        if brake is None:
            raise ValueError("alarm_flags: brake_max needs the brake pedal series")
        on &= ~(np.asarray(brake, float) > brake_max)
    out = np.zeros((len(r), len(h)), dtype=bool)
    s = np.zeros(len(h))
    for t in range(len(r)):
        if not on[t]:
            s[:] = 0.0
            continue
        if not known[t]:
            continue
        s = np.maximum(0.0, s + z[t])
        hit = s >= h
        out[t] = hit
        s[hit] = 0.0
    return out
