"""Aggressiveness, beta(q) and the competitor estimate of eq. 3.29."""

import numpy as np
import pytest

from ua_sumo.drivers.aggressiveness import (
    AggressivenessEstimate,
    AggressivenessParams,
    PayoffTerms,
    beta_of_q,
    q_of_beta,
    sample_q,
    update_estimate,
)
from ua_sumo.drivers.game import (
    CarState,
    GameSituation,
    competitor_answer,
    competitor_payoff_terms,
)

P = AggressivenessParams()


def test_beta_is_one_to_one_and_centred():
    q = np.linspace(-3, 3, 61)
    b = np.array([beta_of_q(x) for x in q])
    assert np.all(np.diff(b) > 0)
    assert beta_of_q(0.0) == pytest.approx(0.5 * (P.beta_min + P.beta_max))
    assert b.min() >= P.beta_min and b.max() <= P.beta_max
    for x in (-2.5, -0.3, 0.0, 1.7):
        assert q_of_beta(beta_of_q(x)) == pytest.approx(x, abs=1e-9)


def test_sampled_population_is_standard_normal():
    rng = np.random.default_rng(7)
    q = np.array([sample_q(rng) for _ in range(4000)])
    assert abs(q.mean()) < 0.05 and abs(q.std() - 1.0) < 0.05
    # beta(q) is then uniform over the population (probability integral transform).
    u = (np.array([beta_of_q(x) for x in q]) - P.beta_min) / (P.beta_max - P.beta_min)
    assert abs(np.mean(u < 0.25) - 0.25) < 0.03


def test_payoff_terms_total_is_3_24():
    t = PayoffTerms(0.8, 0.2, -0.4)
    assert t.total(0.25) == pytest.approx(0.8 * (0.75 * 0.2 + 0.25 * -0.4 + 1) - 1)


def test_no_update_below_threshold():
    est = AggressivenessEstimate.initial()
    a, b = PayoffTerms(1, 0.3, -0.2), PayoffTerms(1, -0.1, 0.4)
    assert update_estimate(est, a, b, 0.29) == est


def _scripted_estimate(q_true: float, steps: int = 12):
    sit = GameSituation(
        CarState(0.0, 25.0),
        CarState(-20.0, 26.0),
        CarState(200.0, 30.0),
        CarState(45.0, 20.0),
        4.0,
    )
    est = AggressivenessEstimate.initial()
    history = [est.q_hat]
    for _ in range(steps):
        pred = competitor_answer(sit, 0.0, True, est.q_hat)
        real = competitor_answer(sit, 0.0, True, q_true)
        t_real = competitor_payoff_terms(sit, 0.0, True, real)
        t_pred = competitor_payoff_terms(sit, 0.0, True, pred)
        est = update_estimate(est, t_real, t_pred, real - pred)
        history.append(est.q_hat)
        assert est.q_lo - 1e-9 <= q_true <= est.q_hi + 1e-9  # the true q stays consistent
    return est, np.array(history), sit


@pytest.mark.parametrize("q_true", [-2.0, 1.8, 2.5])
def test_estimate_converges_towards_true_value(q_true):
    est, hist, sit = _scripted_estimate(q_true)
    assert abs(hist[-1] - q_true) < abs(hist[0] - q_true)
    # Converged in behaviour: the predicted answer is within the 0.3 m/s^2 threshold.
    pred = competitor_answer(sit, 0.0, True, est.q_hat)
    real = competitor_answer(sit, 0.0, True, q_true)
    assert abs(pred - real) <= 0.3 + 1e-9


def test_bad_params_raise():
    with pytest.raises(ValueError, match="beta_min"):
        AggressivenessParams(beta_min=0.8, beta_max=0.2)
    with pytest.raises(ValueError, match="finite"):
        beta_of_q(float("nan"))
