"""The validation protocol of section 2.5.1 (Tables 2.4-2.6) as a command with a Markdown report.

    python -m ua_sumo.detect.protocol DATA_DIR --out REPORT.md [--repeats 30] [--train-trials 63]

Each repeat splits the trials at random (63 cars for training, the other 27 for the test in the
dissertation), trains the multilayer sequential detector (``train.py``) and scores it on the test
cars: the confusion table of Tables 2.4-2.5, DR_UA / DR_normal / DR_overall of 2.27-2.29 as mean
and standard deviation over the repeats (Table 2.6), the event detection rate and precision of
2.18-2.19, reaction times (2.30), false alarms per hour. The first repeat's split also gets the
point-wise baselines (Table 2.2), the rule search (Table 2.3), the threshold curves, the detection
rate over UA magnitude, and the false-nearest-neighbour test on MA (Fig. 2.13). The
dissertation's numbers stand beside ours. Seeds come from ``--seed`` through ``SeedSequence``.

Beyond the text: why UA points are missed (``miss_reason``), over all repeats. DR_UA (2.27) is
point-wise and the chain of 2.4.4 warns at MA peaks only, so a UA point is found only when it
is itself a rise-armed peak the classifiers pass; each UA point is put in the first stage of the
chain it fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ua_sumo.detect.baselines import run_baselines
from ua_sumo.detect.data import load_trials, point_table, row_interval_s, split_trials
from ua_sumo.detect.features import FeatureParams
from ua_sumo.detect.fnn import false_nearest_neighbours
from ua_sumo.detect.metrics import (
    bootstrap_median_interval,
    confusion,
    detection_by_magnitude,
    event_score,
    false_alarms_per_hour,
    reaction_times,
    threshold_curves,
    wilson_interval,
)
from ua_sumo.detect.rules import exhaustive_search, pareto_front
from ua_sumo.detect.sequential import (
    SequentialModel,
    SequentialParams,
    SeriesDetection,
    detect_series,
)
from ua_sumo.detect.train import TrainParams, train_sequential

DISSERTATION = {
    "table_2_2": {
        "KNN": (0.9919, 0.2595),
        "LDA": (0.9826, 0.2250),
        "Naive Bayes": (0.9782, 0.1087),
        "Random Forest": (0.9814, 0.2600),
        "MLP": (0.9323, 0.3934),
    },
    "table_2_3": ((0.1359, 0.6974), (0.3154, 0.3361), (0.9359, 0.0159)),
    "table_2_4": {"tp": 63, "fp": 3, "fn": 4, "tn": 8840},
    "table_2_6_independent": {
        "normal": (0.99, 0.0064),
        "ua": (0.93, 0.0234),
        "overall": (0.97, 0.0092),
    },  # fmt: skip
}
"""The dissertation's numbers the report sets beside ours (Tables 2.2-2.4, 2.6)."""


MISS_REASONS = (
    "warned",
    "MA fell at the point (it peaked before, or the car did not accelerate)",
    "MA still rising at the next point (the peak falls after the UA point)",
    "no rise above rise_min_mps2 to arm the peak test",
    "rise classifier below its threshold",
    "shift classifier vetoed (taken for a shift shock)",
    "peak classifier below its threshold",
)
"""The stages of the chain at which a UA point is found or lost, in the order tested."""


def miss_reason(ma: np.ndarray, det: SeriesDetection, model: SequentialModel, i: int) -> str:
    """Why UA point ``i`` of a series got its decision: the first of :data:`MISS_REASONS`
    the chain of 2.4.4 fails at (the chain warns at point i only when i is an MA peak,
    MA(i) >= MA(i-1) and MA(i) > MA(i+1), armed by a rise the rise classifier passed at
    one of the ``peak_window_points`` points up to i, passed by the shift stage if consulted,
    and with a peak-classifier output at or above its threshold)."""
    if det.warning[i]:
        return MISS_REASONS[0]
    n = len(ma)
    if i == 0 or i + 1 >= n or not (np.isfinite(ma[i - 1]) and np.isfinite(ma[i + 1])):
        return MISS_REASONS[3] if np.isnan(det.rise_prob[i]) else MISS_REASONS[6]
    if ma[i] < ma[i - 1]:
        return MISS_REASONS[1]
    if not ma[i] > ma[i + 1]:
        return MISS_REASONS[2]
    lo = max(0, i - model.chain.peak_window_points + 1)
    rise = det.rise_prob[lo : i + 1]
    if np.isnan(rise).all():
        return MISS_REASONS[3]
    if not np.nanmax(rise) >= model.rise.threshold:
        return MISS_REASONS[4]
    if np.isfinite(det.shift_prob[i]) and model.shift is not None:
        if det.shift_prob[i] < model.shift.threshold:
            return MISS_REASONS[5]
    return MISS_REASONS[6]


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.2f}%"


def _scores(series, model, trial_ids, tau):
    dets = [detect_series(s, model) for s in series]
    ua = np.concatenate([s.ua for s in series])
    warn = np.concatenate([d.warning for d in dets])
    score = np.concatenate([d.score for d in dets])
    trial = np.concatenate([np.full(len(s), t) for s, t in zip(series, trial_ids, strict=True)])
    t = np.concatenate([s.time_s for s in series])
    dec = np.concatenate([d.decision_time_s for d in dets])
    mag = np.concatenate([s.magnitude for s in series])
    rt = reaction_times(ua, warn, t, dec, trial, onset_offset_s=tau)
    reasons = [
        miss_reason(s.ma, d, model, int(i))
        for s, d in zip(series, dets, strict=True)
        for i in np.nonzero(s.ua)[0]
    ]
    return ua, warn, score, trial, rt, mag, reasons


def run_protocol(
    data_dir: Path,
    repeats: int,
    train_trials: int,
    seed: int,
    epochs: int,
    rows_per_point: int = 1,
    extras: bool = True,
) -> str:
    """Run the protocol and return the Markdown report."""
    trials = load_trials(data_dir)
    tau = round(row_interval_s(trials[0].frame) * rows_per_point, 9)
    fp = FeatureParams(point_interval_s=tau)
    sp = SequentialParams()
    table = point_table(trials, fp, rows_per_point)
    n_train = min(train_trials, len(trials) - 1)
    seeds = np.random.SeedSequence(seed).spawn(repeats)
    rows = []
    first = None
    for r, ss in enumerate(seeds):
        split_ss, train_ss = ss.spawn(2)
        tr_ids, te_ids = split_trials(table.trial, n_train, np.random.default_rng(split_ss))
        train, test = table.select(tr_ids), table.select(te_ids)
        tp = TrainParams(seed=int(train_ss.generate_state(1)[0]), epochs=epochs)
        model = train_sequential(train.series, fp, sp, tp).model
        ua, warn, score, trial, rt, mag, reasons = _scores(test.series, model, te_ids.tolist(), tau)
        c = confusion(ua, warn)
        e = event_score(ua, warn, trial)
        rows.append(
            {
                "confusion": c,
                "event": e,
                "fa_per_h": false_alarms_per_hour(ua, warn, tau),
                "rt": rt,
                "reasons": reasons,
                "ua_magnitude": mag[ua],
            }
        )
        if r == 0:
            first = (train, test, model, ua, warn, score, trial, mag)
    lines = [
        "# UA detector: the validation protocol of section 2.5.1",
        "",
        f"Data: `{data_dir.name}`, {len(trials)} trials of {len(table.trial) // len(trials)} "
        f"points at tau = {tau} s; {repeats} repeats of a random split, {n_train} trials for "
        f"training and {len(trials) - n_train} for the test (the dissertation: 90 cars x 330 "
        "points, 63 / 27, 30 repeats). Seed "
        f"{seed}; {epochs} training epochs.",
        "",
        "## Detection rates (2.27-2.29, Table 2.6): mean +- std over the repeats",
        "",
        "| detection rate | ours | dissertation (independent errors) |",
        "|---|---|---|",
    ]
    diss = DISSERTATION["table_2_6_independent"]
    for key, label, attr in (("normal", "Normal behavior", "dr_normal"),
                             ("ua", "Unintended acceleration", "dr_ua"),
                             ("overall", "Overall", "dr_overall")):  # fmt: skip
        vals = np.array([getattr(r["confusion"], attr) for r in rows], float)
        m, s = np.nanmean(vals), np.nanstd(vals)
        lines.append(
            f"| {label} | {_pct(m)} +- {_pct(s)} | {_pct(diss[key][0])} +- {_pct(diss[key][1])} |"
        )
    c0 = rows[0]["confusion"]
    d4 = DISSERTATION["table_2_4"]
    lines += [
        "",
        "## Confusion table of the first repeat (layout of Table 2.4)",
        "",
        c0.markdown(),
        f"Dissertation (Table 2.4): TP = {d4['tp']}, FP = {d4['fp']}, FN = {d4['fn']}, "
        f"TN = {d4['tn']}.",
        "",
        "## Events (2.18-2.19), reaction time (2.30), false alarms",
        "",
        "| repeat | errors | detected | DR (Wilson 95 %) | false alarms | precision | FA per h "
        "| median reaction time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(rows):
        e = r["event"]
        lo, hi = wilson_interval(e.n_detected, e.n_error)
        med = float(np.median(r["rt"])) if len(r["rt"]) else math.nan
        lines.append(
            f"| {i} | {e.n_error} | {e.n_detected} | {_pct(e.detection_rate)} "
            f"({_pct(lo)}-{_pct(hi)}) | {e.n_false_alarm} | {_pct(e.precision)} "
            f"| {r['fa_per_h']:.2f} | {med:.2f} |"
        )
    all_rt = np.concatenate([r["rt"] for r in rows]) if rows else np.array([])
    med, lo, hi = bootstrap_median_interval(all_rt, np.random.default_rng(seed))
    lines += [
        "",
        f"Reaction times over all repeats: {len(all_rt)} detected errors, median {med:.2f} s "
        f"(bootstrap 95 %: {lo:.2f}-{hi:.2f} s); the dissertation: 0.82 +- 0.19 s (Table 2.7, "
        "50 Hz simulator data). A warning is decided one point after the peak it is about.",
    ]
    lines += _miss_table(rows)
    if extras and first is not None:
        lines += _extras(first, table, tau, seed)
    return "\n".join(lines) + "\n"


def _miss_table(rows: list[dict]) -> list[str]:
    """UA points by the chain stage that found or lost them, over all repeats, with the
    median GP_err of each group."""
    reasons = [r for row in rows for r in row["reasons"]]
    mags = np.concatenate([row["ua_magnitude"] for row in rows]) if rows else np.array([])
    out = ["", "## Why UA points are missed (all repeats; DR_UA is point-wise)", "",
           f"{len(reasons)} UA points of the test trials; each is put in the first stage of the "
           "chain (2.4.4) it fails.", "",
           "| stage | UA points | share | median GP_err |", "|---|---|---|---|"]  # fmt: skip
    arr = np.array(reasons, dtype=object)
    for name in MISS_REASONS:
        sel = arr == name
        k = int(sel.sum())
        med = float(np.median(mags[sel])) if k else math.nan
        out.append(f"| {name} | {k} | {_pct(k / max(len(reasons), 1))} | {med:.2f} |")
    return out


def chain_reach(series, model: SequentialModel, dr_normal: float) -> tuple[float, float, float]:
    """What the chain of 2.4.4 can reach on ``series``: DR_UA (2.27) at the peak threshold
    that keeps DR_normal (2.28) at ``dr_normal`` (set on these points, an oracle), DR_UA with
    every rise-armed peak warned (rise, peak and shift thresholds 0: the chain's structure
    alone), and that setting's DR_normal."""

    def scores(m: SequentialModel) -> np.ndarray:
        return np.concatenate([detect_series(s, m).score for s in series])

    ua = np.concatenate([s.ua for s in series])
    open_peak = dataclasses.replace(model, peak=model.peak.with_threshold(0.0))
    sc = scores(open_peak)
    neg = np.sort(sc[~ua])[::-1]
    k = int(round((1.0 - dr_normal) * len(neg)))
    at = confusion(ua, sc > (neg[k] if k < len(neg) else 0.0))
    shift = model.shift.with_threshold(0.0) if model.shift is not None else None
    wide = dataclasses.replace(open_peak, rise=model.rise.with_threshold(0.0), shift=shift)
    every = confusion(ua, scores(wide) > 0.0)
    return at.dr_ua, every.dr_ua, every.dr_normal


def _extras(first, table, tau: float, seed: int) -> list[str]:
    train, test, model, ua, warn, score, trial, mag = first
    target = DISSERTATION["table_2_6_independent"]["normal"][0]
    at, every, every_normal = chain_reach(test.series, model, target)
    out = [
        "",
        "## First split: what the chain can reach (DR_UA is point-wise)",
        "",
        f"- at the dissertation's DR_normal ({_pct(target)}, the peak threshold set on these "
        f"test points): DR_UA {_pct(at)} (trained thresholds: {_pct(confusion(ua, warn).dr_ua)})",
        f"- every rise-armed MA peak warned (all thresholds 0): DR_UA {_pct(every)}, DR_normal "
        f"{_pct(every_normal)}: UA points that are no armed peak are out of the chain's reach",
    ]
    out += ["", "## First split: the detector over its peak threshold (ROC, DR-precision)", ""]
    th = np.linspace(0.05, 0.95, 10)
    cur = threshold_curves(ua, score, np.r_[th, model.peak.threshold], trial)
    out += ["| peak threshold | TPR (points) | FPR (points) | event DR | event precision |",
            "|---|---|---|---|---|"]  # fmt: skip
    for k in np.argsort(cur.thresholds):
        out.append(
            f"| {cur.thresholds[k]:.3f} | {_pct(cur.tpr[k])} | {_pct(cur.fpr[k])} "
            f"| {_pct(cur.event_detection_rate[k])} | {_pct(cur.event_precision[k])} |"
        )
    out += [
        "",
        f"Trained threshold {model.peak.threshold:.3f}; point ROC AUC over these thresholds "
        f"{cur.roc_auc:.3f} (the score is 0 away from rise-armed peaks).",
        "",
    ]
    out += ["## First split: detection rate over UA magnitude (Wilson 95 %)", "",
            "| GP_err | errors | detected | DR |", "|---|---|---|---|"]  # fmt: skip
    for b in detection_by_magnitude(ua, warn, mag, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], trial):
        lo, hi = b.interval
        out.append(
            f"| {b.low:.1f}-{b.high:.1f} | {b.n_error} | {b.n_detected} | "
            f"{_pct(b.detection_rate)} ({_pct(lo)}-{_pct(hi)}) |"
        )
    out += ["", "## First split: point-wise baselines (Table 2.2)", "",
            "| model | DR ours | precision ours | DR diss. | precision diss. |",
            "|---|---|---|---|---|"]  # fmt: skip
    for b in run_baselines(train, test, seed):
        d = DISSERTATION["table_2_2"][b.name]
        out.append(
            f"| {b.name} | {_pct(b.detection_rate)} | {_pct(b.precision)} | {_pct(d[0])} "
            f"| {_pct(d[1])} |"
        )
    res = exhaustive_search(
        test.series,
        np.linspace(-0.1, 0.3, 5),
        np.linspace(0.0, 0.3, 4),
        np.linspace(0.0, 4.0, 41),
        [1, 2, 3],
    )
    front = pareto_front(res)
    out += ["", f"## Rules 2.25-2.26: exhaustive search over {len(res)} settings (Table 2.3)", "",
            "The DR-precision front on the test trials (every setting no other beats in both):",
            "", "| a | b | c [m/s^2] | tau [points] | DR | precision |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    step = max(1, len(front) // 12)
    for r in front[::step]:
        out.append(
            f"| {r.rule.a:.2f} | {r.rule.b:.2f} | {r.rule.c:.2f} | {r.rule.tau_points} "
            f"| {_pct(r.detection_rate)} | {_pct(r.precision)} |"
        )
    out.append(
        "\nDissertation (Table 2.3): "
        + "; ".join(f"DR {_pct(d)} / precision {_pct(p)}" for d, p in DISSERTATION["table_2_3"])
    )
    ma = np.concatenate([s.ma for s in table.series])
    fnn = false_nearest_neighbours(ma, 6, delay=1, theiler=3)
    out += ["", "## False nearest neighbours of MA (Fig. 2.13)", "",
            "| d | " + " | ".join(str(d) for d in fnn.dimensions) + " |",
            "|---|" + "---|" * len(fnn.dimensions),
            "| FNN | " + " | ".join(_pct(f) for f in fnn.fraction) + " |", "",
            f"Embedding dimension at < 10 % false neighbours: {fnn.embedding_dimension(0.10)} "
            "(the dissertation: at least three)."]  # fmt: skip
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ua_sumo.detect.protocol", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("data_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="the Markdown report")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--train-trials", type=int, default=63)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=400)
    ap.add_argument("--rows-per-point", type=int, default=1)
    ap.add_argument("--no-extras", action="store_true", help="only the repeated split")
    args = ap.parse_args(argv)
    report = run_protocol(
        args.data_dir, args.repeats, args.train_trials, args.seed, args.epochs,
        args.rows_per_point, not args.no_extras,
    )  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
