"""The one 50 Hz loop: any number of egos in one world, for every use.

SUMO episodes (``ua_sumo.sim.episode``) and the SUMO-free car-following data sets
(``ua_sumo.datasets.car_following`` on ``ua_sumo.sim.scripted``) run through ``run_loop``. One
tick, in phases, so that every ego decides on the same picture of the world (DESIGN.md):

    1. snapshots   world.snapshots()                        every ego's view, other egos included
    2. decide      driver.step(snapshot, last output)        per ego; then its responders act
    3. act         fault -> mitigation -> plant -> pose      per ego; the mitigation sees the
                                                             detections of the previous tick
    4. move        world.set_poses(all); world.step()        one world step per tick
    5. observe     collisions, sensors -> detectors          per ego
    6. record      observers (trace rows, Rerun boxes, ...)  never inside the loop body

Each ego has one ``EgoStack``: plant, driver, fault, mitigation, sensors, detectors and
responders, each with ``reset`` and ``step``. What an ego did in a tick is an ``EgoStep``; the
observers receive every ego's step and build what they keep (``ua_sumo.sim.observers``).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from ua_sumo.components import Detection, Detector, Driver, Mitigation, Plant
from ua_sumo.faults.base import Fault, NoFault
from ua_sumo.faults.labels import FaultLabel
from ua_sumo.sensors.suite import SensorReading, SensorSuite
from ua_sumo.signals import DriverCommand, EgoPose, PlantInput, PlantOutput, WorldSnapshot
from ua_sumo.sim.pose import advance_pose
from ua_sumo.sim.world import Collision, EgoBody, World
from ua_sumo.slots import quick_init
from ua_sumo.trace import Column


class NullMitigation:
    """The empty mitigation slot: the plant gets the faulted input unchanged."""

    name = "mitigation"
    columns: tuple[Column, ...] = ()

    def reset(self, rng: object) -> None:
        pass

    def step(
        self,
        plant_input: PlantInput,
        command: DriverCommand,
        last_detections: Mapping[str, Detection],
        last_output: PlantOutput,
    ) -> tuple[PlantInput, Mapping[str, float | bool]]:
        return plant_input, {}


class Responder(Protocol):
    """Acts on other vehicles in answer to one ego after its driver has decided (the
    lane-change competitor of section 3.3.2 plays the same game as the ego)."""

    def step(self, world: World, snapshot: WorldSnapshot, driver: Driver) -> None: ...


@dataclass(frozen=True, slots=True)
class TraceSource:
    """Trace columns a component fills from its own state each tick (the driver's reaction,
    the competitor's command): the columns it declares and the function that reads them."""

    columns: tuple[Column, ...]
    values: Callable[[], Mapping[str, object]]


@quick_init  # built once per ego and tick
@dataclass(frozen=True, slots=True)
class EgoStep:
    """What one ego did in one tick: the observers' input."""

    step: int
    time_s: float
    """World time at the end of the tick [s]."""
    snapshot: WorldSnapshot
    """The ego's view at the start of the tick."""
    command: DriverCommand
    faulted: PlantInput
    """The driver's command after the faults (what the ECU received)."""
    plant_input: PlantInput
    """After the mitigation: what the plant integrated."""
    label: FaultLabel
    output: PlantOutput
    pose: EgoPose
    """Pose at the end of the tick."""
    reading: SensorReading | None
    detections: Mapping[str, Detection]
    mitigation_values: Mapping[str, float | bool]
    collisions: tuple[Collision, ...]


@dataclass(slots=True)
class EgoStack:
    """One instrumented ego: its components and its evolving place in the loop."""

    ego_id: str
    plant: Plant
    driver: Driver
    start: EgoPose
    """Pose the ego starts from."""
    body: EgoBody = field(default_factory=EgoBody)
    fault: Fault = field(default_factory=NoFault)
    mitigation: Mitigation = field(default_factory=NullMitigation)
    sensors: SensorSuite | None = None
    detectors: tuple[Detector, ...] = ()
    responders: tuple[Responder, ...] = ()
    sources: tuple[TraceSource, ...] = ()
    """Trace columns of the driver and the responders."""
    # Evolving state, set by the loop.
    pose: EgoPose | None = None
    output: PlantOutput | None = None
    last: EgoStep | None = None
    """The ego's previous tick (None before the first)."""

    @property
    def columns(self) -> tuple[Column, ...]:
        """The trace columns its slots add beyond the fixed schema (detectors, mitigation)."""
        cols = [*self.mitigation.columns]
        for d in self.detectors:
            cols.extend(d.columns)
        return tuple(cols)


class Observer(Protocol):
    """Sees every tick of the loop; keeps what it needs (trace rows, boxes for Rerun)."""

    def start(self, world: World, stacks: Sequence[EgoStack]) -> None: ...

    def step(self, steps: Mapping[str, EgoStep]) -> None: ...


PHASES = ("snapshot", "driver", "responders", "fault", "mitigation", "plant", "world",
          "collisions", "sensors", "detectors", "observers")  # fmt: skip
"""The loop's phases as ``LoopResult.phase_s`` names them."""


@dataclass(slots=True)
class LoopResult:
    """How the loop ended."""

    steps: int
    """Ticks run."""
    wall_s: float
    """Wall time of the ticks [s]."""
    collisions: dict[str, list[Collision]]
    """Every contact of every ego."""
    phase_s: dict[str, float] = field(default_factory=dict)
    """With ``profile``: wall time spent in each phase over the run [s]."""


def start_egos(world: World, stacks: Sequence[EgoStack]) -> None:
    """Place every ego, reset its plant and driver on its first snapshot."""
    ids = [s.ego_id for s in stacks]
    if len(set(ids)) != len(ids):
        raise ValueError(f"ego ids must be distinct, got {ids}")
    for s in stacks:
        s.pose = s.start
        s.output = s.plant.reset(s.start.speed_mps, world.road.at(s.start.s_m).grade)
        s.last = None
        world.add_ego(s.ego_id, s.start, s.body)
    world.begin()
    snaps = world.snapshots()
    for s in stacks:
        s.driver.reset(snaps[s.ego_id], s.output)


def run_loop(
    world: World,
    stacks: Sequence[EgoStack],
    n_steps: int,
    observers: Sequence[Observer] = (),
    stop_on_collision: bool = True,
    profile: bool = False,
) -> LoopResult:
    """Run ``n_steps`` ticks of every ego in ``world``. The components must have been reset
    (faults, sensors, detectors, mitigation draw from the generators handed to them);
    ``start_egos`` places the egos. ``stop_on_collision`` ends the run after the first tick in
    which any ego touched another vehicle."""
    dt = world.step_s
    for obs in observers:
        obs.start(world, stacks)
    contacts: dict[str, list[Collision]] = {s.ego_id: [] for s in stacks}
    clock = time.perf_counter
    spent = dict.fromkeys(PHASES, 0.0)
    t0 = clock()
    k = 0
    # The ticks make no reference cycles (tests/sim/test_loop_gc.py), so the cyclic collector
    # would only walk the heap: in a 120-s default episode 100 young passes and one full one
    # over every object of the process, 20-25 us a tick (2-3 %). Paused for the ticks only.
    collecting = gc.isenabled()
    gc.disable()
    try:
        for k in range(n_steps):  # noqa: B007 (k is the count of ticks run)
            tp = clock()
            snaps = world.snapshots()
            if profile:
                tp = _lap(spent, "snapshot", tp)
            cmds = {}
            for s in stacks:
                cmds[s.ego_id] = s.driver.step(snaps[s.ego_id], s.output)
            if profile:
                tp = _lap(spent, "driver", tp)
            for s in stacks:
                for responder in s.responders:
                    responder.step(world, snaps[s.ego_id], s.driver)
            if profile:
                tp = _lap(spent, "responders", tp)
            acted = {}
            poses = {}
            for s in stacks:
                snap, cmd, last_out = snaps[s.ego_id], cmds[s.ego_id], s.output
                faulted, label = s.fault.step(snap.time_s, cmd, last_out, snap.grade)
                if profile:
                    tp = _lap(spent, "fault", tp)
                last_det = s.last.detections if s.last is not None else {}
                inp, mvalues = s.mitigation.step(faulted, cmd, last_det, last_out)
                if profile:
                    tp = _lap(spent, "mitigation", tp)
                out = s.plant.step(inp, dt)
                s.pose = advance_pose(
                    s.pose, out.vx_mps, out.vy_mps, out.yaw_rate_radps, snap.curvature_1pm, dt
                )
                s.output = out
                acted[s.ego_id] = (faulted, label, inp, mvalues)
                poses[s.ego_id] = (s.pose, out.long_accel_mps2)
                if profile:
                    tp = _lap(spent, "plant", tp)
            world.set_poses(poses)
            world.step()
            if profile:
                tp = _lap(spent, "world", tp)
            steps = {}
            hit = False
            now = world.time_s
            for s in stacks:
                hits = tuple(world.collisions(s.ego_id))
                if profile:
                    tp = _lap(spent, "collisions", tp)
                snap, cmd = snaps[s.ego_id], cmds[s.ego_id]
                faulted, label, inp, mvalues = acted[s.ego_id]
                # The pedal sensors read the driver's pedals (GP_d), not what the ECU received.
                reading = s.sensors.step(now, s.output, cmd) if s.sensors is not None else None
                if profile:
                    tp = _lap(spent, "sensors", tp)
                detections = {}
                if s.detectors:
                    if reading is None:
                        raise ValueError(f"ego {s.ego_id!r} has detectors but no sensors")
                    # What the car's own systems know: brake assist has cut the engine power.
                    context = {"engine_cut": inp.throttle_limit <= 0.0, **mvalues}
                    for d in s.detectors:
                        detections[d.name] = d.step(reading, snap, context)
                if profile:
                    tp = _lap(spent, "detectors", tp)
                step = EgoStep(
                    k, now, snap, cmd, faulted, inp, label, s.output, s.pose, reading,
                    detections, mvalues, hits,
                )  # fmt: skip
                s.last = step
                steps[s.ego_id] = step
                if hits:
                    contacts[s.ego_id].extend(hits)
                    hit = True
            for obs in observers:
                obs.step(steps)
            if profile:
                tp = _lap(spent, "observers", tp)
            if hit and stop_on_collision:
                break
    finally:
        if collecting:
            gc.enable()
    wall = clock() - t0
    return LoopResult(k + 1 if n_steps else 0, wall, contacts, spent if profile else {})


def _lap(spent: dict[str, float], phase: str, since: float) -> float:
    now = time.perf_counter()
    spent[phase] += now - since
    return now


__all__ = [
    "PHASES",
    "EgoStack",
    "EgoStep",
    "LoopResult",
    "NullMitigation",
    "Observer",
    "Responder",
    "TraceSource",
    "run_loop",
    "start_egos",
]
