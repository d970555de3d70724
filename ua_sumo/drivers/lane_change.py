"""The lateral driver: when to change lanes, the lane-change game, steering (section 3.3.2).

Flow of Fig. 3.6, one call per 50 Hz step:

1. Desire. In the inner lane the driver considers a change when its leader is slower than the
   desired speed by a margin and close in time, and the passing lane offers more (no leader
   there, a faster one, or more room). In the passing lane it has the duty to return when the
   inner lane is free (no leader within ``return_headway_s``, or one not slower than desired).
2. Game (eq. 3.10-3.28). With a follower C in the target lane, the ego (leader S) plays the
   Stackelberg game against it, with A (ahead in the target lane) and B (ahead in its own lane)
   as constraints; the time horizon is T_cl of eq. 3.11 from the lateral distance still to go.
   The chosen acceleration is requested from the longitudinal driver while negotiating.
   A solution "change, but end behind C" is carried out as yield first: the ego keeps its lane
   and slows until C is past, then merges behind it (Appendix C, Fig. C-3), instead of
   steering across C's path. Once the ego's centre has crossed the lane line the change is
   committed and the game ends.
3. Estimation (eq. 3.29, Fig. 3.15): each step the competitor's observed acceleration is
   compared with the answer the game predicted for it; differences above 0.3 m/s^2 update the
   estimated aggressiveness. A new competitor starts at the population mean (a normal driver).
4. Steering: PID to the target lane centre (see ``steering``).

The model-based detector's copy runs this driver compiled (``detect._rational_kernel``, written
out operation for operation from ``LateralDriver.step``; the human driver runs it here). A
change here must be made there too (``tests/detect/test_rational_kernel.py`` runs both in
lockstep and fails on any difference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.random import Generator

from ua_sumo.constants import STEP_S
from ua_sumo.drivers.aggressiveness import AggressivenessEstimate, beta_of_q, update_estimate
from ua_sumo.drivers.game import (
    Car,
    CarState,
    GameParams,
    competitor_answer,
    competitor_answer_of_cars,
    competitor_payoff_terms,
    matrices_of_cars,
    solution_values,
)
from ua_sumo.drivers.steering import (
    SteeringParams,
    SteeringState,
    lane_change_time_left_s,
    steering_kernel_params,
    steering_step_compiled,
)
from ua_sumo.signals import Neighbour, PlantOutput, WorldSnapshot

N_LANES = 2


@dataclass(frozen=True, slots=True)
class LateralParams:
    """Parameters of the lateral driver (section 3.3.2)."""

    game: GameParams = field(default_factory=GameParams)
    """The lane-change game."""
    steering: SteeringParams = field(default_factory=SteeringParams)
    """Steering PID and the lane-change duration T_s."""
    slow_leader_margin_mps: float = 2.0
    """A leader slower than the desired speed by more than this is 'too slow' (assumed) [m/s]
    ..."""
    slow_leader_fraction: float = 0.1
    """... or by this fraction of the desired speed, whichever is larger: a car a few km/h
    slower is followed, not passed, at highway speed (assumed) [-]."""
    consider_headway_s: float = 4.0
    """A too-slow leader matters when its time gap is below this (assumed) [s]."""
    adjacent_advantage_mps: float = 1.0
    """The target lane is better when its leader is faster than B by this, or farther than
    ``return_headway_s`` (assumed) [m/s]."""
    return_headway_s: float = 6.0
    """The inner lane counts as free when its leader is farther than this in time (assumed) [s]."""
    follow_headway_s: float = 3.5
    """Time headway below which the driver counts as following its leader (its ACC-like
    following keeps 2.7-3.0 s in SUMO traffic) [s]."""
    consider_closing_s: float = 10.0
    """... and when the driver would catch up with it within this time at its own speed
    (assumed) [s]."""
    return_closing_time_s: float = 15.0
    """Duty to return (section 2.3.2: no staying in the passing lane): back to the inner lane
    when it lets the driver go on for at least this long before catching up with its leader
    (assumed; the rule of thumb for keeping right is 15-20 s) [s]."""
    leader_memory_s: float = 1.0
    """How long the driver keeps B in mind when the snapshot loses it mid-change [s]."""
    adjacent_memory_s: float = 5.0
    """How long the driver keeps the other lane's leader A in mind when the snapshot loses it
    while it is still ahead (object permanence: the car is still in view). SUMO's search of the
    neighbouring lane loses cars 50-200 m ahead for 0.1-4 s at a time (seen on the circuits);
    each time the inner lane looked free, and the driver started a return towards a car 11-16
    m/s slower than itself [s]."""
    return_max_decel_mps2: float = 1.0
    """A return to the inner lane is not worth braking for: when the game's choice for it asks
    for more deceleration than its best way of staying in the passing lane (which keeps close
    to the car's present acceleration), by more than this, the driver stays and returns later
    (assumed). Braking at the game's -3 m/s^2 in the passing lane to squeeze back in behind a
    slower car was where the pedal driver reached -4 m/s^2 [m/s^2]."""
    min_inner_lane_s: float = 8.0
    """Once back in the inner lane the driver stays there at least this long before it
    starts another overtaking (no swinging between the lanes; assumed) [s]."""
    return_min_headway_s: float = 1.5
    """In dense traffic the driver returns into a gap with at least this time headway to the
    car ahead in the inner lane (assumed) [s]."""
    yield_decel_mps2: float = 3.0
    """Largest deceleration the driver asks for while negotiating or yielding: a comfortable
    brake, the game's grid reaches -6 m/s^2 (assumed) [m/s^2]."""
    min_horizon_s: float = 0.5
    """Floor on T_cl for the game near the end of a change (avoids a zero horizon) [s]."""
    accept_gap_m: float = 2.0
    """Hard gap acceptance on top of the game: no move across while a car of the target lane
    is closer than accept_gap_m + accept_gap_s * (follower speed) (assumed) [m]."""
    accept_gap_s: float = 0.5
    """Time part of the hard gap acceptance [s]."""
    complete_tolerance_m: float = 0.2
    """A change is complete within this lateral distance of the target centre [m]."""
    ego_length_m: float = 4.5
    """Length of the ego (not in the snapshot) [m]."""
    dt_s: float = STEP_S
    """Step of the driver [s]."""

    def __post_init__(self) -> None:
        for name in (
            "consider_headway_s",
            "return_headway_s",
            "return_closing_time_s",
            "consider_closing_s",
            "follow_headway_s",
            "return_min_headway_s",
            "min_inner_lane_s",
            "leader_memory_s",
            "adjacent_memory_s",
            "return_max_decel_mps2",
            "yield_decel_mps2",
            "min_horizon_s",
            "complete_tolerance_m",
            "ego_length_m",
            "dt_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"LateralParams.{name} must be positive, got {v}")

    def slow_margin_mps(self, desired_speed_mps: float) -> float:
        """How much slower than desired a leader must be to be passed [m/s]."""
        return max(self.slow_leader_margin_mps, self.slow_leader_fraction * desired_speed_mps)


class LateralDecision(NamedTuple):
    """What the lateral driver does this step (an immutable named tuple: one is built every
    50 Hz step, in a third of a frozen dataclass's time)."""

    steering_wheel_rad: float
    """Steering command, counter-clockwise (left) positive [rad]."""
    target_lane: int
    """Lane the driver is heading for (0 inner, 1 passing)."""
    changing: bool
    """A lane change is in progress (the ego moves towards the other lane)."""
    accel_request_mps2: float | None
    """The game's chosen ego acceleration while a lane change is negotiated, else None."""
    model_disagrees: bool
    """The driver's wish to change lanes differs from the wish at the reference desired speed
    (for the desired-speed estimator's multiple-enqueue rule, section 3.3.3)."""


@dataclass(frozen=True, slots=True)
class _Prediction:
    """What the ego predicted last step for the competitor (for eq. 3.29)."""

    competitor_id: str
    matrices: object
    """The game's payoff matrices of that step (reused for eq. 3.29, not rebuilt)."""
    ego_accel_mps2: float
    ego_changing: bool
    competitor_accel_mps2: float


@dataclass(slots=True)
class LateralState:
    """Explicit state of the lateral driver."""

    steer: tuple[float, float, float, float]
    """The steering loop's state, ``SteeringState``'s fields in order (reference, integral,
    path, path rate): the compiled steering step takes and returns them as floats."""
    target_lane: int
    origin_lane: int
    changing: bool = False
    competitor_id: str | None = None
    competitor_estimate: AggressivenessEstimate = field(
        default_factory=AggressivenessEstimate.initial
    )
    prediction: _Prediction | None = None
    lane_entered_s: float = -math.inf
    """When the driver last completed a lane change [s]."""
    last_leader: Neighbour | None = None
    """The own-lane leader B last seen, and when (``last_leader_s``): SUMO loses it for a
    moment while the ego's body straddles the line."""
    last_leader_s: float = -math.inf
    last_adjacent_leader: Neighbour | None = None
    """The other lane's leader A last seen, and when (``last_adjacent_leader_s``)."""
    last_adjacent_leader_s: float = -math.inf

    @property
    def steering(self) -> SteeringState:
        """The steering loop's state as a ``SteeringState`` (a copy)."""
        return SteeringState(*self.steer)


def lane_centre_m(lane: int, lane_width_m: float) -> float:
    """Lateral position of a lane centre: lane 0 at -LW/2, lane 1 at +LW/2."""
    if lane not in (0, 1):
        raise ValueError(f"unknown lane index {lane} (two lanes: 0 inner, 1 passing)")
    return (lane - 0.5) * lane_width_m


def _fields(s: SteeringState) -> tuple[float, float, float, float]:
    return s.reference_m, s.integral_ms, s.path_m, s.path_rate_mps


def _car(n: Neighbour, ego_length_m: float, ahead: bool) -> Car:
    """A neighbour as a game car (``game.Car``: the values of a ``CarState``), positioned
    relative to the ego's centre (s = 0)."""
    offset = float(n.gap_m) + 0.5 * (ego_length_m + n.length_m)
    return (offset if ahead else -offset, float(max(n.speed_mps, 0.0)), float(n.accel_mps2),
            float(n.length_m))  # fmt: skip


def _check_snapshot(snap: WorldSnapshot) -> None:
    p = snap.pose
    # One test per step: a sum of finite values is finite (the loop below names the culprit,
    # or finds none when only the sum overflowed).
    total = p.lateral_m + p.heading_rad + p.speed_mps + snap.accel_mps2 + snap.curvature_1pm
    if not math.isfinite(total + snap.lane_width_m):
        _check_finite(snap)
    if snap.lane_index not in (0, 1):
        raise ValueError(f"unknown lane index {snap.lane_index} (two lanes: 0 inner, 1 passing)")
    if snap.lane_width_m <= 0:
        raise ValueError(f"lane width must be positive, got {snap.lane_width_m}")


def _check_finite(snap: WorldSnapshot) -> None:
    p = snap.pose
    for name, v in (
        ("pose.lateral_m", p.lateral_m),
        ("pose.heading_rad", p.heading_rad),
        ("pose.speed_mps", p.speed_mps),
        ("accel_mps2", snap.accel_mps2),
        ("curvature_1pm", snap.curvature_1pm),
        ("lane_width_m", snap.lane_width_m),
    ):
        if not math.isfinite(v):
            raise ValueError(f"WorldSnapshot.{name} must be finite, got {v}")


class LateralDriver:
    """Lane-change decisions (with the Stackelberg game) and steering for one car."""

    def __init__(self, params: LateralParams, aggressiveness_q: float, rng: Generator):
        if not math.isfinite(aggressiveness_q):
            raise ValueError(f"aggressiveness_q must be finite, got {aggressiveness_q}")
        self.params = params
        self.q = float(aggressiveness_q)
        # Kept for per-driver variability; the decision logic itself is deterministic.
        self.rng = rng
        self.state: LateralState | None = None
        self._steer_k: np.ndarray | None = None
        """``steering_kernel_params`` of ``_steer_k_of`` (built again if the params change)."""
        self._steer_k_of: SteeringParams | None = None
        self._matrices: list = [None, None]
        """Two sets of the game's arrays, filled in turn: the one the last prediction holds
        (read by eq. 3.29 a step later) is never overwritten."""
        self._beta: dict[float, float] = {}
        """beta of eq. 3.24 by q (``beta_of_q`` with the game's params; a few q per driver)."""

    # ------------------------------------------------------------------ public

    def reset(self, snapshot: WorldSnapshot) -> None:
        _check_snapshot(snapshot)
        lane = snapshot.lane_index
        self.state = LateralState(
            steer=_fields(SteeringState(reference_m=lane_centre_m(lane, snapshot.lane_width_m))),
            target_lane=lane,
            origin_lane=lane,
            competitor_estimate=AggressivenessEstimate.initial(self.params.game.aggressiveness),
        )

    @property
    def competitor_q_hat(self) -> float:
        """Current estimate of the competitor's aggressiveness (population mean before any)."""
        if self.state is None:
            raise RuntimeError("LateralDriver.reset must be called before use")
        return self.state.competitor_estimate.q_hat

    @property
    def has_competitor(self) -> bool:
        """Whether a competitor C is known from the current negotiation."""
        return self.state is not None and self.state.competitor_id is not None

    def step(
        self,
        snapshot: WorldSnapshot,
        plant: PlantOutput,
        desired_speed_mps: float,
        *,
        reference_desired_speed_mps: float | None = None,
    ) -> LateralDecision:
        """One 50 Hz step. ``reference_desired_speed_mps`` (optional) is the desired speed the
        model believes in; ``model_disagrees`` compares the lane-change wish at both."""
        st = self.state
        if st is None:
            raise RuntimeError("LateralDriver.reset must be called before step")
        _check_snapshot(snapshot)
        if not math.isfinite(desired_speed_mps):
            raise ValueError(f"desired_speed_mps must be finite, got {desired_speed_mps}")
        p = self.params
        b, a = snapshot.leader, snapshot.adjacent_leader
        if b is not None and a is not None:  # both seen: both held cars are simply renewed
            t = snapshot.time_s
            st.last_leader, st.last_leader_s = b, t
            st.last_adjacent_leader, st.last_adjacent_leader_s = a, t
        else:
            snapshot = self._hold_adjacent_leader(self._hold_leader(snapshot))
        lw = snapshot.lane_width_m
        lane = snapshot.lane_index
        speed = snapshot.pose.speed_mps
        accel_request: float | None = None

        wants = self._wants_change(snapshot, desired_speed_mps)
        if st.changing and not wants:
            wants = self._wants_change(snapshot, desired_speed_mps, relaxed=True)
        if lane == 0 and snapshot.time_s - st.lane_entered_s < p.min_inner_lane_s:
            wants = False  # just back in the inner lane: no new overtaking yet
        disagrees = False
        if reference_desired_speed_mps is not None:
            if not math.isfinite(reference_desired_speed_mps):
                raise ValueError("reference_desired_speed_mps must be finite")
            disagrees = wants != self._wants_change(snapshot, reference_desired_speed_mps)

        committed = st.changing and lane == st.target_lane and lane != st.origin_lane
        if committed:
            # Past the lane line: finish the manoeuvre, no more negotiation.
            st.prediction = None
            done = abs(snapshot.pose.lateral_m - lane_centre_m(lane, lw)) < p.complete_tolerance_m
            if done:
                st.changing = False
                st.origin_lane = lane
                st.lane_entered_s = snapshot.time_s
        elif not st.changing and lane != st.origin_lane:
            # The centre is across the line without a decision to change (a drift): the lane
            # is still the driver's own, it steers back and negotiates nothing meanwhile.
            st.target_lane = st.origin_lane
            st.prediction = None
        elif wants or st.changing:
            accel_request = self._negotiate(snapshot, lane, speed)
        else:
            st.target_lane = lane
            st.origin_lane = lane
            st.changing = False
            st.prediction = None

        heading = snapshot.pose.heading_rad
        # The drift the driver sees against the lane markings includes the body's side slip.
        lateral_rate = plant.vx_mps * math.sin(heading) + plant.vy_mps * math.cos(heading)
        if not math.isfinite(lateral_rate):
            raise ValueError(f"plant vx/vy must be finite, got {plant.vx_mps}, {plant.vy_mps}")
        if self._steer_k_of is not p.steering:
            self._steer_k, self._steer_k_of = steering_kernel_params(p.steering), p.steering
        sw, st.steer = steering_step_compiled(
            st.steer,
            self._steer_k,
            lane_centre_m(st.target_lane, lw),
            snapshot.pose.lateral_m,
            heading,
            speed,
            snapshot.curvature_1pm,
            lw,
            p.dt_s,
            lateral_rate,
        )
        return _new_tuple(
            LateralDecision, (sw, st.target_lane, st.changing, accel_request, disagrees)
        )

    # ------------------------------------------------------------------ internals

    def _hold_leader(self, snap: WorldSnapshot) -> WorldSnapshot:
        """During an uncommitted change keep B for up to ``leader_memory_s`` when the
        snapshot loses it, moved on at the speeds last seen (a driver does not forget the car
        it is pulling out from behind)."""
        st, p = self.state, self.params
        assert st is not None
        b = snap.leader
        if b is not None:
            st.last_leader, st.last_leader_s = b, snap.time_s
            return snap
        old = _moved_on(st.last_leader, st.last_leader_s, snap, p.leader_memory_s)
        if not st.changing or old is None or snap.lane_index != old.lane_index:
            return snap
        return _with_leaders(snap, old, snap.adjacent_leader)

    def _hold_adjacent_leader(self, snap: WorldSnapshot) -> WorldSnapshot:
        """Keep A for up to ``adjacent_memory_s`` when the snapshot loses it while it is still
        ahead in the other lane, moved on at the speeds last seen (a driver does not forget
        the slow car it saw a moment ago in the lane it wants to go back to)."""
        st, p = self.state, self.params
        assert st is not None
        a = snap.adjacent_leader
        if a is not None:
            st.last_adjacent_leader, st.last_adjacent_leader_s = a, snap.time_s
            return snap
        old = _moved_on(
            st.last_adjacent_leader, st.last_adjacent_leader_s, snap, p.adjacent_memory_s
        )
        if old is None or old.lane_index != snap.adjacent_lane_index:
            return snap  # forgotten, or it (or the ego) changed lanes
        lead, fol = snap.leader, snap.adjacent_follower
        if (
            old.gap_m <= 0.0
            or (lead is not None and lead.vehicle_id == old.vehicle_id)
            or (fol is not None and fol.vehicle_id == old.vehicle_id)
        ):
            return snap  # alongside by now, or seen elsewhere
        return _with_leaders(snap, snap.leader, old)

    def _wants_change(
        self, snap: WorldSnapshot, desired_speed_mps: float, relaxed: bool = False
    ) -> bool:
        """The wish to change lanes; ``relaxed`` (a change under way) judges the passing
        lane's advantage with half the margin, so a change is not given up and taken up
        again step after step at the threshold."""
        p = self.params
        v = max(snap.pose.speed_mps, 1.0)
        if snap.lane_index == 0:
            b = snap.leader
            if b is None:
                return False
            too_slow = b.speed_mps < desired_speed_mps - p.slow_margin_mps(desired_speed_mps)
            # Close: already following, or catching up within consider_closing_s (shorter than
            # the return's closing time, so a driver that has just returned stays a while).
            headway = b.gap_m / v
            closing = v - b.speed_mps
            close = headway < p.consider_headway_s and (
                headway < p.follow_headway_s
                or (closing > 0.0 and b.gap_m / closing < p.consider_closing_s)
            )
            a = snap.adjacent_leader
            better = _passing_lane_better(a, b, v, p, 0.5 if relaxed else 1.0)
            return too_slow and close and better
        # Passing lane: the duty to return (section 2.3.2) as soon as the inner lane is free far
        # enough ahead, or lets the driver go on for return_closing_time_s before it would
        # catch up with the car there at its own speed.
        inner = snap.adjacent_leader
        if inner is None:
            return True
        if inner.gap_m <= 0.0:
            return False  # alongside
        far = inner.gap_m / v > p.return_headway_s
        closing = min(v, desired_speed_mps) - inner.speed_mps
        room = inner.gap_m / v > p.follow_headway_s and (
            closing <= 0.0 or inner.gap_m / closing > p.return_closing_time_s
        )
        not_slow = inner.speed_mps >= desired_speed_mps - p.slow_margin_mps(desired_speed_mps)
        room = room or (not_slow and inner.gap_m / v > p.return_min_headway_s)
        # Dense traffic: keep right unless overtaking; back when the passing lane gains
        # nothing over the inner one.
        own = snap.leader
        no_gain = (
            own is not None
            and inner.gap_m / v > p.return_min_headway_s
            and not _passing_lane_better(own, inner, v, p, 0.5)
        )
        return far or room or no_gain

    def _negotiate(self, snap: WorldSnapshot, lane: int, speed: float) -> float | None:
        st, p = self.state, self.params
        assert st is not None
        lw = snap.lane_width_m
        other = 1 - lane
        # During an uncommitted change the ego is still in the origin lane: the target is the
        # other lane either way.
        to_go = abs(lane_centre_m(other, lw) - snap.pose.lateral_m)
        t_cl = max(
            lane_change_time_left_s(to_go, lw, p.steering.lane_change_duration_s), p.min_horizon_s
        )
        L = float(p.ego_length_m)
        ego = (0.0, float(max(speed, 0.0)), float(snap.accel_mps2), L)
        comp_n = snap.adjacent_follower
        comp = _car(comp_n, L, ahead=False) if comp_n is not None else None
        a_car = _car(snap.adjacent_leader, L, True) if snap.adjacent_leader else None
        b_car = _car(snap.leader, L, True) if snap.leader is not None else None
        gp = p.game
        k = self._free_matrices()
        m = matrices_of_cars(float(t_cl), ego, comp, a_car, b_car, gp, into=self._matrices[k])
        self._matrices[k] = m
        self._update_estimate(comp_n)
        q_hat = st.competitor_estimate.q_hat
        # solve_game(m, self.q, q_hat, gp, prefer_change=True), its fields as values.
        beta_c = self._beta_of(q_hat) if comp is not None else 0.0
        change, ego_accel, comp_accel, _, _, _, stay_accel, _ = solution_values(
            m, self._beta_of(self.q), beta_c, gp, -1, True
        )
        start = change
        if change and comp is not None and comp_accel is not None:
            t = t_cl
            ps = 0.5 * ego_accel * t * t + speed * t
            pc = comp[0] + comp[1] * t + 0.5 * comp_accel * t * t
            # Merge behind: C is still the follower in the target lane, so hold the lane and
            # slow until C is past (it then becomes car A), then change behind it.
            if ps < pc:
                start = False
        if start and not self._gaps_acceptable(snap):
            start = False
        if start and other == 0:
            # Not worth braking for: go on in the passing lane and return later.
            staying = min(stay_accel, 0.0)
            start = ego_accel >= staying - p.return_max_decel_mps2
        accel = ego_accel
        if change and not start:
            # Holding the lane (yielding, or gaps too small): the best way to stay, which
            # respects B; the change row's accelerations would aim at a slot behind C at T_cl
            # and brake far harder than letting a faster C pass needs.
            accel = stay_accel
        # A person negotiates with comfortable braking only (the grid reaches -6 m/s^2).
        accel = max(accel, -p.yield_decel_mps2)
        if start:
            st.changing = True
            st.target_lane = other
        else:
            st.changing = False
            st.target_lane = lane
        st.origin_lane = lane

        if not start and other == 0:
            # Waiting to return to the inner lane: the ego is passing, it does not slow down in
            # the passing lane for a car there; it goes on and returns when the gap is there.
            st.prediction = None
            return None
        if comp_n is None:
            st.prediction = None
            return None
        # Predict C's answer only to a lane change actually under way: that is what C reacts
        # to (and what eq. 3.29 then compares with C's observed acceleration).
        st.prediction = None
        if start:
            a_pred = competitor_answer(m, accel, True, q_hat, gp, comp_n.accel_mps2)
            st.prediction = _Prediction(comp_n.vehicle_id, m, accel, True, a_pred)
        return accel

    def _free_matrices(self) -> int:
        """Which of ``_matrices`` the stored prediction does not hold (to be filled now)."""
        st = self.state
        held = st.prediction.matrices if st is not None and st.prediction is not None else None
        return 1 if self._matrices[0] is not None and self._matrices[0] is held else 0

    def _beta_of(self, q: float) -> float:
        """``beta_of_q(q, game.aggressiveness)``, kept per q (the same value every time)."""
        beta = self._beta.get(q)
        if beta is None:
            if len(self._beta) >= 64:
                self._beta.clear()
            beta = self._beta[q] = beta_of_q(q, self.params.game.aggressiveness)
        return beta

    def _gaps_acceptable(self, snap: WorldSnapshot) -> bool:
        """Hard check of the current gaps in the target lane (the game looks only at T_cl)."""
        p = self.params
        v = max(snap.pose.speed_mps, 0.0)
        a, c = snap.adjacent_leader, snap.adjacent_follower
        if a is not None and a.gap_m < p.accept_gap_m + p.accept_gap_s * v:
            return False
        if c is not None and c.gap_m < p.accept_gap_m + p.accept_gap_s * c.speed_mps:
            return False
        return True

    def _update_estimate(self, comp: Neighbour | None) -> None:
        st, p = self.state, self.params
        assert st is not None
        if comp is None or comp.vehicle_id != st.competitor_id:
            # A new competitor (or none) starts at the population mean.
            st.competitor_id = None if comp is None else comp.vehicle_id
            st.competitor_estimate = AggressivenessEstimate.initial(p.game.aggressiveness)
            return
        pred = st.prediction
        if pred is None or pred.competitor_id != comp.vehicle_id:
            return
        observed = comp.accel_mps2
        diff = observed - pred.competitor_accel_mps2
        terms_obs = competitor_payoff_terms(
            pred.matrices, pred.ego_accel_mps2, pred.ego_changing, observed, p.game
        )
        terms_pred = competitor_payoff_terms(
            pred.matrices,
            pred.ego_accel_mps2,
            pred.ego_changing,
            pred.competitor_accel_mps2,
            p.game,
        )
        st.competitor_estimate = update_estimate(
            st.competitor_estimate, terms_obs, terms_pred, diff, p.game.aggressiveness
        )


@dataclass(frozen=True, slots=True)
class CompetitorPolicy:
    """The follower C of the game: how the car in the target lane answers the ego (item 6).

    Pure: given C's own state, the ego's state and action, C's aggressiveness and the car ahead
    of C, returns C's acceleration for this step by the same game (the follower of eq. 3.28).
    """

    aggressiveness_q: float
    params: GameParams = field(default_factory=GameParams)
    lane_change_duration_s: float = 4.0
    """T_s used for the horizon T_cl (3.11) [s]."""
    min_horizon_s: float = 0.5
    """Floor on T_cl [s]."""

    def accel(
        self,
        competitor: CarState,
        ego: CarState,
        ego_changing: bool,
        ego_lateral_to_go_m: float,
        lane_width_m: float,
        competitor_leader: CarState | None,
        ego_leader: CarState | None = None,
    ) -> float:
        """C's acceleration this step [m/s^2].

        ``ego_lateral_to_go_m`` is the lateral distance the ego still has to cover to the
        centre of C's lane (LW before it starts). ``competitor_leader`` is car A.
        """
        return self.answer(
            competitor.values(), ego.values(), ego_changing, ego_lateral_to_go_m, lane_width_m,
            competitor_leader.values() if competitor_leader is not None else None,
            ego_leader.values() if ego_leader is not None else None,
        )  # fmt: skip

    def answer(
        self,
        competitor: Car,
        ego: Car,
        ego_changing: bool,
        ego_lateral_to_go_m: float,
        lane_width_m: float,
        competitor_leader: Car | None,
        ego_leader: Car | None = None,
    ) -> float:
        """``accel`` with the cars as ``game.Car`` values (what a ``CarState`` holds), so that
        the SUMO competitor builds no ``CarState`` per tick; the same answer bit for bit."""
        t_cl = max(
            lane_change_time_left_s(ego_lateral_to_go_m, lane_width_m, self.lane_change_duration_s),
            self.min_horizon_s,
        )
        return competitor_answer_of_cars(
            float(t_cl), ego, competitor, competitor_leader, ego_leader, ego[2], ego_changing,
            self.aggressiveness_q, self.params, competitor[2],
        )  # fmt: skip


_new_tuple = tuple.__new__


def _moved_on(
    old: Neighbour | None, seen_s: float, snap: WorldSnapshot, memory_s: float
) -> Neighbour | None:
    """A car last seen at ``seen_s``, moved on at the speeds then seen, while it is remembered
    (up to ``memory_s``); None when there is none or it is forgotten."""
    age = snap.time_s - seen_s
    if old is None or not 0.0 < age <= memory_s:
        return None
    gap = old.gap_m + (old.speed_mps - snap.pose.speed_mps) * age
    return Neighbour(
        old.vehicle_id, gap, old.speed_mps, old.accel_mps2, old.lane_index, old.length_m
    )


def _with_leaders(
    s: WorldSnapshot, leader: Neighbour | None, adjacent_leader: Neighbour | None
) -> WorldSnapshot:
    """``dataclasses.replace(s, leader=..., adjacent_leader=...)``, by the constructor in
    ``WorldSnapshot``'s field order (a third of the cost; tested equal to ``replace``). A
    snapshot that is a named tuple with the same fields (the rational copy's ``CopySnapshot``)
    gives one of its own type."""
    values = (
        s.time_s, s.ego_id, s.pose, s.accel_mps2, s.lane_index, s.grade, s.curvature_1pm,
        s.speed_limit_mps, s.lane_width_m, leader, s.follower, s.adjacent_lane_index,
        adjacent_leader, s.adjacent_follower, s.sumo_speed_mps, s.sumo_lane_index,
    )  # fmt: skip
    if isinstance(s, tuple):
        return _new_tuple(type(s), values)
    return WorldSnapshot(*values)


def _passing_lane_better(
    passing: Neighbour | None,
    inner: Neighbour,
    speed_mps: float,
    p: LateralParams,
    margin_scale: float,
) -> bool:
    """Whether the passing lane offers more than the inner one: no leader there, a faster one
    (by ``margin_scale`` times the margin), or a free road (its leader farther than
    ``margin_scale`` times ``return_headway_s``). The return asks with smaller margins, so a
    driver just back does not want out at once. More room behind an equally slow car is no
    reason to pass."""
    if passing is None:
        return True
    if passing.speed_mps >= inner.speed_mps + margin_scale * p.adjacent_advantage_mps:
        return True
    return passing.gap_m / speed_mps > margin_scale * p.return_headway_s
