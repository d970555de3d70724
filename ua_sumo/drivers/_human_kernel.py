"""The human driver's numeric step as one compiled (numba) kernel (``HumanDriver.step``).

One call per 50 Hz step replaces the Python of ``HumanDriver._advance_reference`` (the ACC-like
model of eq. 3.9 and Fig. 3.4-3.5, Gipps' eq. 1.1, the pull share), ``_perceive`` (the internal
model's bound and the UA reaction of Fig. 2.7-2.8) and ``_pedals`` (rules a-f of section 2.2.5,
eq. 2.10-2.13, the anticipation and the hold at a stop), with the driver's car model
(``car_model.CarAt``) read inside. The lateral driver, the pedal noise's draw and the
desired-speed estimator stay in Python.

Every value is the same IEEE expression, in the same order, as the Python it replaces, so the
state and the pedals are the same floats (``tests/drivers/test_human_kernel.py`` runs both on
the full vehicle). Three things make that so:

* ``max``/``min`` are Python's: ``_mx(a, b)`` is ``b if b > a else a`` (the first of equals,
  so a signed zero stays where Python keeps it);
* a square written ``x**2`` in Python is the C library's ``pow(x, 2.0)``, which differs from
  ``x * x`` in the last bit for about one value in a thousand; numba folds a constant exponent
  into ``x * x``, so the kernel raises to ``TWO`` read from the parameter array at run time,
  which calls the same ``pow``;
* ``exp`` and ``expm1`` are the C library's in both.

Layout: ``model`` (one per driver, ``pack_model``) holds the parameters at the ``P_*`` offsets
and then the car model's grids and tables; ``st`` holds the state at the ``S_*`` offsets and
the step's outputs at the ``O_*`` offsets (the caller's arrays: numba boxes returned arrays
expensively). Enumerations are codes: ``Foot``, ``Reaction`` and ``Mode`` in their declaration
order.
"""

from __future__ import annotations

import math

import numpy as np

from ua_sumo.vehicle._jit import njit

# ---------------------------------------------------------------- state (st)
S_REF_M, S_REF_V = 0, 1
S_ACC_MODE, S_ACC_INTEGRAL, S_ACC_PREV_ERROR = 2, 3, 4
S_FOOT, S_SWITCH_LEFT, S_THROTTLE_CMD, S_THROTTLE_HELD, S_BRAKE_CMD = 5, 6, 7, 8, 9
S_ACCEL_PEDAL, S_BRAKE_PEDAL, S_PREV_ERROR, S_PREV_RATE, S_SINCE = 10, 11, 12, 13, 14
S_REACTION, S_PHASE, S_PEAK, S_EXPECTED, S_SURPLUS_TIME = 15, 16, 17, 18, 19
S_CALM, S_BRAKE_LEVEL, S_BRAKE_HELD, S_SURPLUS = 20, 21, 22, 23
N_STATE = 24
O_ACCEL, O_BRAKE = 24, 25
"""Outputs: the accelerator reached and the brake within the foot's reach."""
ST_SIZE = 26

FOOT_ACCEL, FOOT_TO_BRAKE, FOOT_BRAKE, FOOT_TO_ACCEL = 0, 1, 2, 3
NORMAL, NOTICED, SHOCK, BRAKING = 0, 1, 2, 3
FREE, FOLLOWING = 0, 1

# ---------------------------------------------------------------- parameters (model)
_NAMES = (
    "TWO",
    # acc.AccParams
    "ACC_LOOKAHEAD", "ACC_T0", "ACC_T_EPS", "ACC_GAP_GAIN", "ACC_KP", "ACC_KI", "ACC_KD",
    "ACC_MAX_ACCEL", "ACC_MAX_DECEL",
    # gipps.GippsParams
    "G_A", "G_B", "G_B_HAT", "G_TAU", "G_S0", "G_EMERGENCY",
    # pedals.PedalParams
    "PD_TAU", "PD_K1", "PD_K2", "PD_K3", "PD_SWITCH", "PD_CAR_LENGTH", "PD_S0", "PD_LAG",
    "PD_LEAVE_BRAKE", "PD_COMFORT", "PD_MAX_DRIVE",
    # human.HumanParams
    "H_SHARE", "H_MAX_OFFSET", "H_SLACK", "H_REF_BRAKE_TIME", "H_REF_BRAKE_GAIN",
    "H_ANT_GAP", "H_ANT_MIN", "H_ANT_LIFT", "H_LEADER_MARGIN", "H_NEED_FACTOR",
    "H_STANDSTILL_V", "H_HOLD_DECEL", "H_PULL_AWAY", "H_MAX_BRAKE", "H_PANIC_BRAKE",
    # human.UaReactionParams
    "U_NOTICE", "U_PERSIST", "U_DELAY", "U_SHOCK", "U_LEVEL", "U_INEFFECTIVE", "U_SLOWING",
    "U_RELEASE", "U_PEAK_HOLD", "U_MARGIN", "U_MARGIN_FRACTION",
    # car model: sizes, full brake, then the offsets of its grids and tables
    "C_NP", "C_NS", "C_NG", "C_NBP", "C_NBS", "C_FULL_BRAKE",
    "C_PEDALS", "C_SPEEDS", "C_GRADES", "C_BPEDALS", "C_BSPEEDS", "C_TABLE", "C_BTABLE",
    "SAFE_SPEED",
)  # fmt: skip
(
    TWO,
    ACC_LOOKAHEAD, ACC_T0, ACC_T_EPS, ACC_GAP_GAIN, ACC_KP, ACC_KI, ACC_KD, ACC_MAX_ACCEL,
    ACC_MAX_DECEL,
    G_A, G_B, G_B_HAT, G_TAU, G_S0, G_EMERGENCY,
    PD_TAU, PD_K1, PD_K2, PD_K3, PD_SWITCH, PD_CAR_LENGTH, PD_S0, PD_LAG, PD_LEAVE_BRAKE,
    PD_COMFORT, PD_MAX_DRIVE,
    H_SHARE, H_MAX_OFFSET, H_SLACK, H_REF_BRAKE_TIME, H_REF_BRAKE_GAIN, H_ANT_GAP, H_ANT_MIN,
    H_ANT_LIFT, H_LEADER_MARGIN, H_NEED_FACTOR, H_STANDSTILL_V, H_HOLD_DECEL, H_PULL_AWAY,
    H_MAX_BRAKE, H_PANIC_BRAKE,
    U_NOTICE, U_PERSIST, U_DELAY, U_SHOCK, U_LEVEL, U_INEFFECTIVE, U_SLOWING, U_RELEASE,
    U_PEAK_HOLD, U_MARGIN, U_MARGIN_FRACTION,
    C_NP, C_NS, C_NG, C_NBP, C_NBS, C_FULL_BRAKE,
    C_PEDALS, C_SPEEDS, C_GRADES, C_BPEDALS, C_BSPEEDS, C_TABLE, C_BTABLE,
    SAFE_SPEED,
) = range(len(_NAMES))  # fmt: skip
N_PARAMS = len(_NAMES)


def pack_model(params, car, max_brake: float, panic_brake: float, safe_speed_mps: float):
    """The kernel's ``model`` array of one driver: ``params`` (a ``HumanParams``), its
    ``car`` (a ``CarModel``), the foot's reach normally and in a UA panic, and rule a's speed
    per car length (``10 * MPH_TO_MPS``)."""
    acc, gp, pd, ua = params.acc, params.gipps, params.pedals, params.ua
    head = [
        2.0,
        acc.lookahead_m, acc.t0_s, acc.t_eps_s, acc.gap_gain_per_s, acc.kp_per_s, acc.ki_per_s2,
        acc.kd, acc.max_accel_mps2, acc.max_decel_mps2,
        gp.max_accel_mps2, gp.max_decel_mps2, gp.leader_decel_estimate_mps2, gp.reaction_time_s,
        gp.standstill_margin_m, gp.emergency_decel_mps2,
        pd.reaction_time_s, pd.k1_per_m, pd.k2_per_m, pd.k3_s_per_m, pd.pedal_switch_s,
        pd.car_length_m, pd.standstill_gap_m, pd.pedal_lag_s, pd.throttle_to_leave_brake,
        pd.comfort_decel_mps2, pd.max_drive_accel_mps2,
        params.max_pull_share, params.max_reference_offset_m, params.reference_slack_m,
        params.reference_brake_time_s, params.reference_brake_gain_1ps2,
        params.anticipation_gap_s, params.anticipation_min_decel_mps2,
        params.anticipation_lift_decel_mps2, params.leader_margin_m, params.leader_need_factor,
        params.standstill_speed_mps, params.standstill_hold_decel_mps2, params.pull_away_gap_m,
        max_brake, panic_brake,
        ua.notice_threshold_mps2, ua.notice_persistence_s, ua.reaction_delay_s, ua.shock_s,
        ua.hard_brake if ua.brake_hard else ua.soft_brake, ua.ineffective_after_s,
        ua.slowing_mps2, ua.release_after_s, ua.peak_hold_s, ua.model_margin_mps2,
        ua.model_margin_fraction,
    ]  # fmt: skip
    sizes = [len(car.pedals), len(car.speeds_mps), len(car.grades), len(car.brake_pedals),
             len(car.brake_speeds_mps)]  # fmt: skip
    parts = [car.pedals, car.speeds_mps, car.grades, car.brake_pedals, car.brake_speeds_mps,
             np.asarray(car.accel_table_mps2, float).ravel().tolist(),
             # Rows by brake speed, as CarModel.brake_pedal_for reads them.
             np.asarray(car.brake_decel_table_mps2, float).T.ravel().tolist()]  # fmt: skip
    offsets, at = [], N_PARAMS
    for part in parts:
        offsets.append(at)
        at += len(part)
    head += [float(n) for n in sizes] + [float(car.full_brake_pedal)]
    head += [float(o) for o in offsets] + [safe_speed_mps]
    if len(head) != N_PARAMS:  # pragma: no cover - a layout edit that missed a name
        raise AssertionError(f"{len(head)} parameters packed, {N_PARAMS} named")
    values = head + [float(v) for part in parts for v in part]
    # Writeable and contiguous: one compiled signature for every driver.
    return np.ascontiguousarray(np.array(values, dtype=np.float64))


# ---------------------------------------------------------------- Python's min and max


@njit
def _mx(a, b):
    return b if b > a else a


@njit
def _mn(a, b):
    return b if b < a else a


# ---------------------------------------------------------------- the car model (CarAt)


@njit
def _locate(m, off, n, x, clamp):
    """``car_model._locate`` on the grid ``m[off:off + n]``: (cell, fraction)."""
    if clamp:
        if x <= m[off]:
            return 0, 0.0
        if x >= m[off + n - 1]:
            return n - 2, 1.0
    k = 0  # bisect_right: the first index whose value is > x
    while k < n and m[off + k] <= x:
        k += 1
    i = _mn(_mx(k - 1, 0), n - 2)
    return i, (x - m[off + i]) / (m[off + i + 1] - m[off + i])


@njit
def _at(m, speed, grade):
    """``CarAt(model, speed, grade)``'s cells: (speed cells 1 or 2, first cell, its weight,
    second cell, its weight, grade cell, grade fraction); ``speed`` clamped at 0 as
    ``CarModel.at`` does."""
    speed = _mx(speed, 0.0)
    iv, fv = _locate(m, int(m[C_SPEEDS]), int(m[C_NS]), speed, True)
    if fv == 0.0:
        n, i0, w0, i1, w1 = 1, iv, 1.0, 0, 0.0
    elif fv == 1.0:
        n, i0, w0, i1, w1 = 1, iv + 1, 1.0, 0, 0.0
    else:
        n, i0, w0, i1, w1 = 2, iv, 1.0 - fv, iv + 1, fv
    ig, fg = _locate(m, int(m[C_GRADES]), int(m[C_NG]), grade, False)
    return n, i0, w0, i1, w1, ig, fg


@njit
def _row_sum(m, c, k, wp, total):
    """``CarAt._row_sum``: ``total`` plus pedal row ``k``'s terms at pedal weight ``wp``."""
    n, i0, w0, i1, w1, ig, fg = c
    ns, ng = int(m[C_NS]), int(m[C_NG])
    base = int(m[C_TABLE]) + k * ns * ng
    cell = base + i0 * ng
    total += wp * w0 * (m[cell + ig] + fg * (m[cell + ig + 1] - m[cell + ig]))
    if n == 2:
        cell = base + i1 * ng
        total += wp * w1 * (m[cell + ig] + fg * (m[cell + ig + 1] - m[cell + ig]))
    return total


@njit
def _coast(m, c):
    return _row_sum(m, c, 0, 1.0, 0.0)


@njit
def _full(m, c):
    return _row_sum(m, c, int(m[C_NP]) - 1, 1.0, 0.0)


@njit
def _accel(m, c, pedal):
    """``CarAt.accel``."""
    ip, fp = _locate(m, int(m[C_PEDALS]), int(m[C_NP]), _mn(_mx(pedal, 0.0), 1.0), True)
    total = 0.0
    if fp != 1.0:
        total = _row_sum(m, c, ip, 1.0 - fp, total)
    if fp != 0.0:
        total = _row_sum(m, c, ip + 1, fp, total)
    return total


@njit
def _pedal_for_accel(m, c, accel):
    """``CarAt.pedal_for_accel``."""
    off, n = int(m[C_PEDALS]), int(m[C_NP])
    prev_p, prev_a = 0.0, _accel(m, c, m[off])
    if accel <= prev_a:
        return 0.0
    for k in range(1, n):
        pedal = m[off + k]
        a = _accel(m, c, pedal)
        if a >= accel:
            span = a - prev_a
            f = 1.0 if span <= 0.0 else (accel - prev_a) / span
            return prev_p + f * (pedal - prev_p)
        prev_p, prev_a = pedal, a
    return 1.0


@njit
def _pedal_for_share(m, c, share):
    """``CarAt.pedal_for_share``."""
    share = _mn(_mx(share, 0.0), 1.0)
    if share <= 0.0:
        return 0.0
    coast, full = _coast(m, c), _full(m, c)
    return _pedal_for_accel(m, c, coast + share * (full - coast))


@njit
def _brake_pedal_for(m, decel, speed):
    """``CarModel.brake_pedal_for``."""
    if not decel > 0.0:
        return 0.0
    nbs, nbp = int(m[C_NBS]), int(m[C_NBP])
    iv, fv = _locate(m, int(m[C_BSPEEDS]), nbs, speed, True)
    lo = int(m[C_BTABLE]) + iv * nbp
    hi = int(m[C_BTABLE]) + _mn(iv + 1, nbs - 1) * nbp
    pedals = int(m[C_BPEDALS])
    d0 = m[lo] + fv * (m[hi] - m[lo])
    if decel <= d0:
        return m[pedals] * decel / d0
    prev = d0
    for i in range(1, nbp):
        d = m[lo + i] + fv * (m[hi + i] - m[lo + i])
        if decel <= d:
            span = d - prev
            f = 1.0 if span <= 0.0 else (decel - prev) / span
            return m[pedals + i - 1] + f * (m[pedals + i] - m[pedals + i - 1])
        prev = d
    return 1.0


@njit
def _brake_for(m, c, decel, v):
    """``HumanDriver._brake_for`` (``pedals.brake_demand_for`` of ``-decel``): the brake pedal
    that gives ``decel`` in all."""
    missing = _coast(m, c) - -decel
    if missing <= 0.0:
        return 0.0
    return _brake_pedal_for(m, missing, v)


# ---------------------------------------------------------------- the longitudinal models


@njit
def _acc_step(m, st, dt, speed, free_speed, has_gap, gap, lead_v):
    """``acc.acc_step`` (the default headway t0); writes the new state into ``st``, returns
    the commanded acceleration."""
    if has_gap and gap > m[ACC_LOOKAHEAD]:
        has_gap = False
    mode = int(st[S_ACC_MODE])
    if not has_gap:
        if mode == FOLLOWING:
            mode = FREE
    else:
        if speed <= 1e-6:  # acc.time_headway_s
            headway = math.inf if gap > 0 else 0.0
        else:
            headway = gap / speed
        if mode == FREE:
            mode = FOLLOWING if headway < m[ACC_T0] else FREE
        else:
            mode = FREE if headway > m[ACC_T0] + m[ACC_T_EPS] else FOLLOWING
    if mode == FREE or not has_gap:
        desired = free_speed
    else:
        follow = lead_v + m[ACC_GAP_GAIN] * (gap - m[ACC_T0] * speed)
        desired = _mn(_mx(follow, 0.0), free_speed)
    error = desired - speed
    integral = st[S_ACC_INTEGRAL]
    accel_raw = m[ACC_KP] * error + m[ACC_KI] * integral
    accel_raw += m[ACC_KD] * (error - st[S_ACC_PREV_ERROR]) / dt
    accel = _mn(_mx(accel_raw, -m[ACC_MAX_DECEL]), m[ACC_MAX_ACCEL])
    saturated = accel != accel_raw and (accel_raw > 0) == (error > 0)
    st[S_ACC_MODE] = mode
    st[S_ACC_INTEGRAL] = integral if saturated else integral + error * dt
    st[S_ACC_PREV_ERROR] = error
    return accel


@njit
def _gipps_accel(m, speed, desired, has_gap, gap, lead_v):
    """``gipps.target_accel_mps2``."""
    ratio = _mx(speed, 0.0) / desired
    tau = m[G_TAU]
    free = speed + 2.5 * m[G_A] * tau * (1.0 - ratio) * math.sqrt(0.025 + ratio)
    free = _mx(free, 0.0)
    floor = -m[G_B]
    target = free
    if has_gap:
        big_b, two = m[G_B], m[TWO]
        spacing = gap - m[G_S0]
        lead = _mx(lead_v, 0.0)
        radicand = big_b**two * tau**two + big_b * (
            2.0 * spacing - 2.0 * speed * tau + lead**two / m[G_B_HAT]
        )
        braking = 0.0 if radicand <= 0.0 else _mx(-big_b * tau + math.sqrt(radicand), 0.0)
        if braking < free:
            target, floor = braking, -m[G_EMERGENCY]
    accel = (target - speed) / tau
    return _mn(_mx(accel, floor), m[G_A])


@njit
def _held_at_stop(m, v, has_lead, gap, lead_v):
    """``HumanDriver._held_at_stop``."""
    if v >= m[H_STANDSTILL_V] or not has_lead:
        return False
    room = m[PD_S0] + m[H_PULL_AWAY]
    return lead_v < m[H_STANDSTILL_V] or gap < room


# ---------------------------------------------------------------- the pedals


@njit
def _moved(m, st, dt, throttle_target, brake_target, alpha):
    """``pedals._moved``: the foot and the pedals into ``st`` (the revision fields are the
    caller's)."""
    foot, left = int(st[S_FOOT]), _mx(st[S_SWITCH_LEFT] - dt, 0.0)
    if foot == FOOT_ACCEL and brake_target > 0.0:
        foot, left = FOOT_TO_BRAKE, m[PD_SWITCH]
    elif foot == FOOT_BRAKE and brake_target <= 0.0 and throttle_target > m[PD_LEAVE_BRAKE]:
        foot, left = FOOT_TO_ACCEL, m[PD_SWITCH]
    elif foot == FOOT_TO_BRAKE and left <= 0.0:
        foot = FOOT_BRAKE
    elif foot == FOOT_TO_ACCEL and left <= 0.0:
        foot = FOOT_ACCEL
    accel_goal = throttle_target if foot == FOOT_ACCEL else 0.0
    brake_goal = brake_target if foot == FOOT_BRAKE else 0.0
    accel = st[S_ACCEL_PEDAL] + (accel_goal - st[S_ACCEL_PEDAL]) * alpha
    brake = st[S_BRAKE_PEDAL] + (brake_goal - st[S_BRAKE_PEDAL]) * alpha
    if foot == FOOT_BRAKE:
        accel = 0.0
    if foot == FOOT_ACCEL:
        brake = 0.0
    st[S_FOOT], st[S_SWITCH_LEFT] = foot, left
    st[S_ACCEL_PEDAL], st[S_BRAKE_PEDAL] = accel, brake


@njit
def _needed_decel(m, v, gap, lead_v, lead_a, margin):
    """``HumanDriver._needed_decel_mps2``."""
    room = gap - margin
    if room <= 0.0:
        return math.inf
    closing = v - lead_v
    need = closing * closing / (2.0 * room) if closing > 0.0 else 0.0
    lead_decel = -lead_a
    if lead_decel > 0.3:
        need = _mx(need, v * v / (2.0 * (room + lead_v ** m[TWO] / (2.0 * lead_decel))))
    return need


@njit
def _anticipation(m, c, c_level, v, gap, lead_v, lead_a):
    """``HumanDriver._anticipation``: (lift, brake pedal)."""
    s0 = m[PD_S0]
    closing = v - lead_v
    decel = 0.0
    margin = gap - s0 - m[H_ANT_GAP] * lead_v
    if closing > 0.0 and margin > 0.0:
        decel = closing * closing / (2.0 * margin)
    lead_decel = -lead_a
    if lead_decel > 0.3 and v > 0.0:
        room = gap - s0 + lead_v ** m[TWO] / (2.0 * lead_decel)
        if room > 0.0:
            decel = _mx(decel, v * v / (2.0 * room))
    climb = _mx(_coast(m, c_level) - _coast(m, c), 0.0)
    lift = decel >= m[H_ANT_LIFT] + climb
    if decel < m[H_ANT_MIN]:
        return lift, 0.0
    brake = _brake_for(m, c, decel, v)
    return lift or brake > 0.0, brake


@njit
def _revise(m, st, c, c_level, dt, x, v, has_lead, gap, lead_v, lead_a, jitter, alpha):
    """``HumanDriver._pedals`` at a revision: the demands, eq. 2.12 and the pedal map."""
    error = st[S_REF_M] - x
    ref_v = st[S_REF_V]
    lift, brake = False, 0.0  # combine(): the first demand is PedalDemand()
    if has_lead:
        # pedals.rule_c_pedal_demand (following_demand, brake_theta, brake_position)
        safe = m[PD_S0] + m[PD_CAR_LENGTH] * _mx(v, 0.0) / m[SAFE_SPEED]
        c_lift, theta = False, 0.0
        if not gap > safe:
            closing = v - lead_v
            if closing <= 0.0:
                theta = 0.0
            else:
                theta = math.inf if gap <= 0.0 else closing / gap
            c_lift = True
        c_brake = m[C_FULL_BRAKE] * -math.expm1(-theta) if theta > 0.0 else 0.0
        e_lift, e_brake = _anticipation(m, c, c_level, v, gap, lead_v, lead_a)
        lead_brake = _mx(c_brake, e_brake)
        if lead_brake > 0.0:
            margin = m[H_LEADER_MARGIN] + m[H_ANT_GAP] * lead_v
            need = m[H_NEED_FACTOR] * _needed_decel(m, v, gap, lead_v, lead_a, margin)
            lead_brake = _mn(lead_brake, _brake_for(m, c, need, v))
        lift = lift or (c_lift or e_lift)
        brake = _mx(brake, lead_brake)
    if _held_at_stop(m, v, has_lead, gap, lead_v):
        ramp = 1.0 - 0.5 * _mn(_mx(v, 0.0) / m[H_STANDSTILL_V], 1.0)
        lift = True
        brake = _mx(brake, _brake_pedal_for(m, m[H_HOLD_DECEL], 0.0) * ramp)
    if error < -m[H_SLACK] and v > ref_v:
        decel = (v - ref_v) / m[H_REF_BRAKE_TIME] + (m[H_REF_BRAKE_GAIN] * (-error - m[H_SLACK]))
        decel = _mn(decel, m[PD_COMFORT])
        brake = _mx(brake, _brake_for(m, c, decel, v))
    # pedals.pedal_step at a revision (no demand carries a theta: rule c's is a pedal here)
    rate = ref_v - v
    du = (
        m[PD_K1] * error
        + m[PD_K2] * (error - st[S_PREV_ERROR])
        + m[PD_K3] * (rate - st[S_PREV_RATE])
    )
    throttle = 0.0 if lift else _mn(_mx(st[S_THROTTLE_CMD] + du, 0.0), 1.0)
    held = _mn(_mx(throttle + jitter, 0.0), 1.0)
    share = m[H_SHARE]
    # pedals.pedal_map_for's press(min(u, share))
    cap = _pedal_for_accel(m, c, m[PD_MAX_DRIVE])
    held = _mn(_pedal_for_share(m, c, _mn(held, share)), cap)
    brake = _mx(0.0, _mn(_mx(brake, 0.0), 1.0))
    _moved(m, st, dt, held, brake, alpha)
    if throttle > share and _pedal_for_share(m, c, share) < cap:
        throttle = share
    st[S_THROTTLE_CMD], st[S_THROTTLE_HELD], st[S_BRAKE_CMD] = throttle, held, brake
    st[S_PREV_ERROR], st[S_PREV_RATE], st[S_SINCE] = error, rate, 0.0


# ---------------------------------------------------------------- the step


@njit
def human_step(
    m, st, dt, x, v, grade, felt, desired, has_lead, gap, lead_v, lead_a, has_req, req, jitter
):
    """One step of ``HumanDriver`` after its lateral decision (module docstring): the state
    in ``st`` moves on by ``dt``; ``x``, ``v``, ``grade``: the snapshot's; ``felt``: the
    plant's longitudinal acceleration; ``desired``: the driver's desired speed; the leader to
    follow (``has_lead``: its gap, speed, acceleration); the game's acceleration request
    (``has_req``); ``jitter``: this step's pedal noise. Writes the outputs at ``O_*``."""
    c = _at(m, v, grade)
    # ---- HumanDriver._advance_reference
    vr, ref_m = st[S_REF_V], st[S_REF_M]
    r_gap = gap + (x - ref_m) if has_lead else 0.0
    accel = _acc_step(m, st, dt, vr, desired, has_lead, r_gap, lead_v)
    accel = _mn(accel, _gipps_accel(m, vr, desired, has_lead, r_gap, lead_v))
    if has_req:
        accel = _mn(req, accel)
    if accel > 0.0:
        coast = _coast(m, c)
        pull = coast + m[H_SHARE] * (_full(m, c) - coast)
        accel = _mn(accel, _mx(pull, 0.0))
    new_v = _mx(vr + accel * dt, 0.0)
    ref = ref_m + 0.5 * (vr + new_v) * dt
    ref = _mn(_mx(ref, x - m[H_MAX_OFFSET]), x + m[H_MAX_OFFSET])
    if _held_at_stop(m, v, has_lead, gap, lead_v):
        ref, new_v = _mn(ref, x), 0.0
    # ---- HumanDriver._perceive
    coast = _coast(m, c)
    now = _accel(m, c, st[S_ACCEL_PEDAL]) - coast
    peak = _mx(now, now + (st[S_PEAK] - now) * math.exp(-dt / m[U_PEAK_HOLD]))
    expected = coast + peak * (1.0 + m[U_MARGIN_FRACTION]) + m[U_MARGIN]
    surplus = felt - expected
    notice = m[U_NOTICE]
    reaction = int(st[S_REACTION])
    at_level = reaction == BRAKING and st[S_BRAKE_PEDAL] >= 0.9 * st[S_BRAKE_LEVEL]
    st[S_REF_M], st[S_REF_V] = ref, new_v
    phase = st[S_PHASE] + dt
    st[S_PEAK], st[S_EXPECTED], st[S_SURPLUS] = peak, expected, surplus
    st[S_SURPLUS_TIME] = st[S_SURPLUS_TIME] + dt if surplus > notice else 0.0
    st[S_CALM] = 0.0 if surplus > 0.5 * notice else st[S_CALM] + dt
    st[S_BRAKE_HELD] = st[S_BRAKE_HELD] + dt if at_level else 0.0
    if reaction == NORMAL:
        if st[S_SURPLUS_TIME] >= m[U_PERSIST]:
            reaction, phase = NOTICED, 0.0
    elif reaction == NOTICED:
        if phase >= m[U_DELAY]:
            reaction, phase = SHOCK, 0.0
    elif reaction == SHOCK:
        if phase >= m[U_SHOCK]:
            reaction, phase = BRAKING, 0.0
            st[S_BRAKE_LEVEL], st[S_CALM] = m[U_LEVEL], 0.0
    else:
        if st[S_BRAKE_HELD] >= m[U_INEFFECTIVE] and felt > m[U_SLOWING]:
            st[S_BRAKE_LEVEL] = 1.0
        braked = phase - m[PD_SWITCH]
        if (st[S_CALM] >= m[U_RELEASE] and braked > m[U_RELEASE]) or v < 0.5:
            reaction, phase = NORMAL, 0.0
            st[S_REF_M], st[S_REF_V] = x, v
            st[S_ACC_MODE], st[S_ACC_INTEGRAL], st[S_ACC_PREV_ERROR] = FREE, 0.0, 0.0
            st[S_THROTTLE_CMD], st[S_THROTTLE_HELD] = 0.0, 0.0
            st[S_SURPLUS_TIME], st[S_BRAKE_HELD] = 0.0, 0.0
    st[S_REACTION], st[S_PHASE] = reaction, phase
    # ---- HumanDriver._pedals
    alpha = -math.expm1(-dt / m[PD_LAG])
    if reaction == SHOCK:
        _moved(m, st, dt, 0.0, 0.0, alpha)
    elif reaction == BRAKING:
        _moved(m, st, dt, 0.0, st[S_BRAKE_LEVEL], alpha)
    elif st[S_SINCE] + dt >= m[PD_TAU] - 1e-9:  # pedals.revision_due
        c_level = _at(m, v, 0.0)
        _revise(m, st, c, c_level, dt, x, v, has_lead, gap, lead_v, lead_a, jitter, alpha)
    else:
        st[S_SINCE] = st[S_SINCE] + dt
        _moved(m, st, dt, st[S_THROTTLE_HELD], st[S_BRAKE_CMD], alpha)
    # ---- the foot's reach (HumanDriver.step)
    reach = m[H_PANIC_BRAKE] if reaction == BRAKING else m[H_MAX_BRAKE]
    st[O_ACCEL] = st[S_ACCEL_PEDAL]
    st[O_BRAKE] = _mn(st[S_BRAKE_PEDAL], reach)


def warm() -> None:
    """Compile (or load) ``human_step`` with the one signature ``HumanDriver`` calls it with
    (``ua_sumo.kernels.warm_all``): a small made-up car model, so that no measurement runs."""
    from ua_sumo.drivers.car_model import CarModel
    from ua_sumo.drivers.human import HumanParams

    car = CarModel(
        pedals=(0.0, 1.0), speeds_mps=(0.0, 40.0), grades=(-0.1, 0.1),
        accel_table_mps2=np.array([[[-0.5, -0.3], [-1.0, -0.8]], [[3.0, 3.2], [1.0, 1.2]]]),
        brake_pedals=(0.1, 1.0), brake_speeds_mps=(10.0, 30.0),
        brake_decel_table_mps2=np.array([[1.0, 1.0], [9.0, 9.0]]), max_brake_decel_mps2=9.0,
    )  # fmt: skip
    model = pack_model(HumanParams(), car, 0.8, 1.0, 4.4704)
    st = np.zeros(ST_SIZE)
    st[S_SINCE] = math.inf
    for lead, req in ((False, False), (True, True)):
        human_step(model, st, 0.02, 0.0, 10.0, 0.0, 0.1, 27.0, lead, 20.0, 9.0, -1.0, req, 0.5,
                   0.001)  # fmt: skip


__all__ = ["N_STATE", "O_ACCEL", "O_BRAKE", "ST_SIZE", "human_step", "pack_model", "warm"]
