"""Compiled hot path of the full vehicle: one 50 Hz step = ``n_sub`` fixed sub-steps.

State, inputs, parameters and outputs are flat float64 arrays indexed by the constants below
(``ua_sumo.vehicle.plant`` converts them to and from named dataclasses). The scheme per sub-step:

* first-order lags (throttle tau_e, brake pressure tau_b, lock-up, booster) exactly;
* engine speed linearly implicit in its own Jacobian; each wheel's speed and transient slip
  kappa' (``ua_sumo.vehicle.tyre``) linearly implicit in their 2x2 Jacobian, because the tyre
  at low speed and the lock-up clutch are far too stiff for an explicit step;
* the friction brake as Coulomb friction solved with the wheel step: the brake torque is the
  one that brings the wheel to rest in this sub-step when that is within the capacity (the
  wheel then sticks), otherwise the capacity against the motion. Sticking needs no
  regularisation, so a braked car on a grade stands still;
* the stop: when the body's speed passes zero every contact patch stops sliding, and a tyre
  whose slip state lies beyond the peak (a locked wheel) is moved to the rising branch at the
  same force (``tyre.rising_branch_slip``); below V_threshold the patch's damping d_x acts on
  the carcass deflection rate whatever the slope of the force curve. The carcasses then
  release the braking force m a / (4 c_x) per tyre critically damped: the car rocks back by
  that deflection (7 mm after a 7.5 m/s^2 stop) at under 0.1 m/s, and its acceleration goes to
  zero within about 60 ms, overshooting by exp(-2) of the deceleration
  (tests/vehicle/test_stops_and_grades.py). Before, the falling branch acted as a spring of
  negative stiffness and threw the car back at 0.22 m/s with +4.4 m/s^2;
* everything else explicit (Euler; roll and pitch semi-implicit Euler). The scheme is first
  order (tests/vehicle/test_lateral_energy_integration.py).

The gearbox shifts by a schedule of speed and throttle with downshift hysteresis, plus grade
logic (``upshift_allowed``): up a climb an upshift into a gear that at full load would leave
less than ``GearboxParams.grade_reserve_mps2`` over the road load is refused
(tests/vehicle/test_grade_logic.py).

Reading of eq. 2.14 (UA as ``real V_frontwheel = V_frontwheel + 0.1 m/s``, "an instantaneous
increase of the velocity to drive wheels"): while the fault acts, the drive tyres see their rim
``U_WHEEL_OFFSET`` faster than the wheels actually turn. The extra slip follows
dv / max(|V_x|, V_threshold) (eq. 2.9 applied to the offset) through the tyre's zero-slip
relaxation length and adds its traction force to the body; the fault, not the driveline,
supplies the reaction torque, so the wheels' own dynamics are unchanged and the car accelerates
by about 2 C_kappa dv / (m |V_x|) (tests/vehicle/test_low_speed_faults_abs.py). Applying it
as a jump of the wheel speed instead has no effect: a torque-driven wheel returns within
milliseconds to the speed its torque balance dictates. The fault's work on the body is
booked separately (``X_E_FAULT``).
"""

from __future__ import annotations

import math

import numpy as np

from ua_sumo.vehicle._jit import njit
from ua_sumo.vehicle.pedal import pedal_force
from ua_sumo.vehicle.tyre import rising_branch_slip, tyre_forces

# ---- state
X_VX, X_VY, X_R = 0, 1, 2
X_W0 = 3  # wheel speeds FL, FR, RL, RR at 3..6 [rad/s]
X_WE = 7
X_THR, X_PRESS, X_VAC = 8, 9, 10
X_ROLL, X_ROLL_RATE, X_PITCH, X_PITCH_RATE = 11, 12, 13, 14
X_GEAR, X_GEAR_TARGET, X_SHIFT_T, X_LOCK, X_FUEL_CUT = 15, 16, 17, 18, 19
X_AX, X_AY, X_BRAKE_PREV, X_LEVER = 20, 21, 22, 23
X_DIST, X_TIME = 24, 25
# energy accumulators [J]
X_E_ENGINE, X_E_CONVERTER, X_E_LINE, X_E_DRIVE = 26, 27, 28, 29
X_E_BRAKE, X_E_ROLL, X_E_SLIP, X_E_DRAG, X_E_GRADE = 30, 31, 32, 33, 34
X_KAP0 = 35  # transient longitudinal slip kappa' of FL, FR, RL, RR at 35..38 [-]
X_DEL0 = 39  # slip added by the drive-wheel speed fault (eq. 2.14), FL, FR at 39..40 [-]
X_ABS0 = 41  # ABS pressure factor per wheel at 41..44 [0, 1]
X_E_FAULT = 45  # work of the wheel-speed fault on the body [J]
N_STATE = 46

# ---- inputs
U_ACCEL, U_BRAKE, U_STEER, U_GRADE = 0, 1, 2, 3
U_TORQUE_OFFSET, U_WHEEL_OFFSET, U_BRAKE_EFF, U_ASSIST, U_THR_LIMIT = 4, 5, 6, 7, 8
N_INPUT = 9

# ---- parameters
PARAM_NAMES = (
    "mass", "sprung_mass", "h", "twf", "twr", "lf", "lr", "muf", "mur", "huf", "hur",
    "iz", "ix", "iy", "d_roll", "d_pitch", "k_roll_f", "k_roll_r", "c_roll_f", "c_roll_r",
    "k_pitch", "c_pitch", "drag_k", "iw_f", "iw_r", "steer_ratio",
    "radius", "f_rr", "v_th",
    "je", "tau_e", "idle_rpm", "idle_base", "idle_gain", "idle_max", "fc_on", "fc_off",
    "redline", "vac_max", "flow_k0", "flow_k1",
    "lock_max", "lock_slip", "tau_lock", "lock_gear", "lock_v", "lock_thr",
    "final_drive", "eta", "hyst", "shift_t", "shift_dip", "n_gears",
    "tau_b", "pedal_k", "pedal_ratio", "boost", "diaphragm", "a_mc", "p_max",
    "kb_f", "kb_r", "refill", "vac_use",
    "abs_on", "abs_dump", "abs_apply", "abs_tdump", "abs_tapply", "abs_vmin", "peak_slip",
    "c_carc", "d_carc", "c_slip",
    "g", "tau_unlock", "pedal_knee", "pedal_full", "grade_reserve",
)  # fmt: skip
P = {name: i for i, name in enumerate(PARAM_NAMES)}
(P_MASS, P_MC, P_H, P_TWF, P_TWR, P_LF, P_LR, P_MUF, P_MUR, P_HUF, P_HUR,
 P_IZ, P_IX, P_IY, P_DROLL, P_DPITCH, P_KRF, P_KRR, P_CRF, P_CRR,
 P_KP, P_CP, P_DRAG, P_IWF, P_IWR, P_STEER,
 P_RAD, P_FRR, P_VTH,
 P_JE, P_TAUE, P_IDLE, P_IDLE0, P_IDLEK, P_IDLEMAX, P_FCON, P_FCOFF,
 P_RED, P_VACMAX, P_FK0, P_FK1,
 P_LOCKMAX, P_LOCKSLIP, P_TAULOCK, P_LOCKGEAR, P_LOCKV, P_LOCKTHR,
 P_FD, P_ETA, P_HYST, P_SHIFTT, P_SHIFTDIP, P_NG,
 P_TAUB, P_PEDALK, P_PRATIO, P_BOOST, P_DIAPH, P_AMC, P_PMAX,
 P_KBF, P_KBR, P_REFILL, P_VACUSE,
 P_ABSON, P_ABSDUMP, P_ABSAPPLY, P_ABSTDUMP, P_ABSTAPPLY, P_ABSVMIN, P_PEAKSLIP,
 P_CCARC, P_DCARC, P_CSLIP,
 P_G, P_TAUUNLOCK, P_PEDALKNEE, P_PEDALFULL, P_GRADERES) = range(len(PARAM_NAMES))  # fmt: skip
N_PARAM = len(PARAM_NAMES)

# ---- outputs of the last sub-step
A_TE, A_TP, A_TT, A_TC, A_WT, A_LOAD = 0, 1, 2, 3, 4, 5
A_FX0, A_FY0, A_FZ0, A_MZ0, A_TW0, A_TB0, A_SIG0, A_ALP0 = 6, 10, 14, 18, 22, 26, 30, 34
A_AX, A_AY, A_DVX, A_DELTA, A_VAC_MAN = 38, 39, 40, 41, 42
N_AUX = 43
N_TYRE = 16
"""Length of ``TyreParams.as_tuple``."""

RPM = 2.0 * math.pi / 60.0


@njit
def interp1(xs, ys, v):
    """Linear interpolation in a short ascending table, clamped at both ends."""
    n = xs.shape[0]
    if v <= xs[0]:
        return ys[0]
    if v >= xs[n - 1]:
        return ys[n - 1]
    i = 1
    while xs[i] < v:
        i += 1
    t = (v - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + t * (ys[i] - ys[i - 1])


@njit
def _bracket(xs, v):
    n = xs.shape[0]
    if v <= xs[0]:
        return 0, 0.0
    if v >= xs[n - 1]:
        return n - 2, 1.0
    i = 1
    while xs[i] < v:
        i += 1
    return i - 1, (v - xs[i - 1]) / (xs[i] - xs[i - 1])


@njit
def engine_map(map_thr, map_rpm, map_tq, throttle, rpm):
    """Bilinear interpolation of the torque map over (throttle, rpm) [N m]."""
    i, ti = _bracket(map_thr, throttle)
    j, tj = _bracket(map_rpm, rpm)
    a = map_tq[i, j] + tj * (map_tq[i, j + 1] - map_tq[i, j])
    b = map_tq[i + 1, j] + tj * (map_tq[i + 1, j + 1] - map_tq[i + 1, j])
    return a + ti * (b - a)


@njit
def upshift_speed(up_lo, up_hi, gear, throttle):
    """Speed of the upshift from ``gear`` (1-based) at ``throttle`` [m/s]."""
    return up_lo[gear - 1] + (up_hi[gear - 1] - up_lo[gear - 1]) * throttle


@njit
def full_load_reserve_mps2(p, map_rpm, map_tq, ratios, gear, v, grade):
    """Acceleration that ``gear`` (1-based) leaves at full load at speed ``v`` on ``grade``
    after the road load (grade, rolling resistance, drag) [m/s^2].

    The engine turns with the wheels (converter coupled, no torque multiplication) and gives
    its full-load torque at that speed, none above the rev limiter."""
    gamma = math.atan(grade)
    return _full_load_reserve(p, map_rpm, map_tq, ratios, gear, v, math.sin(gamma),
                              math.cos(gamma))  # fmt: skip


@njit
def _full_load_reserve(p, map_rpm, map_tq, ratios, gear, v, sin_g, cos_g):
    """``full_load_reserve_mps2`` with the grade angle's sine and cosine given: ``advance``
    has them for its call (the grade is one input of the call), so the sub-steps that ask the
    grade logic take no trigonometry."""
    ratio = ratios[gear - 1] * p[P_FD]
    rpm = max(v, 0.0) / p[P_RAD] * ratio / RPM
    te = 0.0
    if rpm <= p[P_RED]:
        te = interp1(map_rpm, map_tq[map_tq.shape[0] - 1], rpm)
    m = p[P_MASS]
    road = m * p[P_G] * (sin_g + p[P_FRR] * cos_g) + p[P_DRAG] * v * abs(v)
    return (te * ratio * p[P_ETA] / p[P_RAD] - road) / m


@njit
def upshift_allowed(p, map_rpm, map_tq, ratios, gear, v, sin_g, cos_g):
    """Grade logic: the upshift from ``gear`` is refused while the next gear at full load would
    leave less than the reserve (``GearboxParams.grade_reserve_mps2``) over the road load and
    the current gear pulls better; a reserve of 0 switches the rule off. ``sin_g``, ``cos_g``:
    sine and cosine of the grade angle atan(grade)."""
    reserve = p[P_GRADERES]
    if reserve <= 0.0:
        return True
    nxt = _full_load_reserve(p, map_rpm, map_tq, ratios, gear + 1, v, sin_g, cos_g)
    if nxt >= reserve:
        return True
    return nxt >= _full_load_reserve(p, map_rpm, map_tq, ratios, gear, v, sin_g, cos_g)


@njit
def initial_gear(p, map_rpm, map_tq, ratios, up_lo, up_hi, v, grade):
    """Gear to start in at speed ``v`` on ``grade``: the schedule's at a fifth of the throttle,
    lowered while the grade logic would not have shifted into it."""
    gear = 1
    for i in range(up_lo.shape[0]):
        if v > up_lo[i] + 0.2 * (up_hi[i] - up_lo[i]):
            gear += 1
    gamma = math.atan(grade)
    sin_g, cos_g = math.sin(gamma), math.cos(gamma)
    while gear > 1 and not upshift_allowed(p, map_rpm, map_tq, ratios, gear - 1, v, sin_g, cos_g):
        gear -= 1
    return gear


@njit
def unpack_model(model):
    """Views of the parameter vector, the tyre coefficients and the tables in ``model``
    (layout: ``pack_model``)."""
    n_thr, n_rpm, n_tc, n_g = int(model[0]), int(model[1]), int(model[2]), int(model[3])
    # Where each part starts: header, parameters, tyre, then the tables in their order.
    o_tp = 4 + N_PARAM
    o_thr = o_tp + N_TYRE
    o_rpm = o_thr + n_thr
    o_tq = o_rpm + n_rpm
    o_sr = o_tq + n_thr * n_rpm
    o_cap = o_sr + n_tc
    o_tr = o_cap + n_tc
    o_gear = o_tr + n_tc
    o_lo = o_gear + n_g
    o_hi = o_lo + n_g - 1
    return (model[4:o_tp], model[o_tp:o_thr], model[o_thr:o_rpm], model[o_rpm:o_tq],
            model[o_tq:o_sr].reshape((n_thr, n_rpm)), model[o_sr:o_cap], model[o_cap:o_tr],
            model[o_tr:o_gear], model[o_gear:o_lo], model[o_lo:o_hi],
            model[o_hi : o_hi + n_g - 1])  # fmt: skip


def pack_model(p, tp, map_thr, map_rpm, map_tq, tc_sr, tc_cap, tc_tr, ratios, up_lo, up_hi):
    """Everything constant that ``advance`` reads, in one float64 vector: a header of the
    table sizes (throttle and rpm points of the engine map, converter points, gears), then
    the parameter vector (``PARAM_NAMES``), the tyre coefficients (``TyreParams.as_tuple``)
    and the tables. One array instead of eleven: numba unboxes each array argument at every
    call (about 0.3 us each)."""
    map_tq = np.asarray(map_tq, dtype=float)
    n_thr, n_rpm = map_tq.shape
    if len(p) != N_PARAM or len(tp) != N_TYRE:
        raise ValueError(f"model needs {N_PARAM} parameters and {N_TYRE} tyre coefficients")
    if len(map_thr) != n_thr or len(map_rpm) != n_rpm:
        raise ValueError(f"engine map of shape {map_tq.shape} against grids of "
                         f"{len(map_thr)} x {len(map_rpm)}")  # fmt: skip
    if not len(tc_sr) == len(tc_cap) == len(tc_tr):
        raise ValueError("converter tables differ in length")
    if not len(up_lo) == len(up_hi) == len(ratios) - 1:
        raise ValueError("shift schedule needs one upshift speed fewer than gears")
    head = [float(n_thr), float(n_rpm), float(len(tc_sr)), float(len(ratios))]
    parts = (head, p, tp, map_thr, map_rpm, map_tq.ravel(), tc_sr, tc_cap, tc_tr, ratios,
             up_lo, up_hi)  # fmt: skip
    return np.concatenate([np.asarray(v, dtype=float).ravel() for v in parts])


@njit
def advance(work, model, n_sub, h, accel_pedal, brake_pedal, steering_wheel_rad, grade,
            torque_offset_nm, wheel_offset_mps, brake_effectiveness, assist_brake,
            throttle_limit):  # fmt: skip
    """Advance the state in ``work`` (``x``, then ``aux``: ``N_STATE + N_AUX`` values) in
    place by ``n_sub`` sub-steps of ``h`` seconds under the inputs given (those of
    ``PlantInput``, in its order; the ``U_*`` indices of ``N_INPUT`` name them), with the
    constants of ``model`` (``pack_model``). Two arrays and floats: the arguments numba
    unboxes fastest."""
    x = work[:N_STATE]
    aux = work[N_STATE : N_STATE + N_AUX]
    p, tp, map_thr, map_rpm, map_tq, tc_sr, tc_cap, tc_tr, ratios, up_lo, up_hi = unpack_model(
        model
    )
    u = (accel_pedal, brake_pedal, steering_wheel_rad, grade, torque_offset_nm,
         wheel_offset_mps, brake_effectiveness, assist_brake, throttle_limit)  # fmt: skip
    g = p[P_G]
    radius = p[P_RAD]
    # Once per 50 Hz step: booster vacuum used by pushing the pedal further.
    brake = min(max(u[U_BRAKE], 0.0), 1.0)
    dped = brake - x[X_BRAKE_PREV]
    if dped > 0.0:
        x[X_VAC] *= 1.0 - p[P_VACUSE] * dped
    x[X_BRAKE_PREV] = brake
    f_pedal = pedal_force(brake, p[P_PEDALK], p[P_PEDALKNEE], p[P_PEDALFULL])
    dv_fault = u[U_WHEEL_OFFSET]
    abs_on = p[P_ABSON] > 0.5
    abs_keep = math.exp(-h / p[P_ABSTDUMP])
    abs_rise = h / p[P_ABSTAPPLY]
    kap_dump = -p[P_ABSDUMP] * p[P_PEAKSLIP]
    kap_apply = -p[P_ABSAPPLY] * p[P_PEAKSLIP]
    accel = min(max(u[U_ACCEL], 0.0), 1.0)
    thr_limit = min(max(u[U_THR_LIMIT], 0.0), 1.0)
    thr_cmd = min(accel, thr_limit)
    # UA as a torque error T_error (eq. 2.17) is torque the throttle path should not give: an
    # engine cut (brake assist, throttle_limit 0) removes it with the driver's torque; a
    # partial limit scales it.
    te_error = u[U_TORQUE_OFFSET] * thr_limit
    delta = u[U_STEER] / p[P_STEER]
    cd = math.cos(delta)
    sd = math.sin(delta)
    gamma = math.atan(u[U_GRADE])
    sing = math.sin(gamma)
    cosg = math.cos(gamma)
    eff = min(max(u[U_BRAKE_EFF], 0.0), 1.0)
    a_e = 1.0 - math.exp(-h / p[P_TAUE])
    a_b = 1.0 - math.exp(-h / p[P_TAUB])
    a_lock = 1.0 - math.exp(-h / p[P_TAULOCK])
    a_unlock = 1.0 - math.exp(-h / p[P_TAUUNLOCK])
    a_fill = 1.0 - math.exp(-h / p[P_REFILL])
    m = p[P_MASS]
    mc = p[P_MC]
    wb = p[P_LF] + p[P_LR]
    sum_mh = mc * p[P_H] + p[P_MUF] * p[P_HUF] + p[P_MUR] * p[P_HUR]
    k_roll = p[P_KRF] + p[P_KRR]
    n_gears = int(p[P_NG])
    # The parameters the sub-steps read, as locals, and what the sub-steps compute from the
    # parameters and this call's inputs alone, once. Each hoisted term is a whole
    # sub-expression of the formula it came from, evaluated in the same order, so every result
    # keeps its bits (tests/vehicle/test_kernel_reference.py). The time goes elsewhere (half
    # of it in the tyres' arctangents and sines), so this bought little: it keeps what varies
    # per sub-step apart from what does not.
    lf, lr, twf, twr = p[P_LF], p[P_LR], p[P_TWF], p[P_TWR]
    kb_f, kb_r, iw_f, iw_r = p[P_KBF], p[P_KBR], p[P_IWF], p[P_IWR]
    v_th, abs_vmin, c_slip = p[P_VTH], p[P_ABSVMIN], p[P_CSLIP]
    c_carc, d_carc = p[P_CCARC], p[P_DCARC]
    f_rr, drag, iz, pmax = p[P_FRR], p[P_DRAG], p[P_IZ], p[P_PMAX]
    fc_on, fc_off, redline = p[P_FCON], p[P_FCOFF], p[P_RED]
    idle0, idlek, idle_rpm, idle_max = p[P_IDLE0], p[P_IDLEK], p[P_IDLE], p[P_IDLEMAX]
    fk0, vac_max, diaph, amc = p[P_FK0], p[P_VACMAX], p[P_DIAPH], p[P_AMC]
    fd, shift_t, shift_dip, eta, je = p[P_FD], p[P_SHIFTT], p[P_SHIFTDIP], p[P_ETA], p[P_JE]
    lock_max, lock_slip, hyst = p[P_LOCKMAX], p[P_LOCKSLIP], p[P_HYST]
    lock_gear, lock_v, lock_thr = p[P_LOCKGEAR], p[P_LOCKV], p[P_LOCKTHR]
    huf, hur, muf, mur, droll = p[P_HUF], p[P_HUR], p[P_MUF], p[P_MUR], p[P_DROLL]
    cp, kp, krf, krr = p[P_CP], p[P_KP], p[P_KRF], p[P_KRR]
    tpc = (tp[0], tp[1], tp[2], tp[3], tp[4], tp[5], tp[6], tp[7], tp[8], tp[9], tp[10],
           tp[11], tp[12], tp[13], tp[14], tp[15])  # fmt: skip
    f_in = f_pedal * p[P_PRATIO]
    boost_f = (p[P_BOOST] - 1.0) * f_in
    p_assist = min(max(u[U_ASSIST], 0.0), 1.0) * pmax
    fk1k = p[P_FK1] * 1000.0
    neg_h = -p[P_H]
    two_wb = 2.0 * wb
    grade_mh = sum_mh * g * sing
    stat_f = m * g * lr * cosg / two_wb
    stat_r = m * g * lf * cosg / two_wb
    twf_k = twf * k_roll
    twr_k = twr * k_roll
    half_f = 0.5 * twf
    half_r = 0.5 * twr
    fslope = m * g * sing
    mc_droll = mc * droll
    roll_c = p[P_CRF] + p[P_CRR]
    roll_i = p[P_IX] + mc * p[P_DROLL] ** 2
    mc_dpitch = mc * p[P_DPITCH]
    pitch_i = p[P_IY] + mc * p[P_DPITCH] ** 2
    for _ in range(n_sub):
        vx = x[X_VX]
        vy = x[X_VY]
        r = x[X_R]
        # ---- throttle (tau_e) and brake pressure (tau_b) lags, vacuum booster (section 1.3.2)
        x[X_THR] += (thr_cmd - x[X_THR]) * a_e
        f_assist = min(boost_f, x[X_VAC] * diaph)
        p_cmd = (f_in + f_assist) / amc + p_assist
        p_cmd = min(p_cmd, pmax)
        x[X_PRESS] += (p_cmd - x[X_PRESS]) * a_b
        # ---- engine: fuel cut, idle control, torque map (eq. 2.17 offset)
        we = x[X_WE]
        rpm = we / RPM
        if accel < 0.01 and rpm > fc_on:
            x[X_FUEL_CUT] = 1.0
        elif accel >= 0.01 or rpm < fc_off:
            x[X_FUEL_CUT] = 0.0
        thr_eff = x[X_THR]
        if x[X_FUEL_CUT] > 0.5 or rpm > redline:
            thr_eff = 0.0
        else:
            idle = idle0 + idlek * (idle_rpm - rpm) / idle_rpm
            idle = min(max(idle, 0.0), idle_max)
            thr_eff = max(thr_eff, idle)
        te = engine_map(map_thr, map_rpm, map_tq, thr_eff, rpm) + te_error
        kf = fk0 + fk1k / max(rpm, 300.0)
        load = (1.0 - math.exp(-kf * thr_eff)) / (1.0 - math.exp(-kf))
        vac_man = vac_max * (1.0 - load)
        if vac_man > x[X_VAC]:  # the check valve only lets the booster gain vacuum
            x[X_VAC] += (vac_man - x[X_VAC]) * a_fill
        # ---- torque converter, lock-up clutch, gearbox with shift dip, differential
        gear = int(x[X_GEAR])
        ratio = ratios[gear - 1] * fd if gear > 0 else 0.0
        if gear > 0 and x[X_SHIFT_T] >= 0.0:
            # The ratio moves smoothly from the old gear to the new over the shift (the
            # clutches hand over while slipping), so the converter takes the speed change; a
            # step in the ratio made the driveline jolt the car at every downshift.
            f = x[X_SHIFT_T] / shift_t
            f = f * f * (3.0 - 2.0 * f)
            ratio += f * (ratios[int(x[X_GEAR_TARGET]) - 1] * fd - ratio)
        wt = ratio * 0.5 * (x[X_W0] + x[X_W0 + 1])
        tpump = 0.0
        tturb = 0.0
        tclutch = 0.0
        dtp = 0.0
        dtc = 0.0
        scale = 1.0
        if gear > 0:
            if wt <= we:
                sr = wt / we if we > 1e-6 else 0.0
                cap = interp1(tc_sr, tc_cap, max(sr, 0.0))
                tpump = cap * we * we
                tturb = interp1(tc_sr, tc_tr, max(sr, 0.0)) * tpump
                dtp = 2.0 * tpump / we if we > 1.0 else 0.0
            else:  # overrun: the turbine drives the pump, fluid coupling
                cap = interp1(tc_sr, tc_cap, we / wt)
                tturb = -cap * wt * wt
                tpump = tturb
            tcap = x[X_LOCK] * lock_max
            th = math.tanh((we - wt) / lock_slip)
            tclutch = tcap * th
            dtc = tcap / lock_slip * (1.0 - th * th)
            if x[X_SHIFT_T] >= 0.0:
                scale = 1.0 - shift_dip * math.sin(math.pi * x[X_SHIFT_T] / shift_t)
        t_drive = 0.5 * (tturb + tclutch) * ratio * scale * eta
        dtd = -0.25 * dtc * ratio * ratio * scale * eta
        fe = (te - tpump - tclutch) / je
        dfe = -(dtp + dtc) / je
        we_new = max(we + h * fe / (1.0 - h * min(dfe, 0.0)), 0.0)
        # ---- normal loads (Appendix A), accelerations of the previous sub-step
        ax_prev = x[X_AX]
        ay_prev = x[X_AY]
        phi = x[X_ROLL]
        cos_phi = math.cos(phi)  # twice below, at the same roll angle
        sin_phi = math.sin(phi)
        vmag = math.sqrt(vx * vx + vy * vy)
        fdrag = drag * vx * vmag
        long_f = (neg_h * fdrag - grade_mh - sum_mh * ax_prev) / two_wb
        roll_m = (ay_prev * cos_phi + g * sin_phi) * mc * droll
        lat_f = roll_m * krf / twf_k + (mc * ay_prev * huf * lr / wb + muf * ay_prev * huf) / twf
        lat_r = roll_m * krr / twr_k + (mc * ay_prev * hur * lf / wb + mur * ay_prev * hur) / twr
        # ISO: a positive (leftward) lateral acceleration unloads the left wheels.
        fz_fl = max(stat_f + long_f - lat_f, 0.0)
        fz_fr = max(stat_f + long_f + lat_f, 0.0)
        fz_rl = max(stat_r - long_f - lat_r, 0.0)
        fz_rr = max(stat_r - long_f + lat_r, 0.0)
        # ---- wheel-centre velocities (A.2-A.9, ISO signs), slips (2.9, A.1), tyres, wheels
        # (scalars, not arrays: numba would allocate an array at every call)
        wx_l = vx - r * 0.5 * twf
        wx_r = vx + r * 0.5 * twf
        wx_rl = vx - r * 0.5 * twr
        wx_rr = vx + r * 0.5 * twr
        wy_f = vy + r * lf
        wy_r = vy - r * lr
        sum_fx = 0.0
        sum_fy = 0.0
        yaw_m = 0.0
        press = x[X_PRESS]
        for i in range(4):
            front = i < 2
            if i == 0:
                wxi, wyi, fzi = wx_l, wy_f, fz_fl
            elif i == 1:
                wxi, wyi, fzi = wx_r, wy_f, fz_fr
            elif i == 2:
                wxi, wyi, fzi = wx_rl, wy_r, fz_rl
            else:
                wxi, wyi, fzi = wx_rr, wy_r, fz_rr
            if front:
                vlong = wxi * cd + wyi * sd
                vlat = -wxi * sd + wyi * cd
                iw = iw_f
                bcap = kb_f * press * eff
                td = t_drive
                dtdi = dtd
            else:
                vlong = wxi
                vlat = wyi
                iw = iw_r
                bcap = kb_r * press * eff
                td = 0.0
                dtdi = 0.0
            w = x[X_W0 + i]
            kap = x[X_KAP0 + i]
            vabs = abs(vlong)
            den = max(vabs, v_th)
            vs = w * radius - vlong  # slip velocity, the numerator of eq. 2.9
            alpha = -math.atan(vlat / den)
            # ABS: per-wheel pressure factor from the kinematic slip of eq. 2.9 (dump beyond
            # the peak, hold near it, re-apply below it).
            a_abs = x[X_ABS0 + i]
            if abs_on and press > 0.0 and vabs > abs_vmin:
                kin = vs / den
                if kin < kap_dump:
                    a_abs *= abs_keep
                elif kin > kap_apply:
                    a_abs = min(a_abs + abs_rise, 1.0)
            else:
                a_abs = min(a_abs + abs_rise, 1.0)
            x[X_ABS0 + i] = a_abs
            bcap *= a_abs
            fx, fy, mz, dfx = tyre_forces(fzi, kap, alpha, tpc)
            # Transient slip: relaxation length from the local slope of the force curve over
            # the carcass stiffness; carcass damping below V_threshold (faded in by a cosine).
            c0 = c_slip * fzi
            slope = max(dfx, 0.0)
            sig_r = max(max(slope, 0.02 * c0) / c_carc, 1e-3)
            udot = vs - vabs * kap  # carcass deflection rate sigma dkappa'/dt [m/s]
            dmp = 0.0
            if vabs < v_th and c0 > 0.0:
                # Damping of the carcass deflection, independent of the slope: a tyre that slid
                # into the stop (slope about 0) must still be damped when its carcass releases.
                wlow = 0.5 * (1.0 + math.cos(math.pi * vabs / v_th))
                dmp = wlow * d_carc
            fw = fx + dmp * udot  # force of the road on this tyre, felt by the wheel
            fbody = fw
            if front and (dv_fault != 0.0 or x[X_DEL0 + i] != 0.0):
                # Eq. 2.14: the tyre sees the rim dv_fault faster than the wheel turns; the
                # extra slip dl follows dv_fault / max(|V_x|, V_threshold) (eq. 2.9) with the
                # zero-slip relaxation length; the fault supplies the reaction torque.
                dl = x[X_DEL0 + i]
                fx2, fy, mz, _ = tyre_forces(fzi, kap + dl, alpha, tpc)
                fbody = fx2 + dmp * udot
                sig0 = max(c0 / c_carc, 1e-3)
                dl = (dl + h * dv_fault / sig0) / (1.0 + h * den / sig0)
                if dv_fault == 0.0 and abs(dl) < 1e-9:
                    dl = 0.0
                x[X_DEL0 + i] = dl
                x[X_E_FAULT] += (fbody - fw) * vlong * h
            fx = fbody
            rr_th = math.tanh(w / 0.5)
            trr = f_rr * fzi * radius * rr_th
            dtrr = f_rr * fzi * radius * 2.0 * (1.0 - rr_th * rr_th)
            # Wheel speed and kappa' linearly implicit in their 2x2 Jacobian; the brake is
            # Coulomb friction solved with the step: the torque that stops the wheel within
            # this sub-step if the capacity suffices (then it sticks at 0), else the capacity.
            f_w = (td - trr - radius * fw) / iw
            f_k = udot / sig_r
            j11 = (min(dtdi, 0.0) - dtrr - radius * radius * dmp) / iw
            j12 = -radius * max(slope - dmp * vabs, 0.0) / iw
            a11 = 1.0 - h * j11
            a12 = -h * j12
            a21 = -h * radius / sig_r
            a22 = 1.0 + h * vabs / sig_r
            det = a11 * a22 - a12 * a21
            d_w = h * (a22 * f_w - a12 * f_k) / det
            d_k = h * (a11 * f_k - a21 * f_w) / det
            g_w = h * a22 / (iw * det)
            g_k = -h * a21 / (iw * det)
            tb = (w + d_w) / g_w
            if abs(tb) <= bcap:
                x[X_W0 + i] = 0.0  # sticks: exactly at rest, not a round-off away from it
            else:
                tb = bcap if tb > 0.0 else -bcap
                x[X_W0 + i] = w + d_w - tb * g_w
            x[X_KAP0 + i] = kap + d_k - tb * g_k
            # body-frame wheel forces (2.4, 2.5)
            if front:
                fxb = fx * cd - fy * sd
                fyb = fx * sd + fy * cd
                yaw_m += fyb * lf
                half = half_f
            else:
                fxb = fx
                fyb = fy
                yaw_m -= fyb * lr
                half = half_r
            # (2.3) in ISO: the right wheel's force turns the car left.
            yaw_m += fxb * half if (i == 1 or i == 3) else -fxb * half
            yaw_m += mz
            sum_fx += fxb
            sum_fy += fyb
            x[X_E_DRIVE] += td * w * h
            x[X_E_BRAKE] += tb * w * h
            x[X_E_ROLL] += trr * w * h
            x[X_E_SLIP] += (fw * vs - fy * vlat - mz * r) * h
            aux[A_FX0 + i] = fx
            aux[A_FY0 + i] = fy
            aux[A_FZ0 + i] = fzi
            aux[A_MZ0 + i] = mz
            aux[A_TW0 + i] = td - tb
            aux[A_TB0 + i] = tb
            aux[A_SIG0 + i] = kap
            aux[A_ALP0 + i] = alpha
        # ---- body: (2.1)-(2.3) with drag (2.22) and grade; roll (2.6) and pitch (2.7)
        ax = (sum_fx - fdrag - fslope) / m
        ay = sum_fy / m
        dvx = ax + vy * r
        x[X_VX] = vx + h * dvx
        if (vx > 0.0) != (x[X_VX] > 0.0) or x[X_VX] == 0.0:
            # The body comes to rest on its tyres: every contact patch stops sliding (its slip
            # velocity |V_x| kappa' changes sign with V_x). A tyre that slid past the peak (a
            # locked wheel) keeps its force, now as elastic deflection of the carcass: kappa'
            # moves to the rising branch at the same force, so the carcass springs back along
            # its stiffness c_x instead of along the falling branch (negative stiffness), which
            # threw the car backwards at the full sliding force after every locked stop.
            for i in range(4):
                x[X_KAP0 + i] = rising_branch_slip(aux[A_FZ0 + i], x[X_KAP0 + i],
                                                   aux[A_ALP0 + i], tpc)  # fmt: skip
        x[X_VY] = vy + h * (ay - vx * r)
        x[X_R] = r + h * yaw_m / iz
        roll_acc = (
            mc_droll * (ay * cos_phi + g * sin_phi) - roll_c * x[X_ROLL_RATE] - k_roll * phi
        ) / roll_i
        x[X_ROLL_RATE] += h * roll_acc
        x[X_ROLL] += h * x[X_ROLL_RATE]
        th_p = x[X_PITCH]
        pitch_acc = (
            mc_dpitch * (g * math.sin(th_p) - ax * math.cos(th_p))
            - cp * x[X_PITCH_RATE]
            - kp * th_p
        ) / pitch_i
        x[X_PITCH_RATE] += h * pitch_acc
        x[X_PITCH] += h * x[X_PITCH_RATE]
        x[X_AX] = ax
        x[X_AY] = ay
        # ---- energy bookkeeping
        x[X_E_ENGINE] += te * we * h
        x[X_E_CONVERTER] += (tpump * we - tturb * wt + tclutch * (we - wt)) * h
        x[X_E_LINE] += ((tturb + tclutch) * wt - 2.0 * t_drive * 0.5 * (x[X_W0] + x[X_W0 + 1])) * h
        x[X_E_DRAG] += fdrag * vx * h
        x[X_E_GRADE] += fslope * vx * h
        x[X_DIST] += vx * h
        x[X_TIME] += h
        x[X_WE] = we_new
        # ---- shift schedule with hysteresis, shift in progress, lock-up
        if x[X_LEVER] < 0.5:
            x[X_GEAR] = 0.0
            x[X_GEAR_TARGET] = 0.0
            x[X_SHIFT_T] = -1.0
        elif x[X_SHIFT_T] >= 0.0:
            x[X_SHIFT_T] += h
            if x[X_SHIFT_T] >= shift_t:
                x[X_GEAR] = x[X_GEAR_TARGET]
                x[X_SHIFT_T] = -1.0
        else:
            gear = int(x[X_GEAR])
            if gear == 0:
                x[X_GEAR] = 1.0
                x[X_GEAR_TARGET] = 1.0
            else:
                v = x[X_VX]
                if (
                    gear < n_gears
                    and v > upshift_speed(up_lo, up_hi, gear, x[X_THR])
                    and upshift_allowed(p, map_rpm, map_tq, ratios, gear, v, sing, cosg)
                ):
                    x[X_GEAR_TARGET] = gear + 1.0
                    x[X_SHIFT_T] = 0.0
                elif gear > 1 and v < upshift_speed(up_lo, up_hi, gear - 1, x[X_THR]) - hyst:
                    x[X_GEAR_TARGET] = gear - 1.0
                    x[X_SHIFT_T] = 0.0
        lock_on = (
            x[X_GEAR] >= lock_gear
            and x[X_SHIFT_T] < 0.0
            and x[X_VX] > lock_v
            and x[X_THR] < lock_thr
        )
        # The lock-up clutch lets go fast (before a shift changes the ratio), applies slowly.
        x[X_LOCK] += ((1.0 if lock_on else 0.0) - x[X_LOCK]) * (a_lock if lock_on else a_unlock)
        aux[A_TE] = te
        aux[A_TP] = tpump
        aux[A_TT] = tturb
        aux[A_TC] = tclutch
        aux[A_WT] = wt
        aux[A_LOAD] = load
        aux[A_AX] = ax
        aux[A_AY] = ay
        aux[A_DVX] = dvx
        aux[A_DELTA] = delta
        aux[A_VAC_MAN] = vac_man
