"""Metrics of 2.18-2.19, 2.27-2.30 and the extra ones, against hand-counted cases."""

import math

import numpy as np
import pytest

from ua_sumo.detect.metrics import (
    bootstrap_median_interval,
    confusion,
    detection_by_magnitude,
    event_runs,
    event_score,
    false_alarms_by_condition,
    false_alarms_per_hour,
    poisson_interval,
    reaction_times,
    threshold_curves,
    wilson_interval,
)

UA = np.array([0, 1, 1, 0, 0, 1, 0, 0, 1, 1, 1, 0], dtype=bool)
WARN = np.array([1, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1, 1], dtype=bool)


def test_event_rate_and_precision_as_defined():
    # Errors: points 1-2, 5, 8-10. Detected: the first (warning at 2) and the third (at 10).
    # False alarms: the normal points 0, 7 and 11.
    s = event_score(UA, WARN)
    assert (s.n_error, s.n_detected, s.n_false_alarm) == (3, 2, 3)
    assert s.detected == (True, False, True)
    assert s.detection_rate == pytest.approx(2 / 3)  # (2.18)
    assert s.precision == pytest.approx(2 / 5)  # (2.19): events over events + false points


def test_confusion_table_and_the_three_rates():
    c = confusion(UA, WARN)
    assert (c.tp, c.fp, c.fn, c.tn) == (2, 3, 4, 3)
    assert c.dr_ua == pytest.approx(2 / 6)  # (2.27)
    assert c.dr_normal == pytest.approx(3 / 6)  # (2.28)
    assert c.dr_overall == pytest.approx(5 / 12)  # (2.29)
    assert "TP = 2 | FP = 3" in c.markdown() and "FN = 4 | TN = 3" in c.markdown()


def test_table_2_4_numbers_give_the_text_rates():
    # Table 2.4: TP 63, FP 3, FN 4, TN 8840 (67 errors in 8910 points).
    ua = np.r_[np.ones(67, bool), np.zeros(8843, bool)]
    warn = np.r_[np.ones(63, bool), np.zeros(4, bool), np.ones(3, bool), np.zeros(8840, bool)]
    c = confusion(ua, warn)
    assert (c.tp, c.fp, c.fn, c.tn) == (63, 3, 4, 8840)
    assert c.dr_ua == pytest.approx(0.9403, abs=1e-4)
    assert c.dr_normal == pytest.approx(0.99966, abs=1e-5)


def test_errors_do_not_run_across_trials():
    ua = np.array([0, 1, 1, 1, 1, 0], dtype=bool)
    trial = np.array([0, 0, 0, 1, 1, 1])
    assert event_runs(ua, trial) == [(1, 3), (3, 5)]
    assert event_runs(ua) == [(1, 5)]


def test_reaction_time_uses_the_first_warning_and_the_onset():
    t = np.arange(12.0)
    rt = reaction_times(UA, WARN, t, decision_time_s=t + 0.5, onset_offset_s=1.0)
    # Error 1 starts at 1 - 1 = 0 s, first warning decided at 2.5 s; error 3: 7 s and 10.5 s.
    np.testing.assert_allclose(rt, [2.5, 3.5])
    np.testing.assert_allclose(reaction_times(UA, WARN, t), [1.0, 2.0])


def test_false_alarms_per_hour():
    # 3 false alarms in 6 normal points of 1 s: 3 per 1/600 h.
    assert false_alarms_per_hour(UA, WARN, 1.0) == pytest.approx(1800.0)


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert (lo, hi) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(0, 20)[1] == pytest.approx(
        0.1611, abs=1e-4
    )


def test_bootstrap_median_interval_is_seeded_and_covers():
    x = np.random.default_rng(1).normal(0.8, 0.2, size=200)
    a = bootstrap_median_interval(x, np.random.default_rng(5))
    b = bootstrap_median_interval(x, np.random.default_rng(5))
    assert a == b
    med, lo, hi = a
    assert lo < med < hi and hi - lo < 0.1
    assert lo < 0.8 < hi


def test_curves_over_the_threshold():
    ua = np.array([0, 0, 1, 1, 0, 1], dtype=bool)
    perfect = np.where(ua, 0.9, 0.1)
    c = threshold_curves(ua, perfect, [0.0, 0.5, 1.0])
    assert c.roc_auc == pytest.approx(1.0)
    np.testing.assert_allclose(c.tpr, [1.0, 1.0, 0.0])
    np.testing.assert_allclose(c.fpr, [1.0, 0.0, 0.0])
    # Two errors (points 2-3 and 5), both found at 0.5 with no false alarm.
    assert c.event_detection_rate[1] == 1.0 and c.event_precision[1] == 1.0
    assert threshold_curves(ua, 1 - perfect, [0.0, 0.5, 1.0]).roc_auc == pytest.approx(0.0)


def test_detection_over_magnitude():
    mag = np.where(UA, 0.0, 0.0)
    mag[1:3] = 0.1
    mag[5] = 0.4
    mag[8:11] = 0.45
    bins = detection_by_magnitude(UA, WARN, mag, [0.0, 0.25, 0.5])
    assert [(b.n_error, b.n_detected) for b in bins] == [(1, 1), (2, 1)]
    assert bins[1].detection_rate == 0.5
    assert bins[1].interval == pytest.approx(wilson_interval(1, 2))


def test_false_alarms_by_condition_counts_normal_points_per_hour_of_each_condition():
    ua = np.array([0, 0, 1, 1, 0, 0, 0, 0], dtype=bool)
    warn = np.array([1, 0, 1, 0, 0, 1, 1, 0], dtype=bool)
    cond = np.array(["a", "a", "a", "b", "b", "b", "a", "b"])
    # Normal points 0, 1, 6 are 'a' (alarms at 0 and 6), 4, 5, 7 are 'b' (alarm at 5); the
    # warning at UA point 2 is no false alarm. Points of 1200 s: 3 points = 1 h per condition.
    a, b, c = false_alarms_by_condition(ua, warn, cond, 1200.0, order=["a", "b", "c"])
    assert (a.false_alarms, b.false_alarms, c.false_alarms) == (2, 1, 0)
    assert a.hours == pytest.approx(1.0) and c.hours == 0.0 and a.total_hours == pytest.approx(2.0)
    assert a.per_hour == pytest.approx(2.0) and b.per_hour == pytest.approx(1.0)
    assert a.share_of_alarms == pytest.approx(2 / 3) and b.share_of_hours == pytest.approx(0.5)
    # Garwood: 2 events -> (0.2422, 7.2247); Wilson 2 of 3 -> (0.2077, 0.9385).
    assert a.interval == pytest.approx((0.2422, 7.2247), abs=1e-4)
    assert a.share_interval == pytest.approx((0.2077, 0.9385), abs=1e-4)
    assert math.isnan(c.per_hour) and all(math.isnan(x) for x in c.interval)
    assert c.share_of_alarms == 0.0  # a bin with no alarm and no hours
    # Default order: the labels of the normal points, sorted.
    assert [x.label for x in false_alarms_by_condition(ua, warn, cond, 1.0)] == ["a", "b"]
    with pytest.raises(ValueError, match="one value per point"):
        false_alarms_by_condition(ua, warn, cond[:-1], 1.0)
    assert poisson_interval(4, 2.0) == pytest.approx((1.0899 / 2, 10.2416 / 2), abs=1e-4)
