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
from ua_sumo.drivers.steering import SteeringParams
from ua_sumo.signals import (
    DriverCommand,
    EgoPose,
    Neighbour,
    PlantInput,
    PlantOutput,
    WorldSnapshot,
)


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


def _keeper(v: float, desired: float | None, gap: float | None, leader_v: float, tg: float):
    """Simple speed and gap keeper for cars that are not playing the game (``gap`` None: no
    leader)."""
    if desired is None:
        return 0.0
    a = 0.5 * (desired - v)
    if gap is not None:
        a = min(a, 0.2 * (gap - 2.0 - tg * v) + 0.6 * (leader_v - v))
    return float(np.clip(a, -6.0, 2.0))


def _keeper_accel(car: _Car, leader: _Car | None, time_gap_s: float) -> float:
    if leader is None:
        return _keeper(car.v, car.desired, None, 0.0, time_gap_s)
    gap = leader.s - car.s - 0.5 * (leader.length + car.length)
    return _keeper(car.v, car.desired, gap, leader.v, time_gap_s)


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


ACCEL_LIMITS_MPS2 = (-6.0, 4.0)
"""Braking and acceleration limits of the encounter cars [m/s^2]."""


class KinematicCar:
    """The encounters' ego plant (a ``Plant``): a point mass whose accelerator and brake
    pedals command an acceleration directly, ``a = 4 * accel_pedal - 6 * brake_pedal``
    (fractions of the limits), steered as the driver's own kinematic bicycle
    (``kinematic_bicycle_step``'s yaw rate, no side slip)."""

    def __init__(self, steering: SteeringParams) -> None:
        self.steering = steering
        self.v = 0.0

    def _out(self, a: float, sw: float, r: float) -> PlantOutput:
        v = self.v
        return PlantOutput(0.0, 0.0, 0.0, sw, 800.0, v, r, a, v, 0.0, 0.0, 3, 0.0)

    def reset(self, speed_mps: float, grade: float) -> PlantOutput:
        self.v = speed_mps
        return self._out(0.0, 0.0, 0.0)

    def step(self, inp: PlantInput, dt_s: float) -> PlantOutput:
        lo, hi = ACCEL_LIMITS_MPS2
        a = hi * inp.accel_pedal + lo * inp.brake_pedal
        self.v = max(self.v + a * dt_s, 0.0)
        p = self.steering
        delta = inp.steering_wheel_rad / p.steering_ratio
        r = self.v * math.tan(delta) / (p.wheelbase_m + p.understeer_gradient_radpmps2 * self.v**2)
        return self._out(a, inp.steering_wheel_rad, r)


def pedals_for(accel_mps2: float) -> tuple[float, float]:
    """The ``KinematicCar`` pedals that command ``accel_mps2`` (clipped to the limits)."""
    lo, hi = ACCEL_LIMITS_MPS2
    a = min(max(accel_mps2, lo), hi)
    return (a / hi, 0.0) if a >= 0.0 else (0.0, a / lo)


class EncounterEgo:
    """The ego S of an encounter as a loop ``Driver``: the lateral driver decides and steers;
    its acceleration is the game's request while it negotiates, else the simple keeper's."""

    def __init__(self, setup: EncounterSetup, lateral: LateralDriver) -> None:
        self.setup = setup
        self.lateral = lateral
        self.desired = setup.ego.desired_speed_mps or setup.ego.speed_mps
        self.last_decision = None

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        self.lateral.reset(snapshot)

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        dec = self.lateral.step(snapshot, plant, self.desired)
        self.last_decision = dec
        if dec.accel_request_mps2 is not None:
            a = dec.accel_request_mps2
        else:
            tg, v, d = (
                self.setup.time_gap_s,
                snapshot.pose.speed_mps,
                self.setup.ego.desired_speed_mps,
            )
            a = _keeper_accel_gap(v, d, snapshot.leader, tg)
            if dec.changing and dec.target_lane == snapshot.adjacent_lane_index:
                a = min(a, _keeper_accel_gap(v, d, snapshot.adjacent_leader, tg))
        accel, brake = pedals_for(a)
        return DriverCommand(accel, brake, dec.steering_wheel_rad)


def _keeper_accel_gap(v: float, desired: float | None, leader: Neighbour | None, tg: float):
    """``_keeper`` from a snapshot's view of the leader."""
    if leader is None:
        return _keeper(v, desired, None, 0.0, tg)
    return _keeper(v, desired, leader.gap_m, leader.speed_mps, tg)


class EncounterWorld:
    """The scripted two-lane road of an encounter (a ``World``): the ego from the loop, the
    competitor C, the car A ahead of it and B ahead of the ego, integrated each tick (C at the
    acceleration its responder commanded, else its keeper's; A and B by their keepers)."""

    def __init__(self, setup: EncounterSetup) -> None:
        from ua_sumo.sim.scripted import straight_road

        self.setup = setup
        self.step_s = STEP_S
        self.road = straight_road(3000.0)
        self.offset_m = 500.0  # encounter s = 0 lies here on the road
        lw = setup.lane_width_m
        self.cars = {
            name: _Car(
                c.s_m, lane_centre_m(c.lane, lw), c.speed_mps, 0.0, c.length_m,
                c.desired_speed_mps,
            )
            for name, c in (
                ("C", setup.competitor), ("A", setup.target_leader), ("B", setup.origin_leader)
            )
        }  # fmt: skip
        self.commanded: dict[str, float] = {}
        self.heading = 0.0
        self.time_s = 0.0
        self.min_distance_m = math.inf
        self._ego: _Car | None = None
        self._ego_id = ""

    def add_ego(self, ego_id: str, pose: EgoPose, body) -> None:
        if self._ego is not None:
            raise ValueError("an encounter has one ego")
        self._ego_id = ego_id
        e = self.setup.ego
        self._ego = _Car(pose.s_m - self.offset_m, pose.lateral_m, pose.speed_mps, 0.0,
                         e.length_m, e.desired_speed_mps)  # fmt: skip
        self.heading = pose.heading_rad

    def begin(self) -> None:
        pass

    def ego_car(self) -> _Car:
        return self._ego

    def snapshots(self) -> dict[str, WorldSnapshot]:
        snap = _snapshot(self.time_s, self._ego, self.heading, self.cars, self.setup.lane_width_m)
        pose = replace(snap.pose, s_m=snap.pose.s_m + self.offset_m)
        return {self._ego_id: replace(snap, ego_id=self._ego_id, pose=pose)}

    def set_poses(self, poses) -> None:
        pose, accel = poses[self._ego_id]
        e = self._ego
        e.s, e.lat, e.v, e.a = pose.s_m - self.offset_m, pose.lateral_m, pose.speed_mps, accel
        self.heading = pose.heading_rad

    def step(self) -> None:
        ego = self._ego
        comp = self.cars["C"]
        if "C" in self.commanded:
            comp.a = self.commanded.pop("C")
        else:
            lead = _nearest(comp, {"ego": ego, **self.cars}, _lane_of(comp.lat), True)
            comp.a = _keeper_accel(comp, lead[1] if lead and lead[1] is not comp else None,
                                   self.setup.time_gap_s)  # fmt: skip
        for c in self.cars.values():
            v_new = max(c.v + c.a * self.step_s, 0.0)
            c.s += 0.5 * (c.v + v_new) * self.step_s
            c.v = v_new
        self.time_s += self.step_s
        for c in self.cars.values():
            if abs(c.lat - ego.lat) < self.setup.car_width_m:
                d = abs(c.s - ego.s) - 0.5 * (c.length + ego.length)
                self.min_distance_m = min(self.min_distance_m, d)

    def collisions(self, ego_id: str) -> list:
        from ua_sumo.sim.world import Collision

        ego = self._ego
        return [
            Collision(self.time_s, ego_id, name, "scripted")
            for name, c in self.cars.items()
            if abs(c.lat - ego.lat) < self.setup.car_width_m
            and abs(c.s - ego.s) - 0.5 * (c.length + ego.length) <= 0.0
        ]

    def vehicle_boxes(self) -> dict:
        boxes = {}
        for name, c in self.cars.items():
            x, y, z, h, _, _ = self.road.frame_at(c.s + self.offset_m, c.lat)
            boxes[name] = (x, y, z, h, c.length, self.setup.car_width_m)
        return boxes


class ScriptedCompetitor:
    """C's driver (a loop ``Responder``): while the ego changes towards C's lane from ahead of
    it, C plays the game (``CompetitorPolicy``); otherwise the world's keeper drives it."""

    def __init__(self, setup: EncounterSetup, policy: CompetitorPolicy) -> None:
        self.setup = setup
        self.policy = policy

    def step(self, world: EncounterWorld, snapshot: WorldSnapshot, driver: EncounterEgo) -> None:
        dec = driver.last_decision
        ego, comp, lw = world.ego_car(), world.cars["C"], self.setup.lane_width_m
        comp_lane = _lane_of(comp.lat)
        if dec.changing and _lane_of(ego.lat) != comp_lane and comp.s < ego.s + 0.5 * ego.length:
            a_lead = world.cars["A"]
            world.commanded["C"] = self.policy.accel(
                CarState(comp.s, max(comp.v, 0.0), comp.a, comp.length),
                CarState(ego.s, max(ego.v, 0.0), ego.a, ego.length),
                dec.changing,
                abs(lane_centre_m(comp_lane, lw) - ego.lat),
                lw,
                CarState(a_lead.s, a_lead.v, a_lead.a, a_lead.length),
            )


class _EncounterRecorder:
    """Observer keeping the time series of ``EncounterResult``."""

    def __init__(self, n: int, world: EncounterWorld, driver: EncounterEgo) -> None:
        self.world, self.driver = world, driver
        self.rec = {k: np.empty(n) for k in ("t", "s", "lat", "v", "a", "cs", "cv", "ca", "q",
                                             "ch", "tl")}  # fmt: skip
        self.collided = False

    def start(self, world, stacks) -> None:
        pass

    def step(self, steps) -> None:
        (e,) = steps.values()
        k, comp, dec = e.step, self.world.cars["C"], self.driver.last_decision
        values = (e.snapshot.time_s, e.pose.s_m - self.world.offset_m, e.pose.lateral_m,
                  e.output.vx_mps, e.output.long_accel_mps2, comp.s, comp.v, comp.a,
                  self.driver.lateral.competitor_q_hat, float(dec.changing),
                  float(dec.target_lane))  # fmt: skip
        for key, val in zip(self.rec, values, strict=True):
            self.rec[key][k] = val
        self.collided |= bool(e.collisions)


def run_encounter(setup: EncounterSetup, seed: int = 0) -> EncounterResult:
    """Run one scripted encounter through the 50 Hz loop (``ua_sumo.sim.loop``)."""
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos

    params = replace(setup.lateral, ego_length_m=setup.ego.length_m)
    world = EncounterWorld(setup)
    driver = EncounterEgo(setup, LateralDriver(params, setup.ego_q, np.random.default_rng(seed)))
    policy = CompetitorPolicy(
        setup.competitor_q,
        params.game,
        params.steering.lane_change_duration_s,
        params.min_horizon_s,
    )
    lw = setup.lane_width_m
    start = EgoPose(
        setup.ego.s_m + world.offset_m, lane_centre_m(setup.ego.lane, lw), 0.0, setup.ego.speed_mps
    )
    stack = EgoStack(
        "ego", KinematicCar(params.steering), driver, start,
        responders=(ScriptedCompetitor(setup, policy),),
    )  # fmt: skip
    n = int(round(setup.duration_s / STEP_S))
    recorder = _EncounterRecorder(n, world, driver)
    start_egos(world, [stack])
    run_loop(world, [stack], n, [recorder], stop_on_collision=False)
    r = recorder.rec
    return EncounterResult(
        r["t"], r["s"], r["lat"], r["v"], r["a"], r["cs"], r["cv"], r["ca"], r["q"],
        r["ch"].astype(bool), r["tl"].astype(int), recorder.collided, world.min_distance_m,
    )  # fmt: skip
