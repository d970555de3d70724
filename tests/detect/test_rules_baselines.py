"""Rules 2.25-2.26 with the exhaustive search (Table 2.3) and the point-wise baselines (2.2)."""

import numpy as np
import pytest

from ua_sumo.detect.baselines import run_baselines
from ua_sumo.detect.features import PointSeries
from ua_sumo.detect.metrics import event_score
from ua_sumo.detect.rules import (
    RuleParams,
    exhaustive_search,
    pareto_front,
    rule_warnings,
)
from ua_sumo.detect.sequential import detect_series


def _hand_series() -> PointSeries:
    # Point 3: MA jumps by 1.0 with the gas pedal steady (2.25); point 7: MA up 0.8 while the
    # brake goes up by 0.3 (2.26, UA with a brake press); point 10: MA up 1.2 with the gas
    # pedal up by 0.4 (a normal launch: no rule). Only 3 and 7 are UA.
    n = 12
    ma = np.zeros(n)
    ma[3:] += 1.0
    ma[7:] += 0.8
    ma[10:] += 1.2
    gp = np.full(n, 0.2)
    gp[10:] = 0.6
    bp = np.zeros(n)
    bp[7:10] = 0.3
    ua = np.zeros(n, dtype=bool)
    ua[[3, 7]] = True
    return PointSeries(np.arange(n) * 1.0, gp, bp, np.full(n, 2000.0), np.full(n, 15.0), ma,
                       np.zeros(n), ua, np.where(ua, 0.4, 0.0))  # fmt: skip


def test_rules_on_a_hand_made_series():
    s = _hand_series()
    w = rule_warnings([s], RuleParams(a=0.05, b=0.1, c=0.5, tau_points=1))
    assert np.nonzero(w)[0].tolist() == [3, 7]
    # Without the brake rule's branch (b too high) point 7 still has a steady gas pedal: 2.25.
    w = rule_warnings([s], RuleParams(a=-0.01, b=0.5, c=0.5, tau_points=1))
    assert np.nonzero(w)[0].tolist() == []
    w = rule_warnings([s], RuleParams(a=-0.01, b=0.1, c=0.5, tau_points=1))
    assert np.nonzero(w)[0].tolist() == [7]
    # A larger c than any rise: nothing.
    assert not rule_warnings([s], RuleParams(0.05, 0.1, 1.5, 1)).any()


def test_the_search_scores_agree_with_the_rules_applied_directly(table):
    series = table.series
    res = exhaustive_search(series, [-0.05, 0.1], [0.0, 0.2], [0.2, 0.6, 1.0], [1, 3])
    assert len(res) == 2 * 2 * 3 * 2
    ua = np.concatenate([s.ua for s in series])
    trial = np.concatenate([np.full(len(s), i) for i, s in enumerate(series)])
    for r in res[::5]:
        direct = event_score(ua, rule_warnings(series, r.rule), trial)
        assert (r.n_detected, r.n_false_alarm) == (direct.n_detected, direct.n_false_alarm)
        assert r.detection_rate == pytest.approx(direct.detection_rate)
    front = pareto_front(res)
    # Table 2.3's trade-off: along the front, detection rate falls as precision rises.
    assert len(front) >= 2
    assert all(
        a.detection_rate >= b.detection_rate for a, b in zip(front[:-1], front[1:], strict=True)
    )
    assert all(a.precision < b.precision for a, b in zip(front[:-1], front[1:], strict=True))
    # No result dominates a point of the front.
    for f in front:
        assert not any(
            r.detection_rate > f.detection_rate and r.precision > f.precision for r in res
        )


def test_point_wise_baselines_raise_many_more_false_alarms_than_the_sequential_chain(
    table, trained
):
    """Table 2.2 against 2.4.4: classifiers applied to every point find errors but pay with
    false alarms; the chain, which looks only at rises and peaks, raises far fewer."""
    train, test = table.select(np.arange(4)), table.select([4])
    res = run_baselines(train, test, seed=0, names=("KNN", "LDA", "Naive Bayes"))
    assert [r.name for r in res] == ["KNN", "LDA", "Naive Bayes"]
    chain_fa = sum(
        int(np.sum(d.warning & ~s.ua))
        for s in test.series
        for d in [detect_series(s, trained.model)]
    )
    for r in res:
        assert r.n_error == 2
        assert r.n_false_alarm >= 10 * max(chain_fa, 1)


@pytest.mark.slow
def test_all_five_baselines_of_table_2_2(table):
    res = run_baselines(table.select(np.arange(4)), table.select([4]), seed=0)
    assert [r.name for r in res] == ["KNN", "LDA", "Naive Bayes", "Random Forest", "MLP"]
    assert all(r.n_false_alarm > 5 for r in res)
    assert max(r.detection_rate for r in res) >= 0.5
