"""Detection metrics of sections 2.4 and 2.5, exactly as the text defines them, and more.

Points and events. A time point is labelled UA when UA acted in its interval. An *error* (an
event) is a maximal run of consecutive UA points of one trial. Following the text of 2.4:

* (2.18) detection rate = N_detected / N_error, an error detected when at least one of its
  points is found abnormal;
* (2.19) precision = N_detected / (N_detected + N_falsealarm), one false alarm per normal time
  point found abnormal (so precision mixes event counts and point counts, as defined);
* (2.27)-(2.29) the point-wise DR_UA = TP / (TP + FN), DR_normal = TN / (TN + FP),
  DR_overall = (TP + TN) / (TP + FP + TN + FN), with the confusion table in the layout of
  Tables 2.4-2.5;
* (2.30) reaction time = t_first_warning - t_error_beginning per detected error.

Beyond the text: false alarms per hour of normal driving, ROC and precision-recall curves over a
score threshold, the reaction-time distribution, the detection rate over UA magnitude, with a
Wilson interval for rates and a bootstrap interval for medians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Z95 = 1.959963984540054
"""Standard normal quantile of a two-sided 95 % interval."""


def settled_normal(ua: np.ndarray, settle_points: int) -> np.ndarray:
    """Normal points with no UA in them nor in the ``settle_points`` before them (the car still
    answers a UA that has just ended)."""
    recent = np.zeros(len(ua), dtype=bool)
    for i in np.nonzero(ua)[0]:
        recent[i : i + settle_points + 1] = True
    return ~recent


def event_runs(ua: np.ndarray, trial: np.ndarray | None = None) -> list[tuple[int, int]]:
    """Errors as (first, end) index pairs, end exclusive: runs of True within one trial."""
    ua = np.asarray(ua, dtype=bool)
    trial = np.zeros(len(ua), dtype=np.int64) if trial is None else np.asarray(trial)
    runs: list[tuple[int, int]] = []
    start = -1
    for i, flag in enumerate(ua):
        new_trial = i > 0 and trial[i] != trial[i - 1]
        if start >= 0 and (not flag or new_trial):
            runs.append((start, i))
            start = -1
        if flag and start < 0:
            start = i
    if start >= 0:
        runs.append((start, len(ua)))
    return runs


@dataclass(frozen=True, slots=True)
class Confusion:
    """Point-wise confusion table (Tables 2.4-2.5)."""

    tp: int
    fp: int
    fn: int
    tn: int

    @property
    def dr_ua(self) -> float:
        """(2.27) TP / (TP + FN)."""
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def dr_normal(self) -> float:
        """(2.28) TN / (TN + FP)."""
        return _ratio(self.tn, self.tn + self.fp)

    @property
    def dr_overall(self) -> float:
        """(2.29) (TP + TN) / (TP + FP + TN + FN)."""
        return _ratio(self.tp + self.tn, self.tp + self.fp + self.tn + self.fn)

    def markdown(self) -> str:
        """The table in the layout of Tables 2.4-2.5."""
        return (
            "| | Condition positive | Condition negative |\n|---|---|---|\n"
            f"| Test outcome positive | TP = {self.tp} | FP = {self.fp} |\n"
            f"| Test outcome negative | FN = {self.fn} | TN = {self.tn} |\n"
        )


def confusion(ua: np.ndarray, warning: np.ndarray) -> Confusion:
    ua = np.asarray(ua, dtype=bool)
    w = np.asarray(warning, dtype=bool)
    return Confusion(
        tp=int(np.sum(ua & w)),
        fp=int(np.sum(~ua & w)),
        fn=int(np.sum(ua & ~w)),
        tn=int(np.sum(~ua & ~w)),
    )


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else math.nan


@dataclass(frozen=True, slots=True)
class EventScore:
    """Event-level counts of (2.18)-(2.19)."""

    n_error: int
    n_detected: int
    n_false_alarm: int
    """Normal points with a warning."""
    detected: tuple[bool, ...]
    """Per error, in ``event_runs`` order."""

    @property
    def detection_rate(self) -> float:
        """(2.18) N_detected / N_error."""
        return _ratio(self.n_detected, self.n_error)

    @property
    def precision(self) -> float:
        """(2.19) N_detected / (N_detected + N_falsealarm)."""
        return _ratio(self.n_detected, self.n_detected + self.n_false_alarm)


def event_f_beta(n_detected: int, n_error: int, n_false_alarm: int, beta: float) -> float:
    """F-beta of the event-level detection rate R (2.18) and precision P (2.19):
    (1 + b^2) P R / (b^2 P + R) = (1 + b^2) D / (b^2 N_error + D + N_falsealarm), D the
    detected errors; 0 when nothing is detected (NaN without errors). Near D = N_error with
    few false alarms one more false alarm costs as much as 1 / b^2 more missed errors."""
    if n_error <= 0:
        return math.nan
    if not beta > 0:
        raise ValueError("event_f_beta: beta must be > 0")
    b2 = beta * beta
    return (1.0 + b2) * n_detected / (b2 * n_error + n_detected + n_false_alarm)


def event_score(ua: np.ndarray, warning: np.ndarray, trial: np.ndarray | None = None) -> EventScore:
    ua = np.asarray(ua, dtype=bool)
    w = np.asarray(warning, dtype=bool)
    runs = event_runs(ua, trial)
    detected = tuple(bool(w[a:b].any()) for a, b in runs)
    return EventScore(len(runs), int(sum(detected)), int(np.sum(w & ~ua)), detected)


def reaction_times(
    ua: np.ndarray,
    warning: np.ndarray,
    time_s: np.ndarray,
    decision_time_s: np.ndarray | None = None,
    trial: np.ndarray | None = None,
    onset_offset_s: float = 0.0,
) -> np.ndarray:
    """(2.30) t_first_warning - t_error_beginning of every detected error [s].

    t_first_warning is the decision time of the first warning point inside the error (when the
    detector reports one: an online detector decides about a point later than its time stamp),
    else its time. t_error_beginning is the time of the error's first point minus
    ``onset_offset_s`` (a point labels the interval before it: pass the point interval when the
    fault starts at the interval's beginning)."""
    ua = np.asarray(ua, dtype=bool)
    w = np.asarray(warning, dtype=bool)
    t = np.asarray(time_s, dtype=float)
    dt = t if decision_time_s is None else np.asarray(decision_time_s, dtype=float)
    out = []
    for a, b in event_runs(ua, trial):
        hits = np.nonzero(w[a:b])[0]
        if len(hits):
            out.append(dt[a + hits[0]] - (t[a] - onset_offset_s))
    return np.array(out)


def false_alarms_per_hour(ua: np.ndarray, warning: np.ndarray, point_interval_s: float) -> float:
    """Normal points with a warning per hour of normal driving [1/h]."""
    ua = np.asarray(ua, dtype=bool)
    hours = np.sum(~ua) * point_interval_s / 3600.0
    return _ratio(float(np.sum(np.asarray(warning, bool) & ~ua)), hours)


# ------------------------------------------------------------------------------ intervals


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial rate (NaN, NaN when n = 0)."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def poisson_interval(k: int, exposure: float) -> tuple[float, float]:
    """Exact (Garwood) 95 % interval of a Poisson rate with ``k`` events in ``exposure``
    (NaN, NaN when the exposure is zero)."""
    from scipy.stats import chi2

    if exposure <= 0:
        return (math.nan, math.nan)
    lo = 0.0 if k == 0 else chi2.ppf(0.025, 2 * k) / 2.0
    hi = chi2.ppf(0.975, 2 * k + 2) / 2.0
    return (lo / exposure, hi / exposure)


def bootstrap_median_interval(
    values: np.ndarray, rng: np.random.Generator, n_boot: int = 2000, level: float = 0.95
) -> tuple[float, float, float]:
    """Median and its percentile-bootstrap interval (NaNs when empty)."""
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    meds = np.median(x[idx], axis=1)
    lo, hi = np.quantile(meds, [(1 - level) / 2, (1 + level) / 2])
    return float(np.median(x)), float(lo), float(hi)


# ------------------------------------------------------------------------- curves and bins


@dataclass(frozen=True, slots=True)
class Curves:
    """Point-wise ROC and precision-recall, and the event-level (2.18)-(2.19) front, over
    thresholds (a point is a warning when its score >= the threshold)."""

    thresholds: np.ndarray
    fpr: np.ndarray
    tpr: np.ndarray
    point_precision: np.ndarray
    event_detection_rate: np.ndarray
    event_precision: np.ndarray

    @property
    def roc_auc(self) -> float:
        """Area under the ROC curve (trapezoids, the curve closed at (0, 0) and (1, 1))."""
        x = np.concatenate([[0.0], self.fpr[::-1], [1.0]])
        y = np.concatenate([[0.0], self.tpr[::-1], [1.0]])
        return float(np.sum(np.diff(x) * 0.5 * (y[1:] + y[:-1])))


def threshold_curves(
    ua: np.ndarray,
    score: np.ndarray,
    thresholds: Sequence[float] | np.ndarray,
    trial: np.ndarray | None = None,
) -> Curves:
    ua = np.asarray(ua, dtype=bool)
    s = np.asarray(score, dtype=float)
    th = np.sort(np.asarray(thresholds, dtype=float))
    fpr, tpr, prec, edr, eprec = [], [], [], [], []
    for t in th:
        w = s >= t
        c = confusion(ua, w)
        fpr.append(_ratio(c.fp, c.fp + c.tn))
        tpr.append(_ratio(c.tp, c.tp + c.fn))
        prec.append(_ratio(c.tp, c.tp + c.fp))
        e = event_score(ua, w, trial)
        edr.append(e.detection_rate)
        eprec.append(e.precision)
    return Curves(th, *(np.array(v) for v in (fpr, tpr, prec, edr, eprec)))


@dataclass(frozen=True, slots=True)
class MagnitudeBin:
    low: float
    high: float
    n_error: int
    n_detected: int

    @property
    def detection_rate(self) -> float:
        return _ratio(self.n_detected, self.n_error)

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.n_detected, self.n_error)


def detection_by_magnitude(
    ua: np.ndarray,
    warning: np.ndarray,
    magnitude: np.ndarray,
    edges: Sequence[float],
    trial: np.ndarray | None = None,
) -> list[MagnitudeBin]:
    """Event detection rate in magnitude bins [edges[i], edges[i+1]) (the last bin closed);
    an error's magnitude is the largest over its points."""
    mag = np.asarray(magnitude, dtype=float)
    score = event_score(ua, warning, trial)
    runs = event_runs(ua, trial)
    emag = np.array([np.max(mag[a:b]) for a, b in runs]) if runs else np.array([])
    det = np.array(score.detected, dtype=bool)
    out = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        last = i == len(edges) - 2
        sel = (emag >= lo) & ((emag <= hi) if last else (emag < hi))
        out.append(MagnitudeBin(float(lo), float(hi), int(sel.sum()), int(det[sel].sum())))
    return out


@dataclass(frozen=True, slots=True)
class RateBin:
    """False alarms among the normal points of one driving condition."""

    label: str
    false_alarms: int
    hours: float
    """Normal driving in the condition [h]."""
    total_false_alarms: int
    """False alarms in all conditions together."""
    total_hours: float
    """Normal driving in all conditions together [h]."""

    @property
    def per_hour(self) -> float:
        """False alarms per hour of normal driving in the condition [1/h]."""
        return _ratio(self.false_alarms, self.hours)

    @property
    def interval(self) -> tuple[float, float]:
        """Exact Poisson 95 % interval of ``per_hour`` [1/h]."""
        return poisson_interval(self.false_alarms, self.hours)

    @property
    def share_of_alarms(self) -> float:
        return _ratio(self.false_alarms, self.total_false_alarms)

    @property
    def share_interval(self) -> tuple[float, float]:
        """Wilson 95 % interval of ``share_of_alarms`` [-]."""
        return wilson_interval(self.false_alarms, self.total_false_alarms)

    @property
    def share_of_hours(self) -> float:
        return _ratio(self.hours, self.total_hours)


def false_alarms_by_condition(
    ua: np.ndarray, warning: np.ndarray, condition: np.ndarray, point_interval_s: float,
    order: Sequence[str] | None = None,
) -> list[RateBin]:  # fmt: skip
    """False alarms (normal points with a warning, 2.19) per hour of the normal driving in each
    condition: a condition label per point; the exposure of a bin is its normal points times
    ``point_interval_s``. ``order`` fixes the bins listed (default: the labels present, sorted);
    UA points count in no bin."""
    ua = np.asarray(ua, dtype=bool)
    w = np.asarray(warning, dtype=bool)
    c = np.asarray(condition)
    if not (len(ua) == len(w) == len(c)):
        raise ValueError("ua, warning and condition need one value per point")
    if not point_interval_s > 0:
        raise ValueError("point_interval_s must be > 0")
    normal = ~ua
    total_fa = int(np.sum(w & normal))
    total_n = int(np.sum(normal))
    labels = list(order) if order is not None else sorted(set(c[normal].tolist()))
    out = []
    for lab in labels:
        m = normal & (c == lab)
        k, n = int(np.sum(w & m)), int(np.sum(m))
        hours = n * point_interval_s / 3600.0
        out.append(RateBin(str(lab), k, hours, total_fa, total_n * point_interval_s / 3600.0))
    return out
