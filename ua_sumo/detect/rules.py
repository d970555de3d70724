"""The threshold rules of eq. 2.25-2.26 and the exhaustive search of Table 2.3.

Warn at point t when

    GP_d(t) - GP_d(t - tau) <= a  and  MA(t) - MA(t - tau) > c      (2.25)
 or BP_d(t) - BP_d(t - tau) >  b  and  MA(t) - MA(t - tau) > c      (2.26)

("a substantial increase in acceleration while the gas pedal position does not increase
obviously", or "the acceleration increases as the brake pedal position increases"). tau is in
points here (a whole number of point intervals). The search tries every (a, b, c, tau) of a grid
and scores each with the event detection rate (2.18) and precision (2.19); ``pareto_front``
keeps the combinations no other beats in both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ua_sumo.detect.features import PointSeries
from ua_sumo.detect.metrics import event_runs


@dataclass(frozen=True, slots=True)
class RuleParams:
    """One setting of eq. 2.25-2.26."""

    a: float
    """Largest gas-pedal increase over tau still taken as 'no obvious increase' [fraction]."""
    b: float
    """Brake-pedal increase over tau above which (2.26) applies [fraction]."""
    c: float
    """MA increase over tau above which the acceleration rise counts [m/s^2]."""
    tau_points: int
    """tau in point intervals [-]."""


def _diff(x: np.ndarray, lag: int) -> np.ndarray:
    out = np.full(len(x), np.nan)
    out[lag:] = x[lag:] - x[:-lag]
    return out


def rule_differences(
    series: Sequence[PointSeries], tau_points: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dGP, dBP, dMA over tau of every point of the trials, stacked (NaN at each trial start)."""
    parts = [
        (_diff(s.gp, tau_points), _diff(s.bp, tau_points), _diff(s.ma, tau_points)) for s in series
    ]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))  # type: ignore[return-value]


def rule_warnings(series: Sequence[PointSeries], rule: RuleParams) -> np.ndarray:
    """Warnings of eq. 2.25-2.26 at every point (stacked over the trials)."""
    d_gp, d_bp, d_ma = rule_differences(series, rule.tau_points)
    rise = d_ma > rule.c
    return ((d_gp <= rule.a) & rise) | ((d_bp > rule.b) & rise)


@dataclass(frozen=True, slots=True)
class RuleResult:
    rule: RuleParams
    detection_rate: float
    precision: float
    n_detected: int
    n_false_alarm: int


def exhaustive_search(
    series: Sequence[PointSeries],
    a_values: Sequence[float],
    b_values: Sequence[float],
    c_values: Sequence[float],
    tau_values: Sequence[int],
) -> list[RuleResult]:
    """Every combination scored by (2.18)-(2.19) on the stacked trials."""
    ua = np.concatenate([s.ua for s in series])
    trial = np.concatenate([np.full(len(s), i) for i, s in enumerate(series)])
    runs = event_runs(ua, trial)
    n_err = len(runs)
    # Event index of every UA point, for 'any warning inside the error' by a bincount.
    ev = np.full(len(ua), -1)
    for k, (lo, hi) in enumerate(runs):
        ev[lo:hi] = k
    c_sorted = np.sort(np.asarray(c_values, dtype=float))
    out: list[RuleResult] = []
    for tau in tau_values:
        d_gp, d_bp, d_ma = rule_differences(series, tau)
        for a in a_values:
            for b in b_values:
                pedal = (d_gp <= a) | (d_bp > b)
                # The largest MA rise among a point's candidates decides for every c at once.
                cand = np.nonzero(pedal & np.isfinite(d_ma))[0]
                rise = d_ma[cand]
                normal = rise[~ua[cand]]
                fa = len(normal) - np.searchsorted(np.sort(normal), c_sorted, side="right")
                # Per error, the largest rise of its candidate points.
                best = np.full(n_err, -np.inf)
                pos = ev[cand] >= 0
                np.maximum.at(best, ev[cand][pos], rise[pos])
                det = len(best) - np.searchsorted(np.sort(best), c_sorted, side="right")
                for c, nd, nf in zip(c_sorted, det, fa, strict=True):
                    dr = nd / n_err if n_err else np.nan
                    pr = nd / (nd + nf) if nd + nf else np.nan
                    out.append(
                        RuleResult(
                            RuleParams(float(a), float(b), float(c), int(tau)),
                            dr,
                            pr,
                            int(nd),
                            int(nf),
                        )  # fmt: skip
                    )
    return out


def pareto_front(results: Sequence[RuleResult]) -> list[RuleResult]:
    """Results not dominated in (detection rate, precision), by detection rate descending."""
    ok = [r for r in results if np.isfinite(r.detection_rate) and np.isfinite(r.precision)]
    ok.sort(key=lambda r: (-r.detection_rate, -r.precision))
    front: list[RuleResult] = []
    best_prec = -1.0
    for r in ok:
        if r.precision > best_prec:
            front.append(r)
            best_prec = r.precision
    return front
