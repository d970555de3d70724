"""The oracle comparison of item 7: restarting CUSUMs, calibration to a false-alarm count, the
known-size delays against Siegmund, the ratio intervals, and the command on scripted drives."""

import json
import math

import numpy as np
import pytest

from ua_sumo.detect import limit
from ua_sumo.detect.cusum import (
    CusumParams,
    alarm_indices,
    alarm_rate,
    alarms_over_thresholds,
    cusum,
    siegmund_arl0,
)

TAU = 0.1


def test_restarting_cusum_alarms_at_the_rate_one_over_arl0():
    # Renewal: alarms per sample -> 1 / ARL_0 (Siegmund 338.1 samples for delta = sigma, h = 4).
    # 200000 samples hold about 590 alarms (sd 4 %); Siegmund's approximation is within 2 %.
    p = CusumParams(1.0, 1.0, 4.0)
    rate = alarm_rate(p, 200_000, np.random.default_rng(11))
    assert rate == pytest.approx(1.0 / siegmund_arl0(p), rel=0.12)
    # Half the shift, the same threshold: Siegmund's ARL_0 is 738 samples (270 alarms).
    q = CusumParams(0.5, 1.0, 4.0)
    assert alarm_rate(q, 200_000, np.random.default_rng(12)) == pytest.approx(
        1.0 / siegmund_arl0(q), rel=0.2
    )


def test_threshold_grid_matches_the_single_cusum_and_restarts():
    rng = np.random.default_rng(4)
    r = 0.3 * rng.standard_normal(3000)
    r[1000:1100] += 0.6
    hs = np.array([2.0, 5.0, 9.0])
    flags = alarms_over_thresholds(r, 0.6, 0.3, hs)
    for j, h in enumerate(hs):
        p = CusumParams(0.6, 0.3, h)
        _, first = cusum(r, p)
        hits = np.nonzero(flags[:, j])[0]
        assert hits[0] == first  # same first alarm as the non-restarting statistic
        np.testing.assert_array_equal(hits, alarm_indices(r, p))
    counts = flags.sum(axis=0)
    assert counts[0] > counts[1] > counts[2] >= 1  # higher threshold, fewer alarms
    with pytest.raises(ValueError, match="positive"):
        alarms_over_thresholds(r, 0.6, 0.3, np.array([0.0]))


def _traces(rng, n_trials=6, n_points=4000, sigma=0.2, delta=0.6, onsets=(1200, 2800),
            length=30, our_delay_points=8):  # fmt: skip
    traces = []
    for _ in range(n_trials):
        r = sigma * rng.standard_normal(n_points)
        ua = np.zeros(n_points, dtype=bool)
        warn = np.zeros(n_points, dtype=bool)
        for a in onsets:
            ua[a : a + length] = True
            r[a : a + length] += delta
            warn[a + our_delay_points] = True
        t = TAU * np.arange(1, n_points + 1)
        traces.append(limit.Trace(t, ua, np.where(ua, 0.4, 0.0), r, warn, t.copy()))
    return traces


def test_oracle_on_gaussian_residuals_meets_the_iid_theory():
    rng = np.random.default_rng(1)
    sigma, delta = 0.2, 0.6
    traces = _traces(rng, sigma=sigma, delta=delta)
    p = limit.LimitParams(delta_grid_mps2=(0.3, 0.6, 1.2), h_grid=tuple(np.geomspace(1, 30, 60)))
    s, rho = limit.noise_sigma(traces, 30)
    assert s == pytest.approx(sigma, rel=0.03) and abs(rho) < 0.05
    events = limit.events_of(traces, TAU, p)
    assert len(events) == 12
    assert np.mean([e.delta for e in events]) == pytest.approx(
        delta, abs=0.05
    )  # about 3 sd of a 120-point mean
    # Ours: 8 points after the first UA point, counted from one tau before it (2.30).
    assert all(e.cascade_rt_s == pytest.approx(0.9) for e in events)
    sw = limit.sweep(traces, events, s, TAU, p)
    n_normal = sum(int(np.sum(~tr.ua)) for tr in traces)
    for count in (0, 10):
        o = limit.oracle_at(sw, events, count, p)
        assert o.false_alarms <= count and np.all(o.sizes == 0.6)
        # Known size 3 sigma: every event found; the delay within 30 % of Siegmund at the ARL_0
        # the count gives (the running statistic starts above zero, so a little shorter).
        assert np.isfinite(o.delays).all()
        theory = limit.iid_delay_s(delta, s, n_normal / max(count, 1), TAU)
        assert np.median(o.delays) == pytest.approx(theory, rel=0.3)
    # More false alarms allowed, shorter delays; flipping the fault off leaves nothing to find.
    d0 = np.median(limit.oracle_at(sw, events, 0, p).delays)
    d50 = np.median(limit.oracle_at(sw, events, 50, p).delays)
    assert d50 < d0
    quiet = _traces(np.random.default_rng(2), n_trials=2, delta=0.0)
    ev_q = limit.events_of(quiet, TAU, p)
    o_q = limit.oracle_at(limit.sweep(quiet, ev_q, s, TAU, p), ev_q, 0, p)
    assert np.isfinite(o_q.delays).sum() <= 1


def test_threshold_index_and_nearest_size():
    fa = np.array([9, 5, 2, 2, 0])
    assert limit.threshold_index(fa, 2) == 2
    assert limit.threshold_index(fa, 0) == 4
    assert limit.threshold_index(np.array([5, 3]), 1) == 1  # none reaches it: the highest
    grid = (0.1, 0.2, 0.4, 0.8)
    assert (
        limit.nearest_size(0.27, grid) == 1 and limit.nearest_size(0.29, grid) == 2
    )  # log midpoint 0.283
    assert limit.nearest_size(-1.0, grid) == 0 and limit.nearest_size(math.nan, grid) == 0
    assert limit.nearest_size(5.0, grid) == 3


def test_ratio_intervals_by_hand():
    ours = np.array([1.0, 2.0, np.nan, 4.0])
    oracle = np.array([0.5, 1.0, 1.0, np.nan])
    r = limit.ratio_intervals(ours, oracle, np.random.default_rng(0), 500)
    assert r["n_both"] == 2
    assert r["median_ratio"][0] == pytest.approx(2.0)  # 1 / 0.5 and 2 / 1
    assert r["median_ratio"][1] == r["median_ratio"][2] == pytest.approx(2.0)
    # median(1, 2, 4) / median(0.5, 1, 1) = 2 / 1.
    lo, hi = r["ratio_of_medians"][1:]
    assert r["ratio_of_medians"][0] == pytest.approx(2.0) and lo <= 2.0 <= hi


def test_command_on_scripted_drives(tmp_path, drives, steps_per_point):
    root = tmp_path / "scripted"
    ep = root / "episodes"
    ep.mkdir(parents=True)
    for i, tr in enumerate(drives[:3]):
        tr.frame.to_parquet(ep / f"ep{i:04d}.parquet")
        tr.oversampled.to_parquet(ep / f"ep{i:04d}.oversampled.parquet")
    out = tmp_path / "report"
    assert limit.main([str(root), "--out", str(out)]) == 0
    text = (out / "REPORT.md").read_text()
    assert "ratio of medians" in text and "0.82 (mean)" in text
    assert "3 trials (all)" in text and (out / "limit.png").stat().st_size > 0


def test_card_test_trials_are_used_when_the_set_is_the_cards(tmp_path):
    class T:
        def __init__(self, i):
            self.trial_id = i

    trials = [T(i) for i in range(5)]
    d = tmp_path / "simset"
    d.mkdir()
    (d / "run.json").write_text(json.dumps({"fingerprint": "abc"}))
    card = {"data": "simset", "data_run": {"fingerprint": "abc"}, "test_trials": [1, 3]}
    assert limit._test_trials(d, trials, card, False) == [1, 3]
    assert limit._test_trials(d, trials, card, True) == list(range(5))
    other = dict(card, data_run={"fingerprint": "xyz"})
    assert limit._test_trials(d, trials, other, False) == list(range(5))
