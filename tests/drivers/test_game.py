"""The lane-change game (section 3.3.2, eq. 3.10-3.28)."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.special import ndtr

from ua_sumo.drivers.game import (
    RAMP_SIGMA_PER_WIDTH,
    SAFETY_SIGMA_PER_BREAKPOINT,
    CarState,
    GameParams,
    GameSituation,
    competitor_answer,
    gaussian_cdf,
    jerk_factor,
    safety_factor,
    safety_factor_piecewise,
    solve_game,
    space_different_lanes,
    space_different_lanes_piecewise,
    space_same_lane,
    space_same_lane_piecewise,
    stackelberg,
)

EGO = CarState(0.0, 25.0, 0.0)
SLOW_B = CarState(45.0, 20.0, 0.0)
FAR_A = CarState(200.0, 30.0, 0.0)


def test_fig_3_10_worked_example_stays():
    # Fig. 3.10 / Table 1.1: rows S = (change, stay), columns C = (accelerate, yield).
    u_s = np.array([[6.0, 4.0], [5.0, 3.0]])
    u_c = np.array([[1.0, 3.0], [4.0, 2.0]])
    (row,), col, value = stackelberg(u_s, u_c)
    assert (row, col, value) == (1, 0, 5.0)  # stay, C accelerates, S gets 5 (not 4)
    # The simultaneous-move Nash equilibrium of Table 1.1 is (change, yield) instead.
    assert u_c[0].argmax() == 1 and u_s[:, 1].argmax() == 0


def test_pessimistic_over_follower_ties():
    # C is indifferent between its answers: S must count on the worse one (3.27 min).
    u_s = np.array([[10.0, -5.0], [1.0, 1.0]])
    u_c = np.array([[0.0, 0.0], [0.0, -1.0]])
    (row,), _, value = stackelberg(u_s, u_c)
    assert row == 1 and value == 1.0


def test_grid_is_table_3_1():
    g = GameParams().accel_grid_mps2
    assert g.size == 101 and g[0] == -6.0 and g[-1] == 4.0
    np.testing.assert_allclose(np.diff(g), 0.1, atol=1e-9)


def test_safety_factor_fit_and_limits():
    tb = 3.0
    assert safety_factor(0.0, tb) == pytest.approx(-1.0)
    assert safety_factor(2 * tb, tb) == pytest.approx(1.0, abs=1e-4)
    h = np.linspace(0, 2 * tb, 2001)
    err = np.abs(safety_factor(h, tb) - safety_factor_piecewise(h, tb))
    assert err.max() < 0.3 and np.sqrt(np.mean(err**2)) < 0.08
    # The stored width is the least-squares optimum of Fig. 3.11's approximation.
    x = h / tb
    v = safety_factor_piecewise(h, tb)
    res = minimize_scalar(
        lambda k: np.mean((1 - 2 * np.exp(-0.5 * (x / k) ** 2) - v) ** 2),
        bounds=(0.1, 2.0),
        method="bounded",
        options={"xatol": 1e-7},
    )
    assert res.x == pytest.approx(SAFETY_SIGMA_PER_BREAKPOINT, abs=5e-4)


def test_ramp_fit_is_least_squares():
    x = np.linspace(-1, 2, 3001)
    ramp = np.clip(x, 0, 1)
    res = minimize_scalar(
        lambda s: np.mean((ndtr((x - 0.5) / s) - ramp) ** 2),
        bounds=(0.05, 2.0),
        method="bounded",
        options={"xatol": 1e-7},
    )
    assert res.x == pytest.approx(RAMP_SIGMA_PER_WIDTH, abs=5e-4)


def test_gaussian_cdf_matches_scipy():
    z = np.linspace(-8, 8, 4001)
    assert np.abs(gaussian_cdf(z) - ndtr(z)).max() < 1e-7


def test_space_payoffs_shape_and_symmetry():
    t = np.linspace(-9, 9, 1801)
    same = space_same_lane(t)
    # 3.22: what C gains S loses; the same-lane payoff is odd in the relative time.
    np.testing.assert_allclose(same, -space_same_lane(-t), atol=1e-6)
    assert np.abs(same - space_same_lane_piecewise(t)).max() < 0.12
    assert same[0] == pytest.approx(-1, abs=1e-3) and same[-1] == pytest.approx(1, abs=1e-3)
    diff = space_different_lanes(t)
    np.testing.assert_allclose(diff, space_different_lanes(-t), atol=1e-6)
    assert np.abs(diff - space_different_lanes_piecewise(t)).max() < 0.12
    assert diff.argmax() == t.size // 2 and abs(diff[0]) < 1e-3


def test_jerk_factor():
    assert jerk_factor(1.0, 1.0, 4.0, 400.0) == 1.0
    # f_w = exp(-T^2 da^2 / W): 16 * 4 / 400 = 0.16.
    assert jerk_factor(3.0, 1.0, 4.0, 400.0) == pytest.approx(np.exp(-0.16))


def test_fig_3_8_aggressive_fast_competitor():
    # C far behind but much faster: under constant velocity the gap looks big enough; an
    # aggressive C answers by accelerating and the game keeps S in its lane.
    sit = GameSituation(EGO, CarState(-40.0, 34.0, 0.0), FAR_A, SLOW_B, 4.0)
    cv = solve_game(sit, 0.0, 2.0, assume_constant_velocity=True)
    st = solve_game(sit, 0.0, 2.0)
    assert cv.change and not st.change


def test_fig_3_9_timid_close_competitor():
    # C close behind: a timid C yields hard, so S need not race ahead as under constant velocity.
    sit = GameSituation(EGO, CarState(-8.0, 26.0, 0.0), FAR_A, SLOW_B, 4.0)
    cv = solve_game(sit, 0.0, -2.0, assume_constant_velocity=True)
    st = solve_game(sit, 0.0, -2.0)
    assert st.change and st.competitor_accel_mps2 <= -3.0
    assert cv.ego_accel_mps2 - st.ego_accel_mps2 >= 0.5


def test_competitor_answer_orders_with_aggressiveness():
    sit = GameSituation(EGO, CarState(-20.0, 26.0, 0.0), FAR_A, SLOW_B, 4.0)
    answers = [competitor_answer(sit, 0.0, True, q) for q in (-2, -1, 0, 1, 2)]
    assert answers == sorted(answers)
    assert answers[0] <= -2.0 and answers[-1] >= 0.5


def test_constraints_keep_ego_behind_b():
    # B close ahead and slower: every 'stay' action kept must not run into B by T_cl.
    b = CarState(15.0, 15.0, 0.0)
    sol = solve_game(GameSituation(EGO, None, None, b, 4.0), 0.0, 0.0)
    t = 4.0
    ps = 25.0 * t + 0.5 * sol.stay_accel_mps2 * t * t
    assert ps <= 15.0 + 15.0 * t - 4.5 - 1.0 + 1e-9


def test_bad_input_raises():
    with pytest.raises(ValueError, match="speed_mps"):
        CarState(0.0, float("nan"))
    with pytest.raises(ValueError, match="t_cl_s"):
        GameSituation(EGO, None, None, None, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        stackelberg(np.array([[np.nan, 1.0]]), np.array([[0.0, 1.0]]))


def test_competitor_answer_from_one_row_equals_full_matrices():
    # C's answer needs only the row of the ego's action: same answer and payoff terms.
    from ua_sumo.drivers.game import build_matrices, competitor_payoff_terms

    sit = GameSituation(
        CarState(0.0, 25.0, 0.1), CarState(-22.0, 27.0), CarState(200.0, 28.0),
        CarState(50.0, 20.0), 3.2,
    )  # fmt: skip
    full = build_matrices(sit)
    for a_s in (-2.0, 0.0, 0.3, 1.5):
        for q in (-1.0, 0.0, 1.5):
            assert competitor_answer(sit, a_s, True, q) == competitor_answer(full, a_s, True, q)
        assert competitor_payoff_terms(sit, a_s, True, -1.0) == competitor_payoff_terms(
            full, a_s, True, -1.0
        )
    with pytest.raises(ValueError, match="every ego action"):
        from ua_sumo.drivers.game import _matrices

        solve_game(_matrices(sit, GameParams(), 0.0), 0.0, 0.0)
