"""The validation protocols of section 2.5.2 on the simulator data sets, one command each.

    python -m ua_sumo.detect.sim_protocol split DATA_DIR --out DIR [--repeats 5]
    python -m ua_sumo.detect.sim_protocol lodo DATA_DIR --out DIR
    python -m ua_sumo.detect.sim_protocol loro DATA_DIR --out DIR
    python -m ua_sumo.detect.sim_protocol style DATA_DIR --out DIR [--frequent-set DIR]
    python -m ua_sumo.detect.sim_protocol realtime SET_DIR [SET_DIR ...] --out DIR [--weights DIR]

* ``split``: Table 2.7, first row: 100 trials for training and 20 for the test, at random,
  repeated ``--repeats`` times;
* ``lodo``: Table 2.7, second row: leave one driver out (each of the 20 drivers once);
* ``loro``: leave one road out (the three circuits of Appendix D);
* ``style``: train on the drivers of the "smooth" pedal style, test on the "frequent" ones (the
  hard case of Fig. 2.11), and, with ``--frequent-set``, count false alarms on that fault-free
  set of frequent drivers too;
* ``realtime``: the four tests of section 2.5.2 (Figs. 2.17-2.20): a detector trained on other
  data (default: the shipped one, ``ua_sumo.detect.default``) over the condition data sets
  (``experiments/condition_*.toml`` and ``normal_frequent.toml``), SUMO episodes with the human
  driver; per set the errors found, false alarms and reaction times, and a figure of one trial.
  The detector is run offline over the recorded episodes with ``online.detect_trace``, whose
  decisions equal the online detector's step by step (tested), and the detector acts on
  nothing in these episodes, so this is the run the loop would have made.

Each writes ``DIR/REPORT.md`` (the dissertation's numbers beside ours; rates pooled over the
folds with Wilson 95 % intervals and as mean +- 95 % t-interval over the folds, reaction-time
median and 95th percentile with bootstrap intervals, false alarms per hour of normal driving
with an exact Poisson interval) and PNG figures. Beyond the dissertation, two sections: which
errors are missed (by the conditions at the error's first point), and where the false alarms
come from (false alarms per hour of the normal driving in each condition at the alarm point:
pedal activity, a gear shift near, speed, grade, the residual, time to the nearest error, the
driver's pedal style); when the chain has its stages 4-5 (``sequential``), every fold
scored with and without them by the same trained model (a paired before / after); and the peak
threshold of ``--peak-threshold`` (default: the online chain's event F-beta on the validation
trials, ``train``) against the other choice, the validation counts each choice saw and the
same networks scored on the test trials with both (paired). Points are
every ``--rows-per-point`` rows (default 5: 0.1 s at 50 Hz); features and chain from
``train.params_for_interval``.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ua_sumo.detect.data import PointTable, load_trials, point_table, row_interval_s
from ua_sumo.detect.features import feature_matrix
from ua_sumo.detect.metrics import (
    bootstrap_median_interval,
    confusion,
    detection_by_magnitude,
    event_f_beta,
    event_runs,
    event_score,
    false_alarms_by_condition,
    poisson_interval,
    wilson_interval,
)
from ua_sumo.detect.sequential import (
    SequentialModel,
    detect_series,
    residual_columns,
    shift_flags,
)
from ua_sumo.detect.train import (
    CUSUM_CHOICES,
    EVENT_BETA,
    PEAK_THRESHOLD_CHOICES,
    TrainParams,
    params_for_interval,
    train_sequential,
)

DISSERTATION_TABLE_2_7 = {
    "split": {"dr": (0.9721, 0.0055), "precision": (0.9957, 0.0035), "rt": (0.82, 0.19)},
    "lodo": {"dr": (0.9783, 0.0150), "precision": (0.9965, 0.0049), "rt": (0.81, 0.17)},
}
"""Table 2.7 (95 % confidence intervals as printed: value +- half width)."""

TARGETS = {"dr": 0.99, "precision": 0.995, "rt_median_s": 0.5, "rt_p95_s": 1.0, "fa_per_h": 0.1}
"""The issue's targets for the report."""


# ------------------------------------------------------------------------------ scoring


@dataclass
class FoldResult:
    """What one trained detector did on its test trials."""

    name: str
    errors: int
    detected: int
    false_alarms: int
    normal_hours: float
    reaction_s: np.ndarray
    magnitude: np.ndarray
    """Largest fault magnitude of each error."""
    found: np.ndarray
    """Whether each error was detected."""
    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def detection_rate(self) -> float:
        return self.detected / self.errors if self.errors else math.nan

    @property
    def precision(self) -> float:
        n = self.detected + self.false_alarms
        return self.detected / n if n else math.nan


def score_series(
    series, model: SequentialModel, tau: float, name: str, styles: Sequence[str] | None = None
) -> FoldResult:
    """Run the detector over ``series`` (one per trial) and count as sections 2.4-2.5 do;
    ``styles``: the pedal style of each series' driver (for the false-alarm table)."""
    ua_parts, warn_parts, trial_parts, t_parts, dec_parts, mag_parts = [], [], [], [], [], []
    onset = {"gp": [], "bp": [], "speed": []}
    cond_parts: list[dict[str, np.ndarray]] = []
    for i, s in enumerate(series):
        onset["gp"].append(s.gp)
        onset["bp"].append(s.bp)
        onset["speed"].append(s.speed_mps)
        d = detect_series(s, model)
        cond_parts.append(
            point_conditions(s, model, tau, styles[i] if styles is not None else "unknown")
        )
        ua_parts.append(s.ua)
        warn_parts.append(d.warning)
        trial_parts.append(np.full(len(s), i))
        t_parts.append(s.time_s)
        dec_parts.append(d.decision_time_s)
        mag_parts.append(s.magnitude)
    ua = np.concatenate(ua_parts)
    warn = np.concatenate(warn_parts)
    trial = np.concatenate(trial_parts)
    t = np.concatenate(t_parts)
    dec = np.concatenate(dec_parts)
    mag = np.concatenate(mag_parts)
    ev = event_score(ua, warn, trial)
    runs = event_runs(ua, trial)
    found = np.array([bool(warn[a:b].any()) for a, b in runs], dtype=bool)
    rt = np.array(
        [dec[a + np.nonzero(warn[a:b])[0][0]] - (t[a] - tau) for a, b in runs if warn[a:b].any()]
    )
    c = confusion(ua, warn)
    gp, bp, v = (np.concatenate(onset[k]) for k in ("gp", "bp", "speed"))
    first = np.array([a for a, _ in runs], dtype=np.int64)
    mags = np.array([mag[a:b].max() for a, b in runs])
    events = {
        "found": found,
        "headroom": np.minimum(mags, 1.0 - gp[first]) if len(runs) else np.array([]),
        "pedal": np.where(bp[first] > PEDAL_ON, "brake", np.where(gp[first] > PEDAL_ON, "gas",
                                                                  "none")),
        "speed": v[first],
    }  # fmt: skip
    return FoldResult(
        name=name,
        errors=ev.n_error,
        detected=ev.n_detected,
        false_alarms=ev.n_false_alarm,
        normal_hours=float(np.sum(~ua)) * tau / 3600.0,
        reaction_s=rt,
        magnitude=np.array([mag[a:b].max() for a, b in runs]),
        found=found,
        tp=c.tp,
        fp=c.fp,
        fn=c.fn,
        tn=c.tn,
        extra={"ua": ua, "warn": warn, "mag": mag, "trial": trial, "events": events,
               "conditions": {k: np.concatenate([c[k] for c in cond_parts])
                              for k in cond_parts[0]} if cond_parts else {}},
    )  # fmt: skip


FA_CONDITIONS = {
    "pedal": ("brake", "gas rising", "gas falling", "gas steady", "no pedal"),
    "shift": ("gear shift within 0.5 s", "no shift within 0.5 s"),
    "speed": ("0-3", "3-10", "10-20", "20-30", ">= 30"),
    "grade": ("< -4", "-4 to -1", "-1 to 1", "1 to 4", ">= 4"),
    "residual": ("< 0", "0-0.1", "0.1-0.2", "0.2-0.4", ">= 0.4", "unknown"),
    "error": ("within 1 s before an error", "within 3 s after an error", "farther from errors"),
    "style": None,
}
"""The condition groups of the false-alarm table and their bins (None: those present). A gear
shift is 'near' within 0.5 s, a little beyond the chain's own shift window (0.4 s); 1 s before
an error catches warnings ahead of its label (a point labels the interval before it, and the
powertrain answers about 0.5 s late); 3 s after one covers the simulator set's 3.1-s errors'
after-effects: the powertrain's lag, the driver's reaction, a peak that falls after the end."""

FA_TITLES = {
    "pedal": "pedal at the point (gas rising / falling: GP_d moved > 0.05 over the last 1 s)",
    "shift": "gear shift (GR of 2.23 as the chain's shift test sees it) within 0.5 s",
    "speed": "speed [m/s]",
    "grade": "road grade (2.21 estimate) [%]",
    "residual": "residual r = MA - MA_hat at the point [m/s^2]",
    "error": "time to the nearest error of the trial",
    "style": "driver's pedal style",
}

GAS_MOVE = 0.05
"""Change of GP_d over 1 s that makes the gas pedal 'rising' or 'falling' [0, 1]."""


def _bins(x: np.ndarray, edges: Sequence[float], labels: Sequence[str]) -> np.ndarray:
    """Label of each value's bin [edges[i], edges[i + 1]) (NaN: 'unknown')."""
    idx = np.searchsorted(np.asarray(edges, float), x, side="right") - 1
    out = np.array(labels, dtype=object)[np.clip(idx, 0, len(labels) - 1)]
    out[~np.isfinite(x)] = "unknown"
    return out


def point_conditions(s, model: SequentialModel, tau: float, style: str) -> dict[str, np.ndarray]:
    """What the car was doing at each point of a series, by the groups of ``FA_CONDITIONS``."""
    n = len(s)
    back = max(1, round(1.0 / tau))
    d_gp = np.full(n, 0.0)
    d_gp[back:] = s.gp[back:] - s.gp[:-back]
    pedal = np.where(s.gp > PEDAL_ON, "gas steady", "no pedal").astype(object)
    pedal[d_gp > GAS_MOVE] = "gas rising"
    pedal[d_gp < -GAS_MOVE] = "gas falling"
    pedal[s.bp > PEDAL_ON] = "brake"
    feats = feature_matrix(s, model.features)
    names = model.features.names
    gr = feats[:, names.index("gr_lag0")]
    sh = shift_flags(s, np.nan_to_num(gr), model.chain, tau)
    near = max(1, round(0.5 / tau))
    close = np.zeros(n, dtype=bool)
    for i in np.nonzero(sh)[0]:
        close[max(0, i - near) : i + near + 1] = True
    if model.expected is not None:
        spacing = model.features.tap_spacing_points
        r = residual_columns(feats, s.ma, model.expected, 1, spacing, names)[:, 0]
    else:
        r = np.full(n, np.nan)
    # Time to the nearest error: points up to 1 s before an error's first point, up to 3 s
    # after its last (the car still answers the fault, the driver reacts).
    err = np.full(n, "farther from errors", dtype=object)
    before, after = max(1, round(1.0 / tau)), max(1, round(3.0 / tau))
    for a, b in event_runs(s.ua):
        err[b : b + after] = "within 3 s after an error"
        err[max(0, a - before) : a] = "within 1 s before an error"
    return {
        "pedal": pedal,
        "shift": np.where(close, FA_CONDITIONS["shift"][0], FA_CONDITIONS["shift"][1]),
        "speed": _bins(s.speed_mps, [-np.inf, 3, 10, 20, 30], FA_CONDITIONS["speed"]),
        "grade": _bins(
            100 * np.tan(s.grade_rad), [-np.inf, -4, -1, 1, 4], FA_CONDITIONS["grade"]
        ),  # fmt: skip
        "residual": _bins(r, [-np.inf, 0, 0.1, 0.2, 0.4], FA_CONDITIONS["residual"][:-1]),
        "error": err,
        "style": np.full(n, style, dtype=object),
    }


def false_alarm_lines(folds: Sequence[FoldResult], tau: float) -> list[str]:
    """False alarms per hour of normal driving by the conditions at the alarm point, pooled
    over the folds (exact Poisson intervals; the share of all alarms with a Wilson interval)."""
    cond = [f.extra.get("conditions") for f in folds]
    if not cond or any(not c for c in cond):
        return []
    ua = np.concatenate([f.extra["ua"] for f in folds])
    warn = np.concatenate([f.extra["warn"] for f in folds])
    lines = [
        "False alarms are normal points with a warning (2.19); each row is the normal driving "
        "in one condition: its hours, the alarms in it and their rate (exact Poisson 95 %), "
        "and its share of all alarms (Wilson 95 %) beside its share of the hours.",
        "",
        "| condition at the point | normal h (share) | false alarms | share of alarms "
        "(95 %) | per hour (95 %) |",
        "|---|---|---|---|---|",
    ]
    for key, order in FA_CONDITIONS.items():
        c = np.concatenate([x[key] for x in cond])
        lines.append(f"| **{FA_TITLES[key]}** | | | | |")
        for b in false_alarms_by_condition(ua, warn, c, tau, order):
            if b.hours == 0 and b.false_alarms == 0:
                continue
            slo, shi = b.share_interval
            lo, hi = b.interval
            lines.append(
                f"| {b.label} | {b.hours:.2f} ({_pct(b.share_of_hours)}) | {b.false_alarms} "
                f"| {_pct(b.share_of_alarms)} ({_pct(slo)}-{_pct(shi)}) "
                f"| {b.per_hour:.1f} ({lo:.1f}-{hi:.1f}) |"
            )
    return lines


PEDAL_ON = 0.02
"""A pedal above this at an error's first point counts as pressed [0, 1]."""


def miss_lines(folds: Sequence[FoldResult]) -> list[str]:
    """Detection rate by what the car was doing at each error's first point: the headroom
    min(GP_err, 1 - GP_d) (2.16 bounds GP_d + GP_err at one, so a pedal near full travel leaves
    the error little to add), the pedal pressed, the speed."""
    ev = [f.extra.get("events") for f in folds]
    if not ev or any(e is None for e in ev):
        return []
    found = np.concatenate([e["found"] for e in ev])
    groups = [
        ("headroom min(GP_err, 1 - GP_d)", np.concatenate([e["headroom"] for e in ev]),
         [0.0, 0.05, 0.1, 0.2, 0.3, 0.5]),
        ("speed at onset [m/s]", np.concatenate([e["speed"] for e in ev]), [0, 10, 20, 30, 60]),
    ]  # fmt: skip
    lines = ["| condition at the error's first point | errors | detected | DR (Wilson 95 %) |",
             "|---|---|---|---|"]  # fmt: skip

    def row(label: str, m: np.ndarray) -> None:
        k, n = int(found[m].sum()), int(m.sum())
        lo, hi = wilson_interval(k, n)
        lines.append(f"| {label} | {n} | {k} | {_pct(k / n if n else math.nan)} "
                     f"({_pct(lo)}-{_pct(hi)}) |")  # fmt: skip

    for name, x, edges in groups:
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            last = hi == edges[-1]
            row(f"{name} {lo}-{hi}", (x >= lo) & ((x < hi) | (last & (x <= hi))))
    pedal = np.concatenate([e["pedal"] for e in ev])
    for state in ("none", "gas", "brake"):
        row(f"pedal pressed: {state}", pedal == state)
    return lines


def _t_interval(values: Sequence[float]) -> tuple[float, float]:
    """(mean, half width of the 95 % t-interval) over folds (NaN folds left out)."""
    from scipy.stats import t as student

    v = np.array([x for x in values if math.isfinite(x)], float)
    if len(v) == 0:
        return (math.nan, math.nan)
    if len(v) == 1:
        return (float(v[0]), math.nan)
    half = student.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v))
    return (float(v.mean()), float(half))


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.2f}%"


def _sec(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.2f}"


def summarise(folds: Sequence[FoldResult], seed: int = 0) -> dict:
    """Pooled and per-fold figures of a protocol."""
    errors = sum(f.errors for f in folds)
    detected = sum(f.detected for f in folds)
    fa = sum(f.false_alarms for f in folds)
    hours = sum(f.normal_hours for f in folds)
    rt = np.concatenate([f.reaction_s for f in folds]) if folds else np.array([])
    rng = np.random.default_rng(seed)
    med = bootstrap_median_interval(rt, rng)
    if len(rt):
        boots = np.array(
            [np.quantile(rng.choice(rt, len(rt)), 0.95) for _ in range(1000)]
        )  # fmt: skip
        p95 = (float(np.quantile(rt, 0.95)), *np.quantile(boots, [0.025, 0.975]))
    else:
        p95 = (math.nan, math.nan, math.nan)
    return {
        "errors": errors,
        "detected": detected,
        "false_alarms": fa,
        "normal_hours": hours,
        "dr": detected / errors if errors else math.nan,
        "dr_ci": wilson_interval(detected, errors),
        "precision": detected / (detected + fa) if detected + fa else math.nan,
        "precision_ci": wilson_interval(detected, detected + fa),
        "fa_per_h": fa / hours if hours else math.nan,
        "fa_per_h_ci": poisson_interval(fa, hours),
        "rt_median": med,
        "rt_p95": p95,
        "rt_mean": float(np.mean(rt)) if len(rt) else math.nan,
        "fold_dr": _t_interval([f.detection_rate for f in folds]),
        "fold_precision": _t_interval([f.precision for f in folds]),
        "fold_rt": _t_interval(
            [float(np.mean(f.reaction_s)) if len(f.reaction_s) else math.nan for f in folds]
        ),  # fmt: skip
        "reaction_s": rt,
    }


# ------------------------------------------------------------------------------ protocols


@dataclass(frozen=True, slots=True)
class Setup:
    data_dir: Path
    rows_per_point: int = 5
    epochs: int = 400
    seed: int = 0
    peak_beta: float = 1.0
    peak_threshold: str = "event"
    """``TrainParams.peak_threshold_choice``; the other choice is scored beside it (paired)."""
    event_beta: float = EVENT_BETA
    cusum: str = "off"
    """``TrainParams.cusum_choice`` (off, as the shipped detector; ``--cusum event`` measures
    the path); when a fold takes the second path, the same networks without it are scored
    beside it (paired)."""

    def train_params(self, seed: int) -> TrainParams:
        return TrainParams(
            seed=seed, epochs=self.epochs, peak_beta=self.peak_beta,
            peak_threshold_choice=self.peak_threshold, event_beta=self.event_beta,
            cusum_choice=self.cusum,
        )  # fmt: skip


def _load(setup: Setup):
    trials = load_trials(setup.data_dir)
    tau = round(row_interval_s(trials[0].frame) * setup.rows_per_point, 9)
    fp, sp = params_for_interval(tau)
    table = point_table(trials, fp, setup.rows_per_point)
    return trials, tau, fp, sp, table


def _fold(table: PointTable, train_ids, test_ids, fp, sp, tau, tp: TrainParams, name: str,
          styles: dict[int, str] | None = None):  # fmt: skip
    train, test = table.select(np.asarray(train_ids)), table.select(np.asarray(test_ids))
    trained = train_sequential(train.series, fp, sp, tp)
    test_styles = series_styles(test, styles)
    res = score_with_plain(test.series, trained.model, tau, name, test_styles)
    add_other_choice(res, trained, test.series, tau, test_styles)
    add_without_cusum(res, trained, test.series, tau, test_styles)
    return res


def without_cusum(trained) -> SequentialModel:
    """The fold's chain as it was before the second path was chosen: the path off and the
    peak threshold of the choice without it (``Trained.selection``, else the model's; the
    same as the model's since the path no longer re-chooses it)."""
    model = trained.model
    sel = trained.selection
    thr = sel[sel["chosen"]]["threshold"] if sel else model.peak.threshold
    return replace(model, peak=model.peak.with_threshold(thr),
                   chain=replace(model.chain, cusum_drift_mps2=None))  # fmt: skip


def add_without_cusum(res: FoldResult, trained, series, tau: float,
                      styles: Sequence[str] | None = None) -> None:  # fmt: skip
    """The second path's validation choice (``Trained.cusum``) in ``res.extra['cusum']``,
    and, when the fold took the path, the same test series scored without it in
    ``res.extra['no_cusum']`` (the paired comparison of the report)."""
    if not trained.cusum:
        return
    res.extra["cusum"] = trained.cusum
    res.extra["no_cusum"] = score_series(series, without_cusum(trained), tau, res.name, styles)


def add_other_choice(res: FoldResult, trained, series, tau: float,
                     styles: Sequence[str] | None = None) -> None:  # fmt: skip
    """The fold's validation selection (``Trained.selection``) in ``res.extra['selection']``,
    and the same test series scored by the same networks with the peak threshold of the other
    choice in ``res.extra['other']`` (the paired comparison of the report)."""
    sel = trained.selection
    if not sel:
        return
    res.extra["selection"] = sel
    other = "point" if sel["chosen"] == "event" else "event"
    thr = sel[other]["threshold"]
    model = trained.model
    res.extra["other"] = score_series(
        series, replace(model, peak=model.peak.with_threshold(thr)), tau, res.name, styles
    )


def without_stages(model: SequentialModel) -> SequentialModel | None:
    """The model with stages 4-5 (residual confirmation, hold-off) off (None: they are)."""
    c = model.chain
    if c.hold_s == 0 and c.confirm_min_residual_mps2 is None:
        return None
    return replace(model, chain=replace(c, hold_s=0.0, confirm_min_residual_mps2=None))


def score_with_plain(series, model: SequentialModel, tau: float, name: str,
                     styles: Sequence[str] | None = None) -> FoldResult:  # fmt: skip
    """``score_series``, and when the model has stages 4-5 the same series scored without
    them in ``extra['plain']`` (the paired before / after of the report)."""
    res = score_series(series, model, tau, name, styles)
    plain = without_stages(model)
    if plain is not None:
        res.extra["plain"] = score_series(series, plain, tau, name, styles)
    return res


def stage_lines(folds: Sequence[FoldResult], chain, seed: int = 0) -> list[str]:
    """The cascade with and without stages 4-5 on the same folds and models (paired)."""
    plain = [f.extra.get("plain") for f in folds]
    if not folds or any(p is None for p in plain):
        return []
    a, b = summarise(plain, seed), summarise(folds, seed)
    removed = a["false_alarms"] - b["false_alarms"]
    lost = a["detected"] - b["detected"]
    after = sum(
        int(np.sum(p.extra["warn"] & ~p.extra["ua"]
                   & (p.extra["conditions"]["error"] == "within 3 s after an error")))
        - int(np.sum(f.extra["warn"] & ~f.extra["ua"]
                     & (f.extra["conditions"]["error"] == "within 3 s after an error")))
        for f, p in zip(folds, plain, strict=True)
    )  # fmt: skip
    rlo, rhi = wilson_interval(removed, a["false_alarms"])
    stages = []
    if chain.confirm_min_residual_mps2 is not None:
        stages.append(f"residual at the decision point >= {chain.confirm_min_residual_mps2} m/s^2")
    if chain.hold_s:
        rearm = chain.hold_rearm_mps2
        stages.append(
            f"hold-off {chain.hold_s} s after a warning"
            + (f", re-armed by a peak {rearm} m/s^2 higher" if rearm is not None else "")
        )
    lines = [
        f"Stages after the third classifier: {'; '.join(stages)}. Each removes warnings only, "
        "so every false alarm with them is one without them, and every error detected with "
        "them is detected without.",
        "",
        "| chain | detection rate (95 %) | false alarms | per hour (95 %) | precision (95 %) "
        "| median RT [s] (95 %) |",
        "|---|---|---|---|---|---|",
    ]
    for label, s in (("without stages 4-5", a), ("with them", b)):
        lo, hi = s["dr_ci"]
        flo, fhi = s["fa_per_h_ci"]
        plo, phi = s["precision_ci"]
        med, mlo, mhi = s["rt_median"]
        lines.append(
            f"| {label} | {_pct(s['dr'])} ({_pct(lo)}-{_pct(hi)}); {s['detected']} of "
            f"{s['errors']} | {s['false_alarms']} | {s['fa_per_h']:.1f} ({flo:.1f}-{fhi:.1f}) "
            f"| {_pct(s['precision'])} ({_pct(plo)}-{_pct(phi)}) | {_sec(med)} "
            f"({_sec(mlo)}-{_sec(mhi)}) |"
        )
    lines += [
        "",
        f"Paired: {removed} of {a['false_alarms']} false alarms removed "
        f"({_pct(removed / a['false_alarms']) if a['false_alarms'] else 'n/a'}, Wilson "
        f"{_pct(rlo)}-{_pct(rhi)}), {after} of them in the 3 s after an error; "
        f"{lost} detected errors lost.",
    ]
    return lines


def _trial_counts(f: FoldResult) -> tuple[np.ndarray, np.ndarray]:
    """Per test trial of a fold: errors detected and false alarms."""
    ua, warn, trial = f.extra["ua"], f.extra["warn"], f.extra["trial"]
    ids = np.unique(trial)
    det = np.zeros(len(ids), dtype=np.int64)
    fa = np.zeros(len(ids), dtype=np.int64)
    for i, t in enumerate(ids):
        m = trial == t
        ev = event_score(ua[m], warn[m])
        det[i], fa[i] = ev.n_detected, ev.n_false_alarm
    return det, fa


def paired_difference(a: Sequence[FoldResult], b: Sequence[FoldResult], seed: int = 0,
                      n_boot: int = 4000) -> dict:  # fmt: skip
    """b - a in errors detected and in false alarms over the same test trials of the same
    folds, with percentile-bootstrap 95 % intervals over the (fold, trial) pairs."""
    da, fa_a, db, fa_b = [], [], [], []
    for fa_, fb_ in zip(a, b, strict=True):
        d1, f1 = _trial_counts(fa_)
        d2, f2 = _trial_counts(fb_)
        da.append(d1), fa_a.append(f1), db.append(d2), fa_b.append(f2)
    dd = np.concatenate(db) - np.concatenate(da)
    df = np.concatenate(fa_b) - np.concatenate(fa_a)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(dd), size=(n_boot, len(dd))) if len(dd) else None
    out = {"detected": int(dd.sum()), "false_alarms": int(df.sum()), "pairs": len(dd)}
    for key, v in (("detected", dd), ("false_alarms", df)):
        out[f"{key}_ci"] = (
            tuple(np.quantile(v[idx].sum(axis=1), [0.025, 0.975])) if idx is not None
            else (math.nan, math.nan)
        )  # fmt: skip
    return out


def choice_lines(folds: Sequence[FoldResult], seed: int = 0) -> list[str]:
    """The peak threshold by the event-level and the point-wise choice, paired: each fold's
    validation counts (``Trained.selection``) and both scored on the same test trials."""
    if not folds or any("other" not in f.extra for f in folds):
        return []
    chosen = folds[0].extra["selection"]["chosen"]
    other = "point" if chosen == "event" else "event"
    crit = folds[0].extra["selection"]["criterion"]
    lines = [
        f"The peak threshold of each fold is set on its validation trials (held out from "
        f"fitting inside the training trials) by the {chosen} choice; the same networks with "
        f"the {other} choice's threshold are scored beside it. Event choice: the online chain "
        f"(hold-off included) at every candidate threshold, the highest {crit}. Point-wise: "
        "F-beta of the held-out peak points.",
        "",
        "Validation trials (what the choice saw):",
        "",
        "| fold | threshold event / point | detected event / point | false alarms event / "
        "point | event F-beta event / point |",
        "|---|---|---|---|---|",
    ]
    tot = {k: [0, 0, 0, 0.0] for k in ("event", "point")}  # detected, errors, FA, hours
    for f in folds:
        sel = f.extra["selection"]
        e, p = sel["event"], sel["point"]
        for k, v in (("event", e), ("point", p)):
            t = tot[k]
            t[0] += v["detected"]
            t[1] += v["errors"]
            t[2] += v["false_alarms"]
            t[3] += v["normal_hours"]
        lines.append(
            f"| {f.name} | {e['threshold']:.4f} / {p['threshold']:.4f} | {e['detected']} / "
            f"{p['detected']} of {e['errors']} | {e['false_alarms']} / {p['false_alarms']} | "
            f"{e['f_beta']:.4f} / {p['f_beta']:.4f} |"
        )
    beta = float(folds[0].extra["selection"]["beta"])
    cells = []
    for k in ("event", "point"):
        d, n, fa, h = tot[k]
        cells.append((d, n, fa, h, event_f_beta(d, n, fa, beta)))
    (de, ne, fe, he, f_e), (dp, _, fp_, hp, f_p) = cells
    lines.append(
        f"| all | - | {de} / {dp} of {ne} | {fe} ({fe / he:.1f}/h) / {fp_} ({fp_ / hp:.1f}/h) "
        f"| {f_e:.4f} / {f_p:.4f} |"
    )
    alt = [f.extra["other"] for f in folds]
    ev_folds, pt_folds = (folds, alt) if chosen == "event" else (alt, folds)
    lines += ["", "Test trials, the same networks (pooled over the folds):", ""]
    lines += paired_test_lines(
        ("point-wise choice", pt_folds), ("event-level choice", ev_folds), "peak threshold",
        "event minus point-wise", seed,
    )  # fmt: skip
    return lines


def paired_test_lines(a: tuple[str, Sequence[FoldResult]], b: tuple[str, Sequence[FoldResult]],
                      head: str, diff: str, seed: int = 0) -> list[str]:  # fmt: skip
    """Two chains on the same test trials of the same folds: pooled figures (b first), and
    b - a paired (``paired_difference``)."""
    lines = [
        f"| {head} | detection rate (95 %) | false alarms | per hour (95 %) | precision "
        "(95 %) | median RT [s] | p95 RT [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, fs in (b, a):
        s = summarise(fs, seed)
        lo, hi = s["dr_ci"]
        flo, fhi = s["fa_per_h_ci"]
        plo, phi = s["precision_ci"]
        lines.append(
            f"| {label} | {_pct(s['dr'])} ({_pct(lo)}-{_pct(hi)}); {s['detected']} of "
            f"{s['errors']} | {s['false_alarms']} | {s['fa_per_h']:.1f} ({flo:.1f}-{fhi:.1f}) | "
            f"{_pct(s['precision'])} ({_pct(plo)}-{_pct(phi)}) | {_sec(s['rt_median'][0])} | "
            f"{_sec(s['rt_p95'][0])} |"
        )
    d = paired_difference(a[1], b[1], seed)
    dlo, dhi = d["detected_ci"]
    flo, fhi = d["false_alarms_ci"]
    return lines + [
        "",
        f"Paired, {diff}, over {d['pairs']} (fold, test trial) pairs "
        f"(bootstrap 95 %): errors detected {d['detected']:+d} ({dlo:+.0f} to {dhi:+.0f}), "
        f"false alarms {d['false_alarms']:+d} ({flo:+.0f} to {fhi:+.0f}).",
    ]


def cusum_lines(folds: Sequence[FoldResult], seed: int = 0) -> list[str]:
    """The chain with the second warning path against the same networks without it (both at
    the peak threshold chosen without it), paired: each fold's validation counts
    (``Trained.cusum``) and both scored on the same test trials. Empty when no fold took it."""
    if not folds or any("cusum" not in f.extra for f in folds):
        return []
    if not any("no_cusum" in f.extra and f.extra["cusum"].get("chosen") for f in folds):
        return ["No fold's validation trials had a setting of the second path that raised the "
                "event F-beta: it is off in every fold."]  # fmt: skip
    lines = [
        "A one-sided CUSUM of the residual r = MA - MA_hat (``cusum.ExcessCusum``) warns beside "
        "the peak path, both through the hold-off, held at 0 while the driver brakes. Each fold "
        "chose its gas gate, drift and threshold on its validation trials by the event F-beta "
        "at the peak threshold chosen without it (which stays); the path is off where "
        "nothing raised the F-beta.",
        "",
        "Validation trials (what the choice saw):",
        "",
        "| fold | gate / drift [m/s^2] / h [m/s] | peak threshold | detected without / with | "
        "false alarms without / with | event F-beta without / with |",
        "|---|---|---|---|---|---|",
    ]
    tot = np.zeros((2, 3), dtype=np.int64)
    for f in folds:
        sel = f.extra["cusum"]
        w0 = sel["without"]
        w1 = sel.get("with") or w0
        ch = sel.get("chosen")
        setting = f"{ch['gas_min']} / {ch['drift_mps2']} / {ch['h_mps']}" if ch else "off"
        for i, v in enumerate((w0, w1)):
            tot[i] += (v["detected"], v["errors"], v["false_alarms"])
        lines.append(
            f"| {f.name} | {setting} | {w0['threshold']:.4f} -> {w1['threshold']:.4f} | "
            f"{w0['detected']} / {w1['detected']} of {w0['errors']} | {w0['false_alarms']} / "
            f"{w1['false_alarms']} | {w0['f_beta']:.4f} / {w1['f_beta']:.4f} |"
        )
    beta = float(folds[0].extra["selection"]["beta"]) if "selection" in folds[0].extra else (
        EVENT_BETA
    )  # fmt: skip
    f0, f1 = (event_f_beta(int(t[0]), int(t[1]), int(t[2]), beta) for t in tot)
    lines.append(
        f"| all | - | - | {tot[0, 0]} / {tot[1, 0]} of {tot[0, 1]} | {tot[0, 2]} / {tot[1, 2]} "
        f"| {f0:.4f} / {f1:.4f} |"
    )
    without = [f.extra.get("no_cusum", f) for f in folds]
    lines += ["", "Test trials, the same networks (pooled over the folds):", ""]
    lines += paired_test_lines(
        ("without the second path", without), ("with it", folds), "chain", "with minus without",
        seed,
    )  # fmt: skip
    return lines


def series_styles(table: PointTable, styles: dict[int, str] | None) -> list[str]:
    """The pedal style of the driver of each of ``table.series`` ('unknown' without styles)."""
    _, first = np.unique(table.trial, return_index=True)
    drivers = table.driver[np.sort(first)]
    return [styles.get(int(d), "unknown") if styles else "unknown" for d in drivers]


def known_styles(data_dir: Path, driver_ids: Sequence[int]) -> dict[int, str] | None:
    """``driver_styles`` where the data set names its population (its run.json), else None."""
    if not (Path(data_dir) / "run.json").is_file() or not len(driver_ids):
        return None
    return driver_styles(data_dir, driver_ids)


def _trial_attr(trials, key: str) -> np.ndarray:
    return np.array([tr.frame[key].iloc[0] if key in tr.frame else "" for tr in trials])


def driver_styles(data_dir: Path, driver_ids: Sequence[int]) -> dict[int, str]:
    """Pedal style of each driver of a data set (from its population seed in run.json)."""
    from ua_sumo.drivers.population import draw_humans

    run = json.loads((Path(data_dir) / "run.json").read_text())
    seed = run["config"]["episode"]["driver_population_seed"]
    pop = draw_humans(seed, max(driver_ids) + 1)
    return {int(d): pop[int(d)].style.value for d in driver_ids}


def run_folds(setup: Setup, kind: str, repeats: int = 5, train_trials: int = 100,
              max_folds: int | None = None) -> tuple[list[FoldResult], dict]:  # fmt: skip
    """The folds of ``split``, ``lodo``, ``loro`` or ``style``; and facts for the report."""
    trials, tau, fp, sp, table = _load(setup)
    ids = np.array([tr.trial_id for tr in trials])
    seeds = np.random.SeedSequence(setup.seed).generate_state(1000)
    folds: list[tuple[str, np.ndarray, np.ndarray]] = []
    facts = {"trials": len(trials), "tau": tau, "features": fp, "chain": sp}
    styles = known_styles(setup.data_dir, sorted({tr.driver_id for tr in trials}))
    if kind == "split":
        n_train = min(train_trials, len(ids) - 1)
        for r in range(repeats):
            perm = np.random.default_rng(int(seeds[r])).permutation(ids)
            folds.append((f"repeat {r}", np.sort(perm[:n_train]), np.sort(perm[n_train:])))
        facts["split"] = f"{n_train} / {len(ids) - n_train}"
    elif kind in ("lodo", "loro"):
        key = "driver_id" if kind == "lodo" else "road"
        if kind == "lodo":
            groups = np.array([tr.driver_id for tr in trials])
        else:
            groups = _trial_attr(trials, key)
        for g in sorted(set(groups.tolist())):
            folds.append((f"{key} {g}", ids[groups != g], ids[groups == g]))
    elif kind == "style":
        drivers = np.array([tr.driver_id for tr in trials])
        styles = driver_styles(setup.data_dir, sorted(set(drivers.tolist())))
        is_frequent = np.array([styles[int(d)] == "frequent" for d in drivers])
        facts["styles"] = styles
        folds.append(("smooth -> frequent", ids[~is_frequent], ids[is_frequent]))
    else:
        raise ValueError(f"unknown protocol {kind!r}")
    if max_folds is not None:
        folds = folds[:max_folds]
    out = []
    for i, (name, tr_ids, te_ids) in enumerate(folds):
        if len(tr_ids) == 0 or len(te_ids) == 0:
            raise ValueError(f"fold {name!r} has no training or no test trials")
        tp = setup.train_params(int(seeds[500 + i]))
        out.append(_fold(table, tr_ids, te_ids, fp, sp, tau, tp, name, styles))
    facts["table"] = table
    return out, facts


# ------------------------------------------------------------------------------ report


TITLES = {
    "split": "Table 2.7, row 1: random trial split",
    "lodo": "Table 2.7, row 2: leave one driver out",
    "loro": "Leave one road out",
    "style": "Smooth drivers for training, frequent drivers for the test (Fig. 2.11)",
}


def _summary_lines(s: dict, diss: dict | None) -> list[str]:
    lo, hi = s["dr_ci"]
    plo, phi = s["precision_ci"]
    flo, fhi = s["fa_per_h_ci"]
    med, mlo, mhi = s["rt_median"]
    p95, qlo, qhi = s["rt_p95"]
    fdr, fprec, frt = s["fold_dr"], s["fold_precision"], s["fold_rt"]
    d = diss or {}

    def diss_cell(key: str, pct: bool = True) -> str:
        if key not in d:
            return "-"
        v, h = d[key]
        return f"{_pct(v)} +- {_pct(h)}" if pct else f"{v:.2f} +- {h:.2f}"

    return [
        "| figure | ours (pooled, 95 % interval) | ours (mean over folds +- 95 % t) "
        "| dissertation (Table 2.7) | target |",
        "|---|---|---|---|---|",
        f"| detection rate (2.18) | {_pct(s['dr'])} ({_pct(lo)}-{_pct(hi)}); "
        f"{s['detected']} of {s['errors']} | {_pct(fdr[0])} +- {_pct(fdr[1])} "
        f"| {diss_cell('dr')} | >= {_pct(TARGETS['dr'])} |",
        f"| precision (2.19) | {_pct(s['precision'])} ({_pct(plo)}-{_pct(phi)}); "
        f"{s['false_alarms']} false alarms | {_pct(fprec[0])} +- {_pct(fprec[1])} "
        f"| {diss_cell('precision')} | >= {_pct(TARGETS['precision'])} |",
        f"| reaction time (2.30), median [s] | {_sec(med)} ({_sec(mlo)}-{_sec(mhi)}) "
        f"| mean {_sec(frt[0])} +- {_sec(frt[1])} | {diss_cell('rt', False)} (mean) "
        f"| <= {TARGETS['rt_median_s']} |",
        f"| reaction time, 95th percentile [s] | {_sec(p95)} ({_sec(qlo)}-{_sec(qhi)}) | - | - "
        f"| <= {TARGETS['rt_p95_s']} |",
        f"| false alarms per hour of normal driving | {s['fa_per_h']:.2f} ({flo:.2f}-{fhi:.2f}); "
        f"{s['normal_hours']:.2f} h | - | - | <= {TARGETS['fa_per_h']} |",
    ]


def _fold_table(folds: Sequence[FoldResult]) -> list[str]:
    lines = ["| fold | errors | detected | DR | false alarms | precision | median RT [s] |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for f in folds:
        med = float(np.median(f.reaction_s)) if len(f.reaction_s) else math.nan
        lines.append(
            f"| {f.name} | {f.errors} | {f.detected} | {_pct(f.detection_rate)} "
            f"| {f.false_alarms} | {_pct(f.precision)} | {_sec(med)} |"
        )
    return lines


def _magnitude_lines(folds: Sequence[FoldResult]) -> list[str]:
    ua = np.concatenate([f.extra["ua"] for f in folds])
    warn = np.concatenate([f.extra["warn"] for f in folds])
    mag = np.concatenate([f.extra["mag"] for f in folds])
    trial = np.concatenate([f.extra["trial"] + 1000 * i for i, f in enumerate(folds)])
    lines = ["| GP_err (2.16) | errors | detected | DR (Wilson 95 %) |", "|---|---|---|---|"]
    for b in detection_by_magnitude(ua, warn, mag, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], trial):
        lo, hi = b.interval
        lines.append(
            f"| {b.low:.1f}-{b.high:.1f} | {b.n_error} | {b.n_detected} | "
            f"{_pct(b.detection_rate)} ({_pct(lo)}-{_pct(hi)}) |"
        )
    return lines


def _figures(folds: Sequence[FoldResult], s: dict, out: Path, title: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    names = [f.name for f in folds]
    x = np.arange(len(folds))
    ax[0].bar(x - 0.2, [f.detection_rate for f in folds], 0.4, label="detection rate")
    ax[0].bar(x + 0.2, [f.precision for f in folds], 0.4, label="precision")
    ax[0].set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    ax[0].set_ylim(0, 1.05)
    ax[0].legend(loc="lower right")
    ax[0].set_title("per fold")
    rt = s["reaction_s"]
    if len(rt):
        ax[1].hist(rt, bins=np.arange(0, max(3.0, rt.max()) + 0.1, 0.1))
    ax[1].axvline(0.82, color="k", ls="--", label="dissertation mean 0.82 s")
    ax[1].set_xlabel("reaction time (2.30) [s]")
    ax[1].legend()
    mags = np.concatenate([f.magnitude for f in folds])
    found = np.concatenate([f.found for f in folds])
    edges = np.linspace(0, 0.5, 6)
    rates, los, his = [], [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = (mags >= a) & ((mags < b) | ((b == edges[-1]) & (mags <= b)))
        k, n = int(found[m].sum()), int(m.sum())
        r = k / n if n else math.nan
        lo, hi = wilson_interval(k, n)
        rates.append(r)
        los.append(r - lo if n else 0)
        his.append(hi - r if n else 0)
    centres = 0.5 * (edges[:-1] + edges[1:])
    ax[2].errorbar(centres, rates, yerr=[los, his], fmt="o-", capsize=3)
    ax[2].set_xlabel("UA magnitude GP_err")
    ax[2].set_ylabel("detection rate (Wilson 95 %)")
    ax[2].set_ylim(0, 1.05)
    fig.suptitle(title)
    fig.tight_layout()
    path = out / "folds.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [f"![folds]({path.name})"]


def report(kind: str, folds: Sequence[FoldResult], facts: dict, setup: Setup, out: Path,
           extra_lines: Sequence[str] = ()) -> str:  # fmt: skip
    s = summarise(folds, setup.seed)
    fp, sp = facts["features"], facts["chain"]
    lines = [
        f"# UA detector, simulator data: {TITLES[kind]}",
        "",
        f"Data: `{setup.data_dir.name}`, {facts['trials']} trials; points every "
        f"{facts['tau']} s ({setup.rows_per_point} rows); {len(folds)} folds"
        + (
            f"; peak threshold by the online chain's event F-beta, beta = {setup.event_beta:.3g}"
            if setup.peak_threshold == "event"
            else f"; peak threshold at the best point-wise F-beta, beta = {setup.peak_beta}"
        )
        + (f" ({facts['split']} trials)" if "split" in facts else "")
        + f"; seed {setup.seed}; {setup.epochs} training epochs. Taps every "
        f"{fp.tap_spacing_points} points; rise over {sp.rise_span_points} points of > "
        f"{sp.rise_min_mps2} m/s^2; peak window {sp.peak_window_points} points.",
        "",
        "The dissertation's numbers are its 95 % confidence intervals as printed. An error is a "
        "run of UA points (2.18); a false alarm is a normal point with a warning (2.19).",
        "",
    ]
    lines += _summary_lines(s, DISSERTATION_TABLE_2_7.get(kind))
    lines += ["", "## Per fold", ""] + _fold_table(folds)
    choice = choice_lines(folds, setup.seed)
    if choice:
        lines += ["", "## The peak threshold: event-level against point-wise choice", ""]
        lines += choice
    second = cusum_lines(folds, setup.seed)
    if second:
        lines += ["", "## The second warning path: the chain with and without it", ""]
        lines += second
    lines += ["", "## Detection rate over UA magnitude", ""] + _magnitude_lines(folds)
    misses = miss_lines(folds)
    if misses:
        lines += ["", "## Which errors are missed", ""] + misses
    alarms = false_alarm_lines(folds, facts["tau"])
    if alarms:
        lines += ["", "## Where the false alarms come from", ""] + alarms
    paired = stage_lines(folds, sp, setup.seed)
    if paired:
        lines += ["", "## With and without the stages after the third classifier", ""] + paired
        plain = [f.extra["plain"] for f in folds]
        lines += ["", "Where the false alarms come from without them:", ""]
        lines += false_alarm_lines(plain, facts["tau"])[2:]  # the table, without the prose
    lines += ["", *extra_lines]
    lines += ["", *_figures(folds, s, out, TITLES[kind])]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ real time


REALTIME_SETS = {
    "condition_no_pedal": "Fig. 2.17: UA when no pedal is pressed",
    "condition_brake_pressed": "Fig. 2.18: UA while braking, brake at reduced effectiveness",
    "condition_gas_increasing": "Fig. 2.19: UA during a gas ramp",
    "normal_frequent": "Fig. 2.20: normal driving with frequent inputs (no fault)",
}


def realtime(sets: Sequence[Path], out: Path, weights: Path | None, seed: int = 0) -> str:
    """The four tests of 2.5.2 with a detector trained on other data."""
    from ua_sumo.detect.default import load_default
    from ua_sumo.detect.features import point_series
    from ua_sumo.detect.online import detect_trace

    model, card = load_default(weights)
    tau = model.features.point_interval_s
    lines = [
        "# UA detector, the real-time tests of section 2.5.2 (Figs. 2.17-2.20)",
        "",
        f"Detector: `{weights or 'ua_sumo/detect/default'}` trained on `{card.get('data')}` "
        f"(seed {card.get('seed')}, commit {card.get('commit')}); none of these episodes was "
        "seen in training. Each set: SUMO episodes, human driver, full vehicle; square-wave UA "
        "of 0.5 of pedal travel under the named condition (eq. 2.16). The dissertation: at least "
        "one warning per error and no false alarm in each of the four tests.",
        "",
        "| test | trials | errors | detected | DR (Wilson 95 %) | false alarms | FA per h "
        "(95 %) | median RT [s] | p95 RT [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    figs = []
    realtime_folds: list[FoldResult] = []
    for folder in sets:
        folder = Path(folder)
        trials = load_trials(folder)
        rows_per_point = round(tau / row_interval_s(trials[0].frame))
        series = [
            point_series(tr.frame, tr.oversampled, rows_per_point, model.features.smoothing)
            for tr in trials
        ]
        styles = known_styles(folder, sorted({tr.driver_id for tr in trials}))
        f = score_with_plain(
            series, model, tau, folder.name,
            [styles.get(tr.driver_id, "unknown") if styles else "unknown" for tr in trials],
        )  # fmt: skip
        realtime_folds.append(f)
        s = summarise([f], seed)
        lo, hi = s["dr_ci"]
        flo, fhi = s["fa_per_h_ci"]
        label = REALTIME_SETS.get(folder.name, folder.name)
        lines.append(
            f"| {label} | {len(trials)} | {f.errors} | {f.detected} | {_pct(s['dr'])} "
            f"({_pct(lo)}-{_pct(hi)}) | {f.false_alarms} | {s['fa_per_h']:.2f} "
            f"({flo:.2f}-{fhi:.2f}) | {_sec(s['rt_median'][0])} | {_sec(s['rt_p95'][0])} |"
        )
        # The figure: the trial with the most UA (or the first), as the loop would show it.
        ua_share = [float(tr.frame["ua_active"].mean()) for tr in trials]
        tr = trials[int(np.argmax(ua_share))]
        det = detect_trace(tr.frame, tr.oversampled, model, steps_per_point=rows_per_point)
        figs.append(_condition_figure(tr, det, out / f"{folder.name}.png", label))
    if any(f.errors for f in realtime_folds):
        lines += ["", "## Which errors are missed (all sets with UA)", ""]
        lines += miss_lines([f for f in realtime_folds if f.errors])
    alarms = false_alarm_lines(realtime_folds, tau)
    if alarms:
        lines += ["", "## Where the false alarms come from (all sets)", ""] + alarms
    for f in realtime_folds:
        paired = stage_lines([f], model.chain, seed)
        if paired:
            lines += ["", f"### {f.name}: with and without stages 4-5", ""] + paired[2:]
    lines += ["", *[f"![{p.stem}]({p.name})" for p in figs]]
    return "\n".join(lines) + "\n"


def _condition_figure(trial, det, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = trial.frame
    t = f["time_s"].to_numpy()
    fig, ax = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    ua = f["ua_active"].to_numpy(bool)
    for a in ax:
        for s0, s1 in _spans(t, ua):
            a.axvspan(s0, s1, color="m", alpha=0.15, lw=0)
    ax[0].plot(t, f["accel_mps2"], lw=0.8, label="acceleration (plant)")
    ax[0].set_ylabel("[m/s^2]")
    ax[1].plot(t, f["meas_accel_pedal"], label="gas pedal (driver)")
    ax[1].plot(t, f["meas_brake_pedal"], label="brake pedal")
    if "throttle" in f:
        ax[1].plot(t, f["throttle"], lw=0.8, ls="--", label="throttle (pedal + UA)")
    ax[1].set_ylabel("[0-1]")
    dec = det["seqdet_decided"].to_numpy(bool)
    ax[2].plot(t[dec], det["seqdet_score"].to_numpy()[dec], lw=0.8, label="peak score")
    thr = det["seqdet_peak_threshold"].iloc[0]
    ax[2].axhline(thr, color="k", ls=":", label=f"threshold {thr:.2f}")
    w = det["seqdet_warning"].to_numpy(bool)
    ax[2].plot(t[w], np.ones(w.sum()) * 1.05, "rv", label="warning")
    ax[2].set_ylim(-0.05, 1.15)
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.legend(loc="upper right", fontsize=7)
    ax[0].set_title(f"{title} (trial {trial.trial_id}; shaded: UA active)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _spans(t: np.ndarray, flag: np.ndarray) -> list[tuple[float, float]]:
    d = np.diff(np.concatenate([[False], flag, [False]]).astype(int))
    on, off = np.nonzero(d > 0)[0], np.nonzero(d < 0)[0]
    return [(t[a], t[min(b, len(t) - 1)]) for a, b in zip(on, off, strict=True)]


# ------------------------------------------------------------------------------ command


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ua_sumo.detect.sim_protocol", description=__doc__.split("\n\n")[0]
    )
    sub = ap.add_subparsers(dest="kind", required=True)
    for kind in ("split", "lodo", "loro", "style"):
        p = sub.add_parser(kind, help=TITLES[kind])
        p.add_argument("data_dir", type=Path)
        p.add_argument("--out", type=Path, required=True, help="report folder")
        p.add_argument("--rows-per-point", type=int, default=5)
        p.add_argument("--epochs", type=int, default=400)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--max-folds", type=int, default=None, help="run only the first N folds")
        p.add_argument("--peak-beta", type=float, default=1.0,
                       help="point-wise F-beta of the peak threshold")  # fmt: skip
        p.add_argument(
            "--peak-threshold",
            choices=PEAK_THRESHOLD_CHOICES,
            default="event",
            help="peak threshold choice (the other one is scored beside it)",
        )
        p.add_argument(
            "--cusum",
            choices=CUSUM_CHOICES,
            default="off",
            help="second warning path chosen on the validation trials (event) or none (off, "
            "the default, as the shipped detector); with it the chain without it is scored "
            "beside it",
        )
        if kind == "split":
            p.add_argument("--repeats", type=int, default=5)
            p.add_argument("--train-trials", type=int, default=100)
        if kind == "style":
            p.add_argument("--frequent-set", type=Path, default=None,
                           help="fault-free set of frequent drivers for false alarms")  # fmt: skip
    p = sub.add_parser("realtime", help="the four real-time tests of 2.5.2")
    p.add_argument("sets", type=Path, nargs="+", help="condition data-set folders")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--weights", type=Path, default=None, help="detector folder (default: shipped)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.kind == "realtime":
        text = realtime(args.sets, args.out, args.weights)
    else:
        setup = Setup(
            args.data_dir, args.rows_per_point, args.epochs, args.seed, args.peak_beta,
            args.peak_threshold, cusum=args.cusum,
        )  # fmt: skip
        folds, facts = run_folds(
            setup, args.kind, getattr(args, "repeats", 5), getattr(args, "train_trials", 100),
            args.max_folds,
        )  # fmt: skip
        extra: list[str] = []
        if args.kind == "style":
            styles = facts["styles"]
            n_freq = sum(v == "frequent" for v in styles.values())
            extra.append(f"Drivers: {len(styles) - n_freq} smooth, {n_freq} frequent.")
            if args.frequent_set is not None:
                extra += _frequent_set_lines(setup, facts, args.frequent_set)
        text = report(args.kind, folds, facts, setup, args.out, extra)
    (args.out / "REPORT.md").write_text(text)
    print(text)
    return 0


def _frequent_set_lines(setup: Setup, facts: dict, folder: Path) -> list[str]:
    """False alarms of the smooth-trained detector on a fault-free set of frequent drivers."""
    from ua_sumo.detect.features import point_series

    trials, tau, fp, sp, table = _load(setup)
    drivers = np.array([tr.driver_id for tr in trials])
    styles = facts["styles"]
    smooth = np.array([tr.trial_id for tr, d in zip(trials, drivers, strict=True)
                       if styles[int(d)] != "frequent"])  # fmt: skip
    model = train_sequential(
        table.select(smooth).series, fp, sp, setup.train_params(setup.seed)
    ).model
    other = load_trials(folder)
    series = [point_series(tr.frame, tr.oversampled, setup.rows_per_point, fp.smoothing)
              for tr in other]  # fmt: skip
    f = score_with_plain(series, model, tau, folder.name)
    lo, hi = poisson_interval(f.false_alarms, f.normal_hours)
    plain = f.extra.get("plain")
    return [
        "",
        f"On `{folder.name}` ({len(other)} fault-free trials of frequent drivers, "
        f"{f.normal_hours:.2f} h): {f.false_alarms} false alarms, "
        f"{f.false_alarms / f.normal_hours:.2f} per hour (95 %: {lo:.2f}-{hi:.2f})"
        + (f"; without stages 4-5 {plain.false_alarms}" if plain is not None else "")
        + "; the dissertation (Fig. 2.20): no false alarm.",
    ]


if __name__ == "__main__":
    raise SystemExit(main())
