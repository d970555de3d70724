"""The episode runner: the fixed 50 Hz loop that wires every component, in one place.

One step, in the order of DESIGN.md (every component decides on the same snapshot before
anything integrates):

    1. world snapshot      SumoWorld.snapshot(ego)          ego, neighbours, grade
    2. driver              Driver.step(snapshot, plant)      -> DriverCommand
    3. faults              Faults.step(...)                  -> PlantInput + ground truth
    4. mitigation          Mitigation.step(...)              -> PlantInput (brake assist)
    5. plant               Plant.step(input, dt)             -> PlantOutput
    6. pose back to SUMO   advance_pose + set_ego_pose, SumoWorld.step()
    7. sensors, detectors  (their issues plug in here)
    8. logger              one trace row; vehicle boxes for Rerun when recording

An episode is a function of (config, seed): ``run_episode`` starts and closes its own SUMO.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
import pandas as pd

from ua_sumo.components import Driver, Plant
from ua_sumo.faults.base import Fault, NoFault
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.road import Road, load_road, net_path
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import DriverCommand, EgoPose, PlantInput, PlantOutput, WorldSnapshot
from ua_sumo.sim.competitor import CompetitorController
from ua_sumo.sim.pose import advance_pose
from ua_sumo.sim.sumo_world import Collision, EgoBody, SumoParams, SumoWorld
from ua_sumo.sim.traffic import TrafficParams
from ua_sumo.trace import COLUMNS, VEHICLE_COLUMNS, TraceBuffer
from ua_sumo.vehicle import make_plant

EGO_ID = "ego"


@dataclass(frozen=True, slots=True)
class EpisodeParams:
    """One episode: the road, its length, which plant and driver, where the ego starts."""

    road: str = "oval_climb"
    """Road design (``ua_sumo.road.ROAD_NAMES``; a circuit for long episodes)."""
    duration_s: float = 30.0
    """Simulated time [s]."""
    plant: Literal["point_mass", "vehicle"] = "vehicle"
    """Ego plant: the higher-fidelity vehicle (issue 3) or the point-mass stand-in."""
    driver: Literal["simple", "human"] = "human"
    """Ego driver: the dissertation's human driver model (issue 4) or the IDM stand-in."""
    ego_start_s_m: float = 100.0
    """Where the ego's centre starts along the road [m]."""
    ego_start_speed_mps: float = 25.0
    ego_start_lane: int = 0
    """0 inner lane, 1 passing lane."""
    driver_population_seed: int = 0
    """Seed of the driver population that ``driver_index`` picks from."""
    driver_index: int = -1
    """Which human drives: -1 draws a new one from the episode's driver seed; k >= 0 takes
    driver k of the population of ``driver_population_seed`` (trials that share a driver)."""
    stop_on_collision: bool = True
    """End the episode at the first contact of the ego (the trace keeps the contact step)."""
    vehicle_log_hz: float = 10.0
    """Rate at which all vehicle boxes are kept for a Rerun recording [Hz]."""
    gas_ramps: bool = False
    """Ramp the gas pedal up at random times over the driver (the ramp input of the third test
    of section 2.5.2, ``ua_sumo.drivers.gas_ramps``)."""
    keep_oversampled: bool = False
    """Also return the oversampled noisy sensor channels (for the smoothing unit, 2.4.1)."""
    competitor_answers: bool = True
    """With the human driver, the SUMO follower in its target lane answers a lane change by
    the game (section 3.3.2; ``ua_sumo.sim.competitor``); False leaves it to SUMO."""

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError(f"episode.duration_s must be > 0, got {self.duration_s}")
        if self.ego_start_lane not in (0, 1):
            raise ValueError(f"episode.ego_start_lane must be 0 or 1, got {self.ego_start_lane}")
        if self.ego_start_speed_mps < 0:
            raise ValueError("episode.ego_start_speed_mps must be >= 0")


@dataclass(frozen=True, slots=True)
class EpisodeSeeds:
    """The seeds of one episode, one per subsystem, spawned from the experiment seed."""

    sumo: int
    traffic: int
    driver: int
    faults: int
    sensors: int

    @staticmethod
    def spawn(seed_sequence: np.random.SeedSequence) -> EpisodeSeeds:
        children = seed_sequence.spawn(5)
        ints = [int(c.generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF) for c in children]
        return EpisodeSeeds(*ints)


@dataclass(slots=True)
class EpisodeTrace:
    """What an episode produced."""

    trace: pd.DataFrame
    vehicles: pd.DataFrame | None
    """Long-form vehicle boxes for Rerun (only when recording)."""
    collisions: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    oversampled: pd.DataFrame | None = None
    """Per step, the oversampled channels as columns ``<channel>_os<k>`` (oldest k first)."""


def _gap(n) -> float:
    return math.nan if n is None else n.gap_m


def _speed(n) -> float:
    return math.nan if n is None else n.speed_mps


class Responder(Protocol):
    """Acts on SUMO vehicles in answer to the ego, after the driver has decided (for example
    the lane-change competitor of section 3.3.2, which plays the same game as the ego)."""

    def step(self, world: SumoWorld, snapshot: WorldSnapshot, driver: Driver) -> None: ...


class Episode:
    """The components of one ego's loop (a fleet study runs several against one world)."""

    def __init__(
        self,
        world: SumoWorld,
        plant: Plant,
        driver: Driver,
        fault: Fault | None = None,
        sensors: SensorSuite | None = None,
        responders: Sequence[Responder] = (),
        ego_id: str = EGO_ID,
    ) -> None:
        self.world = world
        self.plant = plant
        self.driver = driver
        self.fault = fault or NoFault()
        self.sensors = sensors
        self.responders = tuple(responders)
        self.ego_id = ego_id

    def run(self, params: EpisodeParams, record_vehicles: bool = False) -> EpisodeTrace:
        world, road, dt = self.world, self.world.road, self.world.params.step_s
        n_steps = round(params.duration_s / dt)
        pose = EgoPose(
            s_m=params.ego_start_s_m,
            lateral_m=road.lane_lateral_m(params.ego_start_lane),
            heading_rad=0.0,
            speed_mps=params.ego_start_speed_mps,
        )
        out = self.plant.reset(pose.speed_mps, road.at(pose.s_m).grade)
        world.add_ego(self.ego_id, pose)
        world.step()  # SUMO inserts the ego
        self.driver.reset(world.snapshot(self.ego_id), out)
        buf = TraceBuffer(n_steps)
        boxes: list[tuple] = []
        box_every = max(1, round(1.0 / (params.vehicle_log_hz * dt)))
        contacts: list[str] = []
        keep_os = params.keep_oversampled and self.sensors is not None
        os_rows: list[np.ndarray] = []
        row_sources = [
            c.trace_row for c in (self.driver, *self.responders) if hasattr(c, "trace_row")
        ]
        t0 = time.perf_counter()
        for k in range(n_steps):
            snap = world.snapshot(self.ego_id)
            cmd = self.driver.step(snap, out)
            for responder in self.responders:
                responder.step(world, snap, self.driver)
            inp, label = self.fault.step(snap.time_s, cmd, out, snap.grade)
            out = self.plant.step(inp, dt)
            pose = advance_pose(
                pose, out.vx_mps, out.vy_mps, out.yaw_rate_radps, snap.curvature_1pm, dt
            )
            world.set_ego_pose(self.ego_id, pose, out.long_accel_mps2)
            world.step()
            hits = world.collisions(self.ego_id)
            # The pedal sensors read the driver's pedals (GP_d), not what the ECU received.
            if self.sensors is not None:
                reading = self.sensors.step(world.time_s, out, cmd)
                measured = reading.as_row()
                if keep_os:
                    os_rows.append(reading.oversampled.ravel())
            else:
                measured = _NO_SENSORS
            x, y, z, road_heading, _, _ = road.frame_at(pose.s_m, pose.lateral_m)
            row = _step_row(k, world.time_s, pose, (x, y, z), road, snap, cmd, inp, out, hits)
            row.update(label.as_row())
            row.update(measured)
            for source in row_sources:
                row.update(source())
            buf.append(row)
            if record_vehicles and k % box_every == 0:
                t = world.time_s
                for vid, (bx, by, bz, bh, bl, bw) in world.vehicle_boxes().items():
                    if vid == self.ego_id:
                        continue
                    boxes.append((t, vid, bx, by, bz, bh, bl, bw, False))
            if record_vehicles:
                body = world.egos[self.ego_id].body
                heading = road_heading + pose.heading_rad
                boxes.append(
                    (world.time_s, self.ego_id, x, y, z, heading, body.length_m, body.width_m, True)
                )
            if hits:
                contacts.extend(f"{world.time_s:.2f}:{h.other_id}:{h.source}" for h in hits)
                if params.stop_on_collision:
                    break
        wall = time.perf_counter() - t0
        vehicles = None
        if record_vehicles:
            vehicles = pd.DataFrame(boxes, columns=[c for c in VEHICLE_COLUMNS if c != "height_m"])
            vehicles["height_m"] = np.where(vehicles["length_m"] > 8.0, 3.5, 1.5)  # truck / car
            vehicles = vehicles[list(VEHICLE_COLUMNS)]
        oversampled = None
        if keep_os:
            sp = self.sensors.params
            names = [
                f"{c}_os{k}" for c in sp.oversampled_channels for k in range(sp.oversample_factor)
            ]
            oversampled = pd.DataFrame(np.array(os_rows), columns=names)
        trace = buf.to_frame()
        if oversampled is not None:
            oversampled.insert(0, "time_s", trace["time_s"].to_numpy())
        return EpisodeTrace(trace, vehicles, contacts, wall, oversampled)


def _step_row(
    k: int,
    time_s: float,
    pose: EgoPose,
    xyz: tuple[float, float, float],
    road: Road,
    snap: WorldSnapshot,
    cmd: DriverCommand,
    inp: PlantInput,
    out: PlantOutput,
    hits: list[Collision],
) -> dict[str, object]:
    """The trace columns of one step that the runner itself knows (schema: ``ua_sumo.trace``)."""
    return {
        "time_s": time_s,
        "step": k,
        "s_m": pose.s_m,
        "lateral_m": pose.lateral_m,
        "heading_rad": pose.heading_rad,
        "x_m": xyz[0],
        "y_m": xyz[1],
        "z_m": xyz[2],
        "lane": road.lane_of(pose.lateral_m),
        "grade": snap.grade,
        "curvature_1pm": snap.curvature_1pm,
        "speed_mps": out.speed_mps,
        "vx_mps": out.vx_mps,
        "vy_mps": out.vy_mps,
        "vz_mps": out.vz_mps,
        "accel_mps2": out.long_accel_mps2,
        "yaw_rate_radps": out.yaw_rate_radps,
        "accel_pedal_cmd": cmd.accel_pedal,
        "brake_pedal_cmd": cmd.brake_pedal,
        "steering_wheel_rad": cmd.steering_wheel_rad,
        "accel_pedal": inp.accel_pedal,
        "brake_pedal": inp.brake_pedal,
        "throttle": out.throttle,
        "engine_rpm": out.engine_rpm,
        "gear": out.gear,
        "engine_torque_nm": out.engine_torque_nm,
        "brake_torque_nm": out.brake_torque_nm,
        "leader_id": "" if snap.leader is None else snap.leader.vehicle_id,
        "leader_gap_m": _gap(snap.leader),
        "leader_speed_mps": _speed(snap.leader),
        "follower_gap_m": _gap(snap.follower),
        "follower_speed_mps": _speed(snap.follower),
        "adjacent_leader_gap_m": _gap(snap.adjacent_leader),
        "adjacent_follower_gap_m": _gap(snap.adjacent_follower),
        "sumo_speed_mps": snap.sumo_speed_mps,
        "sumo_lane": snap.sumo_lane_index,
        "collision": bool(hits),
        "collision_with": ";".join(sorted({h.other_id for h in hits})),
    }


_NO_SENSORS = {c.name: np.nan for c in COLUMNS if c.name.startswith("meas_") and c.dtype == "f8"}


def make_driver(
    name: str,
    rng: np.random.Generator,
    population_seed: int = 0,
    index: int = -1,
    plant: str = "vehicle",
) -> Driver:
    """The ego's driver. A human is drawn from ``rng`` (``index`` < 0) or is driver ``index``
    of the population of ``population_seed``; it learns the brakes of the plant it drives."""
    if name == "simple":
        from ua_sumo.drivers.simple_follower import SimpleFollower

        return SimpleFollower()
    if name == "human":
        from dataclasses import replace

        from ua_sumo.drivers.human import build_human_driver
        from ua_sumo.drivers.population import draw_human, draw_humans

        params = draw_human(rng) if index < 0 else draw_humans(population_seed, index + 1)[index]
        if plant == "point_mass":
            # The stand-in brakes linearly, 0.9 g at full pedal.
            params = replace(params, pedals=replace(params.pedals, brake_decel_per_pedal_mps2=8.8))
        return build_human_driver(rng, params)
    raise ValueError(f"unknown driver {name!r}; known: simple, human")


def run_episode(
    params: EpisodeParams,
    traffic: TrafficParams,
    sumo: SumoParams,
    seeds: EpisodeSeeds,
    *,
    faults: FaultConfig | None = None,
    sensors: SensorParams | None = None,
    record_vehicles: bool = False,
    road: Road | None = None,
) -> EpisodeTrace:
    """Run one episode in its own SUMO; identical arguments give identical traces."""
    road = road or load_road(params.road)
    fault = build_fault(faults or FaultConfig(), horizon_s=params.duration_s)
    fault.reset(np.random.default_rng(seeds.faults))
    suite = SensorSuite(sensors)
    suite.reset(np.random.default_rng(seeds.sensors))
    world = SumoWorld(
        road,
        net_path(params.road),
        traffic,
        seeds.sumo,
        np.random.default_rng(seeds.traffic),
        sumo,
    )
    with world:
        world.start(ego_s_m=params.ego_start_s_m, duration_s=params.duration_s)
        driver = make_driver(
            params.driver,
            np.random.default_rng(seeds.driver),
            params.driver_population_seed,
            params.driver_index,
            params.plant,
        )
        if params.gas_ramps:
            from ua_sumo.drivers.gas_ramps import GasRampDriver, GasRampParams

            # Its own stream, so the wrapped driver draws exactly as it would without ramps.
            driver = GasRampDriver(
                driver, GasRampParams(), np.random.default_rng([seeds.driver, 7])
            )
        responders = []
        if params.driver == "human" and params.competitor_answers:
            # The competitors are traffic: their aggressiveness comes from the traffic seed.
            responders.append(CompetitorController(np.random.default_rng([seeds.traffic, 1])))
        episode = Episode(world, make_plant(params.plant), driver, fault, suite, responders)
        return episode.run(params, record_vehicles=record_vehicles)


__all__ = [
    "EGO_ID",
    "Episode",
    "EpisodeParams",
    "EpisodeSeeds",
    "EpisodeTrace",
    "EgoBody",
    "run_episode",
]
