"""The model-based detector's core step as one compiled (numba) kernel (``ModelBasedCore``).

One call per 50 Hz step replaces the Python of ``ModelBasedCore.step_values`` (eq. 3.32-3.35,
the window and the copy's reset) and of the rational copy's whole step
(``detect.rational``): the sensed neighbours placed around the copy, the lateral driver of
``drivers.lane_change`` (its memories of B and A, the wish to change lanes, the Stackelberg
game of ``drivers._game_kernel``, eq. 3.29's estimate of the competitor, the steering PID),
the ACC-like model of eq. 3.9 with the bumpless alignments, the desired-speed and headway
estimators (3.30-3.31), the force and the single-track car (``rational._copy_kernel``).
The Python stays the reference (``ModelBasedCore(compiled=False)``); the surround sensor, the
map data and the trace row stay in Python around the call.

Every value is the same IEEE expression, in the same order, as the Python it replaces, so the
state and the outputs are the same floats (``tests/detect/test_rational_kernel.py`` runs both
in lockstep):

* ``max``/``min`` are Python's: ``_mx(a, b)`` is ``b if b > a else a`` (the first of equals);
* a queue's mean is Python's ``sum`` (left to right from 0) over its length; the measured
  accelerations' mean is numpy's (``_np_mean``: its pairwise sum over the count);
* ``sin``, ``cos``, ``atan`` and ``sqrt`` are the C library's in both; Python's ``math.hypot``
  is not the C library's ``hypot`` (it differs in the last bit for about one pair in a hundred
  of comparable size), so ``_py_hypot`` is its algorithm (all checked on random inputs in the
  tests; the copy's car, ``rational._copy_kernel``, keeps the C library's, as it did);
* the two functions the kernel cannot compute to the bit, the payoff weight beta(q) of eq.
  3.24 (scipy's ``ndtr``) and its inverse (``ndtri``, eq. 3.29's estimate), are read from
  caches the caller fills with the Python functions' own values. A step that needs a value
  not yet cached restores the state it started from and returns ``NEED_BETA`` or ``NEED_Q``
  with the argument in ``st[S_MISS]``; the caller adds the value and calls again (a few times
  per window: the copy's q changes every 3 s, the competitor's estimate rarely).

Layout: ``p`` holds the parameters at the ``P_*`` offsets; ``st`` the state at the ``S_*``
offsets, then the desired-speed queue, the headway queue and the ring of measured
accelerations at offsets read from ``p`` (their lengths are parameters). Booleans, lanes,
modes and track ids are stored as floats (exact for integers below 2**53). A neighbour is
seven floats (``N_*``: present, track, gap, speed, acceleration, lane, length).
"""

from __future__ import annotations

import math

import numpy as np

from ua_sumo.detect.rational import _copy_kernel
from ua_sumo.drivers import _game_kernel as _K
from ua_sumo.drivers.steering import _steering_kernel
from ua_sumo.vehicle._jit import compiled_entry, njit

# ---------------------------------------------------------------- status of a step
OK, NEED_BETA, NEED_Q = 0, 1, 2
ERRORS = {
    10: "the copy's pose, acceleration or the road's curvature or lane width is not finite",
    11: "the lane width is not positive",
    12: "the desired-speed estimate is not finite",
    13: "the speed limit must be finite and > 0 (desired-speed estimator)",
    14: "the step's time is not finite",
    15: "the car's measured speed is not finite (desired-speed estimator)",
    16: "the copy's speed or its free speed is not finite (ACC)",
    17: "a leader's gap or the copy's speed is not finite (ACC headway)",
    18: "the copy's body velocities are not finite (lateral drift)",
    19: "the steering inputs are not finite",
    20: "the lane-change horizon or distance to go is not finite",
    21: "a car of the lane-change game is not finite, has a negative speed or no length",
    22: "the competitor's acceleration difference is not finite (eq. 3.29)",
    23: "an aggressiveness q is not finite (beta of eq. 3.24)",
    24: "a payoff weight beta is not finite (eq. 3.29)",
}
"""Messages of the error statuses (the Python reference raises ``ValueError`` there too)."""

# ---------------------------------------------------------------- neighbours (7 floats)
N_PRESENT, N_ID, N_GAP, N_SPEED, N_ACCEL, N_LANE, N_LEN = range(7)
NB = 7

# ---------------------------------------------------------------- parameters (p)
# ModelBasedParams
(
    P_WINDOW,
    P_KPX,
    P_KIX,
    P_KDX,
    P_KIY,
    P_Q_FORGET,
    P_Q_LIMIT,
    P_W1,
    P_W2,
    P_THRESHOLD,
    P_SPEED_THRESHOLD,
    P_SPEED_SCORE,
    P_FORWARD_ONLY,
    P_BUMPLESS_RESET,
    P_HYSTERESIS,
) = range(0, 15)
# RationalParams
(
    P_DT,
    P_BUMPLESS_SWITCH,
    P_HAS_HEADWAY,
) = range(15, 18)
# AccParams
(
    P_T0,
    P_T_EPS,
    P_LOOKAHEAD,
    P_GAP_GAIN,
    P_KP,
    P_KI,
    P_KD,
    P_MAX_ACCEL,
    P_MAX_DECEL,
) = range(18, 27)
# DesiredSpeedParams, HeadwayParams
(
    P_DS_N,
    P_DS_PERIOD,
    P_DS_MULTI,
    P_HW_N,
    P_HW_PERIOD,
    P_HW_INITIAL,
    P_HW_BELOW,
    P_HW_STEADY,
    P_HW_MIN,
) = range(27, 36)
# SingleTrackParams (the force's limits) and the copy's drag and weight
(
    P_MASS,
    P_MAX_DRIVE,
    P_MAX_POWER,
    P_MAX_BRAKE,
    P_STEERING_RATIO,
    P_HALF_RHO_A,
    P_MG,
) = range(36, 43)
# LateralParams
(
    P_SLOW_MARGIN,
    P_SLOW_FRACTION,
    P_CONSIDER_HW,
    P_ADJ_ADVANTAGE,
    P_RETURN_HW,
    P_FOLLOW_HW,
    P_CONSIDER_CLOSING,
    P_RETURN_CLOSING,
    P_LEADER_MEMORY,
    P_ADJ_MEMORY,
    P_RETURN_MAX_DECEL,
    P_MIN_INNER,
    P_RETURN_MIN_HW,
    P_YIELD_DECEL,
    P_MIN_HORIZON,
    P_ACCEPT_GAP_M,
    P_ACCEPT_GAP_S,
    P_COMPLETE_TOL,
    P_EGO_LEN,
    P_LAT_DT,
    P_T_S,
) = range(43, 64)
# GameParams, AggressivenessParams
(
    P_K_MIN,
    P_TOL,
    P_Q_MIN,
    P_Q_MAX,
    P_UPDATE_THRESHOLD,
    P_BETA_MIN,
    P_BETA_MAX,
    P_RULE,
    P_MIN_BREAKPOINT,
    P_MIN_GAP,
    P_JERK_W,
    P_SPACE_SCALE,
    P_SIGMA_PER_TB,
    P_RAMP_SIGMA,
    P_MIN_SPEED,
) = range(64, 79)
# offsets of the variable-length parts of st, and the accelerations' ring length
(
    P_OFF_DSQ,
    P_OFF_HWQ,
    P_OFF_ACC,
    P_N_ACC,
    P_SIZE_ST,
) = range(79, 84)
P_SIZE = 84
"""The named parameters; the steering kernel's constants (``N_STEER_K``) and the car's
(``rational.kernel_params``) follow them in ``p``."""
N_STEER_K = 11

# ---------------------------------------------------------------- state (st)
# ModelBasedCore
(
    S_Q,
    S_EX0,
    S_EX1,
    S_EX2,
    S_EY,
    S_WSTART,
    S_SUM_DFX,
    S_N,
    S_CAR_CHANGES,
    S_MODEL_CHANGES,
    S_CAR_LANE,
    S_COPY_LANE,
    S_N_ACCEL,
) = range(0, 13)
# RationalCopy
(
    S_STARTED,
    S_VX,
    S_VY,
    S_W,
    S_S,
    S_LAT,
    S_HEAD,
    S_SPEED,
    S_CACCEL,
) = range(13, 22)
# RationalModel
(
    S_LAT_Q,
    S_MODE,
    S_INTEGRAL,
    S_PREV_ERROR,
    S_HAS_ALIGN,
    S_ALIGN,
    S_HAS_LAST,
    S_LAST,
    S_SLOPE_GRADE,
    S_SLOPE_N,
    S_DS_NEXT,
    S_DS_MEAN,
    S_HW_NEXT,
    S_HW_MEAN,
) = range(22, 36)
# LateralState
(
    S_REF,
    S_INT,
    S_PATH,
    S_PATH_RATE,
    S_TARGET,
    S_ORIGIN,
    S_CHANGING,
    S_HAS_CID,
    S_CID,
    S_QLO,
    S_QHI,
    S_HAS_PRED,
    S_PRED_ID,
    S_PRED_BUF,
    S_PRED_EGO,
    S_PRED_COMP,
    S_LANE_ENTERED,
    S_LL,
    S_LL1,
    S_LL2,
    S_LL3,
    S_LL4,
    S_LL5,
    S_LL6,
    S_LL_S,
    S_LA,
    S_LA1,
    S_LA2,
    S_LA3,
    S_LA4,
    S_LA5,
    S_LA6,
    S_LA_S,
) = range(36, 69)
# the argument of a missing cache value
(S_MISS,) = range(69, 70)
S_FIXED = 70
"""The fixed part of ``st``; the queues and the ring follow (``state_size``)."""

CACHE = 64
"""Entries of each cache (beta by q, q by beta)."""


# ---------------------------------------------------------------- Python's helpers


@njit
def _mx(a, b):  # pragma: no cover - compiled
    # Python's max(a, b): the first of equals.
    return b if b > a else a


@njit
def _mn(a, b):  # pragma: no cover - compiled
    # Python's min(a, b): the first of equals.
    return b if b < a else a


@njit
def _py_hypot(a, b):  # pragma: no cover - compiled
    # Python 3.11's math.hypot (its vector_norm: lossless scaling, Dekker's split of each
    # square, compensated sums and one differential correction), not the C library's hypot,
    # from which it differs in the last bit for about one pair in a hundred of comparable
    # size (tested).
    x0, x1 = abs(a), abs(b)
    big = 0.0
    if x0 > big:
        big = x0
    if x1 > big:
        big = x1
    if math.isinf(big):
        return big
    if x0 != x0 or x1 != x1:
        return math.nan
    if big == 0.0:
        return big
    _, max_e = math.frexp(big)
    csum = 1.0
    if max_e < -1023:
        frac1 = 0.0
        for x in (x0 / big, x1 / big):
            x = x * x
            old = csum
            csum += x
            frac1 += (old - csum) + x
        return big * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    frac1 = frac2 = frac3 = 0.0
    for v in (x0, x1):
        x = v * scale
        t = x * 134217729.0
        hi = t - (t - x)
        lo = x - hi
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * 134217729.0
    hi = t - (t - h)
    lo = h - hi
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


@njit
def _py_mean(st, off, n):  # pragma: no cover - compiled
    # sum(queue) / len(queue): left to right from 0.
    s = 0.0
    for i in range(n):
        s += st[off + i]
    return s / n


@njit
def _np_mean(st, off, n):  # pragma: no cover - compiled
    # numpy's mean of a contiguous float64 vector: its pairwise sum (8 accumulators up to 128
    # values, halves above) over the count.
    return _pairwise(st, off, n) / n


@njit
def _pairwise(a, off, n):  # pragma: no cover - compiled
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[off + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[off], a[off + 1], a[off + 2], a[off + 3]
        r4, r5, r6, r7 = a[off + 4], a[off + 5], a[off + 6], a[off + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[off + i]
            r1 += a[off + i + 1]
            r2 += a[off + i + 2]
            r3 += a[off + i + 3]
            r4 += a[off + i + 4]
            r5 += a[off + i + 5]
            r6 += a[off + i + 6]
            r7 += a[off + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[off + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a, off, n2) + _pairwise(a, off + n2, n - n2)


@njit
def _enqueue(st, off, size, value, copies):  # pragma: no cover - compiled
    # queue[copies:] + (value,) * copies
    for i in range(size - copies):
        st[off + i] = st[off + i + copies]
    for i in range(size - copies, size):
        st[off + i] = value


@njit
def _cached(ck, cv, kind, key):  # pragma: no cover - compiled
    # The cached value of ``key`` (beta of q: kind 0; q of beta: kind 1); NaN when missing.
    for i in range(ck.shape[1]):
        if ck[kind, i] == key:
            return cv[kind, i]
    return math.nan


@njit
def _centre(lane, lw):  # pragma: no cover - compiled
    # lane_centre_m: lane 0 at -LW/2, lane 1 at +LW/2 (lane is 0.0 or 1.0).
    return (lane - 0.5) * lw


# ---------------------------------------------------------------- the ACC (acc.py)


@njit
def _acc_step(p, mode, integral, prev_error, speed, free, has_gap, gap, lead_v, has_th, th_s):
    # pragma: no cover - compiled
    # acc_step: returns (status, mode, integral, error, desired, accel).
    if not (math.isfinite(speed) and math.isfinite(free)):
        return 16, mode, integral, prev_error, 0.0, 0.0
    if has_gap and gap > p[P_LOOKAHEAD]:
        has_gap = False
    if not has_gap:
        if mode == 1.0:
            mode = 0.0
    else:
        if not (math.isfinite(gap) and math.isfinite(speed)):
            return 17, mode, integral, prev_error, 0.0, 0.0
        if speed <= 1e-6:
            headway = math.inf if gap > 0 else 0.0
        else:
            headway = gap / speed
        if mode == 0.0:
            mode = 1.0 if headway < p[P_T0] else 0.0
        else:
            mode = 0.0 if headway > p[P_T0] + p[P_T_EPS] else 1.0
    if mode == 0.0 or not has_gap:
        desired = free
    else:
        th = th_s if has_th else p[P_T0]
        follow = lead_v + p[P_GAP_GAIN] * (gap - th * speed)
        desired = _mn(_mx(follow, 0.0), free)
    error = desired - speed
    accel_raw = p[P_KP] * error + p[P_KI] * integral
    accel_raw += p[P_KD] * (error - prev_error) / p[P_DT]
    accel = _mn(_mx(accel_raw, -p[P_MAX_DECEL]), p[P_MAX_ACCEL])
    saturated = accel != accel_raw and (accel_raw > 0) == (error > 0)
    new_integral = integral if saturated else integral + error * p[P_DT]
    return 0, mode, new_integral, error, desired, accel


@njit
def _align(p, st, speed, free, has_gap, gap, lead_v):  # pragma: no cover - compiled
    # RationalModel._align: the lower PID's integral set so that its command is st[S_ALIGN].
    target = st[S_ALIGN]
    st[S_HAS_ALIGN] = 0.0
    if not math.isfinite(target) or p[P_KI] <= 0.0:
        return 0
    target = _mn(_mx(target, -p[P_MAX_DECEL]), p[P_MAX_ACCEL])
    has_th = p[P_HAS_HEADWAY] != 0.0
    status, _, _, _, desired, _ = _acc_step(
        p, st[S_MODE], st[S_INTEGRAL], st[S_PREV_ERROR], speed, free, has_gap, gap, lead_v,
        has_th, st[S_HW_MEAN],
    )  # fmt: skip
    if status:
        return status
    error = desired - speed
    st[S_INTEGRAL] = (target - p[P_KP] * error) / p[P_KI]
    st[S_PREV_ERROR] = error
    return 0


# ---------------------------------------------------------------- the lateral driver


@njit
def _copy_nb(dst, d, src, s):  # pragma: no cover - compiled
    for i in range(NB):
        dst[d + i] = src[s + i]


@njit
def _moved_on(wk, w, st, old, seen_s, t, speed, memory_s):  # pragma: no cover - compiled
    # _moved_on into wk[w:w+7]: the car last seen at seen_s moved on at its speed then, while
    # remembered; wk[w] = 0 when there is none or it is forgotten.
    age = t - seen_s
    if st[old + N_PRESENT] == 0.0 or not (0.0 < age <= memory_s):
        wk[w + N_PRESENT] = 0.0
        return
    _copy_nb(wk, w, st, old)
    wk[w + N_GAP] = st[old + N_GAP] + (st[old + N_SPEED] - speed) * age


@njit
def _better(wk, passing, inner, speed, p, scale):  # pragma: no cover - compiled
    # _passing_lane_better
    if wk[passing + N_PRESENT] == 0.0:
        return True
    if wk[passing + N_SPEED] >= wk[inner + N_SPEED] + scale * p[P_ADJ_ADVANTAGE]:
        return True
    return wk[passing + N_GAP] / speed > scale * p[P_RETURN_HW]


@njit
def _wants(p, wk, lead, alead, lane, speed, desired, relaxed):  # pragma: no cover - compiled
    # LateralDriver._wants_change on the lateral driver's (held) leaders.
    v = _mx(speed, 1.0)
    margin = _mx(p[P_SLOW_MARGIN], p[P_SLOW_FRACTION] * desired)
    if lane == 0.0:
        if wk[lead + N_PRESENT] == 0.0:
            return False
        b_speed, b_gap = wk[lead + N_SPEED], wk[lead + N_GAP]
        too_slow = b_speed < desired - margin
        headway = b_gap / v
        closing = v - b_speed
        close = headway < p[P_CONSIDER_HW] and (
            headway < p[P_FOLLOW_HW] or (closing > 0.0 and b_gap / closing < p[P_CONSIDER_CLOSING])
        )
        better = _better(wk, alead, lead, v, p, 0.5 if relaxed else 1.0)
        return too_slow and close and better
    if wk[alead + N_PRESENT] == 0.0:
        return True
    i_gap, i_speed = wk[alead + N_GAP], wk[alead + N_SPEED]
    if i_gap <= 0.0:
        return False
    far = i_gap / v > p[P_RETURN_HW]
    closing = _mn(v, desired) - i_speed
    room = i_gap / v > p[P_FOLLOW_HW] and (closing <= 0.0 or i_gap / closing > p[P_RETURN_CLOSING])
    not_slow = i_speed >= desired - margin
    room = room or (not_slow and i_gap / v > p[P_RETURN_MIN_HW])
    no_gain = (
        wk[lead + N_PRESENT] != 0.0
        and i_gap / v > p[P_RETURN_MIN_HW]
        and not _better(wk, lead, alead, v, p, 0.5)
    )
    return far or room or no_gain


@njit
def _check_car(s_m, speed, accel, length):  # pragma: no cover - compiled
    # game.check_car: CarState's checks (it raises on a non-finite value, a negative speed or
    # no length; a sum that only overflowed passes).
    if math.isfinite(s_m + speed + accel + length) and speed >= 0.0 and length > 0.0:
        return True
    finite = (math.isfinite(s_m) and math.isfinite(speed) and math.isfinite(accel)
              and math.isfinite(length))  # fmt: skip
    return finite and not speed < 0 and not length <= 0


@njit
def _game_car(wk, n, ego_len, ahead):  # pragma: no cover - compiled
    # lane_change._car: a neighbour as a game car relative to the ego's centre.
    offset = wk[n + N_GAP] + 0.5 * (ego_len + wk[n + N_LEN])
    return (offset if ahead else -offset), _mx(wk[n + N_SPEED], 0.0), wk[n + N_ACCEL], wk[n + N_LEN]


@njit
def _total(fw, safety, space, beta):  # pragma: no cover - compiled
    # PayoffTerms.total (eq. 3.24)
    return fw * ((1.0 - beta) * safety + beta * space + 1.0) - 1.0


@njit
def _update_estimate(p, st, wk, afol, ego_b, comp_b, sc_b, grid, ck, cv):
    # pragma: no cover - compiled
    # LateralDriver._update_estimate (eq. 3.29) with the competitor wk[afol]: returns a status.
    present = wk[afol + N_PRESENT] != 0.0
    if not present or st[S_HAS_CID] == 0.0 or wk[afol + N_ID] != st[S_CID]:
        st[S_HAS_CID] = 1.0 if present else 0.0
        st[S_CID] = wk[afol + N_ID] if present else 0.0
        st[S_QLO], st[S_QHI] = p[P_Q_MIN], p[P_Q_MAX]
        return OK
    if st[S_HAS_PRED] == 0.0 or st[S_PRED_ID] != wk[afol + N_ID]:
        return OK
    k = int(st[S_PRED_BUF])
    ego, comp, sc = ego_b[k], comp_b[k], sc_b[k]
    observed = wk[afol + N_ACCEL]
    pred_c = st[S_PRED_COMP]
    diff = observed - pred_c
    i_s = _K.nearest(grid, st[S_PRED_EGO])
    i_o = _K.nearest(grid, observed)
    saf_o, spc_o, _ = _K.follower_cell(1, i_s, i_o, ego, comp, sc)
    fw_o = comp[_K.C_FW, i_o]
    i_p = _K.nearest(grid, pred_c)
    saf_p, spc_p, _ = _K.follower_cell(1, i_s, i_p, ego, comp, sc)
    fw_p = comp[_K.C_FW, i_p]
    # aggressiveness.update_estimate
    if not math.isfinite(diff):
        return 22
    if abs(diff) <= p[P_UPDATE_THRESHOLD]:
        return OK
    d0 = _total(fw_o, saf_o, spc_o, 0.0) - _total(fw_p, saf_p, spc_p, 0.0)
    d1 = (_total(fw_o, saf_o, spc_o, 1.0) - _total(fw_p, saf_p, spc_p, 1.0)) - d0
    b_lo, b_hi = p[P_BETA_MIN], p[P_BETA_MAX]
    if abs(d1) < 1e-12:
        if not d0 >= 0:
            return OK
        s0, s1 = p[P_Q_MIN], p[P_Q_MAX]
    else:
        b_zero = -d0 / d1
        if d1 > 0:
            lo, hi = _mx(b_zero, b_lo), b_hi
        else:
            lo, hi = b_lo, _mn(b_zero, b_hi)
        if lo > hi:
            return OK
        for b in (lo, hi):
            if not math.isfinite(b):
                return 24
        s0 = _cached(ck, cv, 1, lo)
        if s0 != s0:
            st[S_MISS] = lo
            return NEED_Q
        s1 = _cached(ck, cv, 1, hi)
        if s1 != s1:
            st[S_MISS] = hi
            return NEED_Q
    lo, hi = _mx(st[S_QLO], s0), _mn(st[S_QHI], s1)
    if lo > hi:
        lo, hi = s0, s1
    st[S_QLO], st[S_QHI] = lo, hi
    return OK


@njit
def _beta(st, ck, cv, q):  # pragma: no cover - compiled
    # beta_of_q from the cache: (status, beta).
    if not math.isfinite(q):
        return 23, 0.0
    b = _cached(ck, cv, 0, q)
    if b != b:
        st[S_MISS] = q
        return NEED_BETA, 0.0
    return OK, b


@njit
def _negotiate(p, st, wk, lead, alead, afol, t_now, lane, speed, lat, caccel, lw, ego_b,
               comp_b, sc_b, grid, ck, cv):  # fmt: skip
    # pragma: no cover - compiled
    # LateralDriver._negotiate: returns (status, has_request, request).
    other = 1.0 - lane
    to_go = abs(_centre(other, lw) - lat)
    if not (lw > 0 and math.isfinite(to_go)):
        return 20, False, 0.0
    t_cl = _mx(abs(to_go) * p[P_T_S] / lw, p[P_MIN_HORIZON])
    L = p[P_EGO_LEN]
    e_s, e_v, e_a, e_l = 0.0, _mx(speed, 0.0), caccel, L
    has_c = wk[afol + N_PRESENT] != 0.0
    has_a = wk[alead + N_PRESENT] != 0.0
    has_b = wk[lead + N_PRESENT] != 0.0
    c_s = c_v = c_a = c_l = a_s = a_v = a_a = a_l = b_s = b_v = b_a = b_l = 0.0
    if has_c:
        c_s, c_v, c_a, c_l = _game_car(wk, afol, L, False)
    if has_a:
        a_s, a_v, a_a, a_l = _game_car(wk, alead, L, True)
    if has_b:
        b_s, b_v, b_a, b_l = _game_car(wk, lead, L, True)
    # matrices_of_cars' checks
    if not (math.isfinite(t_cl) and t_cl > 0):
        return 20, False, 0.0
    if not _check_car(e_s, e_v, e_a, e_l):
        return 21, False, 0.0
    if has_c and not _check_car(c_s, c_v, c_a, c_l):
        return 21, False, 0.0
    if has_a and not _check_car(a_s, a_v, a_a, a_l):
        return 21, False, 0.0
    if has_b and not _check_car(b_s, b_v, b_a, b_l):
        return 21, False, 0.0
    # The buffer the stored prediction does not hold (LateralDriver._free_matrices).
    k = 1 if st[S_HAS_PRED] != 0.0 and st[S_PRED_BUF] == 0.0 else 0
    ego, comp, sc = ego_b[k], comp_b[k], sc_b[k]
    _K.game_vectors(
        ego, comp, sc, grid, grid, t_cl, e_s, e_v, e_a, e_l, c_s, c_v, c_a, c_l, a_s, a_v, a_a,
        a_l, b_s, b_v, b_a, b_l, has_c, has_a, has_b, p[P_RULE], p[P_MIN_BREAKPOINT],
        p[P_MIN_GAP], p[P_JERK_W], p[P_SPACE_SCALE], p[P_SIGMA_PER_TB], p[P_RAMP_SIGMA],
        p[P_MIN_SPEED],
    )  # fmt: skip
    status = _update_estimate(p, st, wk, afol, ego_b, comp_b, sc_b, grid, ck, cv)
    if status:
        return status, False, 0.0
    q_hat = 0.5 * (st[S_QLO] + st[S_QHI])
    beta_c = 0.0
    if has_c:
        status, beta_c = _beta(st, ck, cv, q_hat)
        if status:
            return status, False, 0.0
    status, beta_s = _beta(st, ck, cv, st[S_LAT_Q])
    if status:
        return status, False, 0.0
    # game.solution_values(m, beta_s, beta_c, gp, -1, True)
    stay_v, change_v, i_stay, i_change, a_stay, a_change, fallback, fallback_a = _K.solve(
        ego, comp, sc, has_c, beta_s, beta_c, p[P_K_MIN], p[P_TOL], -1
    )
    cl = 1 if (change_v > stay_v or change_v >= stay_v) else 0
    v_cl = change_v if cl else stay_v
    if cl:
        i_s, i_c = i_change, a_change
    else:
        i_s, i_c = i_stay, a_stay
    if not math.isfinite(v_cl):
        cl, i_s, i_c = 0, fallback, fallback_a
    stay_i = i_stay if math.isfinite(stay_v) else fallback
    change = cl == 1
    ego_accel = grid[i_s]
    comp_accel = grid[i_c]
    stay_accel = grid[stay_i]
    start = change
    if change and has_c:
        t = t_cl
        ps = 0.5 * ego_accel * t * t + speed * t
        pc = c_s + c_v * t + 0.5 * comp_accel * t * t
        if ps < pc:
            start = False
    if start:
        # _gaps_acceptable
        v = _mx(speed, 0.0)
        if has_a and wk[alead + N_GAP] < p[P_ACCEPT_GAP_M] + p[P_ACCEPT_GAP_S] * v:
            start = False
        elif has_c:
            if wk[afol + N_GAP] < p[P_ACCEPT_GAP_M] + p[P_ACCEPT_GAP_S] * wk[afol + N_SPEED]:
                start = False
    if start and other == 0.0:
        staying = _mn(stay_accel, 0.0)
        start = ego_accel >= staying - p[P_RETURN_MAX_DECEL]
    accel = ego_accel
    if change and not start:
        accel = stay_accel
    accel = _mx(accel, -p[P_YIELD_DECEL])
    if start:
        st[S_CHANGING] = 1.0
        st[S_TARGET] = other
    else:
        st[S_CHANGING] = 0.0
        st[S_TARGET] = lane
    st[S_ORIGIN] = lane
    st[S_HAS_PRED] = 0.0
    if not start and other == 0.0:
        return OK, False, 0.0
    if not has_c:
        return OK, False, 0.0
    if start:
        # competitor_answer(m, accel, True, q_hat, gp, comp_n.accel_mps2)
        status, beta_a = _beta(st, ck, cv, q_hat)
        if status:
            return status, False, 0.0
        i_a = _K.nearest(grid, accel)
        j = _K.competitor_best(1, i_a, ego, comp, sc, grid, beta_a, p[P_TOL], wk[afol + N_ACCEL])
        st[S_HAS_PRED] = 1.0
        st[S_PRED_ID] = wk[afol + N_ID]
        st[S_PRED_BUF] = float(k)
        st[S_PRED_EGO] = accel
        st[S_PRED_COMP] = grid[j]
    return OK, True, accel


@njit
def _lateral_reset(p, st, lane, lw):  # pragma: no cover - compiled
    # LateralDriver.reset (its snapshot checks are the caller's).
    ref = _centre(lane, lw)
    st[S_REF], st[S_INT], st[S_PATH], st[S_PATH_RATE] = ref, 0.0, ref, 0.0
    st[S_TARGET] = st[S_ORIGIN] = lane
    st[S_CHANGING] = 0.0
    st[S_HAS_CID] = 0.0
    st[S_CID] = 0.0
    st[S_QLO], st[S_QHI] = p[P_Q_MIN], p[P_Q_MAX]
    st[S_HAS_PRED] = 0.0
    st[S_LANE_ENTERED] = -math.inf
    st[S_LL + N_PRESENT] = 0.0
    st[S_LL_S] = -math.inf
    st[S_LA + N_PRESENT] = 0.0
    st[S_LA_S] = -math.inf


@njit
def _check_snapshot(lat, head, speed, caccel, kappa, lw):  # pragma: no cover - compiled
    # lane_change._check_snapshot (the copy's lane is 0 or 1 by construction).
    total = lat + head + speed + caccel + kappa
    if not math.isfinite(total + lw):
        finite = (
            math.isfinite(lat)
            and math.isfinite(head)
            and math.isfinite(speed)
            and math.isfinite(caccel)
            and math.isfinite(kappa)
            and math.isfinite(lw)
        )
        if not finite:  # fmt: skip
            return 10
    if lw <= 0:
        return 11
    return OK


@njit
def _lateral_step(p, ks, st, wk, t, lane, desired, vx, vy, kappa, lw, ego_b, comp_b, sc_b,
                  grid, ck, cv):  # fmt: skip
    # pragma: no cover - compiled
    # LateralDriver.step on the copy's snapshot (wk's original neighbours at W_LEAD.., the
    # held ones written to W_HLEAD, W_HALEAD): (status, sw, has_request, request).
    lat, head, speed, caccel = st[S_LAT], st[S_HEAD], st[S_SPEED], st[S_CACCEL]
    status = _check_snapshot(lat, head, speed, caccel, kappa, lw)
    if status:
        return status, 0.0, False, 0.0
    if not math.isfinite(desired):
        return 12, 0.0, False, 0.0
    _copy_nb(wk, W_HLEAD, wk, W_LEAD)
    _copy_nb(wk, W_HALEAD, wk, W_ALEAD)
    b_seen = wk[W_LEAD + N_PRESENT] != 0.0
    a_seen = wk[W_ALEAD + N_PRESENT] != 0.0
    if b_seen and a_seen:
        _copy_nb(st, S_LL, wk, W_LEAD)
        st[S_LL_S] = t
        _copy_nb(st, S_LA, wk, W_ALEAD)
        st[S_LA_S] = t
    else:
        # _hold_leader
        if b_seen:
            _copy_nb(st, S_LL, wk, W_LEAD)
            st[S_LL_S] = t
        else:
            _moved_on(wk, W_OLD, st, S_LL, st[S_LL_S], t, speed, p[P_LEADER_MEMORY])
            if (st[S_CHANGING] != 0.0 and wk[W_OLD + N_PRESENT] != 0.0
                    and lane == wk[W_OLD + N_LANE]):  # fmt: skip
                _copy_nb(wk, W_HLEAD, wk, W_OLD)
        # _hold_adjacent_leader
        if a_seen:
            _copy_nb(st, S_LA, wk, W_ALEAD)
            st[S_LA_S] = t
        else:
            _moved_on(wk, W_OLD, st, S_LA, st[S_LA_S], t, speed, p[P_ADJ_MEMORY])
            if wk[W_OLD + N_PRESENT] != 0.0 and wk[W_OLD + N_LANE] == 1.0 - lane:
                old_id = wk[W_OLD + N_ID]
                seen = (
                    wk[W_OLD + N_GAP] <= 0.0
                    or (wk[W_HLEAD + N_PRESENT] != 0.0 and wk[W_HLEAD + N_ID] == old_id)
                    or (wk[W_AFOL + N_PRESENT] != 0.0 and wk[W_AFOL + N_ID] == old_id)
                )
                if not seen:
                    _copy_nb(wk, W_HALEAD, wk, W_OLD)
    has_req, req = False, 0.0
    wants = _wants(p, wk, W_HLEAD, W_HALEAD, lane, speed, desired, False)
    if st[S_CHANGING] != 0.0 and not wants:
        wants = _wants(p, wk, W_HLEAD, W_HALEAD, lane, speed, desired, True)
    if lane == 0.0 and t - st[S_LANE_ENTERED] < p[P_MIN_INNER]:
        wants = False
    changing = st[S_CHANGING] != 0.0
    committed = changing and lane == st[S_TARGET] and lane != st[S_ORIGIN]
    if committed:
        st[S_HAS_PRED] = 0.0
        if abs(lat - _centre(lane, lw)) < p[P_COMPLETE_TOL]:
            st[S_CHANGING] = 0.0
            st[S_ORIGIN] = lane
            st[S_LANE_ENTERED] = t
    elif not changing and lane != st[S_ORIGIN]:
        st[S_TARGET] = st[S_ORIGIN]
        st[S_HAS_PRED] = 0.0
    elif wants or changing:
        status, has_req, req = _negotiate(
            p, st, wk, W_HLEAD, W_HALEAD, W_AFOL, t, lane, speed, lat, caccel, lw, ego_b,
            comp_b, sc_b, grid, ck, cv,
        )  # fmt: skip
        if status:
            return status, 0.0, False, 0.0
    else:
        st[S_TARGET] = lane
        st[S_ORIGIN] = lane
        st[S_CHANGING] = 0.0
        st[S_HAS_PRED] = 0.0
    lateral_rate = vx * math.sin(head) + vy * math.cos(head)
    if not math.isfinite(lateral_rate):
        return 18, 0.0, False, 0.0
    target = _centre(st[S_TARGET], lw)
    if not math.isfinite(target + lat + head + speed + kappa + lateral_rate):
        finite = (math.isfinite(target) and math.isfinite(lat) and math.isfinite(head)
                  and math.isfinite(speed) and math.isfinite(kappa))  # fmt: skip
        if not finite:
            return 19, 0.0, False, 0.0
    sw, new = _steering_kernel(
        st[S_REF], st[S_INT], st[S_PATH], st[S_PATH_RATE], ks, target, lat, speed, kappa, lw,
        p[P_LAT_DT], lateral_rate,
    )  # fmt: skip
    st[S_REF], st[S_INT], st[S_PATH], st[S_PATH_RATE] = new
    return OK, sw, has_req, req


# work array (wk) slots
W_LEAD, W_FOL, W_ALEAD, W_AFOL = 0, NB, 2 * NB, 3 * NB
"""The copy's snapshot's neighbours (``place_neighbours``)."""
W_HLEAD, W_HALEAD, W_OLD = 4 * NB, 5 * NB, 6 * NB
"""The lateral driver's held leaders B and A, and a remembered car moved on."""
W_CARS = 7 * NB
"""The four sensed cars, 7 floats each: valid, track, range, range rate, acceleration,
lane, length (leader, follower, adjacent leader, adjacent follower)."""
W_SIZE = W_CARS + 28


@njit
def _place(wk, own_s, own_lane, ego_len, car_speed, nb_s):  # pragma: no cover
    # rational.place_neighbours from the sensed cars at W_CARS into wk's four slots.
    for k in range(4):
        wk[k * NB + N_PRESENT] = 0.0
    for c in range(4):
        o_c = W_CARS + 7 * c
        if wk[o_c] == 0.0:
            continue
        ahead = c == 0 or c == 2
        length = wk[o_c + 6]
        half = 0.5 * (ego_len + length)
        if ahead:
            centre = nb_s + wk[o_c + 2] + half
            speed = car_speed + wk[o_c + 3]
        else:
            centre = nb_s - wk[o_c + 2] - half
            speed = car_speed - wk[o_c + 3]
        forward = centre >= own_s
        gap = centre - half - own_s if forward else own_s - (centre + half)
        k = (0 if wk[o_c + 5] == own_lane else 2) + (0 if forward else 1)
        o = k * NB
        if wk[o + N_PRESENT] == 0.0 or gap < wk[o + N_GAP]:
            wk[o + N_PRESENT] = 1.0
            wk[o + N_ID] = wk[o_c + 1]
            wk[o + N_GAP] = gap
            wk[o + N_SPEED] = speed  # floored at 0 below, once the slot is settled
            wk[o + N_ACCEL] = wk[o_c + 4]
            wk[o + N_LANE] = wk[o_c + 5]
            wk[o + N_LEN] = length
    for k in range(4):
        o = k * NB
        if wk[o + N_PRESENT] != 0.0:
            wk[o + N_SPEED] = _mx(wk[o + N_SPEED], 0.0)


@njit
def _decide(p, ks, st, wk, t, lane, grade, kappa, lw, car_speed, hw_s, hw_rr, ego_b, comp_b,
            sc_b, grid, ck, cv):  # fmt: skip
    # pragma: no cover - compiled
    # RationalModel.decide: (status, force, delta).
    finite_t = t - t == 0.0
    ods, ohw = int(p[P_OFF_DSQ]), int(p[P_OFF_HWQ])
    if p[P_HAS_HEADWAY] != 0.0:
        if not finite_t or not t < st[S_HW_NEXT] - 1e-9:
            # update_headway
            if not math.isfinite(t):
                return 14, 0.0, 0.0
            st[S_HW_NEXT] = st[S_HW_NEXT] + p[P_HW_PERIOD]
            steady = math.isfinite(hw_rr) and abs(hw_rr) <= p[P_HW_STEADY]
            if steady and hw_s < p[P_HW_BELOW]:
                _enqueue(st, ohw, int(p[P_HW_N]), _mx(hw_s, p[P_HW_MIN]), 1)
            st[S_HW_MEAN] = _py_mean(st, ohw, int(p[P_HW_N]))
    free = st[S_DS_MEAN]
    vx, vy = st[S_VX], st[S_VY]
    status, sw, has_req, req = _lateral_step(
        p, ks, st, wk, t, lane, free, vx, vy, kappa, lw, ego_b, comp_b, sc_b, grid, ck, cv
    )
    if status:
        return status, 0.0, 0.0
    # The ACC's leader: the original snapshot's, or A once a change to its lane is under way.
    lead = W_LEAD
    if (st[S_CHANGING] != 0.0 and st[S_TARGET] != lane and wk[W_ALEAD + N_PRESENT] != 0.0
            and wk[W_ALEAD + N_GAP] > 0.0
            and (wk[W_LEAD + N_PRESENT] == 0.0
                 or wk[W_ALEAD + N_GAP] < wk[W_LEAD + N_GAP])):  # fmt: skip
        lead = W_ALEAD
    speed = st[S_SPEED]
    has_gap = wk[lead + N_PRESENT] != 0.0
    gap = wk[lead + N_GAP] if has_gap else 0.0
    lead_v = wk[lead + N_SPEED] if has_gap else 0.0
    if st[S_HAS_ALIGN] != 0.0:
        if math.isfinite(st[S_ALIGN]):
            st[S_HAS_LAST] = 1.0
            st[S_LAST] = st[S_ALIGN]
        status = _align(p, st, speed, free, has_gap, gap, lead_v)
        if status:
            return status, 0.0, 0.0
    has_th = p[P_HAS_HEADWAY] != 0.0
    b_mode, b_int, b_prev = st[S_MODE], st[S_INTEGRAL], st[S_PREV_ERROR]
    status, mode, integral, error, _, accel = _acc_step(
        p, b_mode, b_int, b_prev, speed, free, has_gap, gap, lead_v, has_th, st[S_HW_MEAN]
    )
    if status:
        return status, 0.0, 0.0
    if p[P_BUMPLESS_SWITCH] != 0.0 and mode != b_mode and st[S_HAS_LAST] != 0.0:
        st[S_HAS_ALIGN], st[S_ALIGN] = 1.0, st[S_LAST]
        status = _align(p, st, speed, free, has_gap, gap, lead_v)
        if status:
            return status, 0.0, 0.0
        status, mode, integral, error, _, accel = _acc_step(
            p, st[S_MODE], st[S_INTEGRAL], st[S_PREV_ERROR], speed, free, has_gap, gap, lead_v,
            has_th, st[S_HW_MEAN],
        )  # fmt: skip
        if status:
            return status, 0.0, 0.0
    st[S_MODE], st[S_INTEGRAL], st[S_PREV_ERROR] = mode, integral, error
    st[S_HAS_LAST], st[S_LAST] = 1.0, accel
    if has_req:
        accel = _mn(accel, req)
    drag = p[P_HALF_RHO_A] * vx * _py_hypot(vx, vy)
    if grade != st[S_SLOPE_GRADE]:
        st[S_SLOPE_GRADE] = grade
        st[S_SLOPE_N] = p[P_MG] * math.sin(math.atan(grade))
    force = p[P_MASS] * accel + drag + st[S_SLOPE_N]
    full = _mn(p[P_MAX_DRIVE], p[P_MAX_POWER] / _mx(vx, 1.0))
    force = _mn(_mx(force, -p[P_MAX_BRAKE]), full)
    due = not finite_t or not t < st[S_DS_NEXT] - 1e-9
    if due or car_speed - car_speed != 0.0:
        # update_desired_speed (the model and the driver never disagree here)
        if not (math.isfinite(t) and math.isfinite(car_speed)):
            return 15 if math.isfinite(t) else 14, 0.0, 0.0
        if due:
            st[S_DS_NEXT] = st[S_DS_NEXT] + p[P_DS_PERIOD]
            n = int(p[P_DS_N])
            copies = 0 if mode == 1.0 else 1
            copies = min(copies, n)
            _enqueue(st, ods, n, _mx(car_speed, 0.0), copies)
            st[S_DS_MEAN] = _py_mean(st, ods, n)
    return OK, force, sw / p[P_STEERING_RATIO]


@njit
def _reset_copy(p, st, t, nb_s, nb_lat, nb_head, limit, kappa, lw, vx, vy, yaw):
    # pragma: no cover - compiled
    # ModelBasedCore._reset_copy with RationalCopy.reset_to and, at the first reset,
    # RationalModel.start (the snapshot's neighbours are not read there).
    has_accel = False
    accel = 0.0
    n_acc = int(p[P_N_ACC])
    if p[P_BUMPLESS_RESET] != 0.0 and st[S_N_ACCEL] != 0.0:
        has_accel = True
        accel = _np_mean(st, int(p[P_OFF_ACC]), min(int(st[S_N_ACCEL]), n_acc))
    st[S_VX], st[S_VY], st[S_W] = vx, vy, yaw
    st[S_S], st[S_LAT], st[S_HEAD] = nb_s, nb_lat, nb_head
    st[S_SPEED] = _py_hypot(vx, vy)
    st[S_LAT_Q] = st[S_Q]
    lane = 1.0 if nb_lat > 0.0 else 0.0
    status = _check_snapshot(nb_lat, nb_head, st[S_SPEED], st[S_CACCEL], kappa, lw)
    if st[S_STARTED] == 0.0:
        if status:
            return status
        st[S_MODE], st[S_INTEGRAL], st[S_PREV_ERROR] = 0.0, 0.0, 0.0
        st[S_HAS_LAST] = 0.0
        _lateral_reset(p, st, lane, lw)
        if not (math.isfinite(limit) and limit > 0):
            return 13
        ods, n = int(p[P_OFF_DSQ]), int(p[P_DS_N])
        for i in range(n):
            st[ods + i] = limit
        st[S_DS_NEXT] = t + p[P_DS_PERIOD]
        st[S_DS_MEAN] = _py_mean(st, ods, n)
        if p[P_HAS_HEADWAY] != 0.0:
            ohw, n = int(p[P_OFF_HWQ]), int(p[P_HW_N])
            for i in range(n):
                st[ohw + i] = p[P_HW_INITIAL]
            st[S_HW_NEXT] = t + p[P_HW_PERIOD]
            st[S_HW_MEAN] = _py_mean(st, ohw, n)
        st[S_STARTED] = 1.0
    elif lane != st[S_ORIGIN] and lane != st[S_TARGET]:
        # The car ended up in a lane the copy's manoeuvre does not lead to.
        if status:
            return status
        _lateral_reset(p, st, lane, lw)
    st[S_HAS_ALIGN] = 1.0 if has_accel else 0.0
    st[S_ALIGN] = accel
    st[S_WSTART] = t
    st[S_SUM_DFX] = 0.0
    st[S_N] = 0.0
    st[S_CAR_CHANGES] = 0.0
    st[S_MODEL_CHANGES] = 0.0
    return OK


@njit
def _lane(p, lane, lateral_m):  # pragma: no cover - compiled
    # ModelBasedCore._lane: the lane changes only lane_hysteresis_m past the line.
    h = p[P_HYSTERESIS]
    if lane < 0:
        return 1.0 if lateral_m > 0.0 else 0.0
    if lane == 0.0 and lateral_m > h:
        return 1.0
    if lane == 1.0 and lateral_m < -h:
        return 0.0
    return lane


@njit
def core_step(
    p, mem, cache, ego_b, comp_b, sc_b, grid, t, nb_s, nb_lat, nb_head, nb_lane,
    l_track, l_range, l_rr, l_accel, l_len, l_lane, l_valid,
    f_track, f_range, f_rr, f_accel, f_len, f_lane, f_valid,
    al_track, al_range, al_rr, al_accel, al_len, al_lane, al_valid,
    af_track, af_range, af_rr, af_accel, af_len, af_lane, af_valid,
    grade, kappa, limit, lw, speed_mps, vx_mps, vy_mps, yaw_radps, accel_mps2,
):  # fmt: skip  # pragma: no cover - compiled
    """``ModelBasedCore.step_values`` with the copy's step, on the sensed reading's row values
    (``NeighbourReading.row_values``' order after the ego's four), the map data and the car's
    motion at the start of the tick. ``mem`` holds st, its backup and the work array
    (``layout``); ``p`` the parameters, then the steering and the car's kernel constants.
    Returns (status, then the values of ``OUTPUT_FIELDS``)."""
    n_st = int(p[P_SIZE_ST])
    st = mem[:n_st]
    bak = mem[n_st : 2 * n_st]
    wk = mem[2 * n_st : 2 * n_st + W_SIZE]
    ks = p[P_SIZE : P_SIZE + N_STEER_K]
    kb = p[P_SIZE + N_STEER_K :]
    ck, cv = cache[0], cache[1]
    bak[:] = st
    status, warning, score, value, dfx, dfy, pred_s, pred_lat, window_end, dv = _core(
        p, ks, kb, st, wk, ego_b, comp_b, sc_b, grid, ck, cv, t, nb_s, nb_lat, nb_head,
        nb_lane, l_track, l_range, l_rr, l_accel, l_len, l_lane, l_valid, f_track, f_range,
        f_rr, f_accel, f_len, f_lane, f_valid, al_track, al_range, al_rr, al_accel, al_len,
        al_lane, al_valid, af_track, af_range, af_rr, af_accel, af_len, af_lane, af_valid,
        grade, kappa, limit, lw, speed_mps, vx_mps, vy_mps, yaw_radps, accel_mps2,
    )  # fmt: skip
    if status == NEED_BETA or status == NEED_Q:
        # Back to the state the step started from (the caller adds the value, steps again).
        miss = st[S_MISS]
        st[:] = bak
        st[S_MISS] = miss
    return (status, warning, score, value, dfx, dfy, pred_s, pred_lat, st[S_EX0], st[S_EY],
            st[S_Q], window_end, dv)  # fmt: skip


@njit
def _core(
    p, ks, kb, st, wk, ego_b, comp_b, sc_b, grid, ck, cv, t, nb_s, nb_lat, nb_head,
    nb_lane, l_track, l_range, l_rr, l_accel, l_len, l_lane, l_valid, f_track, f_range, f_rr,
    f_accel, f_len, f_lane, f_valid, al_track, al_range, al_rr, al_accel, al_len, al_lane,
    al_valid, af_track, af_range, af_rr, af_accel, af_len, af_lane, af_valid, grade, kappa,
    limit, lw, speed_mps, vx_mps, vy_mps, yaw_radps, accel_mps2,
):  # fmt: skip  # pragma: no cover - compiled
    n_acc = int(p[P_N_ACC])
    if math.isfinite(accel_mps2):
        k = int(st[S_N_ACCEL]) % n_acc
        st[int(p[P_OFF_ACC]) + k] = accel_mps2
        st[S_N_ACCEL] += 1.0
    lane = _lane(p, st[S_CAR_LANE], nb_lat)
    window_end = False
    if st[S_STARTED] == 0.0:
        st[S_CAR_LANE] = st[S_COPY_LANE] = lane
        status = _reset_copy(p, st, t, nb_s, nb_lat, nb_head, limit, kappa, lw, vx_mps,
                             vy_mps, yaw_radps)  # fmt: skip
        if status:
            return status, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0
        dfx = dfy = dv = 0.0
    else:
        dv = speed_mps - st[S_SPEED]
        copy_lane = _lane(p, st[S_COPY_LANE], st[S_LAT])
        if lane != st[S_CAR_LANE]:
            st[S_CAR_CHANGES] += 1.0
        if copy_lane != st[S_COPY_LANE]:
            st[S_MODEL_CHANGES] += 1.0
        st[S_CAR_LANE], st[S_COPY_LANE] = lane, copy_lane
        dfx = nb_s - st[S_S]
        dfy = nb_lat - st[S_LAT]
        st[S_SUM_DFX] += dfx
        st[S_N] += 1.0
        if t - st[S_WSTART] >= p[P_WINDOW] - 1e-9:
            ex = st[S_SUM_DFX] / st[S_N]  # (3.32)
            st[S_EY] = st[S_CAR_CHANGES] - st[S_MODEL_CHANGES]  # (3.33)
            st[S_EX2], st[S_EX1], st[S_EX0] = st[S_EX1], st[S_EX0], ex
            e0, e1, e2 = st[S_EX0], st[S_EX1], st[S_EX2]
            q_new = (
                p[P_Q_FORGET] * st[S_Q]
                + p[P_KPX] * (e0 - e1)
                + p[P_KIX] * e0
                + p[P_KDX] * (e0 - 2.0 * e1 + e2)
                + p[P_KIY] * st[S_EY]
            )  # (3.34)
            st[S_Q] = _mn(_mx(q_new, -p[P_Q_LIMIT]), p[P_Q_LIMIT])
            status = _reset_copy(p, st, t, nb_s, nb_lat, nb_head, limit, kappa, lw, vx_mps,
                                 vy_mps, yaw_radps)  # fmt: skip
            if status:
                return status, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0
            st[S_COPY_LANE] = st[S_CAR_LANE]
            window_end = True
    value = math.sqrt(p[P_W1] * dfx * dfx + p[P_W2] * dfy * dfy)  # (3.35)
    speed_score = p[P_SPEED_SCORE] != 0.0
    if p[P_FORWARD_ONLY] == 0.0 or dfx > 0.0:
        score = dv if speed_score else value
    else:
        score = 0.0
    warning = score >= (p[P_SPEED_THRESHOLD] if speed_score else p[P_THRESHOLD])
    pred_s, pred_lat = st[S_S], st[S_LAT]
    # RationalCopy.step: the copy's snapshot, its decision, its car over the tick.
    own_lane = 1.0 if st[S_LAT] > 0.0 else 0.0
    _set_car(wk, 0, l_valid, l_track, l_range, l_rr, l_accel, l_lane, l_len)
    _set_car(wk, 1, f_valid, f_track, f_range, f_rr, f_accel, f_lane, f_len)
    _set_car(wk, 2, al_valid, al_track, al_range, al_rr, al_accel, al_lane, al_len)
    _set_car(wk, 3, af_valid, af_track, af_range, af_rr, af_accel, af_lane, af_len)
    _place(wk, st[S_S], own_lane, p[P_EGO_LEN], speed_mps, nb_s)
    # car_headway: the real car's (time headway, range rate) to its sensed own-lane leader
    if l_valid and l_lane == nb_lane and not speed_mps < 1.0:
        hw_s, hw_rr = l_range / speed_mps, l_rr
    else:
        hw_s, hw_rr = math.inf, math.nan
    status, force, delta = _decide(
        p, ks, st, wk, t, own_lane, grade, kappa, lw, speed_mps, hw_s, hw_rr, ego_b, comp_b,
        sc_b, grid, ck, cv,
    )  # fmt: skip
    if status:
        return status, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0
    vx, vy, w, ax, s_m, lat_m, head, speed = _copy_kernel(
        st[S_VX], st[S_VY], st[S_W], force, delta, p[P_DT], kb, grade, st[S_S], st[S_LAT],
        st[S_HEAD], kappa,
    )  # fmt: skip
    st[S_VX], st[S_VY], st[S_W], st[S_CACCEL] = vx, vy, w, ax
    st[S_S], st[S_LAT], st[S_HEAD], st[S_SPEED] = s_m, lat_m, head, speed
    return OK, warning, score, value, dfx, dfy, pred_s, pred_lat, window_end, dv


@njit
def _set_car(wk, c, valid, track, range_m, range_rate, accel, lane, length):
    # pragma: no cover - compiled
    o = W_CARS + 7 * c
    wk[o] = 1.0 if valid else 0.0
    wk[o + 1] = track
    wk[o + 2] = range_m
    wk[o + 3] = range_rate
    wk[o + 4] = accel
    wk[o + 5] = lane
    wk[o + 6] = length


# ---------------------------------------------------------------- Python side


class CoreKernel:
    """The compiled core's arrays for one ``ModelBasedParams``: parameters, state (with its
    backup and the work array), the game's two sets of buffers and the beta caches."""

    def __init__(self, params) -> None:  # a ModelBasedParams (no import cycle)
        from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2
        from ua_sumo.detect.rational import kernel_params
        from ua_sumo.drivers.game import _setup
        from ua_sumo.drivers.steering import steering_kernel_params

        r = params.rational
        acc, lat, v, ds, hw = r.acc, r.lateral, r.vehicle, r.desired, r.headway
        gp = lat.game
        ag = gp.aggressiveness
        self.grid, kp, k_min, tol = _setup(gp)
        self._aggressiveness = ag
        n_acc = max(1, round(params.accel_average_s / r.dt_s))
        hw_n = hw.queue_size if hw is not None else 0
        off_ds = S_FIXED
        off_hw = off_ds + ds.queue_size
        off_acc = off_hw + hw_n
        self.n_st = off_acc + n_acc
        named = {
            P_WINDOW: params.window_s, P_KPX: params.kpx_per_m, P_KIX: params.kix_per_m,
            P_KDX: params.kdx_per_m, P_KIY: params.kiy_per_change,
            P_Q_FORGET: params.q_forget, P_Q_LIMIT: params.q_limit, P_W1: params.w1_per_m2,
            P_W2: params.w2_per_m2, P_THRESHOLD: params.threshold,
            P_SPEED_THRESHOLD: params.speed_threshold_mps,
            P_SPEED_SCORE: params.score_kind == "speed", P_FORWARD_ONLY: params.forward_only,
            P_BUMPLESS_RESET: params.bumpless_reset, P_HYSTERESIS: params.lane_hysteresis_m,
            P_DT: r.dt_s, P_BUMPLESS_SWITCH: r.bumpless_mode_switch,
            P_HAS_HEADWAY: hw is not None,
            P_T0: acc.t0_s, P_T_EPS: acc.t_eps_s, P_LOOKAHEAD: acc.lookahead_m,
            P_GAP_GAIN: acc.gap_gain_per_s, P_KP: acc.kp_per_s, P_KI: acc.ki_per_s2,
            P_KD: acc.kd, P_MAX_ACCEL: acc.max_accel_mps2, P_MAX_DECEL: acc.max_decel_mps2,
            P_DS_N: ds.queue_size, P_DS_PERIOD: ds.sample_period_s,
            P_DS_MULTI: ds.multi_enqueue, P_HW_N: hw_n,
            P_MASS: v.mass_kg, P_MAX_DRIVE: v.max_drive_force_n,
            P_MAX_POWER: v.max_drive_power_w, P_MAX_BRAKE: v.max_brake_force_n,
            P_STEERING_RATIO: v.steering_ratio,
            # RationalModel's own products, in its order
            P_HALF_RHO_A: 0.5 * AIR_DENSITY_KGPM3 * v.drag_area_m2,
            P_MG: v.mass_kg * GRAVITY_MPS2,
            P_SLOW_MARGIN: lat.slow_leader_margin_mps, P_SLOW_FRACTION: lat.slow_leader_fraction,
            P_CONSIDER_HW: lat.consider_headway_s, P_ADJ_ADVANTAGE: lat.adjacent_advantage_mps,
            P_RETURN_HW: lat.return_headway_s, P_FOLLOW_HW: lat.follow_headway_s,
            P_CONSIDER_CLOSING: lat.consider_closing_s,
            P_RETURN_CLOSING: lat.return_closing_time_s, P_LEADER_MEMORY: lat.leader_memory_s,
            P_ADJ_MEMORY: lat.adjacent_memory_s, P_RETURN_MAX_DECEL: lat.return_max_decel_mps2,
            P_MIN_INNER: lat.min_inner_lane_s, P_RETURN_MIN_HW: lat.return_min_headway_s,
            P_YIELD_DECEL: lat.yield_decel_mps2, P_MIN_HORIZON: lat.min_horizon_s,
            P_ACCEPT_GAP_M: lat.accept_gap_m, P_ACCEPT_GAP_S: lat.accept_gap_s,
            P_COMPLETE_TOL: lat.complete_tolerance_m, P_EGO_LEN: lat.ego_length_m,
            P_LAT_DT: lat.dt_s, P_T_S: lat.steering.lane_change_duration_s,
            P_K_MIN: k_min, P_TOL: tol, P_Q_MIN: ag.q_min, P_Q_MAX: ag.q_max,
            P_UPDATE_THRESHOLD: ag.update_threshold_mps2, P_BETA_MIN: ag.beta_min,
            P_BETA_MAX: ag.beta_max,
            P_OFF_DSQ: off_ds, P_OFF_HWQ: off_hw, P_OFF_ACC: off_acc, P_N_ACC: n_acc,
            P_SIZE_ST: self.n_st,
        }  # fmt: skip
        (named[P_RULE], named[P_MIN_BREAKPOINT], named[P_MIN_GAP], named[P_JERK_W],
         named[P_SPACE_SCALE], named[P_SIGMA_PER_TB], named[P_RAMP_SIGMA],
         named[P_MIN_SPEED]) = kp  # fmt: skip
        if hw is not None:
            named.update({
                P_HW_PERIOD: hw.sample_period_s, P_HW_INITIAL: hw.initial_s,
                P_HW_BELOW: hw.following_below_s, P_HW_STEADY: hw.steady_range_rate_mps,
                P_HW_MIN: hw.min_headway_s,
            })  # fmt: skip
        head = np.zeros(P_SIZE)
        for i, value in named.items():
            head[i] = float(value)
        steer = steering_kernel_params(lat.steering)
        if steer.size != N_STEER_K:
            raise ValueError(f"steering_kernel_params gives {steer.size} values, not {N_STEER_K}")
        self.p = np.concatenate([head, steer, kernel_params(v)])
        n = self.grid.size
        self.ego_b = np.zeros((2, _K.EGO_ROWS, n))
        self.comp_b = np.zeros((2, _K.COMP_ROWS, n))
        self.sc_b = np.zeros((2, _K.SCALARS))
        self.cache = np.full((2, 2, CACHE), math.nan)
        """[0]: keys, [1]: values; row 0 beta by q, row 1 q by beta."""
        self._filled = [0, 0]
        self.mem = np.zeros(2 * self.n_st + W_SIZE)
        self._entry = _compiled_entry(self)
        self.reset()

    def __getstate__(self) -> dict:
        # The compiled entry is machine code, which pickles not: found again on load.
        return {key: v for key, v in self.__dict__.items() if key != "_entry"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._entry = _compiled_entry(self)

    @property
    def st(self) -> np.ndarray:
        """The state (a view of ``mem``)."""
        return self.mem[: self.n_st]

    def reset(self) -> None:
        """A fresh core: ``ModelBasedCore.reset`` with a new copy (the caches are kept: their
        values are the functions')."""
        self.mem[:] = 0.0
        st = self.st
        st[S_WSTART] = math.nan
        st[S_CAR_LANE] = st[S_COPY_LANE] = -1.0
        st[S_SLOPE_GRADE] = math.nan

    def fill(self, status: int) -> None:
        """Add the value a step asked for (``NEED_BETA``, ``NEED_Q``) to the cache."""
        from ua_sumo.drivers.aggressiveness import beta_of_q, q_of_beta

        kind = 0 if status == NEED_BETA else 1
        key = float(self.mem[S_MISS])
        fn = beta_of_q if kind == 0 else q_of_beta
        value = float(fn(key, self._aggressiveness))
        slot = self._filled[kind] % CACHE
        self._filled[kind] += 1
        self.cache[0, kind, slot] = key
        self.cache[1, kind, slot] = value

    def step(self, time_s: float, row: tuple, geometry: tuple, motion: tuple) -> tuple:
        """One core step on ``NeighbourReading.row_values()``, the map's (grade, curvature,
        speed limit, lane width) and the car's (speed, vx, vy, yaw rate, acceleration) at the
        start of the tick: the values of ``OUTPUT_FIELDS``."""
        while True:
            out = self._entry(
                self.p, self.mem, self.cache, self.ego_b, self.comp_b, self.sc_b, self.grid,
                time_s, *row, *geometry, *motion,
            )  # fmt: skip
            status = out[0]
            if status == OK:
                return out[1:]
            if status >= 10:
                raise ValueError(f"ModelBasedCore: {ERRORS[status]}")
            self.fill(status)


def _compiled_entry(kernel: CoreKernel):
    """``core_step``'s entry for the loop's argument types (``compiled_entry``): the kernel's
    arrays; a float time; the row's floats, ints for lanes and tracks, bools for validity; the
    map's and the motion's floats. Every caller passes ``NeighbourReading``'s (``int`` track and
    lane, ``bool`` valid) and floats."""
    car = (0, 0.0, 0.0, 0.0, 0.0, 0, True)
    arrays = (kernel.p, kernel.mem, kernel.cache, kernel.ego_b, kernel.comp_b, kernel.sc_b,
              kernel.grid)  # fmt: skip
    return compiled_entry(core_step, (*arrays, 0.0, 0.0, 0.0, 0.0, 0, *car * 4, *(0.0,) * 9))


def warm() -> None:
    """Compile, or load from numba's cache, the core's kernel with the argument types of the
    loop (``kernels.warm_all``): one step with a sensed leader and three missing targets."""
    from ua_sumo.detect.model_based import ModelBasedParams
    from ua_sumo.sensors.neighbours import MISSING, SensedCar

    kernel = CoreKernel(ModelBasedParams())
    lead = SensedCar(1, 30.0, -6.0, 0.0, 4.5, 0, True)
    row = (100.0, -1.75, 0.0, 0, *lead, *MISSING, *MISSING, *MISSING)
    kernel.step(0.0, row, (0.0, 0.0, 30.0, 3.5), (28.0, 28.0, 0.0, 0.0, math.nan))
