"""Compiled kernels of the lane-change game (``ua_sumo.drivers.game``), section 3.3.2.

The payoffs of eq. 3.10-3.26 and the pessimistic Stackelberg search of eq. 3.27-3.28 in scalar
loops for numba: no 2 x 101 x 101 temporaries, and only the payoff cells the solution needs.
Every formula repeats the numpy reference of ``game.py`` operation by operation, in the same
order, so the results agree to rounding of ``exp`` (numpy's and libm's may differ in the last
bit). Without numba the same code runs as plain Python (slow, same results).

Calls from Python pass scalars and the caller's buffers and return scalars: an array built in
Python per call, a read-only array argument (numba's slow type check) and every array returned
(boxed, with a pickled dtype looked up per array) each cost more than the vectors themselves.

Layout of the per-situation vectors (filled by :func:`game_vectors`):

* ``ego``  (EGO_ROWS, n): per ego acceleration a_s of the ego grid.
* ``comp`` (COMP_ROWS, n_c): per competitor acceleration a_c of the full grid.
* ``sc``   (SCALARS,): scalars of the situation.
"""

from __future__ import annotations

import math

import numpy as np

from ua_sumo.vehicle._jit import njit

# Rows of ``ego``.
E_POS, E_SPEED, E_FW, E_SP_STAY, E_SP_CHANGE, E_OK_STAY, E_OK_CHANGE = range(7)
EGO_ROWS = 7
# Rows of ``comp``.
C_POS, C_SPEED, C_FW, C_SP_A, C_OK, C_H_A = range(6)
COMP_ROWS = 6
# Entries of ``sc``.
(S_SP_S0, S_SP_C0, S_SIGMA_RULE, S_SIGMA_C, S_RP0, S_SCALE, S_RAMP_SIGMA, S_LEN_S, S_LEN_C,
 S_MIN_V) = range(10)  # fmt: skip
SCALARS = 10
# Rows of ``cars`` given to :func:`game_vectors`: S, C, A, B; columns s, v, a, length.
CAR_S, CAR_C, CAR_A, CAR_B = range(4)

_INV_SQRT2 = 1.0 / math.sqrt(2.0)
_AS_P = 0.3275911
_A1, _A2, _A3, _A4, _A5 = 0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429


@njit
def cdf(z):
    """Standard normal CDF by Abramowitz & Stegun 7.1.26 (as ``game.gaussian_cdf``)."""
    x = abs(z) * _INV_SQRT2
    t = 1.0 / (1.0 + _AS_P * x)
    poly = t * (_A1 + t * (_A2 + t * (_A3 + t * (_A4 + t * _A5))))
    half_erfc = 0.5 * poly * math.exp(-x * x)
    return 1.0 - half_erfc if z >= 0.0 else half_erfc


@njit
def safety(h, sigma):
    """Smoothed safety factor of eq. 3.12 for a headway ``h`` and Gaussian width ``sigma``."""
    r = h / sigma
    return 1.0 - 2.0 * math.exp(-0.5 * (r * r))


@njit
def ramp(x, width, ramp_sigma):
    """Smoothed unit ramp over ``width`` (3.19, 3.23 smoothing)."""
    return cdf((x - 0.5 * width) / (ramp_sigma * width))


@njit
def space_same(t, scale, ramp_sigma):
    """Eq. 3.23 smoothed (same lane)."""
    return 2.0 * ramp(t + scale, 2.0 * scale, ramp_sigma) - 1.0


@njit
def space_diff(t, scale, ramp_sigma):
    """Eq. 3.19 smoothed (different lanes, tent reading)."""
    return ramp(t + scale, scale, ramp_sigma) - ramp(t, scale, ramp_sigma)


@njit
def predict(s, v, a, t):
    """Position (stopping at v = 0) and unclipped speed after ``t`` (eq. 3.16-3.17)."""
    v_end = v + a * t
    te = t
    if a < 0.0:
        t_stop = v / (-a)
        if t_stop < t:
            te = t_stop
    return s + v * te + 0.5 * a * (te * te), v_end


@njit
def headway(lead_pos, lead_len, fol_pos, fol_len, fol_speed, min_speed):
    """Time headway of a follower (bumper gap, overlap = 0) by its speed (3.14-3.15)."""
    gap = max(lead_pos - fol_pos - 0.5 * (lead_len + fol_len), 0.0)
    return gap / max(fol_speed, min_speed)


@njit
def pair_headway(ps, vs, ls, pc, vc, lc, min_speed):
    """S-C headway whichever leads, divided by the follower's speed (3.14-3.15)."""
    gap = max(abs(ps - pc) - 0.5 * (ls + lc), 0.0)
    v_fol = vc if ps >= pc else vs
    return gap / max(v_fol, min_speed)


@njit
def jerk(a, a0, t, w):
    """Jerk factor f_w of eq. 3.26."""
    d = a - a0
    return math.exp(-(t * t) * (d * d) / w)


@njit
def pack_cars(s_s, s_v, s_a, s_l, c_s, c_v, c_a, c_l, a_s, a_v, a_a, a_l, b_s, b_v, b_a, b_l,
              has_c, has_a, has_b):  # fmt: skip
    """The cars as :func:`fill_vectors` reads them: rows S, C, A, B (``CAR_*``), columns
    position, speed, acceleration, length; and which of them are present (S always). Built
    here from scalars: an array made in Python per call costs more than the game's vectors."""
    cars = np.empty((4, 4))
    cars[CAR_S, 0], cars[CAR_S, 1], cars[CAR_S, 2], cars[CAR_S, 3] = s_s, s_v, s_a, s_l
    cars[CAR_C, 0], cars[CAR_C, 1], cars[CAR_C, 2], cars[CAR_C, 3] = c_s, c_v, c_a, c_l
    cars[CAR_A, 0], cars[CAR_A, 1], cars[CAR_A, 2], cars[CAR_A, 3] = a_s, a_v, a_a, a_l
    cars[CAR_B, 0], cars[CAR_B, 1], cars[CAR_B, 2], cars[CAR_B, 3] = b_s, b_v, b_a, b_l
    has = np.empty(4, dtype=np.bool_)
    has[CAR_S], has[CAR_C], has[CAR_A], has[CAR_B] = True, has_c, has_a, has_b
    return cars, has


@njit
def game_vectors(
    ego, comp, sc, grid, ego_grid, t, s_s, s_v, s_a, s_l, c_s, c_v, c_a, c_l, a_s, a_v, a_a,
    a_l, b_s, b_v, b_a, b_l, has_c, has_a, has_b, rule, min_breakpoint, min_gap, w, scale,
    sigma_per_tb, ramp_sigma, min_speed,
):  # fmt: skip
    """:func:`fill_vectors` into the caller's buffers ``ego`` (EGO_ROWS, ego_grid.size),
    ``comp`` (COMP_ROWS, grid.size) and ``sc`` (SCALARS,), from the cars as scalars (an
    absent car's values are not read). Returns nothing: arrays returned from a kernel are
    boxed at a price per array and per call."""
    cars, has = pack_cars(s_s, s_v, s_a, s_l, c_s, c_v, c_a, c_l, a_s, a_v, a_a, a_l, b_s, b_v,
                          b_a, b_l, has_c, has_a, has_b)  # fmt: skip
    fill_vectors(ego, comp, sc, grid, ego_grid, t, cars, has, rule, min_breakpoint, min_gap, w,
                 scale, sigma_per_tb, ramp_sigma, min_speed)  # fmt: skip


@njit
def fill_vectors(
    ego, comp, sc, grid, ego_grid, t, cars, has, rule, min_breakpoint, min_gap, w, scale,
    sigma_per_tb, ramp_sigma, min_speed,
):  # fmt: skip
    """Everything of the game that depends on one player's action only (see module doc),
    written into ``ego``, ``comp`` and ``sc``: every entry of ``ego``; ``comp`` and the
    competitor's scalars are zero without a competitor."""
    n, nc = ego_grid.size, grid.size
    sc[:] = 0.0
    s_s, s_v, s_a, s_l = cars[CAR_S, 0], cars[CAR_S, 1], cars[CAR_S, 2], cars[CAR_S, 3]
    sigma_rule = sigma_per_tb * rule
    pa = 0.0
    pb = 0.0
    if has[CAR_A]:
        pa = predict(cars[CAR_A, 0], cars[CAR_A, 1], cars[CAR_A, 2], t)[0]
    if has[CAR_B]:
        pb = predict(cars[CAR_B, 0], cars[CAR_B, 1], cars[CAR_B, 2], t)[0]
    sp_s0 = 1.0
    if has[CAR_B]:
        h0 = headway(cars[CAR_B, 0], cars[CAR_B, 3], s_s, s_l, s_v, min_speed)
        sp_s0 = min(sp_s0, safety(h0, sigma_rule))
    for i in range(n):
        ps, vs = predict(s_s, s_v, ego_grid[i], t)
        ego[E_POS, i] = ps
        ego[E_SPEED, i] = vs
        ego[E_FW, i] = jerk(ego_grid[i], s_a, t, w)
        ok = vs >= 0.0
        ok_stay = ok
        ok_change = ok
        sp_stay = 1.0
        if has[CAR_B]:
            lb = cars[CAR_B, 3]
            sp_stay = safety(headway(pb, lb, ps, s_l, vs, min_speed), sigma_rule)
            ok_stay = ok_stay and (pb - ps - 0.5 * (lb + s_l) >= min_gap)
        sp_change = 1.0
        if has[CAR_A]:
            la = cars[CAR_A, 3]
            sp_change = min(1.0, safety(headway(pa, la, ps, s_l, vs, min_speed), sigma_rule))
            ok_change = ok_change and (pa - ps - 0.5 * (la + s_l) >= min_gap)
        ego[E_SP_STAY, i] = sp_stay
        ego[E_SP_CHANGE, i] = sp_change
        ego[E_OK_STAY, i] = 1.0 if ok_stay else 0.0
        ego[E_OK_CHANGE, i] = 1.0 if ok_change else 0.0
    sc[S_SP_S0] = sp_s0
    sc[S_SIGMA_RULE] = sigma_rule
    sc[S_SCALE] = scale
    sc[S_RAMP_SIGMA] = ramp_sigma
    sc[S_LEN_S] = s_l
    sc[S_MIN_V] = min_speed
    if not has[CAR_C]:
        comp[:, :] = 0.0
        return
    c_s, c_v, c_a, c_l = cars[CAR_C, 0], cars[CAR_C, 1], cars[CAR_C, 2], cars[CAR_C, 3]
    sp_c0 = 1.0
    tb_c = rule
    if has[CAR_A]:
        la = cars[CAR_A, 3]
        t0 = headway(cars[CAR_A, 0], la, c_s, c_l, c_v, min_speed)
        tb_c = max(min(rule, t0), min_breakpoint)
        sp_c0 = safety(t0, sigma_per_tb * tb_c)
    sigma_c = sigma_per_tb * tb_c
    for j in range(nc):
        pc, vc = predict(c_s, c_v, grid[j], t)
        comp[C_POS, j] = pc
        comp[C_SPEED, j] = vc
        comp[C_FW, j] = jerk(grid[j], c_a, t, w)
        ok = vc >= 0.0
        if has[CAR_A]:
            la = cars[CAR_A, 3]
            h = headway(pa, la, pc, c_l, vc, min_speed)
            comp[C_H_A, j] = h
            comp[C_SP_A, j] = safety(h, sigma_c)
            ok = ok and (pa - pc - 0.5 * (la + c_l) >= min_gap)
        else:
            comp[C_H_A, j] = np.inf
            comp[C_SP_A, j] = 1.0
        comp[C_OK, j] = 1.0 if ok else 0.0
    sc[S_SP_C0] = sp_c0
    sc[S_SIGMA_C] = sigma_c
    t_cs0 = (c_s - s_s) / max(c_v, min_speed)
    sc[S_RP0] = space_diff(t_cs0, scale, ramp_sigma)
    sc[S_LEN_C] = c_l


@njit
def _cell(cl, ps, vs, pc, vc, sp_a, h_a, sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs):
    """:func:`follower_cell` on scalars (hot loops pass no arrays: no reference counting and
    no array structs on the stack per cell)."""
    t_cs = (pc - ps) / max(vc, min_v)
    if cl == 0:
        space = (space_diff(t_cs, scale, rs) - rp0) * 0.5
        return (sp_a - sp_c0) * 0.5, space, 0.0
    h = pair_headway(ps, vs, len_s, pc, vc, len_c, min_v)
    # The safety factor grows with the headway: from C's headway to A on, A decides the
    # minimum without a second exp; at zero headway it is -1 exactly.
    if h >= h_a:
        sp = sp_a
    elif h == 0.0:
        sp = min(sp_a, -1.0)
    else:
        sp = min(sp_a, safety(h, sigma_c))
    space = (space_same(t_cs, scale, rs) - rp0) * 0.5
    return (sp - sp_c0) * 0.5, space, h


@njit
def follower_cell(cl, i, j, ego, comp, sc):
    """C's safety and space payoffs (3.10, 3.18-3.23) at the cell (cl, a_s[i], a_c[j]), and the
    S-C headway after T_cl (3.15) that S's own safety needs when it changes (0 when it stays)."""
    return _cell(
        cl, ego[E_POS, i], ego[E_SPEED, i], comp[C_POS, j], comp[C_SPEED, j], comp[C_SP_A, j],
        comp[C_H_A, j], sc[S_SP_C0], sc[S_SIGMA_C], sc[S_RP0], sc[S_LEN_S], sc[S_LEN_C],
        sc[S_MIN_V], sc[S_SCALE], sc[S_RAMP_SIGMA],
    )  # fmt: skip


@njit
def _leader_safety(cl, sp_stay, sp_change, sp_s0, sigma_rule, h):
    """:func:`leader_safety` on scalars."""
    if cl == 0:
        return (sp_stay - sp_s0) * 0.5
    if h == 0.0:
        sf = -1.0
    else:
        sf = safety(h, sigma_rule)
    return (min(sp_change, sf) - sp_s0) * 0.5


@njit
def leader_safety(cl, i, ego, sc, h):
    """S's safety payoff (3.10) for the leader action (cl, i) against an S-C headway ``h``."""
    return _leader_safety(
        cl, ego[E_SP_STAY, i], ego[E_SP_CHANGE, i], sc[S_SP_S0], sc[S_SIGMA_RULE], h
    )


@njit
def total(fw, safety_term, space_term, beta):
    """Total payoff, eq. 3.24."""
    return fw * ((1.0 - beta) * safety_term + beta * space_term + 1.0) - 1.0


_BOUND_MARGIN = 1e-12
"""Slack on every upper bound against rounding (payoffs are O(1); rounding is ~1e-15)."""


BLOCK = 8
"""Competitor accelerations per block of the best-response search."""
# Rows of the per-block summary of C's actions (``blocks``).
B_FW_LO, B_FW_HI, B_SAF_HI, B_POS_LO, B_POS_HI, B_V_LO, B_V_HI, B_ANY_OK, B_HA_HI = range(9)
BLOCK_ROWS = 9


@njit
def competitor_blocks(comp, sc, any_ok):
    """Per block of C's accelerations: ranges of f_w, C's own safety against A, position and
    speed after T_cl, and whether any of its answers is allowed."""
    nc = comp.shape[1]
    nb = (nc + BLOCK - 1) // BLOCK
    out = np.empty((BLOCK_ROWS, nb))
    sp_c0 = sc[S_SP_C0]
    for b in range(nb):
        j0, j1 = b * BLOCK, min((b + 1) * BLOCK, nc)
        fw_lo, fw_hi, saf_hi = np.inf, -np.inf, -np.inf
        p_lo, p_hi, v_lo, v_hi, ha_hi = np.inf, -np.inf, np.inf, -np.inf, -np.inf
        ok = 0.0
        for j in range(j0, j1):
            fw_lo = min(fw_lo, comp[C_FW, j])
            fw_hi = max(fw_hi, comp[C_FW, j])
            saf_hi = max(saf_hi, (comp[C_SP_A, j] - sp_c0) * 0.5)
            p_lo = min(p_lo, comp[C_POS, j])
            p_hi = max(p_hi, comp[C_POS, j])
            v_lo = min(v_lo, comp[C_SPEED, j])
            v_hi = max(v_hi, comp[C_SPEED, j])
            ha_hi = max(ha_hi, comp[C_H_A, j])
            if comp[C_OK, j] != 0.0 or not any_ok:
                ok = 1.0
        out[B_FW_LO, b], out[B_FW_HI, b], out[B_SAF_HI, b] = fw_lo, fw_hi, saf_hi
        out[B_POS_LO, b], out[B_POS_HI, b] = p_lo, p_hi
        out[B_V_LO, b], out[B_V_HI, b], out[B_ANY_OK, b] = v_lo, v_hi, ok
        out[B_HA_HI, b] = ha_hi
    return out


@njit
def _headway_high(ps, vs, p_lo, p_hi, v_lo, len_s, len_c, min_v):
    """The largest S-C headway (3.15, ``pair_headway``) over C's positions in [p_lo, p_hi]
    at speeds of at least ``v_lo``: the bumper gap is largest at an extreme position, the
    follower's speed is at least min(v_s, v_lo)."""
    gap = max(max(abs(ps - p_lo), abs(ps - p_hi)) - 0.5 * (len_s + len_c), 0.0)
    return gap / max(min(vs, v_lo), min_v)


@njit
def _bound(cl, ps, vs, p_lo, p_hi, v_lo, v_hi, saf_hi, ha_hi, fw_lo, fw_hi, beta_c, sp_c0,
           sigma_c, rp0, len_s, len_c, min_v, scale, rs):  # fmt: skip
    """:func:`_block_bound` on scalars (the block's summary and the situation's scalars)."""
    d_lo, d_hi = max(v_lo, min_v), max(v_hi, min_v)
    n_lo, n_hi = p_lo - ps, p_hi - ps
    t_lo = n_lo / d_lo if n_lo < 0.0 else n_lo / d_hi
    t_hi = n_hi / d_hi if n_hi < 0.0 else n_hi / d_lo
    if cl == 0:
        # The tent of 3.19 peaks at t_cs = 0 and falls off to either side.
        t_max = 0.0 if t_lo <= 0.0 <= t_hi else (t_hi if t_hi < 0.0 else t_lo)
        s_hi = space_diff(t_max, scale, rs)
    else:
        s_hi = space_same(t_hi, scale, rs)
        # C's safety against S: at most that at the largest S-C headway in the block, which
        # tightens the bound only below the largest headway to A (the safety factor grows).
        h_hi = _headway_high(ps, vs, p_lo, p_hi, v_lo, len_s, len_c, min_v)
        if h_hi < ha_hi:
            sf = -1.0 if h_hi == 0.0 else safety(h_hi, sigma_c)
            saf_hi = min(saf_hi, (sf - sp_c0) * 0.5)
    bracket = (1.0 - beta_c) * saf_hi + beta_c * (s_hi - rp0) * 0.5 + 1.0
    fw = fw_hi if bracket >= 0.0 else fw_lo
    return fw * bracket - 1.0 + _BOUND_MARGIN


@njit
def _block_bound(cl, i, b, ego, sc, blocks, beta_c):
    """An upper bound of C's payoff over the block ``b`` of its answers to (cl, i)."""
    if blocks[B_ANY_OK, b] == 0.0:
        return -np.inf
    return _bound(
        cl, ego[E_POS, i], ego[E_SPEED, i], blocks[B_POS_LO, b], blocks[B_POS_HI, b],
        blocks[B_V_LO, b], blocks[B_V_HI, b], blocks[B_SAF_HI, b], blocks[B_HA_HI, b],
        blocks[B_FW_LO, b], blocks[B_FW_HI, b], beta_c, sc[S_SP_C0], sc[S_SIGMA_C], sc[S_RP0],
        sc[S_LEN_S], sc[S_LEN_C], sc[S_MIN_V], sc[S_SCALE], sc[S_RAMP_SIGMA],
    )  # fmt: skip


@njit
def _next_block(bub):
    """The block of the highest bound not yet searched (the first of equals) and its bound;
    (-1, -inf) when every bound is -inf."""
    b_next = -1
    ub_next = -np.inf
    for b in range(bub.size):
        if bub[b] > ub_next:
            ub_next = bub[b]
            b_next = b
    return b_next, ub_next


@njit
def cheap_block_bounds(blocks, sc, beta_c):
    """Per c_l (rows) and block of C's answers (columns): an upper bound of C's payoff over
    the block that holds for every leader action, without an exp: :func:`_bound` with the
    space payoff at its highest (the tent of 3.19 at its peak t_cs = 0, the ramp of 3.23 at
    1) and C's safety against A alone. ``_bound`` of a block is at most this (the bracket
    grows with both terms, the payoff with the bracket); -inf for a block without an
    allowed answer, as there."""
    nb = blocks.shape[1]
    out = np.empty((2, nb))
    rp0 = sc[S_RP0]
    for cl in range(2):
        s_hi = space_diff(0.0, sc[S_SCALE], sc[S_RAMP_SIGMA]) if cl == 0 else 1.0
        for b in range(nb):
            if blocks[B_ANY_OK, b] == 0.0:
                out[cl, b] = -np.inf
                continue
            bracket = (1.0 - beta_c) * blocks[B_SAF_HI, b] + beta_c * (s_hi - rp0) * 0.5 + 1.0
            fw = blocks[B_FW_HI, b] if bracket >= 0.0 else blocks[B_FW_LO, b]
            out[cl, b] = fw * bracket - 1.0 + _BOUND_MARGIN
    return out


@njit
def _search_block(cl, b, ps, vs, comp, beta_c, any_ok, space_c, h_sc, u_c, best, sp_c0,
                  sigma_c, rp0, len_s, len_c, min_v, scale, rs):  # fmt: skip
    """C's payoff (into ``u_c``), space payoff and S-C headway of every answer of block ``b``
    to the leader action at (``ps``, ``vs``); returns the highest of ``best`` and them."""
    for j in range(b * BLOCK, min((b + 1) * BLOCK, comp.shape[1])):
        saf_c, spc, h = _cell(
            cl, ps, vs, comp[C_POS, j], comp[C_SPEED, j], comp[C_SP_A, j], comp[C_H_A, j],
            sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs,
        )  # fmt: skip
        space_c[j] = spc
        h_sc[j] = h
        allowed = not any_ok or comp[C_OK, j] != 0.0
        u = total(comp[C_FW, j], saf_c, spc, beta_c) if allowed else -np.inf
        u_c[j] = u
        best = max(best, u)
    return best


@njit
def _row_loses(cl, ps, vs, fw_s, sp_stay, sp_change, sp_s0, sigma_rule, blocks, searched, bub,
               space_c, h_sc, u_c, cut, beta_s, k_min, v_floor, rp0, len_s, len_c, min_v,
               scale, rs):  # fmt: skip
    """Whether S's value of the leader action at (``ps``, ``vs``) is below ``v_floor`` or
    -inf, from a partial search of C's answers: ``cut`` is C's best payoff found less the
    tolerance, so C's best-response set lies within the searched answers at or above ``cut``
    and the unsearched blocks whose bound ``bub`` is at or above it. S's value, its payoff at
    the worst of that set for it, is at most its payoff with its safety at the largest S-C
    headway and C's space payoff at the lowest over those answers (known for the searched
    ones; bounded for a block as in :func:`_space_low` and :func:`_change_safety_high`)."""
    nc = u_c.size
    s_lo = np.inf
    h_hi = -np.inf
    for b in range(blocks.shape[1]):
        if searched[b]:
            for j in range(b * BLOCK, min((b + 1) * BLOCK, nc)):
                if u_c[j] >= cut:
                    s_lo = min(s_lo, space_c[j])
                    h_hi = max(h_hi, h_sc[j])
        elif bub[b] >= cut:
            p_lo, p_hi, v_lo = blocks[B_POS_LO, b], blocks[B_POS_HI, b], blocks[B_V_LO, b]
            d_lo, d_hi = max(v_lo, min_v), max(blocks[B_V_HI, b], min_v)
            s_lo = min(s_lo, _space_low(cl, ps, p_lo, p_hi, d_lo, d_hi, rp0, scale, rs))
            if cl == 1:
                h_hi = max(h_hi, _headway_high(ps, vs, p_lo, p_hi, v_lo, len_s, len_c, min_v))
    saf_hi = _leader_safety(cl, sp_stay, sp_change, sp_s0, sigma_rule, h_hi)
    if not saf_hi + _BOUND_MARGIN > k_min:
        return True  # S's safety fails at every answer that can be C's best response
    return total(fw_s, saf_hi, -s_lo, beta_s) + _BOUND_MARGIN < v_floor


@njit
def row_value(cl, i, ego, comp, sc, has_c, beta_s, beta_c, k_min, tol, force_c, ws, hint=-1,
              v_floor=np.nan):  # fmt: skip
    """S's guaranteed payoff for the leader action (cl, i) and C's pessimistic answer.

    C's best-response set (3.28) holds the answers within ``tol`` of C's best payoff; S counts
    on the worst of them for itself (3.27; the first such answer among equals). C's answers
    are searched block by block: first the block ``hint`` (C's answer to a neighbouring
    leader action: a good best payoff early skips more blocks), then from the highest payoff
    bound down. A block whose bound is below C's best payoff found, less the tolerance,
    holds no best response and is skipped; the blocks whose exp-free bound
    (:func:`cheap_block_bounds`) is below it after the hint block get no exact bound at all.
    The order changes which blocks are skipped, never the result: every answer within
    ``tol`` of C's best lies in a block that is searched. S's own action constraints are not
    applied here. ``ws`` is the scratch of :func:`solve`.

    ``v_floor`` (not NaN): the caller needs the row only if its value is at least that and
    finite; after the hint block, when :func:`_row_loses` shows it cannot be, the row ends
    with (-inf, the hint block's first answer), which the caller never keeps. The cells and
    bounds are evaluated on scalars taken out of the arrays once per row.
    """
    fw_s = ego[E_FW, i]
    sp_stay, sp_change = ego[E_SP_STAY, i], ego[E_SP_CHANGE, i]
    sp_s0, sigma_rule = sc[S_SP_S0], sc[S_SIGMA_RULE]
    if not has_c:
        sp = sp_stay if cl == 0 else sp_change
        saf = (sp - sp_s0) * 0.5
        return (total(fw_s, saf, -0.0, beta_s) if saf > k_min else -np.inf), 0
    ps, vs = ego[E_POS, i], ego[E_SPEED, i]
    sp_c0, sigma_c, rp0 = sc[S_SP_C0], sc[S_SIGMA_C], sc[S_RP0]
    len_s, len_c, min_v = sc[S_LEN_S], sc[S_LEN_C], sc[S_MIN_V]
    scale, rs = sc[S_SCALE], sc[S_RAMP_SIGMA]
    if force_c >= 0:
        j = force_c
        _, spc, h = _cell(
            cl, ps, vs, comp[C_POS, j], comp[C_SPEED, j], comp[C_SP_A, j], comp[C_H_A, j],
            sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs,
        )  # fmt: skip
        saf = _leader_safety(cl, sp_stay, sp_change, sp_s0, sigma_rule, h)
        return (total(fw_s, saf, -spc, beta_s) if saf > k_min else -np.inf), force_c
    blocks, any_ok, space_c, h_sc, u_c, searched, bub, cheap = ws
    nb = blocks.shape[1]
    cb = cheap[cl]
    searched[:] = False
    best = -np.inf
    if hint >= 0 and cb[hint] != -np.inf:
        searched[hint] = True
        best = _search_block(cl, hint, ps, vs, comp, beta_c, any_ok, space_c, h_sc, u_c, best,
                             sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs)  # fmt: skip
    cut0 = best - tol
    for b in range(nb):
        if searched[b] or cb[b] == -np.inf or cb[b] < cut0:
            bub[b] = -np.inf  # searched, no allowed answer, or no best response
            continue
        bub[b] = _bound(
            cl, ps, vs, blocks[B_POS_LO, b], blocks[B_POS_HI, b], blocks[B_V_LO, b],
            blocks[B_V_HI, b], blocks[B_SAF_HI, b], blocks[B_HA_HI, b], blocks[B_FW_LO, b],
            blocks[B_FW_HI, b], beta_c, sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs,
        )  # fmt: skip
    if not math.isnan(v_floor) and best != -np.inf:
        loses = _row_loses(
            cl, ps, vs, fw_s, sp_stay, sp_change, sp_s0, sigma_rule, blocks, searched, bub,
            space_c, h_sc, u_c, cut0, beta_s, k_min, v_floor, rp0, len_s, len_c, min_v, scale,
            rs,
        )  # fmt: skip
        if loses:
            return -np.inf, hint * BLOCK
    while True:
        b_next, ub_next = _next_block(bub)
        if b_next < 0 or ub_next < best - tol:
            break
        bub[b_next] = -np.inf
        searched[b_next] = True
        best = _search_block(cl, b_next, ps, vs, comp, beta_c, any_ok, space_c, h_sc, u_c, best,
                             sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs)  # fmt: skip
    nc = comp.shape[1]
    cut = best - tol
    worst = np.inf
    answer = 0
    for b in range(nb):  # the searched answers in index order
        if not searched[b]:
            continue
        for j in range(b * BLOCK, min((b + 1) * BLOCK, nc)):
            if u_c[j] >= cut:
                saf = _leader_safety(cl, sp_stay, sp_change, sp_s0, sigma_rule, h_sc[j])
                v = total(fw_s, saf, -space_c[j], beta_s) if saf > k_min else -np.inf
                if v < worst:
                    worst = v
                    answer = j
    return worst, answer


@njit
def _space_low(cl, ps, pc_lo, pc_hi, d_lo, d_hi, rp0, scale, rs):
    """:func:`_space_lower_bound` on scalars."""
    n_lo, n_hi = pc_lo - ps, pc_hi - ps
    t_lo = n_lo / d_lo if n_lo < 0.0 else n_lo / d_hi
    t_hi = n_hi / d_hi if n_hi < 0.0 else n_hi / d_lo
    if cl == 0:
        # The tent is lowest at the end of the interval farther from its peak at t_cs = 0.
        if t_hi <= 0.0:
            s_min = space_diff(t_lo, scale, rs)
        elif t_lo >= 0.0:
            s_min = space_diff(t_hi, scale, rs)
        else:
            s_min = min(space_diff(t_lo, scale, rs), space_diff(t_hi, scale, rs))
    else:
        s_min = space_same(t_lo, scale, rs)
    return (s_min - rp0) * 0.5


@njit
def _space_lower_bound(cl, i, ego, sc, pc_lo, pc_hi, d_lo, d_hi):
    """A lower bound of C's space payoff over all a_c for the leader action (cl, i).

    The relative time t_cs = (p_c - p_s) / v_c lies between the quotients of the extreme
    positions and speeds of C; 3.23 grows with t_cs and the tent of 3.19 is unimodal, so the
    ends of that interval bound the payoff from below."""
    return _space_low(
        cl, ego[E_POS, i], pc_lo, pc_hi, d_lo, d_hi, sc[S_RP0], sc[S_SCALE], sc[S_RAMP_SIGMA]
    )


@njit
def _change_safety_high(ego, sc, i, pc_lo, pc_hi, vc_lo):
    """An upper bound of S's safety payoff (3.10) over all of C's answers when S changes at
    a_s[i]: its safety against A, and against C at the largest S-C headway that C's positions
    and speeds allow (the bumper gap is largest at an extreme position, the follower's speed
    is at least min(v_s, least v_c); the safety factor grows with the headway)."""
    h_hi = _headway_high(ego[E_POS, i], ego[E_SPEED, i], pc_lo, pc_hi, vc_lo, sc[S_LEN_S],
                         sc[S_LEN_C], sc[S_MIN_V])  # fmt: skip
    return _leader_safety(1, 0.0, ego[E_SP_CHANGE, i], sc[S_SP_S0], sc[S_SIGMA_RULE], h_hi)


@njit
def row_bound(cl, i, ego, sc, beta_s, k_min, span=None):
    """An upper bound of S's value of the leader action (cl, i) (3.27, with C present); -inf
    when the action is infeasible or S's safety fails at every answer of C. Without ``span``
    no exp: S's safety against B (stay) or A (change) and C's space payoff at the floor of
    3.19 (0) or 3.23 (-1). With ``span`` (the least and largest position and speed of C's
    answers after T_cl) tighter: S's safety against C too at its best
    (:func:`_change_safety_high`) and C's space payoff at its lowest (:func:`_space_low`)."""
    ok_row = E_OK_STAY if cl == 0 else E_OK_CHANGE
    sp_row = E_SP_STAY if cl == 0 else E_SP_CHANGE
    saf = (ego[sp_row, i] - sc[S_SP_S0]) * 0.5
    if span is None:
        neg_space = -(-0.5 * sc[S_RP0] if cl == 0 else -0.5 * (1.0 + sc[S_RP0]))
    else:
        pc_lo, pc_hi, vc_lo, vc_hi = span
        if cl == 1:
            saf = _change_safety_high(ego, sc, i, pc_lo, pc_hi, vc_lo)
        d_lo, d_hi = max(vc_lo, sc[S_MIN_V]), max(vc_hi, sc[S_MIN_V])
        neg_space = -_space_low(cl, ego[E_POS, i], pc_lo, pc_hi, d_lo, d_hi, sc[S_RP0],
                                sc[S_SCALE], sc[S_RAMP_SIGMA])  # fmt: skip
    if ego[ok_row, i] == 0.0 or not saf + _BOUND_MARGIN > k_min:
        return -np.inf
    return total(ego[E_FW, i], saf, neg_space, beta_s) + _BOUND_MARGIN


@njit
def solve(ego, comp, sc, has_c, beta_s, beta_c, k_min, tol, force_c):
    """Best leader action per c_l (stay, change) by eq. 3.27-3.28, branch and bound.

    Returns (value_stay, value_change, index_stay, index_change, answer_stay, answer_change,
    fallback, fallback_answer), scalars (arrays returned from a kernel cost a boxing each),
    exactly as the full search over every leader action: the first index among equal values;
    value -inf and index 0 where no action is feasible. ``fallback`` is the highest stay
    action that keeps behind B (0 if none) and ``fallback_answer`` C's answer to it (computed
    only when no stay action is feasible, else 0). An action's value is at most S's payoff
    with its safety against B (stay) or A (change) and C's space payoff at the floor of its
    range, a bound without an exp (:func:`row_bound`); actions are tried from the highest such
    bound down, and the search of one c_l stops once the bound falls below the best value
    found. An action that gets so far is skipped when its tighter bound (``row_bound`` with
    C's span) is below that value, and a row that cannot reach it ends early
    (``row_value``'s ``v_floor``). Without C an
    action's value is that bound less the margin, so the search is one pass in index order
    (:func:`_solve_alone`, the same result).
    """
    n = ego.shape[1]
    fallback = 0
    for i in range(n):
        if ego[E_OK_STAY, i] != 0.0:
            fallback = i
    if not has_c:
        v0, i0 = _solve_alone(ego, sc, 0, beta_s, k_min)
        v1, i1 = _solve_alone(ego, sc, 1, beta_s, k_min)
        return v0, v1, i0, i1, 0, 0, fallback, 0
    nc = comp.shape[1]
    any_ok = False
    for j in range(nc):
        any_ok = any_ok or comp[C_OK, j] != 0.0
    if force_c < 0:
        blocks = competitor_blocks(comp, sc, any_ok)
    else:
        blocks = np.empty((BLOCK_ROWS, 0))  # C's answer is forced: no search over blocks
    scratch = np.empty((3, nc))
    nb = blocks.shape[1]
    ws = (blocks, any_ok, scratch[0], scratch[1], scratch[2], np.zeros(nb, dtype=np.bool_),
          np.empty(nb), cheap_block_bounds(blocks, sc, beta_c))  # fmt: skip
    span = comp[C_POS].min(), comp[C_POS].max(), comp[C_SPEED].min(), comp[C_SPEED].max()
    ub = np.empty(n)
    v_out = np.empty(2)
    i_out = np.zeros(2, dtype=np.int64)
    a_out = np.zeros(2, dtype=np.int64)
    for cl in range(2):
        for i in range(n):
            ub[i] = row_bound(cl, i, ego, sc, beta_s, k_min)
        order = np.argsort(-ub, kind="mergesort")
        v_best, i_best, a_best = -np.inf, n, 0
        hint = -1
        for k in range(n):
            i = order[k]
            if ub[i] == -np.inf or ub[i] < v_best:
                break
            if row_bound(cl, i, ego, sc, beta_s, k_min, span) < v_best:
                continue  # the tighter bound, only for the rows that get this far
            v, a = row_value(cl, i, ego, comp, sc, has_c, beta_s, beta_c, k_min, tol, force_c,
                             ws, hint, v_best)  # fmt: skip
            hint = a // BLOCK
            if v > v_best or (v == v_best and i < i_best):
                v_best, i_best, a_best = v, i, a
        if v_best == -np.inf:
            i_best, a_best = 0, 0
        v_out[cl], i_out[cl], a_out[cl] = v_best, i_best, a_best
    fallback_a = 0
    if v_out[0] == -np.inf:
        fallback_a = row_value(
            0, fallback, ego, comp, sc, has_c, beta_s, beta_c, k_min, tol, force_c, ws
        )[1]
    return v_out[0], v_out[1], i_out[0], i_out[1], a_out[0], a_out[1], fallback, fallback_a


@njit
def _solve_alone(ego, sc, cl, beta_s, k_min):
    """The best leader action for one c_l without a competitor: S's value of an action is
    ``row_value``'s (its safety payoff, no space term; -inf below K or infeasible); the first
    of the highest values, (-inf, 0) when none is finite. The branch and bound of
    :func:`solve` finds the same: there every bound is the value plus the margin, so no
    action of the highest value is cut off, and among equal values it keeps the first."""
    ok_row = E_OK_STAY if cl == 0 else E_OK_CHANGE
    sp_row = E_SP_STAY if cl == 0 else E_SP_CHANGE
    sp_s0 = sc[S_SP_S0]
    v_best, i_best = -np.inf, 0
    for i in range(ego.shape[1]):
        if ego[ok_row, i] == 0.0:
            continue
        saf = (ego[sp_row, i] - sp_s0) * 0.5
        if saf > k_min:
            v = total(ego[E_FW, i], saf, -0.0, beta_s)
            if v > v_best:
                v_best, i_best = v, i
    return v_best, i_best


@njit
def full_matrices(ego, comp, sc):
    """Every payoff piece with a competitor, axes (c_l, a_s, a_c): S's and C's safety (3.10)
    and C's space payoff (3.18; S's is its negative, 3.22)."""
    n, nc = ego.shape[1], comp.shape[1]
    safety_s = np.empty((2, n, nc))
    safety_c = np.empty((2, n, nc))
    space_c = np.empty((2, n, nc))
    for cl in range(2):
        for i in range(n):
            for j in range(nc):
                saf_c, spc, h = follower_cell(cl, i, j, ego, comp, sc)
                safety_s[cl, i, j] = leader_safety(cl, i, ego, sc, h)
                safety_c[cl, i, j] = saf_c
                space_c[cl, i, j] = spc
    return safety_s, safety_c, space_c


@njit
def competitor_best(cl, i, ego, comp, sc, grid, beta_c, tol, accel_now):
    """C's best answer (3.28) to the leader action (cl, i): of its best responses, the one
    closest to its current acceleration ``accel_now`` (the first among equals).

    C's answers are searched block by block from the highest payoff bound down
    (:func:`_block_bound`, as in :func:`row_value`), until the bound falls below the best
    payoff found less the tolerance: every best response lies in a searched block, so the
    answer is that of the search over every answer; the other cells' exps are saved."""
    nc = comp.shape[1]
    any_ok = False
    for j in range(nc):
        any_ok = any_ok or comp[C_OK, j] != 0.0
    blocks = competitor_blocks(comp, sc, any_ok)
    nb = blocks.shape[1]
    bub = np.empty(nb)
    for b in range(nb):
        bub[b] = _block_bound(cl, i, b, ego, sc, blocks, beta_c)
    ps, vs = ego[E_POS, i], ego[E_SPEED, i]
    sp_c0, sigma_c, rp0 = sc[S_SP_C0], sc[S_SIGMA_C], sc[S_RP0]
    len_s, len_c, min_v = sc[S_LEN_S], sc[S_LEN_C], sc[S_MIN_V]
    scale, rs = sc[S_SCALE], sc[S_RAMP_SIGMA]
    u_c = np.full(nc, -np.inf)  # cells not searched: no best response
    best = -np.inf
    for _ in range(nb):
        b_next, ub_next = _next_block(bub)
        if b_next < 0 or ub_next < best - tol:
            break
        bub[b_next] = -np.inf
        for j in range(b_next * BLOCK, min((b_next + 1) * BLOCK, nc)):
            if any_ok and comp[C_OK, j] == 0.0:
                continue  # not allowed: -inf
            saf_c, spc, _ = _cell(
                cl, ps, vs, comp[C_POS, j], comp[C_SPEED, j], comp[C_SP_A, j], comp[C_H_A, j],
                sp_c0, sigma_c, rp0, len_s, len_c, min_v, scale, rs,
            )  # fmt: skip
            u = total(comp[C_FW, j], saf_c, spc, beta_c)
            u_c[j] = u
            best = max(best, u)
    pick = 0
    dist = np.inf
    for j in range(nc):
        if u_c[j] >= best - tol and abs(grid[j] - accel_now) < dist:
            dist = abs(grid[j] - accel_now)
            pick = j
    return pick


@njit
def nearest(grid, x):
    """Index of the grid point nearest ``x``, the first of equals: ``np.argmin(np.abs(grid -
    x))`` without numpy's per-call overhead (and 0 for NaN, as numpy)."""
    i = 0
    d = abs(grid[0] - x)
    for k in range(1, grid.size):
        dk = abs(grid[k] - x)
        if dk < d:
            i = k
            d = dk
    return i


@njit
def competitor_answer(
    grid, t, s_s, s_v, s_a, s_l, c_s, c_v, c_a, c_l, a_s, a_v, a_a, a_l, b_s, b_v, b_a, b_l,
    has_a, has_b, ego_accel, changing, rule, min_breakpoint, min_gap, w, scale, sigma_per_tb,
    ramp_sigma, min_speed, beta_c, tol, accel_now,
):  # fmt: skip
    """Index in ``grid`` of C's answer (:func:`competitor_best`) to the ego's acceleration
    ``ego_accel`` and lane choice ``changing`` (0 or 1), from the cars (as scalars, C present)
    in one call: the ego's action is rounded to the grid as ``np.argmin(np.abs(grid -
    ego_accel))`` does (the first nearest) and only that action's vectors are built
    (:func:`fill_vectors`)."""
    i = nearest(grid, ego_accel)
    cars, has = pack_cars(s_s, s_v, s_a, s_l, c_s, c_v, c_a, c_l, a_s, a_v, a_a, a_l, b_s, b_v,
                          b_a, b_l, True, has_a, has_b)  # fmt: skip
    ego = np.empty((EGO_ROWS, 1))
    comp = np.empty((COMP_ROWS, grid.size))
    sc = np.empty(SCALARS)
    fill_vectors(
        ego, comp, sc, grid, grid[i : i + 1], t, cars, has, rule, min_breakpoint, min_gap, w,
        scale, sigma_per_tb, ramp_sigma, min_speed,
    )  # fmt: skip
    return competitor_best(changing, 0, ego, comp, sc, grid, beta_c, tol, accel_now)
