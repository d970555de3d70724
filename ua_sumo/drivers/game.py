"""The two-player Stackelberg lane-change game (section 3.3.2, eq. 3.10-3.28, Table 3.1).

Players: the ego S (leader, wants to change lanes) and the follower C in the target lane. The car
ahead in the target lane (A) and the car ahead in the ego's lane (B) are constraints only. S picks
(a_s, c_l) (acceleration, change or stay), C answers with a_c; both accelerations are searched
on the grid [-6, 4] m/s^2 at 0.1 m/s^2 (Table 3.1, "one decimal place is accurate enough").
Every payoff of the 2 x 101 x 101 matrix is computed at once with numpy.

Readings of equations that the PDF extraction garbled or left open, written down here:

* 3.12 safety factor: V-shaped in the time headway (-1 at zero headway, +1 beyond the breakpoint
  T_b, either sign). Smoothed as in Fig. 3.11 by a Gaussian of fixed amplitude,
  SP = 1 - 2 exp(-T^2 / (2 (k T_b)^2)), with k = 0.4187 the least-squares fit over [0, 2 T_b].
  Headways use bumper gaps (centre distance less half of both lengths; overlap = 0 s) divided by
  the speed of whichever car follows (3.14-3.15).
* Who counts for the minimum headway of 3.12: at t = 0, S counts B and C (3.14 defines the
  initial S-C headway), C counts A and S. After T_cl, changing: S counts A and C, C counts A and
  S; staying: S counts B, C counts A. S's breakpoint is the three-second rule, C's is 3.13.
* 3.19 (space payoff of C, cars in different lanes) is garbled; the legible pieces are the
  slope -1/3 with offset +1 and the breakpoints -3, 0 of t_cs. We read it as the tent
      RP_cs = 0 (t_cs <= -3), t_cs/3 + 1 (-3 < t_cs <= 0), -t_cs/3 + 1 (0 < t_cs <= 3), 0 (t_cs > 3)
  which keeps the range in [-1, 1], agrees with Fig. 3.13's text (beside S, C holds the space
  S needs; far away, neither gains or loses) and is a difference of two ramps, so it is smoothed
  by two Gaussian CDFs as the text says. 3.23 (same lane) is the ramp t_cs/3 clipped to
  [-1, 1], smoothed by 2 Phi(t / sigma) - 1. Ramps use sigma = 0.3198 x ramp width (least
  squares over one width either side). RP_sc = -RP_cs (3.22).
* 3.27-3.28: the pessimistic Stackelberg solution: for each leader action, C's best-response
  set (3.28), S's value is the worst payoff over that set (3.27), S maximises it. Constraints:
  v >= 0 at T_cl for both; S stays behind A (change) or B (stay) by at least ``min_gap_m``;
  C stays behind A (C's own constraint); S's safety payoff over C's answers above K (the garbled
  "U_safety(s) > K").
* Cars A and B keep their current acceleration (stopping at v = 0); they do not play.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ua_sumo.drivers.aggressiveness import AggressivenessParams, PayoffTerms, beta_of_q

SAFETY_SIGMA_PER_BREAKPOINT = 0.4187
"""Std of the Gaussian that best fits the piecewise-linear safety factor (Fig. 3.11), per T_b."""
RAMP_SIGMA_PER_WIDTH = 0.3198
"""Std of the Gaussian CDF that best fits a unit ramp, per ramp width (3.19, 3.23 smoothing)."""

_MIN_SPEED_FOR_TIME_MPS = 0.5
"""Floor on the speed dividing a distance into a time headway, so standstill gives no 0/0."""


@dataclass(frozen=True, slots=True)
class GameParams:
    """Parameters of the lane-change game (section 3.3.2)."""

    accel_min_mps2: float = -6.0
    """Lowest acceleration either player considers (Table 3.1) [m/s^2]."""
    accel_max_mps2: float = 4.0
    """Highest acceleration either player considers (Table 3.1) [m/s^2]."""
    accel_step_mps2: float = 0.1
    """Resolution of the discrete search (text after 3.28) [m/s^2]."""
    headway_rule_s: float = 3.0
    """Three-second rule [98]: S's safety breakpoint and the cap of C's (3.13) [s]."""
    min_breakpoint_s: float = 0.5
    """Floor on C's breakpoint T_b = min(3, T_0) when it starts very close to A (assumed) [s]."""
    space_scale_s: float = 3.0
    """Relative time at which the space payoff saturates (3.19, 3.23) [s]."""
    jerk_penalty_m2ps2: float = 400.0
    """W of the jerk penalty f_w = exp(-T_cl^2 (a - a0)^2 / W) (3.26; assumed) [m^2/s^2]."""
    min_gap_m: float = 1.0
    """Bumper gap S must keep to A (change) or B (stay) at T_cl: "P_S < P_A / P_B" [m]."""
    min_safety_payoff: float = -0.6
    """K of the constraint U_safety(S) > K under 3.28 (not given, assumed) [-]."""
    best_response_tol: float = 1e-9
    """Payoffs within this of C's best are in its best-response set (3.28) [-]."""
    aggressiveness: AggressivenessParams = AggressivenessParams()
    """Map of aggressiveness to the payoff weight beta."""

    def __post_init__(self) -> None:
        if not self.accel_min_mps2 < 0 < self.accel_max_mps2:
            raise ValueError("the acceleration grid must contain 0 (accel_min < 0 < accel_max)")
        if not self.accel_step_mps2 > 0:
            raise ValueError(f"accel_step_mps2 must be positive, got {self.accel_step_mps2}")
        for name in ("headway_rule_s", "min_breakpoint_s", "space_scale_s", "jerk_penalty_m2ps2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def accel_grid_mps2(self) -> np.ndarray:
        """The discrete accelerations searched, inclusive of both limits [m/s^2]."""
        n = int(round((self.accel_max_mps2 - self.accel_min_mps2) / self.accel_step_mps2)) + 1
        return np.round(self.accel_min_mps2 + self.accel_step_mps2 * np.arange(n), 10)


@dataclass(frozen=True, slots=True)
class CarState:
    """A car on the road for the game: longitudinal position of its centre, speed, acceleration."""

    s_m: float
    """Position of the centre along the road (any common origin) [m]."""
    speed_mps: float
    accel_mps2: float = 0.0
    length_m: float = 4.5

    def __post_init__(self) -> None:
        for name in ("s_m", "speed_mps", "accel_mps2", "length_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"CarState.{name} must be finite, got {getattr(self, name)}")
        if self.speed_mps < 0:
            raise ValueError(f"CarState.speed_mps must be >= 0, got {self.speed_mps}")
        if self.length_m <= 0:
            raise ValueError(f"CarState.length_m must be positive, got {self.length_m}")


@dataclass(frozen=True, slots=True)
class GameSituation:
    """Everything the game needs at one instant."""

    ego: CarState
    """Car S, the leader of the game."""
    competitor: CarState | None
    """Car C, following in the target lane (None: nobody to negotiate with)."""
    target_leader: CarState | None
    """Car A, ahead in the target lane."""
    origin_leader: CarState | None
    """Car B, ahead in the ego's lane."""
    t_cl_s: float
    """Time still needed to complete the lane change, eq. 3.11 [s]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_cl_s) and self.t_cl_s > 0):
            raise ValueError(f"t_cl_s must be positive and finite, got {self.t_cl_s}")


@dataclass(frozen=True, slots=True)
class GameSolution:
    """The Stackelberg solution at one instant (3.27)."""

    change: bool
    """c_l*: True when changing lanes is the ego's best strategy."""
    ego_accel_mps2: float
    """a_s*."""
    competitor_accel_mps2: float | None
    """C's predicted answer a_c* (the worst one for S within C's best responses); None without C."""
    ego_payoff: float
    """S's guaranteed payoff at the solution (-inf when no strategy meets the constraints)."""
    best_stay_payoff: float
    best_change_payoff: float
    stay_accel_mps2: float
    """S's best acceleration if it stays (always meets the 'behind B' constraint when any
    acceleration does)."""
    feasible: bool
    """False when no leader strategy met the constraints; the solution is then 'stay, brake
    as little as keeps behind B'."""


# --------------------------------------------------------------------------- payoff pieces


def safety_factor(headway_s: np.ndarray | float, breakpoint_s: float) -> np.ndarray:
    """Smoothed safety factor of eq. 3.12 (Fig. 3.11): -1 at zero headway, -> 1 beyond T_b."""
    sigma = SAFETY_SIGMA_PER_BREAKPOINT * breakpoint_s
    h = np.asarray(headway_s, dtype=float)
    return 1.0 - 2.0 * np.exp(-0.5 * (h / sigma) ** 2)


def safety_factor_piecewise(headway_s: np.ndarray | float, breakpoint_s: float) -> np.ndarray:
    """The piecewise-linear safety factor of eq. 3.12 itself (for reference and tests)."""
    h = np.abs(np.asarray(headway_s, dtype=float))
    return np.where(h > breakpoint_s, 1.0, 2.0 * h / breakpoint_s - 1.0)


_AS_P = 0.3275911
_AS_A = (0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429)


def gaussian_cdf(z: np.ndarray | float) -> np.ndarray:
    """Standard normal CDF Phi(z) by Abramowitz & Stegun 7.1.26 (|error| < 1e-7).

    Three times faster than scipy's ndtr on the game's 101 x 101 matrices, which matters at 50 Hz.
    """
    z = np.asarray(z, dtype=float)
    x = np.abs(z) * (1.0 / math.sqrt(2.0))
    t = 1.0 / (1.0 + _AS_P * x)
    a1, a2, a3, a4, a5 = _AS_A
    poly = t * (a1 + t * (a2 + t * (a3 + t * (a4 + t * a5))))
    half_erfc = 0.5 * poly * np.exp(-x * x)
    return np.where(z >= 0.0, 1.0 - half_erfc, half_erfc)


def _ramp(x: np.ndarray, width: float) -> np.ndarray:
    """Smoothed unit ramp from 0 (x <= 0) to 1 (x >= width): a Gaussian CDF."""
    return gaussian_cdf((x - 0.5 * width) / (RAMP_SIGMA_PER_WIDTH * width))


def space_same_lane(t_cs_s: np.ndarray | float, scale_s: float = 3.0) -> np.ndarray:
    """Smoothed space payoff of C when both cars are in one lane, eq. 3.23 (t_cs/3 clipped)."""
    t = np.asarray(t_cs_s, dtype=float)
    return 2.0 * _ramp(t + scale_s, 2.0 * scale_s) - 1.0


def space_different_lanes(t_cs_s: np.ndarray | float, scale_s: float = 3.0) -> np.ndarray:
    """Smoothed space payoff of C when the cars are in different lanes, eq. 3.19 (tent reading)."""
    t = np.asarray(t_cs_s, dtype=float)
    return _ramp(t + scale_s, scale_s) - _ramp(t, scale_s)


def space_same_lane_piecewise(t_cs_s: np.ndarray | float, scale_s: float = 3.0) -> np.ndarray:
    """Eq. 3.23 unsmoothed."""
    return np.clip(np.asarray(t_cs_s, dtype=float) / scale_s, -1.0, 1.0)


def space_different_lanes_piecewise(t_cs_s: np.ndarray | float, scale_s: float = 3.0) -> np.ndarray:
    """Eq. 3.19 unsmoothed, in the tent reading of this module's docstring."""
    t = np.asarray(t_cs_s, dtype=float)
    return np.clip(1.0 - np.abs(t) / scale_s, 0.0, 1.0)


def jerk_factor(accel: np.ndarray | float, accel0: float, t_cl_s: float, w: float) -> np.ndarray:
    """Jerk penalty f_w of eq. 3.26."""
    a = np.asarray(accel, dtype=float)
    return np.exp(-(t_cl_s**2) * (a - accel0) ** 2 / w)


def total_payoff(fw, safety, space, beta: float):
    """Total payoff of eq. 3.24 (broadcasts)."""
    return fw * ((1.0 - beta) * safety + beta * space + 1.0) - 1.0


# --------------------------------------------------------------------------- kinematics


def _predict(car: CarState, accel: np.ndarray | float, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and speed after ``t`` under constant acceleration (eq. 3.16-3.17), stopping at 0.

    Returns the unclipped speed too (negative = the strategy would need reversing)."""
    a = np.asarray(accel, dtype=float)
    v_end = car.speed_mps + a * t
    # A braking car stops and stays (the v >= 0 constraint rejects such strategies for players;
    # for the passive cars A and B it is the natural prediction).
    with np.errstate(divide="ignore", invalid="ignore"):
        t_stop = np.where(a < 0, car.speed_mps / np.where(a < 0, -a, 1.0), np.inf)
    te = np.minimum(t, t_stop)
    pos = car.s_m + car.speed_mps * te + 0.5 * a * te**2
    return pos, v_end


def _headway(lead_pos, lead_len, fol_pos, fol_len, fol_speed) -> np.ndarray:
    gap = np.maximum(lead_pos - fol_pos - 0.5 * (lead_len + fol_len), 0.0)
    return gap / np.maximum(fol_speed, _MIN_SPEED_FOR_TIME_MPS)


def _pair_headway(ps, vs, ls, pc, vc, lc) -> np.ndarray:
    """Headway between S and C whichever leads, eq. 3.14-3.15 (follower's speed divides)."""
    s_leads = ps >= pc
    gap = np.maximum(np.abs(ps - pc) - 0.5 * (ls + lc), 0.0)
    v_fol = np.where(s_leads, vc, vs)
    return gap / np.maximum(v_fol, _MIN_SPEED_FOR_TIME_MPS)


def _gap(lead_pos, lead_len, fol_pos, fol_len):
    return lead_pos - fol_pos - 0.5 * (lead_len + fol_len)


# --------------------------------------------------------------------------- solver


def stackelberg(
    leader_payoff: np.ndarray,
    follower_payoff: np.ndarray,
    leader_feasible: np.ndarray | None = None,
    follower_feasible: np.ndarray | None = None,
    tol: float = 1e-9,
) -> tuple[tuple[int, ...], int, float]:
    """Pessimistic Stackelberg solution of a finite game (eq. 3.27-3.28).

    ``leader_payoff`` and ``follower_payoff`` have shape (*leader_actions, n_follower). Returns
    (leader action index, follower answer index, leader's guaranteed payoff). For every leader
    action the follower's best-response set is taken (3.28), the leader's value is its worst
    payoff over that set (3.27), and the leader maximises the value. Infeasible leader actions
    get -inf; if the follower has no feasible answer, all its answers count as feasible.
    """
    u_l = np.asarray(leader_payoff, dtype=float)
    u_f = np.asarray(follower_payoff, dtype=float)
    if u_l.shape != u_f.shape or u_l.ndim < 2:
        raise ValueError(f"payoff shapes differ or are not matrices: {u_l.shape} vs {u_f.shape}")
    if np.isnan(u_l).any() or np.isnan(u_f).any():
        raise ValueError("payoff matrix contains NaN")
    if follower_feasible is not None:
        ff = np.broadcast_to(np.asarray(follower_feasible, dtype=bool), u_f.shape)
        ff = np.where(ff.any(axis=-1, keepdims=True), ff, True)
        u_f = np.where(ff, u_f, -np.inf)
    best = u_f.max(axis=-1, keepdims=True)
    in_br = u_f >= best - tol
    worst = np.where(in_br, u_l, np.inf)
    value = worst.min(axis=-1)
    if leader_feasible is not None:
        value = np.where(np.broadcast_to(leader_feasible, value.shape), value, -np.inf)
    flat = int(np.argmax(value))
    idx = np.unravel_index(flat, value.shape)
    answer = int(np.argmin(worst[idx]))
    return tuple(int(i) for i in idx), answer, float(value[idx])


@dataclass(frozen=True, slots=True)
class _Matrices:
    """Payoff pieces of the whole game: axes (c_l, a_s, a_c); c_l 0 = stay, 1 = change."""

    grid: np.ndarray
    """C's accelerations (the full grid) [m/s^2]."""
    ego_grid: np.ndarray
    """S's accelerations: the full grid, or the one action C answers to [m/s^2]."""
    fw_s: np.ndarray
    fw_c: np.ndarray
    safety_s: np.ndarray
    safety_c: np.ndarray
    space_c: np.ndarray
    leader_ok: np.ndarray
    """(2, n) kinematic/ordering constraints of S."""
    follower_ok: np.ndarray
    """(n,) constraints of C."""


def _matrices(
    sit: GameSituation, params: GameParams, ego_accel_mps2: float | None = None
) -> _Matrices:
    """The payoff pieces; with ``ego_accel_mps2`` only for that ego action (rounded to the
    grid), which is all C's answer needs (101 x 101 -> 1 x 101)."""
    gc = params.accel_grid_mps2
    g = gc
    if ego_accel_mps2 is not None:
        g = gc[[int(np.argmin(np.abs(gc - ego_accel_mps2)))]]
    t = sit.t_cl_s
    s, c, a_car, b_car = sit.ego, sit.competitor, sit.target_leader, sit.origin_leader
    rule = params.headway_rule_s
    ps, vs = _predict(s, g, t)  # (n,)
    leader_ok = np.broadcast_to(vs >= 0.0, (2, g.size)).copy()

    # --- S's safety, stay row (only B counts) and the baseline at t = 0.
    sp_s0 = 1.0
    if b_car is not None:
        pb, _ = _predict(b_car, b_car.accel_mps2, t)
        h0 = _headway(b_car.s_m, b_car.length_m, s.s_m, s.length_m, s.speed_mps)
        sp_s0 = min(sp_s0, float(safety_factor(h0, rule)))
        sp_stay = safety_factor(_headway(pb, b_car.length_m, ps, s.length_m, vs), rule)
        leader_ok[0] &= _gap(pb, b_car.length_m, ps, s.length_m) >= params.min_gap_m
    else:
        sp_stay = np.ones_like(g)
    sp_change = np.ones_like(g)
    if a_car is not None:
        pa, _ = _predict(a_car, a_car.accel_mps2, t)
        sp_change = np.minimum(
            sp_change, safety_factor(_headway(pa, a_car.length_m, ps, s.length_m, vs), rule)
        )
        leader_ok[1] &= _gap(pa, a_car.length_m, ps, s.length_m) >= params.min_gap_m

    if c is None:
        n1 = 1
        fw_s = jerk_factor(g, s.accel_mps2, t, params.jerk_penalty_m2ps2)[None, :, None]
        safety_s = 0.5 * (np.stack([sp_stay, sp_change])[:, :, None] - sp_s0)
        zeros = np.zeros((2, g.size, n1))
        return _Matrices(
            gc, g, fw_s, np.ones((1, 1, n1)), safety_s, zeros, zeros, leader_ok, np.ones(n1, bool)
        )

    pc, vc = _predict(c, gc, t)  # (n_c,) over a_c
    follower_ok = vc >= 0.0
    # C's breakpoint, eq. 3.13.
    if a_car is not None:
        t0 = float(_headway(a_car.s_m, a_car.length_m, c.s_m, c.length_m, c.speed_mps))
        tb_c = max(min(rule, t0), params.min_breakpoint_s)
        h_ca = _headway(pa, a_car.length_m, pc, c.length_m, vc)  # (n_c,)
        sp_ca_t = safety_factor(h_ca, tb_c)
        sp_ca_0 = float(safety_factor(t0, tb_c))
        follower_ok &= _gap(pa, a_car.length_m, pc, c.length_m) >= params.min_gap_m
    else:
        tb_c = rule
        sp_ca_t = np.ones_like(gc)
        sp_ca_0 = 1.0

    # S-C headway now (3.14) and after T_cl (3.15), axes (a_s, a_c).
    PS, PC = ps[:, None], pc[None, :]
    h_sc = _pair_headway(PS, vs[:, None], s.length_m, PC, vc[None, :], c.length_m)
    # Baselines at t = 0: each car against the leader in its own lane only. Counting the S-C
    # headway here as well would make a C alongside S drive both baselines to -1, and no
    # outcome could then look less safe than the start.
    sp_c0 = sp_ca_0

    n, nc = g.size, gc.size
    sf_rule = safety_factor(h_sc, rule)
    # C's breakpoint is the rule's unless C starts close behind A: no second exp then.
    sf_c = sf_rule if tb_c == rule else safety_factor(h_sc, tb_c)
    safety_s = np.empty((2, n, nc))
    safety_s[0] = sp_stay[:, None]
    np.minimum(sp_change[:, None], sf_rule, out=safety_s[1])
    safety_s -= sp_s0
    safety_s *= 0.5  # eq. 3.10
    safety_c = np.empty((2, n, nc))
    safety_c[0] = sp_ca_t[None, :]
    np.minimum(sp_ca_t[None, :], sf_c, out=safety_c[1])
    safety_c -= sp_c0
    safety_c *= 0.5

    # Space payoff of C (3.18-3.23); S's is its negative (3.22).
    scale = params.space_scale_s
    t_cs0 = (c.s_m - s.s_m) / max(c.speed_mps, _MIN_SPEED_FOR_TIME_MPS)
    rp0 = float(space_different_lanes(t_cs0, scale))
    t_cs = (PC - PS) / np.maximum(vc[None, :], _MIN_SPEED_FOR_TIME_MPS)
    space_c = np.empty((2, n, nc))
    space_c[0] = space_different_lanes(t_cs, scale)
    space_c[1] = space_same_lane(t_cs, scale)
    space_c -= rp0
    space_c *= 0.5

    w = params.jerk_penalty_m2ps2
    fw_s = jerk_factor(g, s.accel_mps2, t, w)[None, :, None]
    fw_c = jerk_factor(gc, c.accel_mps2, t, w)[None, None, :]
    return _Matrices(gc, g, fw_s, fw_c, safety_s, safety_c, space_c, leader_ok, follower_ok)


def _leader_values(m: _Matrices, q_s: float, q_c: float, params: GameParams, force_c: int | None):
    """Per leader action (c_l, a_s): guaranteed value and the pessimistic answer index of C."""
    beta_s = beta_of_q(q_s, params.aggressiveness)
    u_s = total_payoff(m.fw_s, m.safety_s, -m.space_c, beta_s)
    # S's safety constraint (U_safety(S) > K) must hold against C's answer.
    u_s = np.where(m.safety_s > params.min_safety_payoff, u_s, -np.inf)
    n_c = u_s.shape[-1]
    if n_c == 1:
        value = u_s[..., 0]
        answer = np.zeros(value.shape, dtype=int)
    else:
        if force_c is not None:
            in_br = np.zeros(n_c, dtype=bool)
            in_br[force_c] = True
            in_br = np.broadcast_to(in_br, u_s.shape)
        else:
            beta_c = beta_of_q(q_c, params.aggressiveness)
            u_c = total_payoff(m.fw_c, m.safety_c, m.space_c, beta_c)
            ok = m.follower_ok if m.follower_ok.any() else np.ones_like(m.follower_ok)
            u_c = np.where(ok, u_c, -np.inf)
            in_br = u_c >= u_c.max(axis=-1, keepdims=True) - params.best_response_tol
        worst = np.where(in_br, u_s, np.inf)
        answer = np.argmin(worst, axis=-1)
        value = np.take_along_axis(worst, answer[..., None], axis=-1)[..., 0]
    value = np.where(m.leader_ok, value, -np.inf)
    return value, answer


def build_matrices(sit: GameSituation, params: GameParams = GameParams()) -> _Matrices:
    """Compute every payoff piece of the game once (reuse it for solve, answer and 3.29)."""
    return _matrices(sit, params)


def solve_game(
    sit: GameSituation | _Matrices,
    q_s: float,
    q_c: float,
    params: GameParams = GameParams(),
    *,
    assume_constant_velocity: bool = False,
    prefer_change: bool = False,
) -> GameSolution:
    """Solve the lane-change game of eq. 3.27-3.28 by discrete search.

    ``q_s`` is the ego's own aggressiveness, ``q_c`` the (estimated) competitor's. With
    ``assume_constant_velocity`` C is assumed to keep its speed (a_c = 0), the assumption of the
    RRT/MPC/gap-acceptance methods that Fig. 3.8-3.9 criticise. ``prefer_change`` breaks a tie
    between the best change and the best stay towards changing (the driver already wants to).
    """
    m = sit if isinstance(sit, _Matrices) else _matrices(sit, params)
    if m.ego_grid.size != m.grid.size:
        raise ValueError("solve_game needs the matrices of every ego action (build_matrices)")
    force = int(np.argmin(np.abs(m.grid))) if assume_constant_velocity else None
    value, answer = _leader_values(m, q_s, q_c, params, force)
    best_i = np.argmax(value, axis=-1)  # (2,)
    best_v = value[np.arange(2), best_i]
    stay_v, change_v = float(best_v[0]), float(best_v[1])
    cl = 1 if (change_v > stay_v or (prefer_change and change_v >= stay_v)) else 0
    i_s = int(best_i[cl])
    feasible = math.isfinite(best_v[cl])
    if not feasible:
        # Nothing meets the constraints: stay and brake as little as keeps behind B.
        cl = 0
        ok = np.flatnonzero(m.leader_ok[0])
        i_s = int(ok[-1]) if ok.size else 0
    stay_i = int(best_i[0])
    if not math.isfinite(stay_v):
        ok = np.flatnonzero(m.leader_ok[0])
        stay_i = int(ok[-1]) if ok.size else 0
    has_c = m.fw_c.shape[-1] > 1
    return GameSolution(
        change=bool(cl == 1),
        ego_accel_mps2=float(m.ego_grid[i_s]),
        competitor_accel_mps2=float(m.grid[answer[cl, i_s]]) if has_c else None,
        ego_payoff=float(value[cl, i_s]),
        best_stay_payoff=stay_v,
        best_change_payoff=change_v,
        stay_accel_mps2=float(m.ego_grid[stay_i]),
        feasible=feasible,
    )


def competitor_answer(
    sit: GameSituation | _Matrices,
    ego_accel_mps2: float,
    ego_changing: bool,
    q_c: float,
    params: GameParams = GameParams(),
    competitor_accel_mps2: float = 0.0,
) -> float:
    """C's best answer (the follower of 3.28) to the ego's observed action.

    Of several equally good answers, the one closest to C's current acceleration is taken.
    """
    m = sit if isinstance(sit, _Matrices) else _matrices(sit, params, ego_accel_mps2)
    if m.fw_c.shape[-1] == 1:
        raise ValueError("competitor_answer needs a competitor in the situation")
    i_s = int(np.argmin(np.abs(m.ego_grid - ego_accel_mps2)))
    fw, saf, spc = _follower_terms(m, int(ego_changing), i_s)
    u = total_payoff(fw, saf, spc, beta_of_q(q_c, params.aggressiveness))
    ok = m.follower_ok if m.follower_ok.any() else np.ones_like(m.follower_ok)
    u = np.where(ok, u, -np.inf)
    cand = np.flatnonzero(u >= u.max() - params.best_response_tol)
    return float(m.grid[cand[np.argmin(np.abs(m.grid[cand] - competitor_accel_mps2))]])


def _follower_terms(m: _Matrices, cl: int, i_s: int):
    return m.fw_c[0, 0], m.safety_c[cl, i_s], m.space_c[cl, i_s]


def competitor_payoff_terms(
    sit: GameSituation | _Matrices,
    ego_accel_mps2: float,
    ego_changing: bool,
    competitor_accel_mps2: float,
    params: GameParams = GameParams(),
) -> PayoffTerms:
    """C's payoff terms (f_w, U_safety, U_space) at one acceleration, for eq. 3.29.

    The acceleration is rounded to the search grid, as the game sees it.
    """
    m = sit if isinstance(sit, _Matrices) else _matrices(sit, params, ego_accel_mps2)
    if m.fw_c.shape[-1] == 1:
        raise ValueError("competitor_payoff_terms needs a competitor in the situation")
    i_s = int(np.argmin(np.abs(m.ego_grid - ego_accel_mps2)))
    i_c = int(np.argmin(np.abs(m.grid - competitor_accel_mps2)))
    fw, saf, spc = _follower_terms(m, int(ego_changing), i_s)
    return PayoffTerms(float(fw[i_c]), float(saf[i_c]), float(spc[i_c]))
