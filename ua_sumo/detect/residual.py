"""Where the expected-acceleration residual comes from, before and after our additions.

    python -m ua_sumo.detect.residual DATA_DIR --out DIR [--seed N] [--train-trials N]

The cascade's fourth network (``sequential``: ``SequentialModel.expected``) predicts MA from the
driver's pedals, speed and gear ratio; UA is what it does not explain, so its residual
r = MA - MA_hat on normal driving is the noise every detector on it works against (the CUSUM
limit of ``limit`` is bound by it). This report trains that network alone on the training trials
of the 100/20 split the shipped detector uses (``train``: same split seed) and measures r on the
held-out trials' settled normal points (no UA in the point nor in the second before it):

* sigma and the lag-1 autocorrelation of r for each variant, with bootstrap 95 % intervals over
  the held-out trials: the dissertation's inputs (2.24 with GR) trained as before (400 full-batch
  Adam steps), the same inputs trained by mini-batches, and ours (the lagged pedals, RPM and
  every-point GR of ``features``);
* a decomposition against the plant's truth in the traces (``accel_mps2``, ``grade``): the error
  of measured MA itself (accelerometer noise after smoothing, GPS grade estimate) and the model
  error MA_true - MA_hat;
* r's mean square by driving condition (within 0.5 s of a gear change, launch, braking, gas
  changes, pedal released, ...): each condition's share of the points and of the squared error.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ua_sumo.constants import GRAVITY_MPS2
from ua_sumo.detect.data import Trial, load_trials, point_table, row_interval_s, split_trials
from ua_sumo.detect.features import FeatureParams, PointSeries, feature_matrix
from ua_sumo.detect.metrics import settled_normal
from ua_sumo.detect.sequential import Mlp, expected_inputs
from ua_sumo.detect.train import (
    TrainParams,
    _fit_regression,
    mlp_from_state,
    normal_points,
    params_for_interval,
)

SETTLE_S = 1.0
"""Normal points this soon after UA are left out [s] (as the network's training set)."""


@dataclass(frozen=True, slots=True)
class Variant:
    name: str
    features: FeatureParams
    train: TrainParams


def residual_stats(parts: Sequence[np.ndarray]) -> tuple[float, float]:
    """Standard deviation and lag-1 autocorrelation of residual series (NaN: left out; a pair
    counts when both of its points are known)."""
    vals = np.concatenate([p[np.isfinite(p)] for p in parts])
    pairs = np.concatenate([np.column_stack([p[:-1], p[1:]]) for p in parts if len(p) > 1])
    pairs = pairs[np.all(np.isfinite(pairs), axis=1)]
    if len(vals) < 3 or len(pairs) < 3:
        raise ValueError("too few residual points")
    return float(np.std(vals)), float(np.corrcoef(pairs.T)[0, 1])


def bootstrap_stats(
    parts: Sequence[np.ndarray], rng: np.random.Generator, n_boot: int = 400
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(value, low, high) of sigma and of the lag-1 autocorrelation, resampling series."""
    sd, rho = residual_stats(parts)
    boot = np.array(
        [residual_stats([parts[i] for i in rng.integers(0, len(parts), len(parts))])
         for _ in range(n_boot)]
    )  # fmt: skip
    lo, hi = np.percentile(boot, [2.5, 97.5], axis=0)
    return (sd, float(lo[0]), float(hi[0])), (rho, float(lo[1]), float(hi[1]))


def fit_expected(series: Sequence[PointSeries], fp: FeatureParams, tp: TrainParams) -> Mlp:
    """The expected-acceleration network fitted as ``train.train_sequential`` fits it (which
    holds its validation trials back; this takes every series given)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        seed = int(np.random.SeedSequence([tp.seed, 5]).generate_state(1)[0])
        x, y = normal_points(series, fp, tp.settle_s, tp.regression_points, seed)
        state, mean, scale = _fit_regression(x, y, tp, seed)
    finally:
        torch.set_num_threads(threads)
    return mlp_from_state(state, mean, scale, math.nan)


def residual_of(s: PointSeries, fp: FeatureParams, model: Mlp, settle_points: int) -> np.ndarray:
    """r = MA - MA_hat on the settled normal points of a series (NaN elsewhere)."""
    x = feature_matrix(s, fp)[:, expected_inputs(fp.names)]
    ok = np.all(np.isfinite(x), axis=1) & np.isfinite(s.ma) & settled_normal(s.ua, settle_points)
    r = np.full(len(s), np.nan)
    if ok.any():
        r[ok] = s.ma[ok] - model.logits(x[ok])
    return r


def true_ma(trial: Trial, rows_per_point: int, n_points: int) -> np.ndarray | None:
    """The plant's MA (dV/dt + g sin(true grade)) averaged over each point's section; None when
    the trace has no truth columns."""
    f = trial.frame
    if not {"accel_mps2", "grade"} <= set(f.columns):
        return None
    n = n_points * rows_per_point
    theta = np.arctan(f["grade"].to_numpy(float)[:n])
    ma = f["accel_mps2"].to_numpy(float)[:n] + GRAVITY_MPS2 * np.sin(theta)
    return ma.reshape(n_points, rows_per_point).mean(axis=1)


def _near(flags: np.ndarray, points: int) -> np.ndarray:
    return np.convolve(flags.astype(float), np.ones(2 * points + 1), mode="same") > 0


def conditions(trial: Trial, s: PointSeries, rows_per_point: int, tau: float) -> dict:
    """Boolean masks of driving conditions on the points of a series."""
    n = len(s)
    out: dict[str, np.ndarray] = {}
    if "gear" in trial.frame:
        g = trial.frame["gear"].to_numpy(float)[: n * rows_per_point].reshape(n, -1)
        changed = g.max(axis=1) != g.min(axis=1)
        out["within 0.5 s of a gear change"] = _near(changed, round(0.5 / tau))
    back = round(1.0 / tau)
    gas_step = np.zeros(n, dtype=bool)
    gas_step[back:] = np.abs(s.gp[back:] - s.gp[:-back]) > 0.1
    out["speed < 3 m/s (launch, creep)"] = s.speed_mps < 3.0
    out["braking (BP_d > 0.01)"] = s.bp > 0.01
    out["gas moved > 0.1 in the last 1 s"] = gas_step
    out["gas released (GP_d = 0)"] = s.gp <= 1e-3
    out["gas > 0.9"] = s.gp > 0.9
    quiet = np.ones(n, dtype=bool)
    for m in out.values():
        quiet &= ~m
    out["none of the above"] = quiet
    return out


def _fmt(v: tuple[float, float, float], digits: int = 3) -> str:
    return f"{v[0]:.{digits}f} ({v[1]:.{digits}f}-{v[2]:.{digits}f})"


def run(data_dir: Path, out: Path, seed: int, train_trials: int, rows_per_point: int,
        variants: Callable[[float], list[Variant]] | None = None) -> str:  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    trials = load_trials(data_dir)
    tau = round(row_interval_s(trials[0].frame) * rows_per_point, 9)
    chosen = (variants or default_variants)(tau)
    base_fp = chosen[0].features
    table = point_table(trials, base_fp, rows_per_point)
    split_seed, _ = np.random.SeedSequence(seed).spawn(2)
    train_ids, test_ids = split_trials(table.trial, train_trials, np.random.default_rng(split_seed))
    by_id = {tr.trial_id: (tr, s) for tr, s in zip(trials, table.series, strict=True)}
    train_series = [by_id[int(t)][1] for t in train_ids]
    test = [by_id[int(t)] for t in test_ids]
    settle = max(1, round(SETTLE_S / tau))
    rng = np.random.default_rng(seed)
    rows, residuals = [], {}
    for v in chosen:
        model = fit_expected(train_series, v.features, replace(v.train, seed=seed))
        res = [residual_of(s, v.features, model, settle) for _, s in test]
        residuals[v.name] = res
        sd, rho = bootstrap_stats(res, rng)
        rows.append(f"| {v.name} | {_fmt(sd)} | {_fmt(rho, 2)} |")
    lines = [
        "# The expected-acceleration residual r = MA - MA_hat",
        "",
        f"Data: `{data_dir.name}`, {len(trials)} trials; the network trained on {train_trials} "
        f"trials, r measured on the other {len(test_ids)} (split seed {seed}, the split of "
        f"`python -m ua_sumo.detect.train --seed {seed}`), settled normal points only "
        f"({SETTLE_S:g} s after UA left out). tau = {tau:g} s. Intervals: bootstrap 95 % over "
        "held-out trials.",
        "",
        "| expected-acceleration network | sigma of r [m/s^2] | lag-1 autocorrelation |",
        "|---|---|---|",
        *rows,
    ]
    truth = [true_ma(tr, rows_per_point, len(s)) for tr, s in test]
    if all(t is not None for t in truth):
        mask = [np.isfinite(r) for r in residuals[chosen[0].name]]
        meas = [
            np.where(m, s.ma - t, np.nan) for (_, s), t, m in zip(test, truth, mask, strict=True)
        ]
        sd, rho = bootstrap_stats(meas, rng)
        lines += [
            "",
            "Against the plant's truth (the traces' true acceleration and grade): measured MA - "
            f"true MA has sigma {_fmt(sd)} m/s^2 (lag-1 autocorrelation {_fmt(rho, 2)}); so the "
            "residual is model error, MA_true - MA_hat, not sensor noise:",
            "",
            "| network | sigma of MA_true - MA_hat [m/s^2] |",
            "|---|---|",
        ]
        for v in chosen:
            err = [r - e for r, e in zip(residuals[v.name], meas, strict=True)]
            lines.append(f"| {v.name} | {_fmt(bootstrap_stats(err, rng)[0])} |")
    lines += ["", "r by driving condition (a point may be in several; mean square and its share "
              "of the sum of squares):", ""]  # fmt: skip
    head = "| condition | share of points |"
    sep = "|---|---|"
    for v in chosen:
        head += f" rms r, {v.name} | share of squares |"
        sep += "---|---|"
    lines += [head, sep]
    conds = [conditions(tr, s, rows_per_point, tau) for tr, s in test]
    for name in conds[0]:
        cells = []
        n_all = n_in = 0
        for v in chosen:
            res = residuals[v.name]
            tot = sum(float(np.nansum(r**2)) for r in res)
            sel = np.concatenate(
                [r[c[name] & np.isfinite(r)] for r, c in zip(res, conds, strict=True)]
            )
            n_all = sum(int(np.isfinite(r).sum()) for r in res)
            n_in = len(sel)
            rms = math.sqrt(float(np.mean(sel**2))) if n_in else math.nan
            cells.append(f" {rms:.3f} | {float(np.sum(sel**2)) / tot:.2f} |")
        lines.append(f"| {name} | {n_in / max(n_all, 1):.3f} |" + "".join(cells))
    lines += ["", f"![residual autocorrelation]({_figure(residuals, tau, out).name})"]
    return "\n".join(lines) + "\n"


def default_variants(tau: float) -> list[Variant]:
    """Before (2.24 inputs, full-batch training), the training alone, and ours."""
    fp, _ = params_for_interval(tau)
    plain = replace(fp, lagged_pedal_taps=0, rpm_taps=0, dense_gear_ratio_taps=0)
    before = replace(TrainParams(), regression_batch_points=None, regression_epochs=400,
                     regression_points=20000)  # fmt: skip
    return [
        Variant("2.24 inputs, 400 full-batch steps (before)", plain, before),
        Variant("2.24 inputs, mini-batch training", plain, TrainParams()),
        Variant("ours: + lagged pedals, RPM, GR every point", fp, TrainParams()),
    ]


def _figure(residuals: dict, tau: float, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    lags = np.arange(0, 16)
    for name, parts in residuals.items():
        vals = np.concatenate([p[np.isfinite(p)] for p in parts])
        ax1.hist(vals, bins=np.linspace(-1, 1, 81), histtype="step", density=True, label=name)
        acf = []
        for k in lags:
            pairs = np.concatenate([np.column_stack([p[: len(p) - k], p[k:]]) for p in parts])
            pairs = pairs[np.all(np.isfinite(pairs), axis=1)]
            acf.append(np.corrcoef(pairs.T)[0, 1] if k else 1.0)
        ax2.plot(lags * tau, acf, marker=".", label=name)
    ax1.set_xlabel("r = MA - MA_hat [m/s^2]")
    ax1.set_ylabel("density")
    ax2.set_xlabel("lag [s]")
    ax2.set_ylabel("autocorrelation of r")
    ax2.axhline(0.0, color="0.6", lw=0.8)
    ax2.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path = out / "residual.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m ua_sumo.detect.residual", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("data_dir", type=Path, help="labelled simulator data set folder")
    ap.add_argument("--out", type=Path, required=True, help="report folder")
    ap.add_argument("--seed", type=int, default=0, help="split and training seed")
    ap.add_argument("--train-trials", type=int, default=100, help="training trials")
    ap.add_argument("--rows-per-point", type=int, default=5, help="trace rows per time point")
    args = ap.parse_args(argv)
    if args.rows_per_point < 1:
        raise SystemExit("--rows-per-point must be >= 1")
    text = run(args.data_dir, args.out, args.seed, args.train_trials, args.rows_per_point)
    (args.out / "REPORT.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
