"""Scripted lane-change encounters on a two-lane road, without SUMO (Appendix C, Fig. C-2..C-4).

A small deterministic point-mass simulation: the ego S drives with :class:`LateralDriver`
(its lateral motion by the kinematic bicycle, its acceleration by the game's request while it
negotiates, else a simple speed/gap keeper); the competitor C in the passing lane answers with
:class:`CompetitorPolicy` while the ego signals or changes, else keeps its own speed and gap;
A (ahead of C) and B (ahead of the ego) drive at constant speed. The setups of the three cases
of Appendix C are :func:`appendix_c_setups`; the SUMO versions can reuse their numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ua_sumo.constants import STEP_S
from ua_sumo.drivers.game import CarState
from ua_sumo.drivers.lane_change import (
    CompetitorPolicy,
    LateralDriver,
    LateralParams,
    lane_centre_m,
)
from ua_sumo.drivers.steering import kinematic_bicycle_step
from ua_sumo.signals import EgoPose, Neighbour, PlantOutput, WorldSnapshot


@dataclass(frozen=True, slots=True)
class EncounterCar:
    """Initial state of one car of an encounter."""

    s_m: float
    """Position of the centre along the road [m]."""
    lane: int
    speed_mps: float
    desired_speed_mps: float | None = None
    """Speed the car keeps when free (None: constant speed, it never accelerates) [m/s]."""
    length_m: float = 4.5


@dataclass(frozen=True, slots=True)
class EncounterSetup:
    """One scripted encounter: the four cars of Fig. 3.7 and the two drivers' aggressiveness."""

    ego_q: float
    competitor_q: float
    ego: EncounterCar = EncounterCar(0.0, 0, 25.0, 30.0)
    competitor: EncounterCar = EncounterCar(-22.0, 1, 27.0, 30.0)
    target_leader: EncounterCar = EncounterCar(200.0, 1, 28.0)
    origin_leader: EncounterCar = EncounterCar(50.0, 0, 20.0)
    duration_s: float = 25.0
    lane_width_m: float = 3.5
    car_width_m: float = 1.8
    time_gap_s: float = 1.5
    """Time gap the simple speed/gap keeper holds (ego when not negotiating, C when free) [s]."""
    lateral: LateralParams = field(default_factory=LateralParams)


@dataclass(frozen=True, slots=True)
class EncounterResult:
    """Time series and outcome of an encounter."""

    time_s: np.ndarray
    ego_s_m: np.ndarray
    ego_lateral_m: np.ndarray
    ego_speed_mps: np.ndarray
    ego_accel_mps2: np.ndarray
    competitor_s_m: np.ndarray
    competitor_speed_mps: np.ndarray
    competitor_accel_mps2: np.ndarray
    competitor_q_hat: np.ndarray
    changing: np.ndarray
    target_lane: np.ndarray
    collided: bool
    min_distance_m: float
    """Smallest bumper distance between the ego and any car it overlapped laterally [m]."""

    @property
    def ego_final_lane(self) -> int:
        return int(self.ego_lateral_m[-1] > 0.0)

    @property
    def ego_ahead_of_competitor(self) -> bool:
        """At the end, is the ego ahead of C?"""
        return bool(self.ego_s_m[-1] > self.competitor_s_m[-1])

    @property
    def ego_ahead_at_change(self) -> bool | None:
        """When the ego's centre first entered the passing lane, was it ahead of C?"""
        idx = np.flatnonzero(self.ego_lateral_m > 0.0)
        if not idx.size:
            return None
        return bool(self.ego_s_m[idx[0]] > self.competitor_s_m[idx[0]])

    @property
    def change_completed_time_s(self) -> float | None:
        """First time the ego's centre was in the passing lane (None: never)."""
        idx = np.flatnonzero(self.ego_lateral_m > 0.0)
        return float(self.time_s[idx[0]]) if idx.size else None


def appendix_c_setups() -> dict[str, EncounterSetup]:
    """The three cases of Appendix C: the ego (red) behind a slow car (blue), C (orange) close
    behind in the passing lane. Aggressiveness in population standard deviations."""
    return {
        "aggressive_vs_timid": EncounterSetup(ego_q=1.5, competitor_q=-1.5),
        "timid_vs_aggressive": EncounterSetup(ego_q=-1.5, competitor_q=1.5),
        "aggressive_vs_more_aggressive": EncounterSetup(ego_q=0.8, competitor_q=2.0),
    }


@dataclass(slots=True)
class _Car:
    s: float
    lat: float
    v: float
    a: float
    length: float
    desired: float | None


def _lane_of(lat: float) -> int:
    return 1 if lat > 0.0 else 0


def _keeper_accel(car: _Car, leader: _Car | None, time_gap_s: float) -> float:
    """Simple speed and gap keeper for cars that are not playing the game."""
    if car.desired is None:
        return 0.0
    a = 0.5 * (car.desired - car.v)
    if leader is not None:
        gap = leader.s - car.s - 0.5 * (leader.length + car.length)
        a = min(a, 0.2 * (gap - 2.0 - time_gap_s * car.v) + 0.6 * (leader.v - car.v))
    return float(np.clip(a, -6.0, 2.0))


def _neighbour(name: str, car: _Car, ego: _Car, ahead: bool) -> Neighbour:
    d = car.s - ego.s if ahead else ego.s - car.s
    return Neighbour(
        name, d - 0.5 * (car.length + ego.length), car.v, car.a, _lane_of(car.lat), car.length
    )


def _nearest(ego: _Car, cars: dict[str, _Car], lane: int, ahead: bool):
    best = None
    for name, c in cars.items():
        if _lane_of(c.lat) != lane:
            continue
        d = c.s - ego.s
        if (d >= 0.0) == ahead and (best is None or abs(d) < abs(best[1].s - ego.s)):
            best = (name, c)
    return best


def _snapshot(t: float, ego: _Car, heading: float, cars: dict[str, _Car], lw: float):
    lane = _lane_of(ego.lat)
    adj = 1 - lane

    def nb(lane_: int, ahead: bool):
        hit = _nearest(ego, cars, lane_, ahead)
        return _neighbour(hit[0], hit[1], ego, ahead) if hit else None

    return WorldSnapshot(
        time_s=t,
        ego_id="ego",
        pose=EgoPose(ego.s, ego.lat, heading, ego.v),
        accel_mps2=ego.a,
        lane_index=lane,
        grade=0.0,
        curvature_1pm=0.0,
        speed_limit_mps=33.0,
        lane_width_m=lw,
        leader=nb(lane, True),
        follower=nb(lane, False),
        adjacent_lane_index=adj,
        adjacent_leader=nb(adj, True),
        adjacent_follower=nb(adj, False),
        sumo_speed_mps=ego.v,
        sumo_lane_index=lane,
    )


def _plant(v: float, a: float, sw: float) -> PlantOutput:
    return PlantOutput(0.0, 0.0, 0.0, sw, 800.0, v, 0.0, a, v, 0.0, 0.0, 3, 0.0)


def run_encounter(setup: EncounterSetup, seed: int = 0) -> EncounterResult:
    """Run one scripted encounter at 50 Hz and return its time series."""
    dt = STEP_S
    lw = setup.lane_width_m
    params = setup.lateral
    ego_d = setup.ego
    ego = _Car(
        ego_d.s_m,
        lane_centre_m(ego_d.lane, lw),
        ego_d.speed_mps,
        0.0,
        ego_d.length_m,
        ego_d.desired_speed_mps,
    )
    params = replace(params, ego_length_m=ego_d.length_m)
    cars = {
        name: _Car(
            c.s_m, lane_centre_m(c.lane, lw), c.speed_mps, 0.0, c.length_m, c.desired_speed_mps
        )
        for name, c in (
            ("C", setup.competitor),
            ("A", setup.target_leader),
            ("B", setup.origin_leader),
        )
    }
    comp = cars["C"]
    driver = LateralDriver(params, setup.ego_q, np.random.default_rng(seed))
    policy = CompetitorPolicy(
        setup.competitor_q,
        params.game,
        params.steering.lane_change_duration_s,
        params.min_horizon_s,
    )
    heading = 0.0
    sw = 0.0
    n = int(round(setup.duration_s / dt))
    rec = {k: np.empty(n) for k in ("t", "s", "lat", "v", "a", "cs", "cv", "ca", "q", "ch", "tl")}
    collided = False
    min_dist = math.inf
    desired = ego_d.desired_speed_mps or ego_d.speed_mps
    driver.reset(_snapshot(0.0, ego, heading, cars, lw))
    for k in range(n):
        t = k * dt
        snap = _snapshot(t, ego, heading, cars, lw)
        dec = driver.step(snap, _plant(ego.v, ego.a, sw), desired)
        sw = dec.steering_wheel_rad

        # Decide every car's acceleration on the same snapshot, then integrate (one phase each).
        if dec.accel_request_mps2 is not None:
            a_ego = dec.accel_request_mps2
        else:
            lead = _nearest(ego, cars, _lane_of(ego.lat), True)
            a_ego = _keeper_accel(ego, lead[1] if lead else None, setup.time_gap_s)
            if dec.changing:
                tl = _nearest(ego, cars, dec.target_lane, True)
                if tl:
                    a_ego = min(a_ego, _keeper_accel(ego, tl[1], setup.time_gap_s))
        a_ego = float(np.clip(a_ego, -6.0, 4.0))

        comp_lane = _lane_of(comp.lat)
        ego_in_comp_lane = _lane_of(ego.lat) == comp_lane
        c_lead_hit = _nearest(comp, {"ego": ego, **cars}, comp_lane, True)
        c_leader = c_lead_hit[1] if c_lead_hit and c_lead_hit[1] is not comp else None
        # C plays the game while the ego is changing towards its lane (the encounter).
        if dec.changing and not ego_in_comp_lane and comp.s < ego.s + 0.5 * ego.length:
            a_lead = cars["A"]
            to_go = abs(lane_centre_m(comp_lane, lw) - ego.lat)
            a_comp = policy.accel(
                CarState(comp.s, max(comp.v, 0.0), comp.a, comp.length),
                CarState(ego.s, max(ego.v, 0.0), ego.a, ego.length),
                dec.changing,
                to_go,
                lw,
                CarState(a_lead.s, a_lead.v, a_lead.a, a_lead.length),
            )
        else:
            a_comp = _keeper_accel(comp, c_leader, setup.time_gap_s)
        comp.a = a_comp
        ego.a = a_ego

        for c in (ego, *cars.values()):
            v_new = max(c.v + c.a * dt, 0.0)
            c.s += 0.5 * (c.v + v_new) * dt
            c.v = v_new
        ego.lat, heading = kinematic_bicycle_step(ego.lat, heading, ego.v, sw, params.steering, dt)

        for c in cars.values():
            if abs(c.lat - ego.lat) < setup.car_width_m:
                d = abs(c.s - ego.s) - 0.5 * (c.length + ego.length)
                min_dist = min(min_dist, d)
                collided |= d <= 0.0
        for key, val in (
            ("t", t),
            ("s", ego.s),
            ("lat", ego.lat),
            ("v", ego.v),
            ("a", ego.a),
            ("cs", comp.s),
            ("cv", comp.v),
            ("ca", comp.a),
            ("q", driver.competitor_q_hat),
            ("ch", float(dec.changing)),
            ("tl", float(dec.target_lane)),
        ):
            rec[key][k] = val
    return EncounterResult(
        rec["t"],
        rec["s"],
        rec["lat"],
        rec["v"],
        rec["a"],
        rec["cs"],
        rec["cv"],
        rec["ca"],
        rec["q"],
        rec["ch"].astype(bool),
        rec["tl"].astype(int),
        collided,
        min_dist,
    )
