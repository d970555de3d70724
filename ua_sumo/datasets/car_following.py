"""The longitudinal car-following data set of section 2.2 and 2.5.1, without SUMO.

One car of the set: a lead car drives a real (or seeded synthetic) speed trace; the follower is
the automatic driver of section 2.2.5 (Fig. 2.5) on the full ``Vehicle``: a virtual modified
Gipps car (eq. 1.1) follows the lead, and the pedal driver tracks the Gipps trajectory with the
PID throttle of eq. 2.12-2.13, brakes by eq. 2.10-2.11 against the real lead within the safe
distance (rule a-f), one foot, 0.6 s pedal switch. Faults (``ua_sumo.faults``) act between the
driver and the plant; the sensors of section 2.3.4 measure the plant at 50 Hz.

The loop runs at 50 Hz; the data set keeps ``points`` time points, one every
``sample_interval_s``. Reading of the dissertation (it gives no sampling interval): the 330 time
points of each of the 90 cars are 1-s samples over 330 s, the 1 Hz rate of the Mobile Century
speeds the Simulink lead cars replayed (section 2.2.4). A time point holds the plant's and the
sensors' values at its instant and the labels of the interval since the previous point
(``ua_active``: UA acted in some step of it). The noisy channels of the 50 steps of each
interval are kept beside the points, oversampled 50 times (section 2.4.1).

Lead cars: the dissertation used 90 Mobile Century cars (I-880), which cannot be shipped. Car
``i`` takes the source ``lead_traces[i % len(lead_traces)]``: a 330-s window at a seeded random
offset of the EPA HWFET or UDDS cycle (real public traces), or a seeded synthetic freeway trace.

The combined-fault variant (Fig. 2.8) scripts the driver's reaction as the dissertation does:
while the fault is in its hesitation phase, the automatic driver presses neither pedal.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from ua_sumo.constants import STEP_S
from ua_sumo.drivers.car_model import CarModel, car_model
from ua_sumo.drivers.gipps import GippsParams, GippsTrack, advance_track, equilibrium_gap_m
from ua_sumo.drivers.lead_traces import EPA_CYCLES, LeadTrace, epa_cycle, synthetic_freeway_trace
from ua_sumo.drivers.pedals import (
    Foot,
    PedalDemand,
    PedalParams,
    PedalState,
    brake_demand_for,
    combine,
    initial_state,
    move_foot,
    pedal_map_for,
    pedal_step,
    rule_c_pedal_demand,
    safe_distance_m,
)
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.faults.labels import CombinedPhase
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import DriverCommand, EgoPose, PlantOutput, WorldSnapshot
from ua_sumo.trace import Column, column
from ua_sumo.vehicle import make_plant

LEAD_SOURCES = (*EPA_CYCLES, "synthetic")
"""Lead-trace sources a car can take."""


def automatic_driver() -> tuple[GippsParams, PedalParams]:
    """The automatic follower's parameters for the full vehicle.

    The dissertation gives no K1-K3 of eq. 2.12. The platform's pedal defaults, on the full
    ``Vehicle``, swing the throttle between 0 and 1 behind the stop-and-go UDDS lead (measured:
    0.25 mean throttle change per second, tracking error 1.0 m/s); half the gains damp it (0.13
    per second, 0.8 m/s). The standstill gaps are raised from 2 m: with the 0.6-s pedal switch
    of rule d, a creeping automatic car needs about 5-6 m to stop behind a stopped lead (with
    2 m it touched the lead at 3 of 5 UDDS stops; with 5 m / 4 m, in 7 of 30 UDDS cars, by up
    to 0.6 m; with 6 m / 5 m, in none of those 7)."""
    base = PedalParams()
    pedals = PedalParams(
        k1_per_m=0.5 * base.k1_per_m,
        k2_per_m=0.5 * base.k2_per_m,
        k3_s_per_m=0.5 * base.k3_s_per_m,
        standstill_gap_m=6.0,
    )
    return GippsParams(standstill_margin_m=5.0), pedals


@dataclass(frozen=True, slots=True)
class CarFollowingParams:
    """The ``[car_following]`` table: one car of the longitudinal set (section 2.2, 2.5.1)."""

    points: int = 330
    """Time points per car (section 2.5.1: 330) [-]."""
    sample_interval_s: float = 1.0
    """Time between two points; a whole number of 50 Hz steps (1 s: the reading above) [s]."""
    lead_traces: tuple[str, ...] = ("hwfet", "udds", "synthetic")
    """Lead sources in rotation over the cars: ``hwfet``, ``udds`` (EPA cycles, real) and
    ``synthetic`` (seeded freeway trace)."""
    plant: Literal["vehicle", "point_mass"] = "vehicle"
    """Follower plant: the full vehicle (default) or the stand-in point mass."""
    desired_speed_mps: float = 31.3
    """Desired speed V of the Gipps free-road branch (70 mph, above every lead trace) [m/s]."""
    lead_length_m: float = 4.5
    """Length of the lead car [m]."""
    standstill_brake: float = 0.3
    """Brake pedal held while stopped behind a stopped lead (the creep of the automatic
    gearbox would otherwise close the gap while the foot switches pedals) [0, 1]."""
    standstill_speed_mps: float = 0.5
    """Below this speed of both cars the driver holds ``standstill_brake`` [m/s]."""
    start_gap_margin_m: float = 3.0
    """Start gap beyond the larger of the Gipps equilibrium gap and the safe distance [m]."""
    gipps: GippsParams = field(default_factory=lambda: automatic_driver()[0])
    """The virtual Gipps car (eq. 1.1); defaults from ``automatic_driver``."""
    pedals: PedalParams = field(default_factory=lambda: automatic_driver()[1])
    """The pedal driver (rules a-f of section 2.2.5); defaults from ``automatic_driver``."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "lead_traces", tuple(self.lead_traces))
        if self.points < 1:
            raise ValueError(f"car_following.points must be >= 1, got {self.points}")
        if not (math.isfinite(self.sample_interval_s) and self.sample_interval_s > 0):
            raise ValueError(
                f"car_following.sample_interval_s must be > 0, got {self.sample_interval_s}"
            )
        steps = self.sample_interval_s / STEP_S
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(
                f"car_following.sample_interval_s = {self.sample_interval_s} s is not a whole "
                f"number of {STEP_S}-s steps"
            )
        if not self.lead_traces:
            raise ValueError("car_following.lead_traces must name at least one source")
        for name in self.lead_traces:
            if name not in LEAD_SOURCES:
                raise ValueError(
                    f"unknown lead trace {name!r} in car_following.lead_traces; "
                    f"known: {', '.join(LEAD_SOURCES)}"
                )
        for name in ("desired_speed_mps", "lead_length_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"car_following.{name} must be > 0, got {value}")
        if not (math.isfinite(self.standstill_brake) and 0.0 <= self.standstill_brake < 1.0):
            raise ValueError("car_following.standstill_brake must be in [0, 1)")
        if not (math.isfinite(self.start_gap_margin_m) and self.start_gap_margin_m >= 0):
            raise ValueError("car_following.start_gap_margin_m must be >= 0")

    @property
    def steps_per_point(self) -> int:
        """50 Hz steps between two points [-]."""
        return round(self.sample_interval_s / STEP_S)

    @property
    def duration_s(self) -> float:
        """Simulated time of one car [s]."""
        return self.points * self.sample_interval_s


# ----------------------------------------------------------------------------- lead car


@dataclass(frozen=True, slots=True)
class LeadSegment:
    """The stretch of a lead trace one car follows."""

    source: str
    """``hwfet``, ``udds`` or ``synthetic``."""
    offset_s: float
    """Start of the window in the source trace [s]."""
    trace: LeadTrace

    def speed_mps(self, time_s: np.ndarray) -> np.ndarray:
        return np.asarray(self.trace.speed_at(self.offset_s + time_s), float)

    def position_m(self, time_s: np.ndarray) -> np.ndarray:
        """Distance the lead has covered since the window start [m]."""
        t = self.offset_s + np.asarray(time_s, float)
        return np.asarray(self.trace.position_at(t), float) - float(
            self.trace.position_at(self.offset_s)
        )


def lead_segment(source: str, duration_s: float, rng: np.random.Generator) -> LeadSegment:
    """A window of ``duration_s`` from ``source``: a seeded offset into an EPA cycle, or a new
    seeded synthetic freeway trace."""
    if source == "synthetic":
        return LeadSegment(source, 0.0, synthetic_freeway_trace(rng, duration_s + 1.0))
    if source not in EPA_CYCLES:
        raise ValueError(f"unknown lead source {source!r}; known: {', '.join(LEAD_SOURCES)}")
    cycle = epa_cycle(source)
    room = cycle.duration_s - duration_s
    if room < 0:
        raise ValueError(
            f"the {source} cycle lasts {cycle.duration_s:.0f} s, shorter than {duration_s:.0f} s"
        )
    # Whole seconds: the EPA schedules are 1 Hz samples.
    return LeadSegment(source, float(rng.integers(0, math.floor(room) + 1)), cycle)


# ----------------------------------------------------------------------------- driver


@dataclass(frozen=True, slots=True)
class FollowerState:
    """Explicit state of the automatic driver."""

    track: GippsTrack
    """The virtual Gipps car X_Gipps (front bumper, same frame as the follower)."""
    pedals: PedalState


def follower_step(
    s: FollowerState,
    p: CarFollowingParams,
    dt_s: float,
    position_m: float,
    speed_mps: float,
    lead_position_m: float,
    lead_speed_mps: float,
    hesitate: bool = False,
    car: CarModel | None = None,
) -> FollowerState:
    """One 50 Hz step of the automatic driver of Fig. 2.5 (positions are front bumpers).

    Throttle: the PID of eq. 2.12 on the error of eq. 2.13 against the Gipps car. Brake: rule c
    (eq. 2.10-2.11 against the real lead within the safe distance, the position read as a
    fraction of the travel that brakes fully), and braking towards the reference when it slows
    faster than coasting or the car runs ahead of it: the wanted acceleration is the reference's
    plus ``(v_ref - v) / reference_brake_time_s`` plus ``reference_brake_gain_1ps2`` times the
    error, turned into a pedal by what the driver knows of its car (``car``: the plant's
    ``CarModel``, measured once; ``car_model(p.plant)`` when not given). A driver that could
    only lift off ran far ahead of its reference behind a slowing lead and then braked at the
    ABS limit, into the lead.

    ``hesitate``: the scripted hesitation of Fig. 2.8, neither pedal pressed."""
    car = car if car is not None else car_model(p.plant)
    track = advance_track(
        s.track,
        dt_s,
        p.desired_speed_mps,
        p.gipps,
        lead_position_m,
        lead_speed_mps,
        p.lead_length_m,
    )
    pp = p.pedals
    off = pp.max_reference_offset_m
    if abs(track.position_m - position_m) > off:
        clamped = min(max(track.position_m, position_m - off), position_m + off)
        track = GippsTrack(clamped, track.speed_mps)
    if hesitate:
        return FollowerState(track, move_foot(s.pedals, p.pedals, dt_s, 0.0, 0.0))
    gap = lead_position_m - p.lead_length_m - position_m
    error = track.position_m - position_m  # eq. 2.13
    demand = rule_c_pedal_demand(speed_mps, lead_speed_mps, gap, pp, car.full_brake_pedal)
    ref_accel = (track.speed_mps - s.track.speed_mps) / dt_s
    want = (
        ref_accel
        + (track.speed_mps - speed_mps) / pp.reference_brake_time_s
        + pp.reference_brake_gain_1ps2 * error
    )
    on_brake = s.pedals.foot in (Foot.BRAKE, Foot.TO_BRAKE)
    engage = 0.0 if on_brake else pp.brake_engage_mps2
    if want < car.coast_accel_mps2(speed_mps, 0.0) - engage:
        demand = combine(demand, brake_demand_for(want, speed_mps, 0.0, car))
    if speed_mps < p.standstill_speed_mps and lead_speed_mps < p.standstill_speed_mps:
        # Pressed down over the last half metre per second, not at once: the full hold
        # pedal at 0.5 m/s stopped the car with a -4 m/s^2 jolt.
        hold = p.standstill_brake * (1.0 - max(speed_mps, 0.0) / p.standstill_speed_mps)
        demand = combine(demand, PedalDemand(lift=True, brake_pedal=hold))
    pedals = pedal_step(
        s.pedals,
        pp,
        dt_s,
        error,
        track.speed_mps - speed_mps,
        demand,
        pedal_map=pedal_map_for(car, speed_mps, 0.0, pp),
    )
    return FollowerState(track, pedals)


# ----------------------------------------------------------------------------- one car

CAR_FOLLOWING_COLUMNS: tuple[Column, ...] = (
    Column("time_s", "f8", "s", "time of the point from the start of the car's run"),
    Column("point", "i4", "-", "index of the time point, 0 .. points-1"),
    Column("trial_id", "i4", "-", "split unit: the car (one trial per car)"),
    Column("driver_id", "i4", "-", "split unit: the driver (one automatic driver per car)"),
    Column("lead_source", "str", "-", "lead trace: hwfet, udds (EPA, real) or synthetic"),
    Column("lead_offset_s", "f8", "s", "start of the window in the lead trace"),
    Column("lead_position_m", "f8", "m", "lead front bumper from the follower's start"),
    Column("lead_speed_mps", "f8", "m/s", "lead speed"),
    Column("position_m", "f8", "m", "follower front bumper from its start"),
    Column("gap_m", "f8", "m", "bumper-to-bumper gap to the lead"),
    Column("gipps_position_m", "f8", "m", "virtual Gipps car X_Gipps (eq. 2.13)"),
    Column("gipps_speed_mps", "f8", "m/s", "speed of the virtual Gipps car"),
    Column("speed_mps", "f8", "m/s", "follower overall speed (true)"),
    Column("accel_mps2", "f8", "m/s^2", "follower longitudinal acceleration (true)"),
    Column("grade", "f8", "-", "road grade, rise over run (flat road)"),
    column("accel_pedal_cmd"),
    column("brake_pedal_cmd"),
    column("accel_pedal"),
    column("brake_pedal"),
    column("throttle"),
    column("engine_rpm"),
    column("gear"),
    column("engine_torque_nm"),
    column("brake_torque_nm"),
    Column("collision", "bool", "-", "gap <= 0 at some step of the interval"),
    Column("ua_active_fraction", "f8", "-", "ground truth: share of the interval's steps with UA"),
)
"""Columns of a car-following point that the episode trace schema does not have (or has with
another meaning); the label and ``meas_*`` columns are those of ``ua_sumo.trace``."""

_LABEL_ANY = ("ua_active", "brake_fault_active")
"""Interval labels: true when true at any step of the interval."""


@dataclass(slots=True)
class CarResult:
    """One car: its time points, the oversampled noisy channels, and what happened."""

    points: pd.DataFrame
    oversampled: pd.DataFrame
    lead: LeadSegment
    collisions: int
    """Steps with a gap <= 0."""


class AutomaticFollower:
    """The automatic driver of section 2.2.5 as a loop ``Driver`` (``follower_step`` each tick).

    It works in front-bumper positions: its own is the pose's centre plus half the body,
    the lead's follows from the snapshot's gap. ``hesitating`` tells it that the combined fault
    of Fig. 2.8 is in its hesitation phase: the dissertation scripts that reaction (neither
    pedal pressed) from the fault itself, so the data set builder hands it the fault's label of
    the previous tick."""

    def __init__(
        self,
        params: CarFollowingParams,
        half_length_m: float,
        hesitating: Callable[[], bool] = lambda: False,
    ) -> None:
        self.params = params
        self.half_length_m = half_length_m
        self.hesitating = hesitating
        self.state: FollowerState | None = None

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        front = snapshot.pose.s_m + self.half_length_m
        self.state = FollowerState(GippsTrack(front, plant.vx_mps), initial_state(0.0))

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        if self.state is None:
            raise RuntimeError("AutomaticFollower.reset must be called first")
        lead = snapshot.leader
        p = self.params
        front = snapshot.pose.s_m + self.half_length_m
        # Past a lead it drove through (a contact in this one-lane world) it drives on free.
        lead_front = front + 1e4 if lead is None else front + lead.gap_m + p.lead_length_m
        lead_speed = p.desired_speed_mps if lead is None else lead.speed_mps
        self.state = follower_step(
            self.state,
            p,
            STEP_S,
            front,
            plant.vx_mps,
            lead_front,
            lead_speed,
            self.hesitating(),
        )
        return DriverCommand(self.state.pedals.accel_pedal, self.state.pedals.brake_pedal, 0.0)


class PointRecorder:
    """Observer that keeps one data-set point per ``steps_per_point`` ticks: the plant's and
    the sensors' values at its instant, the labels of its interval (``ua_active``: UA acted in
    some step of it), and the 50 Hz noisy channels of the interval (the oversampled block)."""

    def __init__(
        self,
        params: CarFollowingParams,
        index: int,
        lead: LeadSegment,
        driver: AutomaticFollower,
        origin_m: float,
        os_names: tuple[str, ...],
    ) -> None:
        self.p, self.index, self.lead, self.driver = params, index, lead, driver
        self.origin_m = origin_m
        self.os_names = os_names
        n_per = params.steps_per_point
        self.rows: list[dict] = []
        self.os_block = np.empty((params.points, len(os_names), n_per))
        self._ua = np.zeros(n_per, dtype=bool)
        self._brake = np.zeros(n_per, dtype=bool)
        self._events = np.full(n_per, -1, dtype=np.int64)
        self._hits = np.zeros(n_per, dtype=bool)
        self._active: dict | None = None
        self.collision_steps = 0

    def start(self, world, stacks) -> None:
        self.world = world
        (self.stack,) = stacks

    def step(self, steps) -> None:
        n_per = self.p.steps_per_point
        e = steps[self.stack.ego_id]
        k = e.step
        j = k % n_per
        if j == 0:
            self._ua[:] = False
            self._brake[:] = False
            self._events[:] = -1
            self._hits[:] = False
            self._active = None
        label, out, reading = e.label, e.output, e.reading
        self._hits[j] = bool(e.collisions)
        self.collision_steps += int(bool(e.collisions))
        self._ua[j] = label.ua_active
        self._brake[j] = label.brake_fault_active
        self._events[j] = label.ua_event_id
        row_label = label.as_row()
        if label.ua_active and self._active is None:
            self._active = row_label
        for c, name in enumerate(self.os_names):
            self.os_block[k // n_per, c, j] = getattr(reading, name)
        if j < n_per - 1:
            return
        labels = dict(row_label)
        if self._active is not None:
            labels.update({key: self._active[key] for key in _LABEL_OF_EVENT})
            labels["fault_event_id"] = int(self._events[self._ua][0])
        labels["ua_active"] = bool(self._ua.any())
        labels["brake_fault_active"] = bool(self._brake.any())
        front = e.pose.s_m + self.driver.half_length_m
        lead_front = float(self.world.lead_front_m[self.world.k])
        track = self.driver.state.track
        cmd, inp = e.command, e.faulted
        self.rows.append(
            {
                "time_s": round(e.time_s, 9),
                "point": k // n_per,
                "trial_id": self.index,
                "driver_id": self.index,
                "lead_source": self.lead.source,
                "lead_offset_s": self.lead.offset_s,
                "lead_position_m": lead_front - self.origin_m,
                "lead_speed_mps": float(self.world.lead_speed_mps[self.world.k]),
                "position_m": front - self.origin_m,
                "gap_m": lead_front - self.p.lead_length_m - front,
                "gipps_position_m": track.position_m - self.origin_m,
                "gipps_speed_mps": track.speed_mps,
                "speed_mps": out.speed_mps,
                "accel_mps2": out.long_accel_mps2,
                "grade": e.snapshot.grade,
                "accel_pedal_cmd": cmd.accel_pedal,
                "brake_pedal_cmd": cmd.brake_pedal,
                "accel_pedal": inp.accel_pedal,
                "brake_pedal": inp.brake_pedal,
                "throttle": out.throttle,
                "engine_rpm": out.engine_rpm,
                "gear": out.gear,
                "engine_torque_nm": out.engine_torque_nm,
                "brake_torque_nm": out.brake_torque_nm,
                "collision": bool(self._hits.any()),
                "ua_active_fraction": float(self._ua.mean()),
                **labels,
                **reading.as_row(),
            }
        )


_LABEL_OF_EVENT = (
    "fault_kind",
    "fault_magnitude",
    "ua_gp_error",
    "ua_engine_torque_offset_nm",
    "ua_drive_wheel_speed_offset_mps",
)
"""Label columns a point takes from the first UA step of its interval."""

ORIGIN_M = 50.0
"""Where the follower's front bumper starts on the scripted world's straight road [m]; the
data set's positions count from it."""


def run_car(
    params: CarFollowingParams,
    faults: FaultConfig,
    sensors: SensorParams,
    index: int,
    lead_rng: np.random.Generator,
    fault_rng: np.random.Generator,
    sensor_rng: np.random.Generator,
) -> CarResult:
    """Simulate car ``index`` of the set through the loop (``ua_sumo.sim.loop``) behind its
    lead in a ``LeadTraceWorld``; the same arguments give the same result."""
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.scripted import LeadTraceWorld
    from ua_sumo.sim.world import EgoBody

    p = params
    dt = STEP_S
    n_steps = p.points * p.steps_per_point
    source = p.lead_traces[index % len(p.lead_traces)]
    lead = lead_segment(source, p.duration_s, lead_rng)
    v0 = float(lead.speed_mps(np.array(0.0)))
    gap0 = p.start_gap_margin_m + max(
        equilibrium_gap_m(v0, p.gipps),
        safe_distance_m(v0, p.pedals.car_length_m, p.pedals.standstill_gap_m),
    )
    # The lead is known ahead (a replayed trace): its front bumper at every tick.
    t = np.arange(n_steps + 1) * dt
    lead_front = ORIGIN_M + gap0 + p.lead_length_m + lead.position_m(t)
    world = LeadTraceWorld(lead_front, lead.speed_mps(t), p.lead_length_m, dt)

    fault = build_fault(faults, horizon_s=p.duration_s)
    fault.reset(fault_rng)
    suite = SensorSuite(sensors)
    suite.reset(sensor_rng)
    body = EgoBody()
    half = 0.5 * body.length_m

    def hesitating() -> bool:
        last = stack.last
        return last is not None and last.label.combined_phase is CombinedPhase.HESITATION

    driver = AutomaticFollower(p, half, hesitating)
    start = EgoPose(ORIGIN_M - half, world.road.lane_lateral_m(0), 0.0, v0)
    stack = EgoStack("ego", make_plant(p.plant), driver, start, body, fault=fault, sensors=suite)
    recorder = PointRecorder(p, index, lead, driver, ORIGIN_M, tuple(sensors.oversampled_channels))
    start_egos(world, [stack])
    run_loop(world, [stack], n_steps, [recorder], stop_on_collision=False)
    frame = pd.DataFrame(recorder.rows)
    frame = frame.astype(
        {
            "point": "int32",
            "trial_id": "int32",
            "driver_id": "int32",
            "gear": "int8",
            "fault_event_id": "int32",
        }
    )
    n_per = p.steps_per_point
    os_frame = pd.DataFrame(
        recorder.os_block.reshape(p.points, -1),
        columns=[f"{c}_os{k}" for c in recorder.os_names for k in range(n_per)],
    )
    os_frame.insert(0, "time_s", frame["time_s"].to_numpy())
    return CarResult(frame, os_frame, lead, recorder.collision_steps)
