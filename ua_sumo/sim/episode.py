"""SUMO episodes: the components of every ego built from a config, run through the one loop.

``run_episode`` starts its own SUMO world, builds one ``EgoStack`` per ego (plant, driver,
faults, mitigation, sensors, detectors, the lane-change competitor as responder), runs
``ua_sumo.sim.loop.run_loop`` with the trace, oversample and vehicle-box observers, and closes
SUMO. An episode is a function of (config, seed): identical arguments give identical traces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import pandas as pd

from ua_sumo.components import Detector, Driver, Mitigation, Plant
from ua_sumo.faults.base import Fault
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.road import Road, load_road, net_path
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import EgoPose
from ua_sumo.sim.competitor import CompetitorController
from ua_sumo.sim.loop import EgoStack, NullMitigation, Responder, TraceSource, run_loop, start_egos
from ua_sumo.sim.observers import OversampleRecorder, TraceRecorder, VehicleBoxRecorder
from ua_sumo.sim.sumo_world import SumoParams, SumoWorld
from ua_sumo.sim.traffic import TrafficParams
from ua_sumo.sim.world import EgoBody, World
from ua_sumo.trace import COMPETITOR_COLUMNS, DRIVER_COLUMNS
from ua_sumo.vehicle import make_plant

if TYPE_CHECKING:
    from ua_sumo.detect.config import DetectorConfig
    from ua_sumo.mitigate.config import MitigationConfig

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
    egos: int = 1
    """Instrumented egos in the world. Ego 0 (``ego``) starts at ``ego_start_s_m``; ego j
    (``ego<j>``) starts ``j * ego_spacing_m`` ahead of it in the same lane, with its own
    driver, faults, sensors and seeds; all see each other through SUMO."""
    ego_spacing_m: float = 60.0
    """Distance between the start positions of neighbouring egos, centre to centre [m]."""

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError(f"episode.duration_s must be > 0, got {self.duration_s}")
        if self.ego_start_lane not in (0, 1):
            raise ValueError(f"episode.ego_start_lane must be 0 or 1, got {self.ego_start_lane}")
        if not (math.isfinite(self.ego_start_speed_mps) and self.ego_start_speed_mps >= 0):
            raise ValueError("episode.ego_start_speed_mps must be >= 0")
        if not math.isfinite(self.ego_start_s_m):
            raise ValueError("episode.ego_start_s_m must be finite")
        if not math.isfinite(self.duration_s):
            raise ValueError(f"episode.duration_s must be finite, got {self.duration_s}")
        if self.egos < 1:
            raise ValueError(f"episode.egos must be >= 1, got {self.egos}")
        if not (math.isfinite(self.ego_spacing_m) and self.ego_spacing_m >= 10.0):
            raise ValueError(f"episode.ego_spacing_m must be >= 10 m, got {self.ego_spacing_m}")
        if not (math.isfinite(self.vehicle_log_hz) and self.vehicle_log_hz > 0):
            raise ValueError("episode.vehicle_log_hz must be > 0")
        from ua_sumo.road import ROAD_NAMES

        if self.road not in ROAD_NAMES:
            raise ValueError(
                f"unknown road {self.road!r} in episode.road; known: {', '.join(ROAD_NAMES)}"
            )

    def ego_id(self, j: int) -> str:
        """Id of ego ``j`` (``ego``, ``ego1``, ``ego2``, ...)."""
        return EGO_ID if j == 0 else f"{EGO_ID}{j}"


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

    @staticmethod
    def of_episode(experiment_seed: int, index: int) -> EpisodeSeeds:
        """Episode ``index``'s seeds in O(1): the ``index``-th child of the experiment's
        ``SeedSequence`` (equal to ``SeedSequence(seed).spawn(n)[index]`` for any n > index)."""
        if experiment_seed < 0 or index < 0:
            raise ValueError("seeds and episode indices must be >= 0")
        child = np.random.SeedSequence(experiment_seed, spawn_key=(index,))
        return EpisodeSeeds.spawn(child)

    def for_ego(self, j: int) -> EpisodeSeeds:
        """Ego ``j``'s own seeds (ego 0 keeps the episode's; the world's stay shared)."""
        if j == 0:
            return self
        return EpisodeSeeds(
            sumo=self.sumo,
            traffic=self.traffic,
            driver=_mix(self.driver, j),
            faults=_mix(self.faults, j),
            sensors=_mix(self.sensors, j),
        )


def _mix(seed: int, j: int) -> int:
    return int(np.random.SeedSequence([seed, j]).generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF)


@dataclass(slots=True)
class EpisodeTrace:
    """What an episode produced."""

    trace: pd.DataFrame
    """Ego 0's trace."""
    vehicles: pd.DataFrame | None
    """Long-form vehicle boxes for Rerun (only when recording)."""
    collisions: list[str] = field(default_factory=list)
    """Ego 0's contacts as ``time:other:source``."""
    wall_s: float = 0.0
    oversampled: pd.DataFrame | None = None
    """Per step, ego 0's oversampled channels as columns ``<channel>_os<k>`` (oldest first)."""
    other_egos: dict[str, pd.DataFrame] = field(default_factory=dict)
    """Traces of egos 1, 2, ... by id."""
    phase_s: dict[str, float] = field(default_factory=dict)
    """With profiling: wall time per loop phase [s]."""


def contact_strings(hits) -> list[str]:
    """Contacts as ``time:other:source`` (the form of ``EpisodeTrace.collisions``)."""
    return [f"{h.time_s:.2f}:{h.other_id}:{h.source}" for h in hits]


def run_stacks(
    world: World,
    stacks: Sequence[EgoStack],
    params: EpisodeParams,
    record_vehicles: bool = False,
    profile: bool = False,
) -> EpisodeTrace:
    """Place the egos of ``stacks`` in ``world`` and run ``params.duration_s`` of the loop."""
    n_steps = round(params.duration_s / world.step_s)
    start_egos(world, stacks)
    trace_obs = TraceRecorder(n_steps)
    observers: list = [trace_obs]
    os_obs = None
    if params.keep_oversampled and all(s.sensors is not None for s in stacks):
        os_obs = OversampleRecorder()
        observers.append(os_obs)
    box_obs = VehicleBoxRecorder(params.vehicle_log_hz) if record_vehicles else None
    if box_obs is not None:
        observers.append(box_obs)
    result = run_loop(world, stacks, n_steps, observers, params.stop_on_collision, profile)
    first = stacks[0].ego_id
    return EpisodeTrace(
        trace=trace_obs.frame(first),
        vehicles=box_obs.frame() if box_obs is not None else None,
        collisions=contact_strings(result.collisions[first]),
        wall_s=result.wall_s,
        oversampled=os_obs.frame(first) if os_obs is not None else None,
        other_egos={s.ego_id: trace_obs.frame(s.ego_id) for s in stacks[1:]},
        phase_s=result.phase_s,
    )


class Episode:
    """One ego in a world, for tests and scripted studies: its stack run by the loop."""

    def __init__(
        self,
        world: World,
        plant: Plant,
        driver: Driver,
        fault: Fault | None = None,
        sensors: SensorSuite | None = None,
        responders: Sequence[Responder] = (),
        ego_id: str = EGO_ID,
        mitigation: Mitigation | None = None,
        detectors: Sequence[Detector] = (),
        sources: Sequence[TraceSource] = (),
    ) -> None:
        self.world = world
        self.stack_parts = dict(
            ego_id=ego_id,
            plant=plant,
            driver=driver,
            responders=tuple(responders),
            sensors=sensors,
            detectors=tuple(detectors),
            sources=tuple(sources),
        )
        if fault is not None:
            self.stack_parts["fault"] = fault
        self.stack_parts["mitigation"] = mitigation or NullMitigation()

    def run(self, params: EpisodeParams, record_vehicles: bool = False) -> EpisodeTrace:
        road = self.world.road
        start = EgoPose(
            params.ego_start_s_m,
            road.lane_lateral_m(params.ego_start_lane),
            0.0,
            params.ego_start_speed_mps,
        )
        stack = EgoStack(start=start, **self.stack_parts)
        return run_stacks(self.world, [stack], params, record_vehicles)


def make_driver(
    name: str,
    rng: np.random.Generator,
    population_seed: int = 0,
    index: int = -1,
    plant: str = "vehicle",
) -> Driver:
    """The ego's driver. A human is drawn from ``rng`` (``index`` < 0) or is driver ``index``
    of the population of ``population_seed``; it knows the plant it drives (its car model)."""
    if name == "simple":
        from ua_sumo.drivers.simple_follower import SimpleFollower

        return SimpleFollower()
    if name == "human":
        from ua_sumo.drivers.car_model import car_model
        from ua_sumo.drivers.human import build_human_driver
        from ua_sumo.drivers.population import draw_human, draw_humans

        params = draw_human(rng) if index < 0 else draw_humans(population_seed, index + 1)[index]
        # It knows the car it drives: the model measured on that plant (cached on disk).
        return build_human_driver(rng, params, car=car_model(plant))
    raise ValueError(f"unknown driver {name!r}; known: simple, human")


def driver_sources(driver: Driver, responders: Sequence[Responder]) -> tuple[TraceSource, ...]:
    """The trace columns the built driver and responders fill (the human driver's reaction,
    the competitor's answer)."""
    from ua_sumo.drivers.gas_ramps import GasRampDriver

    inner = driver.inner if isinstance(driver, GasRampDriver) else driver
    sources = [TraceSource(DRIVER_COLUMNS, inner.trace_row)]
    sources += [
        TraceSource(COMPETITOR_COLUMNS, r.trace_row)
        for r in responders
        if isinstance(r, CompetitorController)
    ]
    return tuple(sources)


def ego_start(params: EpisodeParams, road: Road, j: int) -> EgoPose:
    """Where ego ``j`` starts: ``j * ego_spacing_m`` ahead of ego 0, in the start lane."""
    return EgoPose(
        s_m=params.ego_start_s_m + j * params.ego_spacing_m,
        lateral_m=road.lane_lateral_m(params.ego_start_lane),
        heading_rad=0.0,
        speed_mps=params.ego_start_speed_mps,
    )


def build_stack(
    params: EpisodeParams,
    road: Road,
    seeds: EpisodeSeeds,
    j: int,
    faults: FaultConfig,
    sensors: SensorParams | None,
    detectors: Sequence[Detector] = (),
    mitigation: Mitigation | None = None,
) -> EgoStack:
    """Ego ``j``'s stack, every component seeded from the ego's own seeds."""
    s = seeds.for_ego(j)
    fault = build_fault(faults, horizon_s=params.duration_s)
    fault.reset(np.random.default_rng(s.faults))
    suite = SensorSuite(sensors)
    suite.reset(np.random.default_rng(s.sensors))
    driver = make_driver(
        params.driver,
        np.random.default_rng(s.driver),
        params.driver_population_seed,
        params.driver_index,
        params.plant,
    )
    if params.gas_ramps:
        from ua_sumo.drivers.gas_ramps import GasRampDriver, GasRampParams

        # Its own stream, so the wrapped driver draws exactly as it would without ramps.
        driver = GasRampDriver(driver, GasRampParams(), np.random.default_rng([s.driver, 7]))
    responders = []
    if params.driver == "human" and params.competitor_answers:
        # The competitors are traffic: their aggressiveness comes from the traffic seed.
        key = [s.traffic, 1] if j == 0 else [s.traffic, 1, j]
        responders.append(CompetitorController(np.random.default_rng(key)))
    # Detectors and mitigation draw (if at all) from streams of their own, so adding one
    # changes no other component's draws.
    for k, d in enumerate(detectors):
        d.reset(np.random.default_rng([s.sensors, 101 + k]))
    mitigation = mitigation or NullMitigation()
    mitigation.reset(np.random.default_rng([s.faults, 100]))
    return EgoStack(
        ego_id=params.ego_id(j),
        plant=make_plant(params.plant),
        driver=driver,
        start=ego_start(params, road, j),
        body=EgoBody(),
        fault=fault,
        mitigation=mitigation,
        sensors=suite,
        detectors=tuple(detectors),
        responders=tuple(responders),
        sources=driver_sources(driver, responders),
    )


def prepare_starts(params: EpisodeParams, roads: Sequence[str]) -> None:
    """What the first of these episodes on these roads would pay for and the rest not: the
    import of libsumo, and each ego's steady start (its plant reset at its start speed and
    grade, which ``Vehicle`` keeps per process). A worker forked after this starts every
    episode as its later ones do."""
    import libsumo  # noqa: F401 (0.3 s, once a process)

    for name in roads:
        road = load_road(name)
        for j in range(params.egos):
            start = ego_start(params, road, j)  # reset as start_egos resets it
            make_plant(params.plant).reset(start.speed_mps, road.at(start.s_m).grade)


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
    profile: bool = False,
    detectors: DetectorConfig | None = None,
    mitigation: MitigationConfig | None = None,
) -> EpisodeTrace:
    """Run one episode in its own SUMO; identical arguments give identical traces. Every ego
    gets its own instances of the ``detectors`` and the ``mitigation`` configured."""
    from ua_sumo.detect.config import build_detectors
    from ua_sumo.mitigate.config import build_mitigation

    road = road or load_road(params.road)
    world = SumoWorld(
        road,
        net_path(params.road),
        traffic,
        seeds.sumo,
        np.random.default_rng(seeds.traffic),
        sumo,
    )
    with world:
        world.start(
            ego_s_m=params.ego_start_s_m,
            duration_s=params.duration_s,
            ego_span_m=(params.egos - 1) * params.ego_spacing_m,
        )
        stacks = [
            build_stack(
                params,
                road,
                seeds,
                j,
                faults or FaultConfig(),
                sensors,
                build_detectors(detectors, world.step_s) if detectors is not None else (),
                build_mitigation(mitigation, world.step_s) if mitigation is not None else None,
            )
            for j in range(params.egos)
        ]
        return run_stacks(world, stacks, params, record_vehicles, profile)


__all__ = [
    "EGO_ID",
    "Episode",
    "EpisodeParams",
    "EpisodeSeeds",
    "EpisodeTrace",
    "EgoBody",
    "build_stack",
    "make_driver",
    "run_episode",
    "run_stacks",
]
