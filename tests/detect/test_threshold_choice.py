"""The peak threshold chosen by event-level measures (2.18-2.19) on the online chain."""

import math
from dataclasses import replace

import numpy as np
import pytest

from ua_sumo.detect.cusum import alarm_flags
from ua_sumo.detect.metrics import event_f_beta
from ua_sumo.detect.sequential import SequentialParams, detect_series
from ua_sumo.detect.train import (
    PeakCandidates,
    TrainParams,
    alarm_trial,
    choose_peak_threshold,
    f1_threshold,
    params_for_interval,
    peak_candidates,
    replay_warnings,
    threshold_point,
    train_sequential,
    with_alarms,
)


def test_event_f_beta_is_the_f_beta_of_detection_rate_and_precision():
    # 6 of 10 errors, 2 false alarms: R = 0.6, P = 0.75.
    assert event_f_beta(6, 10, 2, 1.0) == pytest.approx(2 * 0.75 * 0.6 / 1.35)  # 0.667
    assert event_f_beta(6, 10, 2, math.sqrt(0.5)) == pytest.approx(9 / 13)
    assert event_f_beta(6, 10, 2, math.sqrt(0.5)) == pytest.approx(
        1.5 * 0.75 * 0.6 / (0.5 * 0.75 + 0.6)
    )
    assert event_f_beta(0, 10, 3, 1.0) == 0.0
    assert math.isnan(event_f_beta(0, 0, 3, 1.0))
    # Near the corner, one false alarm costs 1 / beta^2 = 2 missed errors at beta^2 = 0.5.
    b = math.sqrt(0.5)
    one_fa = event_f_beta(100, 100, 1, b)
    assert event_f_beta(98, 100, 0, b) == pytest.approx(one_fa, abs=2e-4)
    assert event_f_beta(99, 100, 0, b) > one_fa + 3e-3
    with pytest.raises(ValueError, match="beta"):
        event_f_beta(1, 2, 0, 0.0)


def _cands(points, scores, errors, ma=None, n_error=2, normal=36000):
    n = len(points)
    return PeakCandidates(
        np.asarray(points), np.asarray(scores, float),
        np.asarray(ma if ma is not None else np.ones(n), float), np.ones(n, dtype=bool),
        np.asarray(errors), n_error, normal,
    )  # fmt: skip


# Two errors (0 and 1); peaks scored 0.9 and 0.6 in them, normal peaks at 0.95, 0.7 and 0.2.
HAND = _cands([5, 20, 40, 50, 60], [0.9, 0.6, 0.7, 0.95, 0.2], [0, 1, -1, -1, -1])


def test_threshold_point_counts_errors_and_false_alarms_by_hand():
    b = math.sqrt(0.5)
    pt = threshold_point([HAND], 0.65, 0, None, b, 0.1)  # warns at 0.9, 0.7, 0.95
    assert (pt.errors, pt.detected, pt.false_alarms) == (2, 1, 2)
    assert pt.normal_hours == pytest.approx(1.0)
    assert pt.f_beta == pytest.approx(1.5 / (1 + 1 + 2))
    # Two warnings in one error count it once.
    twice = _cands([5, 6], [0.9, 0.9], [0, 0], n_error=1)
    assert threshold_point([twice], 0.5, 0, None, 1.0, 0.1).detected == 1


def test_the_event_choice_takes_the_best_f_beta_between_candidate_scores():
    # Descending: 0.95 -> F 0; 0.9 -> D 1, FA 1, F 1.5/3; 0.7 -> D 1, FA 2, F 1.5/4;
    # 0.6 -> D 2, FA 2, F 3/5 (best); 0.2 -> D 2, FA 3, F 3/6.
    best, sweep = choose_peak_threshold([HAND], 0, None, math.sqrt(0.5), 0.1)
    assert [p.threshold for p in sweep] == [0.95, 0.9, 0.7, 0.6, 0.2]
    assert [p.f_beta for p in sweep] == pytest.approx([0.0, 0.5, 0.375, 0.6, 0.5])
    assert (best.detected, best.false_alarms) == (2, 2)
    assert best.threshold == pytest.approx(0.4)  # halfway between 0.6 and the next lower 0.2
    # beta decides: errors at 0.9 and 0.5, a normal peak at 0.7. F1: 0.9 -> 2/3, 0.5 -> 4/5;
    # beta = 0.5 (a false alarm costs 4 misses): 0.9 -> 1.25/1.5, 0.5 -> 2.5/3.5.
    b = _cands([5, 20, 40], [0.9, 0.5, 0.7], [0, 1, -1])
    best_1, _ = choose_peak_threshold([b], 0, None, 1.0, 0.1)
    assert best_1.detected == 2 and best_1.threshold == 0.5  # the lowest score: none below
    best_p, _ = choose_peak_threshold([b], 0, None, 0.5, 0.1)
    assert best_p.detected == 1 and best_p.threshold == pytest.approx(0.8)  # (0.7 + 0.9) / 2
    # Ties: the highest threshold (fewer warnings for the same score).
    tie = _cands([5, 30], [0.9, 0.5], [0, -1], n_error=1)  # 0.5 adds a false alarm only
    best_t, _ = choose_peak_threshold([tie], 0, None, 1.0, 0.1)
    assert best_t.false_alarms == 0 and best_t.threshold == pytest.approx(0.7)
    assert choose_peak_threshold([_cands([], [], [], n_error=0)], 0, None, 1.0, 0.1) is None


def test_the_hold_off_decides_which_repeats_count():
    # A repeat 3 points after a warned peak inside its error's after-effects, on normal points.
    c = _cands([10, 13, 40], [0.9, 0.8, 0.85], [0, -1, -1], ma=[2.0, 2.1, 1.0], n_error=1)
    assert threshold_point([c], 0.5, 0, None, 1.0, 0.1).false_alarms == 2  # no hold
    assert threshold_point([c], 0.5, 5, None, 1.0, 0.1).false_alarms == 1  # repeat held off
    assert threshold_point([c], 0.5, 5, 0.05, 1.0, 0.1).false_alarms == 2  # re-armed: higher
    assert threshold_point([c], 0.5, 5, 0.2, 1.0, 0.1).false_alarms == 1
    # Only a warning that stands restarts the hold: 40 is 27 points after 13, so 30 holds it.
    assert threshold_point([c], 0.5, 30, None, 1.0, 0.1).false_alarms == 0
    # The hold follows the threshold: at 0.85 the 0.8 peak no longer starts anything.
    assert replay_warnings(c, 0.85, 30, None).tolist() == [True, False, False]


def test_replay_equals_the_chain_at_every_threshold(table, trained):
    """The replay over the candidates gives the chain's warnings (ChainState, hold-off and its
    re-arm acting) at each peak threshold, point for point."""
    chain = replace(trained.model.chain, hold_s=2.0, hold_rearm_mps2=0.1)
    model = replace(trained.model, chain=chain)
    tau = model.features.point_interval_s
    n_cmp = n_held = 0
    for s in table.series:
        c = peak_candidates(s, model)
        for thr in np.unique(np.quantile(c.score, [0.0, 0.3, 0.6, 0.9])) if len(c.score) else []:
            warn = detect_series(s, replace(model, peak=model.peak.with_threshold(thr))).warning
            replay = replay_warnings(c, thr, chain.hold_points(tau), chain.hold_rearm_mps2)
            expect = np.zeros(len(s), dtype=bool)
            expect[c.point[replay]] = True
            np.testing.assert_array_equal(warn, expect)
            n_cmp += 1
            n_held += int(np.sum((c.score >= thr) & ~replay))
    assert n_cmp >= 10 and n_held >= 1  # the hold acted somewhere


def test_flipping_the_choice_moves_the_peak_threshold(table, feature_params, trained):
    train = table.select(np.arange(4))
    point = trained  # the fixture: TrainParams(epochs=150), the point-wise choice
    trained = train_sequential(train.series, feature_params, SequentialParams(),
                               TrainParams(epochs=150, peak_threshold_choice="event"))  # fmt: skip
    sel = trained.selection
    assert sel["chosen"] == "event" and point.selection["chosen"] == "point"
    # The same networks and validation counts either way; only the peak threshold moves.
    assert sel["event"] == point.selection["event"] and sel["point"] == point.selection["point"]
    for key, v in trained.states["peak"]["state"].items():
        assert np.array_equal(v.numpy(), point.states["peak"]["state"][key].numpy())
    assert trained.model.peak.threshold == sel["event"]["threshold"]
    assert point.model.peak.threshold == sel["point"]["threshold"]
    assert trained.model.peak.threshold != point.model.peak.threshold
    assert trained.model.rise.threshold == point.model.rise.threshold
    assert sel["event"]["f_beta"] >= sel["point"]["f_beta"]
    with pytest.raises(ValueError, match="peak_threshold_choice"):
        TrainParams(peak_threshold_choice="f1")


def test_point_choice_is_the_point_wise_f_beta():
    prob = np.array([0.1, 0.4, 0.6, 0.8, 0.9])
    y = np.array([False, True, False, True, True])
    assert f1_threshold(prob, y) == 0.4  # F1 6/7 at 0.4 against 4/5 at 0.8
    assert f1_threshold(prob, y, 0.5) == 0.8  # F_0.5 2.5/2.75 at 0.8 against 3.75/4.75


@pytest.fixture(scope="module")
def trained_residual(table, feature_params):
    """The chain of the 0.1-s points (residual taps, hold-off) trained on drives 0-3 with the
    second path chosen on its validation trial."""
    fp, sp = params_for_interval(feature_params.point_interval_s)
    return train_sequential(
        table.select(np.arange(4)).series, fp, sp, TrainParams(epochs=150, cusum_choice="event")
    )


def test_replay_with_second_path_alarms_equals_the_chain(table, trained_residual):
    """With the second path's alarms among the candidates (``with_alarms``), the replay gives
    the chain's warnings with the path on, point for point, at several settings."""
    m = trained_residual.model
    base = replace(m, chain=replace(m.chain, cusum_drift_mps2=None, cusum_gas_min=None))
    tau = base.features.point_interval_s
    hold, rearm = base.chain.hold_points(tau), base.chain.hold_rearm_mps2
    n_alarm = n_cmp = 0
    for s in table.series:
        t = alarm_trial(s, base, peak_candidates(s, base))
        for drift, h in ((0.05, 0.05), (0.1, 0.2)):
            flags = alarm_flags(t.residual, t.gas, drift, np.array([h]), None, tau, t.brake,
                                base.chain.cusum_brake_max)[:, 0]  # fmt: skip
            merged = with_alarms(t.peaks, flags, t.ma, t.error)
            on = replace(base, chain=replace(base.chain, cusum_drift_mps2=drift, cusum_h_mps=h))
            d = detect_series(s, on)
            np.testing.assert_array_equal(d.cusum_alarm, flags)
            for thr in (0.5, 0.9, 0.999):
                warn = detect_series(s, replace(on, peak=on.peak.with_threshold(thr))).warning
                expect = np.zeros(len(s), dtype=bool)
                expect[merged.point[replay_warnings(merged, thr, hold, rearm)]] = True
                np.testing.assert_array_equal(warn, expect)
                n_cmp += 1
            n_alarm += int(flags.sum())
    assert n_cmp >= 20 and n_alarm >= 5


def test_second_path_is_chosen_only_when_it_raises_the_event_f_beta(trained_residual):
    sel = trained_residual.cusum
    assert sel["grid_points"] == 2 * 5 * 31
    chosen = sel["chosen"]
    chain = trained_residual.model.chain
    if chosen is None:
        assert chain.cusum_drift_mps2 is None
    else:
        assert sel["with"]["f_beta"] > sel["without"]["f_beta"]
        assert (chain.cusum_drift_mps2, chain.cusum_h_mps, chain.cusum_gas_min) == (
            chosen["drift_mps2"], chosen["h_mps"], chosen["gas_min"])  # fmt: skip
        assert chosen["brake_max"] == chain.cusum_brake_max == 0.02
    # The peak threshold is the one chosen without the path (no second choice).
    sel_peak = trained_residual.selection
    assert trained_residual.model.peak.threshold == sel_peak[sel_peak["chosen"]]["threshold"]
    assert "with_peak_again" not in sel
    with pytest.raises(ValueError, match="cusum_choice"):
        TrainParams(cusum_choice="on")
