"""The lane-change game (section 3.3.2, eq. 3.10-3.28)."""

import math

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


# --------------------------------------------------------------------------- compiled vs numpy
# The numpy implementation the compiled kernel replaced, kept here as the reference: every
# payoff of the 2 x 101 x 101 game at once, then the pessimistic Stackelberg search over all
# of it (eq. 3.10-3.28, readings as in the module docstring of ``ua_sumo.drivers.game``).

from ua_sumo.drivers import game as _game  # noqa: E402
from ua_sumo.drivers.aggressiveness import beta_of_q  # noqa: E402


def _ref_matrices(sit, params, ego_accel_mps2=None):
    gc = params.accel_grid_mps2
    g = gc if ego_accel_mps2 is None else gc[[int(np.argmin(np.abs(gc - ego_accel_mps2)))]]
    t = sit.t_cl_s
    s, c, a_car, b_car = sit.ego, sit.competitor, sit.target_leader, sit.origin_leader
    rule = params.headway_rule_s
    hw, gap, pred = _game._headway, _game._gap, _game._predict
    ps, vs = pred(s, g, t)
    leader_ok = np.broadcast_to(vs >= 0.0, (2, g.size)).copy()
    sp_s0 = 1.0
    if b_car is not None:
        pb, _ = pred(b_car, b_car.accel_mps2, t)
        h0 = hw(b_car.s_m, b_car.length_m, s.s_m, s.length_m, s.speed_mps)
        sp_s0 = min(sp_s0, float(safety_factor(h0, rule)))
        sp_stay = safety_factor(hw(pb, b_car.length_m, ps, s.length_m, vs), rule)
        leader_ok[0] &= gap(pb, b_car.length_m, ps, s.length_m) >= params.min_gap_m
    else:
        sp_stay = np.ones_like(g)
    sp_change = np.ones_like(g)
    if a_car is not None:
        pa, _ = pred(a_car, a_car.accel_mps2, t)
        sp_change = np.minimum(
            sp_change, safety_factor(hw(pa, a_car.length_m, ps, s.length_m, vs), rule)
        )
        leader_ok[1] &= gap(pa, a_car.length_m, ps, s.length_m) >= params.min_gap_m
    w = params.jerk_penalty_m2ps2
    fw_s = jerk_factor(g, s.accel_mps2, t, w)[None, :, None]
    if c is None:
        zeros = np.zeros((2, g.size, 1))
        safety_s = 0.5 * (np.stack([sp_stay, sp_change])[:, :, None] - sp_s0)
        return dict(fw_s=fw_s, fw_c=np.ones((1, 1, 1)), safety_s=safety_s, safety_c=zeros,
                    space_c=zeros, leader_ok=leader_ok, follower_ok=np.ones(1, bool))  # fmt: skip
    pc, vc = pred(c, gc, t)
    follower_ok = vc >= 0.0
    if a_car is not None:
        t0 = float(hw(a_car.s_m, a_car.length_m, c.s_m, c.length_m, c.speed_mps))
        tb_c = max(min(rule, t0), params.min_breakpoint_s)
        sp_ca_t = safety_factor(hw(pa, a_car.length_m, pc, c.length_m, vc), tb_c)
        sp_c0 = float(safety_factor(t0, tb_c))
        follower_ok &= gap(pa, a_car.length_m, pc, c.length_m) >= params.min_gap_m
    else:
        tb_c, sp_ca_t, sp_c0 = rule, np.ones_like(gc), 1.0
    PS, PC = ps[:, None], pc[None, :]
    h_sc = _game._pair_headway(PS, vs[:, None], s.length_m, PC, vc[None, :], c.length_m)
    sf_rule = safety_factor(h_sc, rule)
    sf_c = safety_factor(h_sc, tb_c)
    safety_s = np.stack(
        np.broadcast_arrays(sp_stay[:, None], np.minimum(sp_change[:, None], sf_rule))
    )
    safety_c = np.stack(np.broadcast_arrays(sp_ca_t[None, :], np.minimum(sp_ca_t[None, :], sf_c)))
    scale = params.space_scale_s
    rp0 = float(space_different_lanes((c.s_m - s.s_m) / max(c.speed_mps, 0.5), scale))
    t_cs = (PC - PS) / np.maximum(vc[None, :], 0.5)
    space_c = np.stack([space_different_lanes(t_cs, scale), space_same_lane(t_cs, scale)])
    return dict(
        fw_s=fw_s, fw_c=jerk_factor(gc, c.accel_mps2, t, w)[None, None, :],
        safety_s=(safety_s - sp_s0) * 0.5, safety_c=(safety_c - sp_c0) * 0.5,
        space_c=(space_c - rp0) * 0.5, leader_ok=leader_ok, follower_ok=follower_ok,
    )  # fmt: skip


def _ref_solve(sit, q_s, q_c, params, cv=False, prefer_change=False):
    """(change, a_s, a_c, payoff, stay payoff, change payoff, stay a_s, feasible)."""
    m = _ref_matrices(sit, params)
    grid = params.accel_grid_mps2
    u_s = _game.total_payoff(m["fw_s"], m["safety_s"], -m["space_c"], beta_of_q(q_s))
    u_s = np.where(m["safety_s"] > params.min_safety_payoff, u_s, -np.inf)
    n_c = u_s.shape[-1]
    if n_c == 1:
        value, answer = u_s[..., 0], np.zeros((2, grid.size), int)
    else:
        if cv:
            in_br = np.broadcast_to(np.arange(n_c) == int(np.argmin(np.abs(grid))), u_s.shape)
        else:
            u_c = _game.total_payoff(m["fw_c"], m["safety_c"], m["space_c"], beta_of_q(q_c))
            ok = m["follower_ok"] if m["follower_ok"].any() else True
            u_c = np.where(ok, u_c, -np.inf)
            in_br = u_c >= u_c.max(axis=-1, keepdims=True) - params.best_response_tol
        worst = np.where(in_br, u_s, np.inf)
        answer = np.argmin(worst, axis=-1)
        value = np.take_along_axis(worst, answer[..., None], axis=-1)[..., 0]
    value = np.where(m["leader_ok"], value, -np.inf)
    best_i = np.argmax(value, axis=-1)
    stay_v, change_v = value[0, best_i[0]], value[1, best_i[1]]
    cl = 1 if (change_v > stay_v or (prefer_change and change_v >= stay_v)) else 0
    i_s = best_i[cl]
    feasible = np.isfinite(value[cl, i_s])
    ok = np.flatnonzero(m["leader_ok"][0])
    fallback = ok[-1] if ok.size else 0
    if not feasible:
        cl, i_s = 0, fallback
    stay_i = best_i[0] if np.isfinite(stay_v) else fallback
    a_c = float(grid[answer[cl, i_s]]) if n_c > 1 else None
    return (bool(cl), float(grid[i_s]), a_c, float(value[cl, i_s]), float(stay_v),
            float(change_v), float(grid[stay_i]), bool(feasible))  # fmt: skip


def _random_situation(rng):
    """A game situation drawn over the ranges a lane change meets, with its corner cases:
    cars missing, overlapping or close, standing, C close behind A, B blocking every stay."""

    def car(s_lo, s_hi):
        v = 0.0 if rng.random() < 0.05 else rng.uniform(0.0, 38.0)
        return CarState(rng.uniform(s_lo, s_hi), v, rng.uniform(-4.0, 2.5), rng.uniform(3.5, 12.0))

    ego = car(-0.5, 0.5)
    comp = car(-80.0, 8.0) if rng.random() < 0.85 else None
    a_car = car(-2.0, 150.0) if rng.random() < 0.8 else None
    b_car = car(2.0, 120.0) if rng.random() < 0.8 else None
    t_cl = rng.uniform(0.5, 4.5)
    return GameSituation(ego, comp, a_car, b_car, t_cl)


def _solution_tuple(sol):
    fields = ("change", "ego_accel_mps2", "competitor_accel_mps2", "ego_payoff",
              "best_stay_payoff", "best_change_payoff", "stay_accel_mps2", "feasible")  # fmt: skip
    return tuple(getattr(sol, f) for f in fields)


def _assert_same_solution(fast, ref):
    assert fast[0] == ref[0] and fast[7] == ref[7]
    for x, y in zip(fast[1:7], ref[1:7], strict=True):
        if y is None or not np.isfinite(y):
            assert x == y
        else:
            assert x == pytest.approx(y, abs=1e-12)


def _dissertation_situations():
    e = EGO
    return [
        GameSituation(e, CarState(-40.0, 34.0, 0.0), FAR_A, SLOW_B, 4.0),  # Fig. 3.8
        GameSituation(e, CarState(-8.0, 26.0, 0.0), FAR_A, SLOW_B, 4.0),  # Fig. 3.9
        GameSituation(e, CarState(-20.0, 26.0, 0.0), FAR_A, SLOW_B, 4.0),
        GameSituation(e, None, None, CarState(15.0, 15.0, 0.0), 4.0),
        # Appendix C, Fig. C-2..C-4 at the start of the encounter.
        GameSituation(
            CarState(0.0, 25.0),
            CarState(-22.0, 27.0),
            CarState(200.0, 28.0),
            CarState(50.0, 20.0),
            4.0,
        ),  # fmt: skip
    ]


def _blocked_situations():
    # B and A stopped just ahead: no leader action keeps the gap (the fallback of solve_game).
    blocked = CarState(5.0, 0.0, 0.0)
    return [
        GameSituation(CarState(0.0, 20.0), CarState(-15.0, 22.0), blocked, blocked, 3.0),
        GameSituation(CarState(0.0, 20.0), None, blocked, blocked, 3.0),
    ]


def test_compiled_matrices_equal_numpy_reference():
    rng = np.random.default_rng(20261214)
    p = GameParams()
    sits = _dissertation_situations() + _blocked_situations()
    sits += [_random_situation(rng) for _ in range(60)]
    for sit in sits:
        for ego_accel in (None, 0.3):
            m = _game._matrices(sit, p, ego_accel)
            ref = _ref_matrices(sit, p, ego_accel)
            for name, want in ref.items():
                got = getattr(m, name)
                assert got.shape == want.shape, name
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=name)


def test_compiled_solution_equals_numpy_reference():
    # Branch and bound over the leader's actions and C's answers gives the full search's
    # solution: same strategy, same answer, same payoffs, on hundreds of seeded situations.
    rng = np.random.default_rng(7)
    p = GameParams()
    sits = _dissertation_situations() + _blocked_situations()
    sits += [_random_situation(rng) for _ in range(300)]
    n_infeasible = n_change = 0
    for sit in sits:
        q_s, q_c = rng.uniform(-2.5, 2.5, 2)
        for cv, pref in ((False, False), (False, True), (True, False)):
            fast = _solution_tuple(
                solve_game(sit, q_s, q_c, p, assume_constant_velocity=cv, prefer_change=pref)
            )
            ref = _ref_solve(sit, q_s, q_c, p, cv, pref)
            _assert_same_solution(fast, ref)
            n_infeasible += not ref[7]
            n_change += ref[0]
    # The draw covers both decisions and the no-feasible-action fallback.
    assert n_infeasible >= 8 and n_change >= 50


def test_competitor_terms_equal_numpy_reference():
    rng = np.random.default_rng(11)
    p = GameParams()
    grid = p.accel_grid_mps2
    for _ in range(100):
        sit = _random_situation(rng)
        if sit.competitor is None:
            continue
        a_s, q_c = rng.uniform(-6.0, 4.0), rng.uniform(-2.5, 2.5)
        i_s = int(np.argmin(np.abs(grid - a_s)))
        ref = _ref_matrices(sit, p)
        m = _game.build_matrices(sit, p)
        for changing in (False, True):
            cl = int(changing)
            u = _game.total_payoff(
                ref["fw_c"][0, 0], ref["safety_c"][cl, i_s], ref["space_c"][cl, i_s],
                beta_of_q(q_c),
            )  # fmt: skip
            if ref["follower_ok"].any():
                u = np.where(ref["follower_ok"], u, -np.inf)
            cand = np.flatnonzero(u >= u.max() - p.best_response_tol)
            want = grid[cand[np.argmin(np.abs(grid[cand] - sit.competitor.accel_mps2))]]
            for src in (sit, m):
                got = competitor_answer(src, a_s, changing, q_c, p, sit.competitor.accel_mps2)
                assert got == want
            j = int(rng.integers(grid.size))
            terms = _game.competitor_payoff_terms(m, a_s, changing, grid[j], p)
            assert terms.jerk_factor == pytest.approx(ref["fw_c"][0, 0, j], abs=1e-12)
            assert terms.safety == pytest.approx(ref["safety_c"][cl, i_s, j], abs=1e-12)
            assert terms.space == pytest.approx(ref["space_c"][cl, i_s, j], abs=1e-12)


def test_kernel_bounds_hold_over_every_cell():
    # The branch and bound is exact only if its bounds are: every block bound is at least C's
    # payoff in each cell of the block, every leader bound at least S's payoff in its row.
    from ua_sumo.drivers import _game_kernel as K

    rng = np.random.default_rng(3)
    p = GameParams()
    checked = tight = 0
    for _ in range(40):
        sit = _random_situation(rng)
        if sit.competitor is None:
            continue
        m = _game.build_matrices(sit, p)
        beta_s, beta_c = beta_of_q(rng.uniform(-2, 2)), beta_of_q(rng.uniform(-2, 2))
        ok = m.follower_ok
        blocks = K.competitor_blocks(m.comp, m.scalars, bool(ok.any()))
        u_c = _game.total_payoff(m.fw_c, m.safety_c, m.space_c, beta_c)
        u_c = np.where(ok, u_c, -np.inf) if ok.any() else u_c
        u_s = _game.total_payoff(m.fw_s, m.safety_s, -m.space_c, beta_s)
        comp, sc = m.comp, m.scalars
        span = (comp[K.C_POS].min(), comp[K.C_POS].max())
        speeds = np.maximum(comp[K.C_SPEED], sc[K.S_MIN_V])
        for cl in range(2):
            for i in rng.integers(0, m.grid.size, 10):
                for b in range(blocks.shape[1]):
                    cells = u_c[cl, i, b * K.BLOCK : (b + 1) * K.BLOCK]
                    assert K._block_bound(cl, i, b, m.ego, sc, blocks, beta_c) >= cells.max()
                low = K._space_lower_bound(cl, i, m.ego, sc, *span, speeds.min(), speeds.max())
                assert low <= m.space_c[cl, i].min() + 1e-15
                sp = m.ego[K.E_SP_STAY if cl == 0 else K.E_SP_CHANGE, i]
                assert (sp - sc[K.S_SP_S0]) * 0.5 >= m.safety_s[cl, i].max()
                if cl == 1:
                    hi = K._change_safety_high(m.ego, sc, i, *span, comp[K.C_SPEED].min())
                    assert hi >= m.safety_s[1, i].max()
                    assert hi <= (sp - sc[K.S_SP_S0]) * 0.5
                    tight += hi < m.safety_s[1, i].max() + 0.2
                bound = _game.total_payoff(
                    m.ego[K.E_FW, i], (sp - sc[K.S_SP_S0]) * 0.5, -low, beta_s
                )
                assert bound >= u_s[cl, i].max() - 1e-15
                checked += 1
    assert checked >= 300
    assert tight >= 40  # the change-safety bound is within 0.2 of the truth often


def test_competitor_answer_in_one_call_equals_answer_from_matrices():
    # The one-call kernel (only the ego's row built from the cars) and the answer from the full
    # matrices agree bit for bit, with the ego's action off the grid, at the grid's ends and
    # beyond, both lane choices, and C's current acceleration deciding among equal answers.
    rng = np.random.default_rng(2026)
    p = GameParams()
    grid = p.accel_grid_mps2
    n = 0
    for _ in range(150):
        sit = _random_situation(rng)
        if sit.competitor is None:
            continue
        m = _game.build_matrices(sit, p)
        for a_s in (rng.uniform(-7.0, 5.0), float(rng.choice(grid)), -6.0, 4.0, 9.0, -0.05):
            changing = bool(rng.random() < 0.5)
            q_c, a_c = rng.uniform(-2.5, 2.5), rng.uniform(-4.0, 2.5)
            one = competitor_answer(sit, a_s, changing, q_c, p, a_c)
            assert one == competitor_answer(m, a_s, changing, q_c, p, a_c)
            n += 1
    assert n >= 600
    with pytest.raises(ValueError, match="needs a competitor"):
        competitor_answer(GameSituation(EGO, None, FAR_A, SLOW_B, 4.0), 0.0, True, 0.0)


def test_kernel_nearest_grid_point_is_numpys_argmin():
    # The compiled rounding to the grid must pick what np.argmin(|grid - x|) picks: the first
    # of two equally near points, index 0 for NaN.
    from ua_sumo.drivers import _game_kernel as K

    rng = np.random.default_rng(5)
    grid = GameParams().accel_grid_mps2
    xs = np.concatenate([rng.uniform(-8.0, 6.0, 400), grid, [np.nan, np.inf, -np.inf]])
    for x in xs:
        assert K.nearest(grid, float(x)) == int(np.argmin(np.abs(grid - x)))
    coarse = np.array([0.0, 1.0, 2.0, 3.0])
    assert K.nearest(coarse, 0.5) == 0 and K.nearest(coarse, 2.5) == 2  # ties: the first


def test_cars_rows_and_flags_as_the_kernels_take_them():
    from ua_sumo.drivers import _game_kernel as K
    from ua_sumo.drivers.game import _car, _car_args

    ego, a = CarState(0, 25, 1, 5), CarState(90.0, 28.0, -0.5, 4.5)  # ints as a config gives
    args = _car_args(_car(ego), None, _car(a), None)
    assert all(type(x) is float for x in args[:16]) and args[16:] == (False, True, False)
    cars, has = K.pack_cars(*args)
    assert cars.dtype == np.float64 and cars.shape == (4, 4) and cars.flags.c_contiguous
    np.testing.assert_array_equal(cars, [[0, 25, 1, 5], [0] * 4, [90, 28, -0.5, 4.5], [0] * 4])
    np.testing.assert_array_equal(has, [True, False, True, False])


# --------------------------------------------------------------------------- fast paths
# The paths the lateral driver and the SUMO competitor take every tick (cars as values, the
# game's arrays reused, scalars out of the kernels) give what the situation API gives, bit for
# bit.


def test_solution_from_reused_arrays_equals_solve_game_bit_for_bit():
    rng = np.random.default_rng(41)
    p = GameParams()
    sits = _dissertation_situations() + _blocked_situations()
    sits += [_random_situation(rng) for _ in range(250)]
    held = None
    n_alone = 0
    for sit in sits:
        q_s, q_c = rng.uniform(-2.5, 2.5, 2)
        cars = [None if c is None else c.values() for c in
                (sit.ego, sit.competitor, sit.target_leader, sit.origin_leader)]  # fmt: skip
        m = _game.matrices_of_cars(float(sit.t_cl_s), *cars, p, into=held)
        if held is not None:
            assert m.ego is held.ego  # the arrays were reused ...
        fresh = _game.build_matrices(sit, p)
        for name in ("ego", "comp", "scalars"):  # ... and hold what fresh ones hold
            np.testing.assert_array_equal(getattr(m, name), getattr(fresh, name))
        beta_c = beta_of_q(q_c) if sit.competitor is not None else 0.0
        got = _game.solution_values(m, beta_of_q(q_s), beta_c, p, -1, True)
        want = _solution_tuple(solve_game(sit, q_s, q_c, p, prefer_change=True))
        assert got == want and [math.copysign(1, x) for x in got[3:6]] == [
            math.copysign(1, x) for x in want[3:6]
        ]
        n_alone += sit.competitor is None
        held = m
    assert n_alone >= 30  # the pass without a competitor is among them


def test_without_a_competitor_the_one_pass_equals_the_full_search():
    # solve's pass without C (no branch and bound) against the numpy reference's full search:
    # the same strategies, and payoffs to rounding of exp.
    rng = np.random.default_rng(8)
    p = GameParams()
    n_inf = n_change = 0
    for s in _blocked_situations() * 3 + [_random_situation(rng) for _ in range(300)]:
        sit = GameSituation(s.ego, None, s.target_leader, s.origin_leader, s.t_cl_s)
        q_s = rng.uniform(-2.5, 2.5)
        for pref in (False, True):
            fast = _solution_tuple(solve_game(sit, q_s, 0.0, p, prefer_change=pref))
            ref = _ref_solve(sit, q_s, 0.0, p, False, pref)
            _assert_same_solution(fast, ref)
            n_inf += not ref[7]
            n_change += ref[0]
    assert n_inf >= 5 and n_change >= 50


def test_answer_from_values_equals_answer_from_a_situation():
    from ua_sumo.drivers.lane_change import CompetitorPolicy

    rng = np.random.default_rng(17)
    p = GameParams()
    n = 0
    for _ in range(200):
        sit = _random_situation(rng)
        if sit.competitor is None:
            continue
        q_c, to_go = rng.uniform(-2.5, 2.5), rng.uniform(0.0, 3.6)
        pol = CompetitorPolicy(q_c, p)
        c, e, a, b = sit.competitor, sit.ego, sit.target_leader, sit.origin_leader
        got = pol.answer(c.values(), e.values(), True, to_go, 3.6,
                         a and a.values(), b and b.values())  # fmt: skip
        t_cl = max(to_go * pol.lane_change_duration_s / 3.6, pol.min_horizon_s)
        want = competitor_answer(GameSituation(e, c, a, b, t_cl), e.accel_mps2, True, q_c, p,
                                 c.accel_mps2)  # fmt: skip
        assert got == want == pol.accel(c, e, True, to_go, 3.6, a, b)
        n += 1
    assert n >= 150


@pytest.mark.parametrize(
    ("car", "match"),
    [
        ((0.0, math.nan, 0.0, 4.5), "speed_mps must be finite"),
        ((0.0, 20.0, math.inf, 4.5), "accel_mps2 must be finite"),
        ((0.0, -1.0, 0.0, 4.5), "speed_mps must be >= 0"),
        ((0.0, 20.0, 0.0, 0.0), "length_m must be positive"),
    ],
)
def test_cars_as_values_are_checked_as_car_states(car, match):
    ego = (0.0, 25.0, 0.0, 4.5)
    with pytest.raises(ValueError, match=match):
        _game.matrices_of_cars(3.0, ego, car, None, None)
    with pytest.raises(ValueError, match=match):
        _game.competitor_answer_of_cars(3.0, ego, car, None, None, 0.0, True, 0.0)
    with pytest.raises(ValueError, match="t_cl_s"):
        _game.matrices_of_cars(0.0, ego, None, None, None)


def test_blockwise_answer_equals_the_search_over_every_answer():
    # competitor_best searches C's answers block by block and stops at the payoff bound: the
    # answer must be the full search's (numpy reference), C's current acceleration deciding
    # among equal best responses, with the ego's action anywhere on the grid.
    rng = np.random.default_rng(23)
    p = GameParams()
    grid = p.accel_grid_mps2
    n = 0
    for _ in range(400):
        sit = _random_situation(rng)
        if sit.competitor is None:
            continue
        ref = _ref_matrices(sit, p)
        m = _game.build_matrices(sit, p)
        i_s = int(rng.integers(grid.size))
        cl = int(rng.random() < 0.5)
        q_c, a_now = rng.uniform(-2.5, 2.5), float(rng.choice(grid))
        u = _game.total_payoff(
            ref["fw_c"][0, 0], ref["safety_c"][cl, i_s], ref["space_c"][cl, i_s], beta_of_q(q_c)
        )
        if ref["follower_ok"].any():
            u = np.where(ref["follower_ok"], u, -np.inf)
        cand = np.flatnonzero(u >= u.max() - p.best_response_tol)
        want = grid[cand[np.argmin(np.abs(grid[cand] - a_now))]]
        assert competitor_answer(m, grid[i_s], bool(cl), q_c, p, a_now) == want
        n += 1
    assert n >= 300
