"""The protocol command of 2.5.1: a repeated split with the dissertation's numbers beside ours."""

import math
from types import SimpleNamespace

import numpy as np

from ua_sumo.detect.features import feature_matrix
from ua_sumo.detect.protocol import MISS_REASONS, chain_reach, main, miss_reason
from ua_sumo.detect.sequential import SeriesDetection, _peaks, _rise


def test_protocol_report_on_a_small_set(tmp_path, drives_dir, steps_per_point):
    out = tmp_path / "report.md"
    args = [str(drives_dir), "--out", str(out), "--repeats", "2",
            "--train-trials", "4", "--epochs", "40", "--rows-per-point", str(steps_per_point),
            "--no-extras"]  # fmt: skip
    assert main(args) == 0
    text = out.read_text()
    assert "5 trials of 600 points at tau = 0.1 s; 2 repeats" in text
    assert "| Unintended acceleration |" in text and "93.00% +- 2.34%" in text
    assert "TP = 63, FP = 3, FN = 4, TN = 8840" in text
    # One row per repeat in the events table.
    assert "\n| 0 | " in text and "\n| 1 | " in text and "\n| 2 | " not in text
    # Every UA point of the test trials is in one stage of the miss table.
    assert "## Why UA points are missed" in text


def test_miss_reason_names_the_stage_a_ua_point_fails():
    nan = math.nan
    model = SimpleNamespace(
        chain=SimpleNamespace(peak_window_points=2),
        rise=SimpleNamespace(threshold=0.5),
        shift=SimpleNamespace(threshold=0.4),
    )
    #             0    1    2    3    4    5    6    7    8    9
    ma = np.array([0.0, 1.0, 0.5, 0.6, 0.9, 0.2, 0.0, 0.4, 1.0, 0.3])
    rise = np.array([nan, 0.9, nan, nan, 0.2, nan, nan, 0.7, 0.8, nan])
    shift = np.full(10, nan)
    shift[8] = 0.1
    warning = np.zeros(10, dtype=bool)

    def reason(i, warn=warning, sh=shift):
        det = SeriesDetection(warn, np.zeros(10), np.full(10, nan), rise, sh)
        return miss_reason(ma, det, model, i)

    assert reason(2) == MISS_REASONS[1]  # MA fell
    assert reason(3) == MISS_REASONS[2]  # still rising at point 4
    assert reason(4) == MISS_REASONS[4]  # a peak armed only by a rise scored 0.2 < 0.5
    assert reason(8) == MISS_REASONS[5]  # armed, a shift near, vetoed
    no_shift = np.full(10, nan)
    assert reason(8, sh=no_shift) == MISS_REASONS[6]  # the peak classifier said no
    assert reason(1) == MISS_REASONS[6]  # rise 0.9 at the peak itself
    flat = ma.copy()
    rise_none = rise.copy()
    rise_none[[7, 8]] = nan
    det = SeriesDetection(warning, np.zeros(10), np.full(10, nan), rise_none, no_shift)
    assert miss_reason(flat, det, model, 8) == MISS_REASONS[3]  # nothing armed it
    warned = warning.copy()
    warned[8] = True
    assert reason(8, warn=warned) == MISS_REASONS[0]


def test_chain_reach_counts_the_rise_armed_peaks(table, trained):
    series = table.select(np.arange(4, 5)).series
    model = trained.model
    at, every, every_normal = chain_reach(series, model, 0.99)
    # With every threshold at 0 the chain warns at exactly the rise-armed MA peaks with a full
    # feature vector: count them independently.
    window = model.chain.peak_window_points
    hits = n_ua = n_fp = n_normal = 0
    for s in series:
        feats = feature_matrix(s, model.features)
        valid = np.all(np.isfinite(feats), axis=1)
        rise = _rise(s.ma, model.chain) & valid
        armed = np.array([rise[max(0, j - window + 1) : j + 1].any() for j in range(len(s))])
        warned = _peaks(s.ma) & armed & valid
        hits += int(np.sum(warned & s.ua))
        n_ua += int(s.ua.sum())
        n_fp += int(np.sum(warned & ~s.ua))
        n_normal += int((~s.ua).sum())
    assert n_ua > 0
    assert every == hits / n_ua
    assert every_normal == 1 - n_fp / n_normal
    assert at <= every
