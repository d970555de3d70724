"""The residual report's statistics, and what the expected network's lagged pedals add."""

from dataclasses import replace

import numpy as np
import pytest

from ua_sumo.detect.features import FeatureParams, PointSeries, lag_filter
from ua_sumo.detect.metrics import settled_normal
from ua_sumo.detect.residual import (
    bootstrap_stats,
    fit_expected,
    main,
    residual_of,
    residual_stats,
)
from ua_sumo.detect.train import TrainParams


def test_sigma_and_lag_one_autocorrelation_of_an_ar1_process():
    rng = np.random.default_rng(0)
    parts = []
    for _ in range(10):
        e = rng.standard_normal(3000)
        x = np.empty(3000)
        x[0] = e[0]
        for k in range(1, 3000):  # stationary AR(1), rho 0.6, unit variance
            x[k] = 0.6 * x[k - 1] + 0.8 * e[k]
        x[::50] = np.nan  # left-out points break pairs, not the estimate
        parts.append(x)
    sd, rho = residual_stats(parts)
    assert sd == pytest.approx(1.0, abs=0.03)
    assert rho == pytest.approx(0.6, abs=0.03)
    (s, lo, hi), (r, rlo, rhi) = bootstrap_stats(parts, np.random.default_rng(1), n_boot=100)
    assert (s, r) == (sd, rho) and lo < 1.0 < hi and rlo < 0.6 < rhi


def test_settled_normal_leaves_out_ua_and_the_points_after_it():
    ua = np.zeros(12, dtype=bool)
    ua[3:5] = True
    keep = settled_normal(ua, 2)
    assert keep.tolist() == [True] * 3 + [False] * 4 + [True] * 5


def _lagged_drive(n: int, seed: int) -> PointSeries:
    """A car whose MA is its gas pedal through a 0.5-s first-order lag (0.1-s points)."""
    rng = np.random.default_rng(seed)
    gp = np.repeat(rng.uniform(0, 1, n // 20 + 1), 20)[:n]
    ma = 2.0 * lag_filter(gp, 1 - np.exp(-0.1 / 0.5))
    return PointSeries(
        time_s=0.1 * np.arange(n), gp=gp, bp=np.zeros(n), engine_rpm=np.full(n, 2000.0),
        speed_mps=np.full(n, 15.0), long_accel_mps2=ma, grade_rad=np.zeros(n),
        ua=np.zeros(n, dtype=bool), magnitude=np.zeros(n),
    )  # fmt: skip


def test_the_lagged_pedal_explains_a_lagged_response():
    # Three delayed pedal samples 0.3 s apart see a 0.5-s lag's history only in part; the
    # pedal through the lag is the response itself. Switching the input off must show.
    train = [_lagged_drive(1500, s) for s in range(3)]
    test = [_lagged_drive(1500, 10)]
    ours = FeatureParams(point_interval_s=0.1, engine_lag_s=0.5, tap_spacing_points=3,
                         lagged_pedal_taps=1)  # fmt: skip
    plain = replace(ours, lagged_pedal_taps=0)
    tp = TrainParams(regression_epochs=30, regression_hidden=(8,))
    sigma = {}
    for name, fp in (("ours", ours), ("plain", plain)):
        model = fit_expected(train, fp, tp)
        sigma[name] = residual_stats([residual_of(s, fp, model, 10) for s in test])[0]
    assert sigma["ours"] < 0.5 * sigma["plain"]


def test_residual_report_on_a_small_set(tmp_path, drives_dir, steps_per_point):
    out = tmp_path / "report"
    args = [str(drives_dir), "--out", str(out), "--train-trials", "4",
            "--rows-per-point", str(steps_per_point)]  # fmt: skip
    assert main(args) == 0
    text = (out / "REPORT.md").read_text()
    assert "the network trained on 4 trials, r measured on the other 1" in text
    assert text.count("| 2.24 inputs") == 2 and "| ours: + lagged pedals" in text
    assert (out / "residual.png").stat().st_size > 0
