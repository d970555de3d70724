"""The limit to approach (issue item 7): our reaction time against the optimal known-size test.

    python -m ua_sumo.detect.limit DATA_DIR --out DIR [--weights DIR] [--all-trials]

On the same signals the cascade reads, the residual r = MA - MA_hat (the cascade's own expected-
acceleration network, ``SequentialModel.expected``: the acceleration the driver's pedals, speed and
gear ratio imply in normal driving) is the channel in which UA is a change in the mean. With the
fault's size known, Page's CUSUM for that change (``cusum``) is the optimal sequential test for
Gaussian i.i.d. noise (Lorden's minimax sense): no procedure with the same false-alarm rate has a
shorter worst-case delay. The report runs it as an oracle beside the cascade:

* the known size of event e is delta_e, the mean residual over the event's points from
  ``shift_window_s[0]`` to ``shift_window_s[1]`` after its onset (what the UA of that size did to
  the residual; more favourable to the CUSUM than any size it could know from GP_err alone);
* one CUSUM per value of a geometric grid of sizes; event e is scored by the grid CUSUM nearest
  delta_e; each restarts after an alarm and runs over the whole trials, UA and normal driving;
* its threshold is the lowest of a grid that gives no more false alarms (alarms on normal
  points, as 2.19 counts them) on these trials than the cascade gave ("equal false alarms per
  hour": the same count over the same hours), and for a sweep of other counts;
* delays are counted as 2.30 counts the cascade's: alarm point time - (onset point time - tau).

The ratio reported is our reaction time over the oracle's delay, per event detected by both
(median, bootstrap 95 % interval over events) and as a ratio of medians (bootstrap). The
residual's noise is not i.i.d. (smoothing and model error make it correlated), so the CUSUM is
the optimal test of the idealised model, applied to the real residual; its i.i.d. prediction
(Siegmund's ARL_1 at the same ARL_0) is printed beside it. The dissertation has no such limit;
its reaction time (Table 2.7: 0.82 s mean) and the issue's targets are printed beside ours.

Trials: those the detector's card lists as test trials when ``DATA_DIR`` is the data set it was
trained on (same name and fingerprint), else all trials (``--all-trials``: always all).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ua_sumo.detect.cusum import (
    CusumParams,
    alarms_over_thresholds,
    siegmund_arl1,
    threshold_for_arl0,
)
from ua_sumo.detect.data import load_trials, point_table, row_interval_s
from ua_sumo.detect.features import PointSeries, feature_matrix
from ua_sumo.detect.metrics import event_runs, settled_normal, wilson_interval
from ua_sumo.detect.sequential import SequentialModel, detect_series, residual_columns

DISSERTATION_RT_S = 0.82
"""Table 2.7, random split: mean reaction time 0.82 s (+- 0.19 s)."""
TARGET_RT_MEDIAN_S = 0.5
"""The issue's target for the median reaction time [s]."""


@dataclass(frozen=True, slots=True)
class LimitParams:
    """Grids and windows of the oracle comparison."""

    delta_grid_mps2: tuple[float, ...] = tuple(np.geomspace(0.05, 3.0, 16).round(4).tolist())
    """Sizes of the mean change the grid CUSUMs look for [m/s^2]."""
    h_grid: tuple[float, ...] = tuple(np.geomspace(0.25, 400.0, 80).round(4).tolist())
    """Thresholds searched for a false-alarm count [-]."""
    shift_window_s: tuple[float, float] = (0.2, 1.2)
    """Window after onset over which an event's known size delta_e is measured [s]."""
    settle_s: float = 3.0
    """Normal points this soon after UA are left out of the noise estimate sigma [s]."""
    sweep_counts: tuple[int, ...] = (0, 1, 2, 5, 10, 20, 50)
    """False-alarm counts of the sweep [-]."""
    n_boot: int = 2000
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.delta_grid_mps2 and min(self.delta_grid_mps2) > 0):
            raise ValueError("delta_grid_mps2 must hold positive sizes")
        if not (self.h_grid and min(self.h_grid) > 0):
            raise ValueError("h_grid must hold positive thresholds")
        a, b = self.shift_window_s
        if not 0 <= a < b:
            raise ValueError("shift_window_s must be (start, end) with 0 <= start < end")


@dataclass
class Trace:
    """One trial at the detector's points: residual, labels and the cascade's decisions."""

    time_s: np.ndarray
    ua: np.ndarray
    magnitude: np.ndarray
    residual: np.ndarray
    warning: np.ndarray
    decision_time_s: np.ndarray


@dataclass
class Event:
    trial: int
    first: int
    end: int
    magnitude: float
    delta: float
    """Known size: mean residual over the shift window [m/s^2]."""
    cascade_rt_s: float
    """The cascade's reaction time (2.30), NaN when missed [s]."""
    oracle_rt_s: float = math.nan
    oracle_delta: float = math.nan


def residual_series(series: PointSeries, model: SequentialModel) -> np.ndarray:
    """r = MA - MA_hat at every point (NaN where the inputs are not known yet)."""
    if model.expected is None:
        raise ValueError(
            "the detector has no expected-acceleration model (residual_taps = 0): the oracle "
            "needs its residual; train one with --residual-taps >= 1"
        )
    feats = feature_matrix(series, model.features)
    return residual_columns(feats, series.ma, model.expected, 1, 1, model.features.names)[:, 0]


def build_traces(series: Sequence[PointSeries], model: SequentialModel) -> list[Trace]:
    out = []
    for s in series:
        d = detect_series(s, model)
        out.append(
            Trace(s.time_s, s.ua, s.magnitude, residual_series(s, model), d.warning,
                  d.decision_time_s)
        )  # fmt: skip
    return out


def noise_sigma(traces: Sequence[Trace], settle_points: int) -> tuple[float, float]:
    """Standard deviation and lag-1 autocorrelation of the residual on settled normal points."""
    vals, lag = [], []
    for tr in traces:
        m = settled_normal(tr.ua, settle_points) & np.isfinite(tr.residual)
        vals.append(tr.residual[m])
        pair = m[1:] & m[:-1]
        lag.append(np.column_stack([tr.residual[:-1][pair], tr.residual[1:][pair]]))
    r = np.concatenate(vals)
    pairs = np.concatenate(lag)
    if len(r) < 10:
        raise ValueError("too few normal points to estimate the residual's noise")
    rho = float(np.corrcoef(pairs[:, 0], pairs[:, 1])[0, 1]) if len(pairs) > 2 else math.nan
    return float(np.std(r)), rho


def events_of(traces: Sequence[Trace], tau: float, p: LimitParams) -> list[Event]:
    a0 = round(p.shift_window_s[0] / tau)
    a1 = max(a0 + 1, round(p.shift_window_s[1] / tau))
    out = []
    for i, tr in enumerate(traces):
        for a, b in event_runs(tr.ua):
            win = tr.residual[a + a0 : min(a + a1, b)]
            win = win[np.isfinite(win)]
            delta = float(win.mean()) if len(win) else math.nan
            hits = np.nonzero(tr.warning[a:b])[0]
            rt = tr.decision_time_s[a + hits[0]] - (tr.time_s[a] - tau) if len(hits) else math.nan
            out.append(Event(i, a, b, float(tr.magnitude[a:b].max()), delta, float(rt)))
    return out


@dataclass
class Sweep:
    """Per grid size: false alarms and per-event delays of every threshold of the grid."""

    false_alarms: np.ndarray
    """(sizes, thresholds)."""
    delays: np.ndarray
    """(sizes, events, thresholds) [s], NaN where the event was not detected."""


def sweep(traces: Sequence[Trace], events: Sequence[Event], sigma: float, tau: float,
          p: LimitParams) -> Sweep:  # fmt: skip
    h = np.asarray(p.h_grid)
    deltas = p.delta_grid_mps2
    fa = np.zeros((len(deltas), len(h)), dtype=np.int64)
    delays = np.full((len(deltas), len(events), len(h)), np.nan)
    by_trial: dict[int, list[int]] = {}
    for e_idx, ev in enumerate(events):
        by_trial.setdefault(ev.trial, []).append(e_idx)
    for d_idx, delta in enumerate(deltas):
        for t_idx, tr in enumerate(traces):
            flags = alarms_over_thresholds(tr.residual, delta, sigma, h)
            fa[d_idx] += np.sum(flags & ~tr.ua[:, None], axis=0)
            for e_idx in by_trial.get(t_idx, []):
                ev = events[e_idx]
                seg = flags[ev.first : ev.end]
                any_hit = seg.any(axis=0)
                first = np.argmax(seg, axis=0)
                t_alarm = tr.time_s[ev.first + first]
                d = t_alarm - (tr.time_s[ev.first] - tau)
                delays[d_idx, e_idx] = np.where(any_hit, d, np.nan)
    return Sweep(fa, delays)


def threshold_index(false_alarms: np.ndarray, count: int) -> int:
    """Index of the lowest threshold whose false-alarm count is at most ``count`` (the last,
    highest one when none is)."""
    ok = np.nonzero(false_alarms <= count)[0]
    return int(ok[0]) if len(ok) else len(false_alarms) - 1


def nearest_size(delta: float, grid: Sequence[float]) -> int:
    """Grid index nearest ``delta`` in log scale (the smallest for delta <= its value)."""
    g = np.asarray(grid)
    if not math.isfinite(delta) or delta <= g[0]:
        return 0
    return int(np.argmin(np.abs(np.log(g) - math.log(delta))))


@dataclass
class OracleAt:
    """The oracle at one false-alarm count."""

    count: int
    false_alarms: int
    """The largest false-alarm count among the grid CUSUMs used (<= count unless none could)."""
    delays: np.ndarray
    """Per event [s], NaN: missed."""
    sizes: np.ndarray = field(default_factory=lambda: np.array([]))


def oracle_at(sw: Sweep, events: Sequence[Event], count: int, p: LimitParams) -> OracleAt:
    delays = np.full(len(events), np.nan)
    sizes = np.full(len(events), np.nan)
    used_fa = 0
    for e_idx, ev in enumerate(events):
        d_idx = nearest_size(ev.delta, p.delta_grid_mps2)
        h_idx = threshold_index(sw.false_alarms[d_idx], count)
        used_fa = max(used_fa, int(sw.false_alarms[d_idx, h_idx]))
        delays[e_idx] = sw.delays[d_idx, e_idx, h_idx]
        sizes[e_idx] = p.delta_grid_mps2[d_idx]
    return OracleAt(count, used_fa, delays, sizes)


def ratio_intervals(ours: np.ndarray, oracle: np.ndarray, rng: np.random.Generator,
                    n_boot: int) -> dict:  # fmt: skip
    """Median of the per-event ratios (events both found) and the ratio of the medians (each
    over the events it found), with percentile-bootstrap 95 % intervals over events."""
    ours = np.asarray(ours, float)
    oracle = np.asarray(oracle, float)
    both = np.isfinite(ours) & np.isfinite(oracle) & (oracle > 0)
    n = len(ours)
    out = {"n_both": int(both.sum())}
    r = ours[both] / oracle[both]
    if len(r):
        idx = rng.integers(0, len(r), size=(n_boot, len(r)))
        meds = np.median(r[idx], axis=1)
        out["median_ratio"] = (float(np.median(r)), *np.quantile(meds, [0.025, 0.975]).tolist())
    else:
        out["median_ratio"] = (math.nan, math.nan, math.nan)
    if np.isfinite(ours).any() and np.isfinite(oracle).any():
        idx = rng.integers(0, n, size=(n_boot, n))
        a, b = ours[idx], oracle[idx]
        keep = np.isfinite(a).any(axis=1) & np.isfinite(b).any(axis=1)
        boots = np.nanmedian(a[keep], axis=1) / np.nanmedian(b[keep], axis=1)
        point = float(np.nanmedian(ours) / np.nanmedian(oracle))
        out["ratio_of_medians"] = (point, *np.quantile(boots, [0.025, 0.975]).tolist())
    else:
        out["ratio_of_medians"] = (math.nan, math.nan, math.nan)
    return out


def _median_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int) -> tuple[float, float, float]:
    v = np.asarray(x, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return (math.nan, math.nan, math.nan)
    idx = rng.integers(0, len(v), size=(n_boot, len(v)))
    lo, hi = np.quantile(np.median(v[idx], axis=1), [0.025, 0.975])
    return (float(np.median(v)), float(lo), float(hi))


def iid_delay_s(delta: float, sigma: float, arl0_points: float, tau: float) -> float:
    """Siegmund's delay of the optimal test at ARL_0 for i.i.d. noise [s]."""
    if not (delta > 0 and arl0_points > 1):
        return math.nan
    snr = delta / sigma
    h = threshold_for_arl0(arl0_points, snr)
    return siegmund_arl1(CusumParams(snr, 1.0, h)) * tau


# ------------------------------------------------------------------------------ the report


def _test_trials(data_dir: Path, trials, card: dict, all_trials: bool) -> list[int]:
    ids = [tr.trial_id for tr in trials]
    if all_trials or card.get("data") != data_dir.name:
        return ids
    run = data_dir / "run.json"
    fp = json.loads(run.read_text()).get("fingerprint") if run.is_file() else None
    if fp is None or fp != (card.get("data_run") or {}).get("fingerprint"):
        return ids
    test = [t for t in ids if t in set(card.get("test_trials", []))]
    return test or ids


def _fmt_ci(v: tuple[float, float, float], unit: str = "") -> str:
    if not math.isfinite(v[0]):
        return "n/a"
    return f"{v[0]:.2f}{unit} ({v[1]:.2f}-{v[2]:.2f})"


def run(data_dir: Path, out: Path, weights: Path | None, all_trials: bool,
        p: LimitParams) -> str:  # fmt: skip
    from ua_sumo.detect.default import load_default

    model, card = load_default(weights)
    tau = model.features.point_interval_s
    trials = load_trials(data_dir)
    rows_per_point = round(tau / row_interval_s(trials[0].frame))
    ids = _test_trials(data_dir, trials, card, all_trials)
    chosen = [tr for tr in trials if tr.trial_id in set(ids)]
    table = point_table(chosen, model.features, rows_per_point)
    traces = build_traces(table.series, model)
    settle = round(p.settle_s / tau)
    sigma, rho = noise_sigma(traces, settle)
    events = events_of(traces, tau, p)
    if not events:
        raise ValueError(f"{data_dir} holds no UA event in the trials used")
    n_normal = int(sum(np.sum(~tr.ua) for tr in traces))
    hours = n_normal * tau / 3600.0
    casc_fa = int(sum(np.sum(tr.warning & ~tr.ua) for tr in traces))
    sw = sweep(traces, events, sigma, tau, p)
    rng = np.random.default_rng(p.seed)
    ours = np.array([e.cascade_rt_s for e in events])
    at_ours = oracle_at(sw, events, casc_fa, p)
    for e, d, s in zip(events, at_ours.delays, at_ours.sizes, strict=True):
        e.oracle_rt_s, e.oracle_delta = float(d), float(s)
    ratios = ratio_intervals(ours, at_ours.delays, rng, p.n_boot)
    n_ev = len(events)
    k_ours, k_or = int(np.isfinite(ours).sum()), int(np.isfinite(at_ours.delays).sum())
    deltas = np.array([e.delta for e in events])
    med_delta = float(np.nanmedian(deltas))

    def dr(k: int) -> str:
        lo, hi = wilson_interval(k, n_ev)
        return f"{100 * k / n_ev:.1f} % ({100 * lo:.1f}-{100 * hi:.1f}); {k} of {n_ev}"

    which = "the card's test trials" if len(chosen) < len(trials) else "all"
    command = f"python -m ua_sumo.detect.limit {data_dir} --out {out}"
    rt_ours = _fmt_ci(_median_ci(ours, rng, p.n_boot))
    lines = [
        "# The limit to approach: the cascade against the optimal known-size test",
        "",
        f"Data: `{data_dir.name}`, {len(chosen)} trials ({which}), "
        f"{n_ev} UA events, {hours:.2f} h of normal driving, points every {tau} s. Detector: "
        f"`{weights or 'ua_sumo/detect/default'}` (trained on `{card.get('data')}`, seed "
        f"{card.get('seed')}). Residual r = MA - MA_hat of the detector's expected-acceleration "
        f"network: sigma = {sigma:.3f} m/s^2 on normal points ({p.settle_s} s after UA left out), "
        f"lag-1 autocorrelation {rho:.2f} (not i.i.d.). Known size delta_e: mean r from "
        f"{p.shift_window_s[0]} to {p.shift_window_s[1]} s after onset (median over events "
        f"{med_delta:.2f} m/s^2). Command: `{command}`.",
        "",
        "## At the cascade's false-alarm count",
        "",
        f"The cascade gave {casc_fa} false alarms (normal points with a warning, 2.19) in "
        f"{hours:.2f} h = {casc_fa / hours:.2f} per hour; every grid CUSUM used here gave at most "
        f"{at_ours.false_alarms} on the same points.",
        "",
        "| figure | cascade (ours) | optimal CUSUM, size known | ratio ours / CUSUM | "
        "dissertation | target |",
        "|---|---|---|---|---|---|",
        f"| event detection rate (2.18) | {dr(k_ours)} | {dr(k_or)} | - | 97.2 % | >= 99 % |",
        f"| reaction time, median [s] (bootstrap 95 %) | {rt_ours} "
        f"| {_fmt_ci(_median_ci(at_ours.delays, rng, p.n_boot))} "
        f"| ratio of medians {_fmt_ci(ratios['ratio_of_medians'])} "
        f"| {DISSERTATION_RT_S} (mean) | <= {TARGET_RT_MEDIAN_S} |",
        f"| per-event ratio, median over the {ratios['n_both']} events both found | - | - "
        f"| {_fmt_ci(ratios['median_ratio'])} | - | - |",
        f"| i.i.d. theory (Siegmund ARL_1 at the same ARL_0, median delta_e) | - | "
        f"{_sec(iid_delay_s(med_delta, sigma, n_normal / max(casc_fa, 1), tau))} | - | - | - |",
        "",
        "## Sweep over the false-alarm count",
        "",
        "| false alarms on these trials | per hour | CUSUM DR | CUSUM median delay [s] (95 %) "
        "| i.i.d. theory [s] | cascade median RT / CUSUM median delay (95 %) |",
        "|---|---|---|---|---|---|",
    ]
    curve = []
    for count in sorted(set(p.sweep_counts) | {casc_fa}):
        o = oracle_at(sw, events, count, p)
        k = int(np.isfinite(o.delays).sum())
        med = _median_ci(o.delays, rng, p.n_boot)
        r = ratio_intervals(ours, o.delays, rng, p.n_boot)["ratio_of_medians"]
        theory = iid_delay_s(med_delta, sigma, n_normal / max(count, 1), tau)
        curve.append((count / hours, med, k / n_ev))
        lines.append(
            f"| {count} (used {o.false_alarms}) | {count / hours:.2f} | {dr(k)} | "
            f"{_fmt_ci(med)} | {_sec(theory)} | {_fmt_ci(r)} |"
        )
    lines += ["", "## Events", "", "| trial | onset [s] | GP_err | delta_e [m/s^2] | "
              "cascade RT [s] | CUSUM delay [s] |", "|---|---|---|---|---|---|"]  # fmt: skip
    for e in events:
        lines.append(
            f"| {ids[e.trial]} | {traces[e.trial].time_s[e.first]:.1f} | {e.magnitude:.2f} | "
            f"{e.delta:.2f} | {_sec(e.cascade_rt_s)} | {_sec(e.oracle_rt_s)} |"
        )
    out.mkdir(parents=True, exist_ok=True)
    lines += ["", f"![limit]({_figure(events, curve, casc_fa / hours, ours, rng, p, out).name})"]
    return "\n".join(lines) + "\n"


def _sec(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.2f}"


def _figure(events, curve, our_rate, ours, rng, p: LimitParams, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    rate = np.array([c[0] for c in curve])
    med = np.array([c[1] for c in curve])
    x = np.maximum(rate, 0.05)
    ax[0].errorbar(x, med[:, 0], yerr=[med[:, 0] - med[:, 1], med[:, 2] - med[:, 0]], fmt="o-",
                   capsize=3, label="optimal CUSUM, size known")  # fmt: skip
    m = _median_ci(ours, rng, p.n_boot)
    ax[0].errorbar([max(our_rate, 0.05)], [m[0]], yerr=[[m[0] - m[1]], [m[2] - m[0]]], fmt="rs",
                   capsize=3, label="cascade (ours)")  # fmt: skip
    ax[0].axhline(DISSERTATION_RT_S, color="k", ls="--", lw=0.8, label="dissertation 0.82 s")
    ax[0].set_xscale("log")
    ax[0].set_xlabel("false alarms per hour of normal driving (0 drawn at 0.05)")
    ax[0].set_ylabel("median delay [s] (bootstrap 95 %)")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].plot(x, [c[2] for c in curve], "o-", label="CUSUM")
    ax[1].axhline(np.isfinite(ours).mean(), color="r", ls=":", label="cascade")
    ax[1].set_xscale("log")
    ax[1].set_ylim(0, 1.05)
    ax[1].set_xlabel("false alarms per hour")
    ax[1].set_ylabel("event detection rate")
    ax[1].legend(fontsize=7, loc="lower right")
    a = np.array([e.cascade_rt_s for e in events])
    b = np.array([e.oracle_rt_s for e in events])
    both = np.isfinite(a) & np.isfinite(b)
    ax[2].plot(b[both], a[both], "o", ms=4)
    hi = float(np.nanmax(np.concatenate([a, b, [1.0]])))
    ax[2].plot([0, hi], [0, hi], "k--", lw=0.8, label="equal")
    ax[2].set_xlabel("CUSUM delay [s]")
    ax[2].set_ylabel("cascade reaction time [s]")
    ax[2].legend(fontsize=7, loc="upper left")
    ax[2].set_title("events both found, at the cascade's false alarms", fontsize=9)
    fig.tight_layout()
    path = out / "limit.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ua_sumo.detect.limit", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("data_dir", type=Path, help="labelled simulator data set folder")
    ap.add_argument("--out", type=Path, required=True, help="report folder")
    ap.add_argument("--weights", type=Path, default=None, help="detector folder (default: shipped)")
    ap.add_argument("--all-trials", action="store_true", help="use every trial of the set")
    args = ap.parse_args(argv)
    text = run(args.data_dir, args.out, args.weights, args.all_trials, LimitParams())
    (args.out / "REPORT.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
