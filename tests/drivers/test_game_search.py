"""The compiled branch and bound of the lane-change game (``_game_kernel.solve``) against the
exhaustive search over every cell of the 2 x 101 x 101 game, in the kernel's own arithmetic
(the cells of ``full_matrices``, the payoff of ``total``): the same strategy, answer, payoffs
and fallback, bit for bit, on seeded situations with ties, infeasible rows and every payoff
weight. The numpy reference of ``test_game`` agrees with both to rounding of exp only; this
is the check that the bounds and early exits of the search change nothing."""

from __future__ import annotations

import numpy as np
import pytest

from ua_sumo.drivers import _game_kernel as K
from ua_sumo.drivers import game as _game
from ua_sumo.drivers.aggressiveness import beta_of_q
from ua_sumo.drivers.game import CarState, GameParams, GameSituation


def exhaustive_solve(ego, comp, sc, beta_s, beta_c, k_min, tol, force_c):
    """``K.solve``'s result (with a competitor) by evaluating every cell: C's best-response
    set per leader action (3.28), S's worst payoff over it (3.27, the first answer among
    equals), the first best leader action per c_l; -inf and index 0 where none is feasible."""
    value, answer = _row_search(ego, comp, sc, beta_s, beta_c, k_min, tol, force_c)
    leader_ok = ego[[K.E_OK_STAY, K.E_OK_CHANGE]] != 0.0
    out_v, out_i, out_a = [], [], []
    for cl in range(2):
        i = int(np.argmax(value[cl]))
        v = float(value[cl, i])
        a = int(answer[cl, i])
        if v == -np.inf:
            i, a = 0, 0
        out_v.append(v)
        out_i.append(i)
        out_a.append(a)
    stay_ok = np.flatnonzero(leader_ok[0])
    fallback = int(stay_ok[-1]) if stay_ok.size else 0
    fallback_a = int(answer[0, fallback]) if out_v[0] == -np.inf else 0
    return (*out_v, *out_i, *out_a, fallback, fallback_a)


def _car(rng, s_lo, s_hi, v_lo=0.0, v_hi=38.0):
    v = 0.0 if rng.random() < 0.05 else rng.uniform(v_lo, v_hi)
    return CarState(rng.uniform(s_lo, s_hi), v, rng.uniform(-4.0, 2.5), rng.uniform(3.5, 12.0))


def _situations(rng, n):
    """Lane changes as traffic presents them (C behind in the target lane, A ahead of it, B
    ahead in the ego's lane, speeds from a queue to a free road), and the corners: C beside
    or ahead of the ego, standing cars, A and B stopped just ahead (nothing feasible), a
    short or long horizon."""
    out = []
    for k in range(n):
        kind = k % 4
        v = rng.uniform(0.0, 36.0)
        ego = CarState(0.0, v, rng.uniform(-2.0, 1.5), rng.uniform(4.0, 5.5))
        if kind == 0:  # traffic
            comp = CarState(-rng.uniform(5.0, 70.0), max(v + rng.normal(0.0, 4.0), 0.0),
                            rng.uniform(-2.0, 1.5), rng.uniform(4.0, 12.0))  # fmt: skip
            a = CarState(rng.uniform(6.0, 150.0), max(v + rng.normal(1.0, 4.0), 0.0))
            b = CarState(rng.uniform(6.0, 90.0), max(v - rng.uniform(0.0, 8.0), 0.0))
        elif kind == 1:  # anything, cars missing
            comp = _car(rng, -80.0, 8.0)
            a = _car(rng, -2.0, 150.0) if rng.random() < 0.8 else None
            b = _car(rng, 2.0, 120.0) if rng.random() < 0.8 else None
        elif kind == 2:  # close quarters: C alongside, A and B near or stopped
            comp = _car(rng, -12.0, 4.0)
            a = _car(rng, 3.0, 25.0, 0.0, 10.0)
            b = _car(rng, 3.0, 25.0, 0.0, 10.0)
        else:  # integral positions and speeds, equal cars: ties among answers and actions
            comp = CarState(-float(rng.integers(5, 40)), float(rng.integers(0, 30)), 0.0, 4.5)
            a = CarState(float(rng.integers(10, 120)), float(rng.integers(0, 30)), 0.0, 4.5)
            b = CarState(float(rng.integers(10, 80)), float(rng.integers(0, 30)), 0.0, 4.5)
            ego = CarState(0.0, float(rng.integers(0, 30)), 0.0, 4.5)
        t_cl = float(rng.choice([0.5, 1.0, 2.0, 4.0])) if kind == 3 else rng.uniform(0.5, 4.5)
        out.append(GameSituation(ego, comp, a, b, t_cl))
    return out


def _weights(rng):
    """Payoff weights beta of S and C: the extremes, equal ones, and drawn ones."""
    qs = [(-3.0, 3.0), (3.0, -3.0), (0.0, 0.0)]
    qs += [tuple(rng.uniform(-2.5, 2.5, 2)) for _ in range(2)]
    return [(beta_of_q(q_s), beta_of_q(q_c)) for q_s, q_c in qs]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_branch_and_bound_is_the_exhaustive_search_bit_for_bit(seed):
    rng = np.random.default_rng(1300 + seed)
    p = GameParams()
    _, _, k_min, tol = _game._setup(p)
    n_inf_change = n_inf_stay = n_tie = n = 0
    for sit in _situations(rng, 120):
        m = _game.build_matrices(sit, p)
        for beta_s, beta_c in _weights(rng):
            args = (m.ego, m.comp, m.scalars, beta_s, beta_c, k_min, tol)
            for force in (-1, int(np.argmin(np.abs(m.grid)))):
                got = K.solve(*args[:3], True, *args[3:], force)
                want = exhaustive_solve(*args, force)
                assert got == want, (sit, beta_s, beta_c, force)
                n += 1
            n_inf_stay += got[0] == -np.inf
            n_inf_change += got[1] == -np.inf
            n_tie += got[0] == got[1] != -np.inf
    # The draw reaches the infeasible rows and the fallback.
    assert n >= 1000 and n_inf_change >= 20 and n_inf_stay >= 5


def test_the_early_exit_of_a_row_changes_no_solution():
    # A row is cut off only when it provably cannot reach the best value found (or its value
    # is -inf): with the exit and without it (a NaN floor) every other row is the same, with
    # any hint block searched first.
    _, _, k_min, tol = _game._setup(GameParams())
    exits = 0
    for m, beta_s, beta_c in _drawn_games(99, 40, 2.0):
        ws = _workspace(m, beta_c)
        want = exhaustive_solve(m.ego, m.comp, m.scalars, beta_s, beta_c, k_min, tol, -1)
        v_best = [want[0], want[1]]
        for cl in range(2):
            for i in range(m.grid.size):
                full = K.row_value(cl, i, m.ego, m.comp, m.scalars, True, beta_s, beta_c, k_min,
                                   tol, -1, ws, -1)  # fmt: skip
                for hint in range(ws[0].shape[1]):
                    for floor in (v_best[cl], -np.inf):
                        got = K.row_value(cl, i, m.ego, m.comp, m.scalars, True, beta_s, beta_c,
                                          k_min, tol, -1, ws, hint, floor)  # fmt: skip
                        if got != full:  # cut off: it could not have won or is -inf
                            exits += 1
                            assert got[0] == -np.inf
                            assert full[0] < floor or full[0] == -np.inf
    assert exits >= 100


def _drawn_games(seed: int, n: int, q_max: float):
    """The matrices of ``n`` drawn situations, each with S's and C's weights beta of an
    aggressiveness drawn in [-q_max, q_max]."""
    rng = np.random.default_rng(seed)
    p = GameParams()
    for sit in _situations(rng, n):
        m = _game.build_matrices(sit, p)
        yield m, beta_of_q(rng.uniform(-q_max, q_max)), beta_of_q(rng.uniform(-q_max, q_max))


def _workspace(m, beta_c):
    any_ok = bool((m.comp[K.C_OK] != 0.0).any())
    blocks = K.competitor_blocks(m.comp, m.scalars, any_ok)
    nc, nb = m.comp.shape[1], blocks.shape[1]
    return (blocks, any_ok, np.empty(nc), np.empty(nc), np.empty(nc), np.zeros(nb, np.bool_),
            np.empty(nb), K.cheap_block_bounds(blocks, m.scalars, beta_c))  # fmt: skip


def test_cheap_bounds_hold_over_every_cell():
    # The exp-free block bounds (every leader action) are at least the exact block bounds
    # and C's payoff in each cell; the tent of 3.19 is highest at t_cs = 0.
    rng = np.random.default_rng(5)
    p = GameParams()
    for sit in _situations(rng, 40):
        m = _game.build_matrices(sit, p)
        beta_c = beta_of_q(rng.uniform(-3, 3))
        ok = m.follower_ok
        blocks = K.competitor_blocks(m.comp, m.scalars, bool(ok.any()))
        cheap = K.cheap_block_bounds(blocks, m.scalars, beta_c)
        u_c = _game.total_payoff(m.fw_c, m.safety_c, m.space_c, beta_c)
        u_c = np.where(ok, u_c, -np.inf) if ok.any() else u_c
        for cl in range(2):
            for b in range(blocks.shape[1]):
                cells = u_c[cl, :, b * K.BLOCK : (b + 1) * K.BLOCK]
                assert cheap[cl, b] >= cells.max()
                for i in range(0, m.grid.size, 10):
                    assert cheap[cl, b] >= K._block_bound(cl, i, b, m.ego, m.scalars, blocks,
                                                          beta_c)  # fmt: skip
    sc = m.scalars
    t = np.concatenate([np.linspace(-12.0, 12.0, 4001), np.linspace(-1e-3, 1e-3, 2001)])
    peak = K.space_diff(0.0, sc[K.S_SCALE], sc[K.S_RAMP_SIGMA])
    assert all(K.space_diff(float(x), sc[K.S_SCALE], sc[K.S_RAMP_SIGMA]) <= peak for x in t)


def test_row_bounds_hold_over_every_row():
    # The leader bounds that order and skip the rows are at least S's value of every row
    # (the exhaustive search's), the one without an exp at least the tighter one, and both
    # -inf exactly where no answer of C gives a finite value and the bound says so.
    _, _, k_min, tol = _game._setup(GameParams())
    tight = 0
    for m, beta_s, beta_c in _drawn_games(17, 60, 3.0):
        comp = m.comp
        span = (comp[K.C_POS].min(), comp[K.C_POS].max(), comp[K.C_SPEED].min(),
                comp[K.C_SPEED].max())  # fmt: skip
        value = _row_values(m, beta_s, beta_c, k_min, tol)
        for cl in range(2):
            for i in range(m.grid.size):
                cheap = K.row_bound(cl, i, m.ego, m.scalars, beta_s, k_min)
                exact = K.row_bound(cl, i, m.ego, m.scalars, beta_s, k_min, span)
                assert cheap >= exact >= value[cl, i]
                tight += exact != -np.inf and exact < value[cl, i] + 0.15
    assert tight >= 500  # the tighter bound is within 0.15 of the value often


def _row_values(m, beta_s, beta_c, k_min, tol):
    """S's value of every leader action (2, n) by the exhaustive search (-inf: infeasible)."""
    return _row_search(m.ego, m.comp, m.scalars, beta_s, beta_c, k_min, tol, -1)[0]


def _row_search(ego, comp, sc, beta_s, beta_c, k_min, tol, force_c):
    """S's value of every leader action (2, n; -inf where infeasible) and C's answer that
    gives it (the first of the worst best responses), from every cell of the game."""
    safety_s, safety_c, space_c = K.full_matrices(ego, comp, sc)
    fw_s = ego[K.E_FW][None, :, None]
    fw_c = comp[K.C_FW][None, None, :]
    u_c = fw_c * ((1.0 - beta_c) * safety_c + beta_c * space_c + 1.0) - 1.0
    ok_c = comp[K.C_OK] != 0.0
    if ok_c.any():
        u_c = np.where(ok_c, u_c, -np.inf)
    u_s = fw_s * ((1.0 - beta_s) * safety_s + beta_s * -space_c + 1.0) - 1.0
    u_s = np.where(safety_s > k_min, u_s, -np.inf)
    if force_c >= 0:
        in_br = np.broadcast_to(np.arange(u_c.shape[-1]) == force_c, u_c.shape)
    else:
        in_br = u_c >= u_c.max(axis=-1, keepdims=True) - tol
    worst = np.where(in_br, u_s, np.inf)
    answer = np.argmin(worst, axis=-1)
    value = np.take_along_axis(worst, answer[..., None], axis=-1)[..., 0]
    leader_ok = ego[[K.E_OK_STAY, K.E_OK_CHANGE]] != 0.0
    return np.where(leader_ok, value, -np.inf), answer
