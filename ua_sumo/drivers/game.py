"""The two-player Stackelberg lane-change game (section 3.3.2, eq. 3.10-3.28, Table 3.1).

Players: the ego S (leader, wants to change lanes) and the follower C in the target lane. The car
ahead in the target lane (A) and the car ahead in the ego's lane (B) are constraints only. S picks
(a_s, c_l) (acceleration, change or stay), C answers with a_c; both accelerations are searched
on the grid [-6, 4] m/s^2 at 0.1 m/s^2 (Table 3.1, "one decimal place is accurate enough").

The driver solves the game every 50 Hz step while it negotiates, so the search is compiled
(``_game_kernel``): the vectors of each player's actions are built once, and only the cells of
the 2 x 101 x 101 game that can decide the solution are evaluated, by branch and bound over the
leader's actions and the follower's answers with rigorous payoff bounds. The solution is the
full search's (same tie rules); the numpy payoff functions below are the reference forms.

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

import functools
import math
from dataclasses import dataclass

import numpy as np

from ua_sumo.drivers import _game_kernel as _K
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
        # One test in the common case: a sum of finite values is finite.
        if not math.isfinite(self.s_m + self.speed_mps + self.accel_mps2 + self.length_m):
            for name in ("s_m", "speed_mps", "accel_mps2", "length_m"):
                if not math.isfinite(getattr(self, name)):
                    raise ValueError(f"CarState.{name} must be finite, got {getattr(self, name)}")
        if self.speed_mps < 0:
            raise ValueError(f"CarState.speed_mps must be >= 0, got {self.speed_mps}")
        if self.length_m <= 0:
            raise ValueError(f"CarState.length_m must be positive, got {self.length_m}")

    def values(self) -> Car:
        """The car as the kernels take it (``Car``: floats; an int from a config would make
        numba compile another specialisation)."""
        return float(self.s_m), float(self.speed_mps), float(self.accel_mps2), float(self.length_m)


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


def _grid(params: GameParams) -> np.ndarray:
    return _grid_cached(params.accel_min_mps2, params.accel_max_mps2, params.accel_step_mps2)


@functools.lru_cache(maxsize=16)
def _grid_cached(lo: float, hi: float, step: float) -> np.ndarray:
    # Writable although shared, and never written: numba checks the type of a read-only array
    # argument by its slow path, about a microsecond per array and call.
    return GameParams(lo, hi, step).accel_grid_mps2


_Setup = tuple[np.ndarray, tuple[float, ...], float, float]
"""(grid, ``_kernel_params``, K, best-response tolerance) of one ``GameParams``."""

_SETUPS: dict[int, tuple[GameParams, _Setup]] = {}
"""``_setup``'s results by the id of the params object (kept in the value, so the id stays
that object's): the game is solved with a handful of params objects, at 50 Hz each."""


def _setup(params: GameParams) -> _Setup:
    """What every solve with ``params`` passes to the kernels, built once per params object
    (a frozen dataclass: the same object always has the same values)."""
    hit = _SETUPS.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    if len(_SETUPS) >= 64:
        _SETUPS.clear()
    setup = (_grid(params), _kernel_params(params), float(params.min_safety_payoff),
             float(params.best_response_tol))  # fmt: skip
    _SETUPS[id(params)] = (params, setup)
    return setup


@dataclass(frozen=True, slots=True)
class _Matrices:
    """The game at one instant, as the vectors that the payoff of every cell (c_l, a_s, a_c)
    is computed from (c_l 0 = stay, 1 = change); layout in ``_game_kernel``. The full
    2 x n x n_c arrays are properties, computed on demand (for tests and inspection)."""

    grid: np.ndarray
    """C's accelerations (the full grid) [m/s^2]."""
    ego_grid: np.ndarray
    """S's accelerations: the full grid, or the one action C answers to [m/s^2]."""
    ego: np.ndarray
    """Per S action: position and speed at T_cl, f_w, safety against B and A, constraints."""
    comp: np.ndarray
    """Per C action: position and speed at T_cl, f_w, safety against A, constraints."""
    scalars: np.ndarray
    has_competitor: bool

    @property
    def fw_s(self) -> np.ndarray:
        return self.ego[_K.E_FW][None, :, None]

    @property
    def fw_c(self) -> np.ndarray:
        return self.comp[_K.C_FW][None, None, :] if self.has_competitor else np.ones((1, 1, 1))

    @property
    def leader_ok(self) -> np.ndarray:
        """(2, n) kinematic/ordering constraints of S."""
        return self.ego[[_K.E_OK_STAY, _K.E_OK_CHANGE]] != 0.0

    @property
    def follower_ok(self) -> np.ndarray:
        """(n_c,) constraints of C."""
        return self.comp[_K.C_OK] != 0.0 if self.has_competitor else np.ones(1, bool)

    @property
    def safety_s(self) -> np.ndarray:
        return self._full()[0]

    @property
    def safety_c(self) -> np.ndarray:
        return self._full()[1]

    @property
    def space_c(self) -> np.ndarray:
        return self._full()[2]

    def _full(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.has_competitor:
            return _K.full_matrices(self.ego, self.comp, self.scalars)
        sp = self.ego[[_K.E_SP_STAY, _K.E_SP_CHANGE]]
        zeros = np.zeros((2, self.ego_grid.size, 1))
        return 0.5 * (sp[:, :, None] - self.scalars[_K.S_SP_S0]), zeros, zeros


def _kernel_params(params: GameParams) -> tuple[float, ...]:
    """The game's parameters in the order the kernels take them (after ``t``, cars and has),
    each a Python float: an int from a config would make numba compile another
    specialisation in the middle of an episode."""
    return (
        float(params.headway_rule_s), float(params.min_breakpoint_s), float(params.min_gap_m),
        float(params.jerk_penalty_m2ps2), float(params.space_scale_s),
        SAFETY_SIGMA_PER_BREAKPOINT, RAMP_SIGMA_PER_WIDTH, _MIN_SPEED_FOR_TIME_MPS,
    )  # fmt: skip


Car = tuple[float, float, float, float]
"""A car as the kernels take it: (position of the centre, speed, acceleration, length), floats
in the units of ``CarState``."""

_NO_CAR: Car = (0.0, 0.0, 0.0, 0.0)
"""The values passed for an absent car (not read)."""


def _car(c: CarState | None) -> Car | None:
    return None if c is None else c.values()


def _car_args(
    ego: Car, competitor: Car | None, target_leader: Car | None, origin_leader: Car | None
) -> tuple:
    """The cars as the kernels take them: S, C, A, B (``_K.CAR_*``) as four values each
    (``_NO_CAR`` for an absent one), then whether C, A and B are present."""
    return (
        *ego, *(competitor or _NO_CAR), *(target_leader or _NO_CAR), *(origin_leader or _NO_CAR),
        competitor is not None, target_leader is not None, origin_leader is not None,
    )  # fmt: skip


def check_car(car: Car) -> None:
    """``CarState``'s checks on a car given as values (the fast paths build no ``CarState``):
    one test in the common case, ``CarState``'s error otherwise."""
    s_m, speed, accel, length = car
    if not (math.isfinite(s_m + speed + accel + length) and speed >= 0.0 and length > 0.0):
        CarState(s_m, speed, accel, length)


def _check_cars(t_cl_s: float, *cars: Car | None) -> None:
    """``GameSituation``'s checks on a horizon and cars given as values."""
    if not (math.isfinite(t_cl_s) and t_cl_s > 0):
        raise ValueError(f"t_cl_s must be positive and finite, got {t_cl_s}")
    for car in cars:
        if car is not None:
            check_car(car)


def _nearest(grid: np.ndarray, accel_mps2: float) -> int:
    """Index of the grid point nearest ``accel_mps2`` (the first of equals)."""
    return _K.nearest(grid, float(accel_mps2))


def _matrices(
    sit: GameSituation, params: GameParams, ego_accel_mps2: float | None = None
) -> _Matrices:
    """The game's vectors; with ``ego_accel_mps2`` only for that ego action (rounded to the
    grid), which is all C's answer needs."""
    cars = (_car(sit.ego), _car(sit.competitor), _car(sit.target_leader),
            _car(sit.origin_leader))  # fmt: skip
    return matrices_of_cars(float(sit.t_cl_s), *cars, params, ego_accel_mps2=ego_accel_mps2)


def matrices_of_cars(
    t_cl_s: float,
    ego: Car,
    competitor: Car | None,
    target_leader: Car | None,
    origin_leader: Car | None,
    params: GameParams = GameParams(),
    *,
    ego_accel_mps2: float | None = None,
    into: _Matrices | None = None,
) -> _Matrices:
    """``build_matrices`` of the situation of these cars (S, C, A, B: each ``Car`` floats, or
    None) and horizon ``t_cl_s`` (positive and finite floats; the cars are checked as
    ``CarState`` checks them). ``into``: matrices of every ego action, whose arrays are
    overwritten and reused (the caller must hold no other use of them)."""
    t_cl_s = float(t_cl_s)  # an int would make numba compile another specialisation
    _check_cars(t_cl_s, ego, competitor, target_leader, origin_leader)
    grid, kp, _, _ = _setup(params)
    g = grid
    if ego_accel_mps2 is not None:
        i = _nearest(grid, ego_accel_mps2)
        g = grid[i : i + 1]  # a view like the full grid: one kernel signature
    if into is not None and ego_accel_mps2 is None and into.grid is grid:
        ego_v, comp_v, sc = into.ego, into.comp, into.scalars
    else:
        ego_v = np.empty((_K.EGO_ROWS, g.size))
        comp_v = np.empty((_K.COMP_ROWS, grid.size))
        sc = np.empty(_K.SCALARS)
    cars = _car_args(ego, competitor, target_leader, origin_leader)
    _K.game_vectors(ego_v, comp_v, sc, grid, g, t_cl_s, *cars, *kp)
    return _Matrices(grid, g, ego_v, comp_v, sc, competitor is not None)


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
    has_c = m.has_competitor
    force = int(np.argmin(np.abs(m.grid))) if assume_constant_velocity else -1
    beta_s = beta_of_q(q_s, params.aggressiveness)
    # C's weight matters only where C chooses its answer.
    beta_c = beta_of_q(q_c, params.aggressiveness) if has_c and force < 0 else 0.0
    return GameSolution(*solution_values(m, beta_s, beta_c, params, force, prefer_change))


def solution_values(
    m: _Matrices,
    beta_s: float,
    beta_c: float,
    params: GameParams,
    force: int = -1,
    prefer_change: bool = False,
) -> tuple[bool, float, float | None, float, float, float, float, bool]:
    """``solve_game``'s solution as the values of ``GameSolution``'s fields, in order, from the
    payoff weights beta (eq. 3.24) of S and C; ``force`` >= 0 fixes C's answer to that grid
    index (constant velocity)."""
    if m.ego_grid.size != m.grid.size:
        raise ValueError("solve_game needs the matrices of every ego action (build_matrices)")
    has_c = m.has_competitor
    _, _, k_min, tol = _setup(params)
    stay_v, change_v, i_stay, i_change, a_stay, a_change, fallback, fallback_a = _K.solve(
        m.ego, m.comp, m.scalars, has_c, float(beta_s), float(beta_c), k_min, tol, force
    )
    cl = 1 if (change_v > stay_v or (prefer_change and change_v >= stay_v)) else 0
    v_cl = change_v if cl else stay_v
    i_s, i_c = (i_change, a_change) if cl else (i_stay, a_stay)
    feasible = math.isfinite(v_cl)
    if not feasible:
        # Nothing meets the constraints: stay and brake as little as keeps behind B (then no
        # stay action is feasible, so the solver has C's answer to that one).
        cl, i_s, i_c = 0, fallback, fallback_a
    stay_i = i_stay if math.isfinite(stay_v) else fallback
    grid = m.grid  # the ego's grid too (checked above)
    return (
        cl == 1,
        float(grid[i_s]),
        float(grid[i_c]) if has_c else None,
        v_cl if feasible else -math.inf,
        stay_v,
        change_v,
        float(grid[stay_i]),
        feasible,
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
    From a situation the answer is one compiled call (``_K.competitor_answer``: only the row
    of the ego's action is built); from matrices already built it reuses them. Both give the
    same answer, bit for bit.
    """
    has_c = sit.competitor is not None if isinstance(sit, GameSituation) else sit.has_competitor
    if not has_c:
        raise ValueError("competitor_answer needs a competitor in the situation")
    beta_c = float(beta_of_q(q_c, params.aggressiveness))
    if isinstance(sit, GameSituation):
        return _answer_of_cars(
            float(sit.t_cl_s), _car(sit.ego), _car(sit.competitor), _car(sit.target_leader),
            _car(sit.origin_leader), ego_accel_mps2, ego_changing, beta_c, params,
            competitor_accel_mps2,
        )  # fmt: skip
    m = sit
    i_s = _nearest(m.ego_grid, ego_accel_mps2)
    j = _K.competitor_best(
        int(bool(ego_changing)), i_s, m.ego, m.comp, m.scalars, m.grid, beta_c,
        _setup(params)[3], float(competitor_accel_mps2),
    )  # fmt: skip
    return float(m.grid[j])


def competitor_answer_of_cars(
    t_cl_s: float,
    ego: Car,
    competitor: Car,
    target_leader: Car | None,
    origin_leader: Car | None,
    ego_accel_mps2: float,
    ego_changing: bool,
    q_c: float,
    params: GameParams = GameParams(),
    competitor_accel_mps2: float = 0.0,
) -> float:
    """``competitor_answer`` of the situation of these cars (S, C, A, B as ``Car`` floats, A
    and B may be None) and horizon ``t_cl_s``, without building a ``GameSituation`` (the SUMO
    competitor answers every tick of an encounter); the cars are checked as ``CarState``
    checks them. The same compiled call, so the same answer bit for bit."""
    if competitor is None:
        raise ValueError("competitor_answer needs a competitor in the situation")
    t_cl_s = float(t_cl_s)  # an int would make numba compile another specialisation
    _check_cars(t_cl_s, ego, competitor, target_leader, origin_leader)
    beta_c = float(beta_of_q(q_c, params.aggressiveness))
    return _answer_of_cars(
        t_cl_s, ego, competitor, target_leader, origin_leader, ego_accel_mps2, ego_changing,
        beta_c, params, competitor_accel_mps2,
    )  # fmt: skip


def _answer_of_cars(
    t: float, ego: Car, comp: Car, a: Car | None, b: Car | None, ego_accel_mps2: float,
    ego_changing: bool, beta_c: float, params: GameParams, competitor_accel_mps2: float,
) -> float:  # fmt: skip
    grid, kp, _, tol = _setup(params)
    j = _K.competitor_answer(
        grid, t, *ego, *comp, *(a or _NO_CAR), *(b or _NO_CAR), a is not None, b is not None,
        float(ego_accel_mps2), int(bool(ego_changing)), *kp, beta_c, tol,
        float(competitor_accel_mps2),
    )  # fmt: skip
    return float(grid[j])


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
    if not m.has_competitor:
        raise ValueError("competitor_payoff_terms needs a competitor in the situation")
    i_s = _nearest(m.ego_grid, ego_accel_mps2)
    i_c = _nearest(m.grid, competitor_accel_mps2)
    saf, spc, _ = _K.follower_cell(int(bool(ego_changing)), i_s, i_c, m.ego, m.comp, m.scalars)
    return PayoffTerms(float(m.comp[_K.C_FW, i_c]), float(saf), float(spc))
