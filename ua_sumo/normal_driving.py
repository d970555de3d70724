"""Normal driving that stays normal: both drivers on the full vehicle behind scripted leads.

Every detector figure rests on normal driving: the classifiers learn it and the false-alarm rate
is counted on it. This check drives the automatic Gipps + PID driver of section 2.2.5
(``ua_sumo.datasets.car_following``) and the "human" (``ua_sumo.drivers.human``, drivers drawn
from the population) on the full vehicle (``make_plant("vehicle")``) behind leads that replay

* the EPA UDDS cycle (real urban stop and go, 1369 s) and the EPA HWFET cycle (765 s),
* seeded synthetic stop and go (launches to 5-15 m/s, stops, waits),
* cut-ins (a slower car enters the gap 10-25 m ahead),
* emergency stops of the lead (-8 m/s^2 from 25 m/s, then a relaunch),

through the one loop (``ua_sumo.sim.loop`` on ``ua_sumo.sim.scripted.LeadTraceWorld``), with no
fault, and counts what normal driving must not have: collisions, short headways and gaps,
braking harder than -4 and -6 m/s^2 when the lead does not, full-throttle events, jerk, false
UA notices, and acceleration spikes at stops.

``python -m ua_sumo.normal_driving`` writes ``outputs/normal_driving/REPORT.md`` (with
``metrics.csv`` and PNG plots); ``--quick`` runs shorter leads and fewer drivers.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ua_sumo.constants import STEP_S

LEAD_LENGTH_M = 4.5
"""Length of every scripted lead car [m]."""
ORIGIN_M = 50.0
"""Road position of the ego's front bumper at the start [m]."""
DRIVERS = ("automatic", "human")


# ----------------------------------------------------------------------------- lead scripts


@dataclass(frozen=True, slots=True)
class LeadScript:
    """A lead car at every 50 Hz tick: front bumper ahead of the ego's start and speed."""

    name: str
    front_m: np.ndarray
    """Lead front bumper at tick k, measured from the ego's front bumper at the start [m]."""
    speed_mps: np.ndarray
    """Lead speed at tick k [m/s]."""
    description: str
    grade: float = 0.0
    """Grade of the road beyond a level run-up of ``CLIMB_START_M`` (0: level throughout)
    [-]."""

    def __post_init__(self) -> None:
        if self.front_m.shape != self.speed_mps.shape or self.front_m.size < 2:
            raise ValueError(f"lead script {self.name!r}: positions and speeds must match")

    @property
    def duration_s(self) -> float:
        return (self.front_m.size - 1) * STEP_S

    @property
    def accel_mps2(self) -> np.ndarray:
        """Lead acceleration over each tick (the last repeated) [m/s^2]."""
        a = np.diff(self.speed_mps) / STEP_S
        return np.append(a, a[-1])


def _integrate(speed_mps: np.ndarray) -> np.ndarray:
    """Distance covered at each tick of a 50 Hz speed (trapezoidal) [m]."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (speed_mps[1:] + speed_mps[:-1]) * STEP_S)])


def start_gap_m(speed_mps: float) -> float:
    """Bumper gap the ego starts at behind a lead at ``speed_mps``: a 1.5 s time headway plus
    the 6-m standstill gap of the automatic driver [m]."""
    return 6.0 + 1.5 * speed_mps


def script_from_speed(
    name: str, speed_mps: np.ndarray, description: str, grade: float = 0.0
) -> LeadScript:
    """A single lead car driving ``speed_mps`` (one value per tick), starting ``start_gap_m``
    ahead of the ego, on a road of ``grade`` (``LeadScript.grade``)."""
    v = np.maximum(np.asarray(speed_mps, float), 0.0)
    front = start_gap_m(float(v[0])) + LEAD_LENGTH_M + _integrate(v)
    return LeadScript(name, front, v, description, grade)


CLIMB_START_M = 200.0
"""Level run-up before the climb of a graded lead script: the ego starts on the level at
``ORIGIN_M`` and meets the grade ramp (300 m, centred here) a few seconds in [m]."""


def climb_road(length_m: float, grade: float, speed_limit_mps: float = 36.0):
    """A straight open two-lane road: level for ``CLIMB_START_M``, then ``grade``."""
    from ua_sumo.road import GradeProfile, GradeSection, RoadDesign, Straight, build_road

    if not (math.isfinite(grade) and abs(grade) < 0.2):
        raise ValueError(f"climb grade must be finite and below 20 %, got {grade}")
    design = RoadDesign(
        name="climb",
        description=f"straight road, level then a {grade:.0%} grade",
        plan=(Straight(length_m),),
        profile=GradeProfile((GradeSection(CLIMB_START_M, 0.0), GradeSection(None, grade))),
        speed_limit_mps=speed_limit_mps,
        closed=False,
    )
    return build_road(design, step_m=5.0)


def climb_speed(duration_s: float = 120.0) -> np.ndarray:
    """Lead up a climb: 22 m/s for 20 s, a speed-up at 0.8 m/s^2 to 32 m/s, which it holds
    until 70 s, then easing off at -0.5 m/s^2 to 25 m/s."""
    t = np.arange(round(duration_s / STEP_S) + 1) * STEP_S
    v = np.where(t > 20.0, np.minimum(22.0 + 0.8 * (t - 20.0), 32.0), 22.0)
    return np.where(t > 70.0, np.maximum(32.0 - 0.5 * (t - 70.0), 25.0), v)


def climb_script(grade: float = 0.07, duration_s: float = 120.0) -> LeadScript:
    """``climb_speed`` on a road that climbs at ``grade`` after the run-up."""
    return script_from_speed(
        "climb",
        climb_speed(duration_s),
        f"{grade:.0%} climb: a lead at 22 m/s speeds up at 0.8 m/s^2 to 32 m/s, then eases off "
        "to 25 m/s",
        grade,
    )


def epa_script(cycle: str, duration_s: float | None = None) -> LeadScript:
    """The EPA ``cycle`` (``udds`` or ``hwfet``) from its start, at 50 Hz."""
    from ua_sumo.drivers.lead_traces import epa_cycle

    trace = epa_cycle(cycle)
    end = trace.duration_s if duration_s is None else min(duration_s, trace.duration_s)
    t = np.arange(round(end / STEP_S) + 1) * STEP_S
    return script_from_speed(
        cycle, np.asarray(trace.speed_at(t), float), f"EPA {cycle.upper()} ({trace.source})"
    )


def stop_and_go_speed(rng: np.random.Generator, duration_s: float) -> np.ndarray:
    """Seeded synthetic stop and go at 50 Hz: wait 2-12 s, launch at 0.6-1.6 m/s^2 to
    4-15 m/s, hold it 3-20 s, stop at 0.6-2.0 m/s^2, again (accelerations change over 1 s)."""
    n = round(duration_s / STEP_S) + 1
    v = np.zeros(n)
    k = 0
    speed = 0.0
    while k < n - 1:
        phases = [
            (0.0, rng.uniform(2.0, 12.0), 1.0),
            (rng.uniform(4.0, 15.0), rng.uniform(3.0, 20.0), rng.uniform(0.6, 1.6)),
        ]
        for target, hold_s, rate in phases:
            if target == 0.0:
                rate = rng.uniform(0.6, 2.0)
            # Ramp at ``rate`` with a 1-s rounding of the corners (a smooth lead).
            while k < n - 1 and abs(target - speed) > 1e-9:
                step = np.clip(target - speed, -rate * STEP_S, rate * STEP_S)
                near = min(abs(target - speed) / (rate * 0.5), 1.0)
                speed = speed + step * max(near, 0.05)
                if abs(target - speed) < 0.01:
                    speed = target
                k += 1
                v[k] = speed
            for _ in range(round(hold_s / STEP_S)):
                if k >= n - 1:
                    break
                k += 1
                v[k] = speed
    return v


def cut_in_script(duration_s: float = 150.0) -> LeadScript:
    """Three cut-ins while the ego follows a lead at 25 m/s: a car enters the gap with its front
    16 m (t = 30 s), 12 m (t = 70 s) and 8 m (t = 110 s) behind the rear of the lead it
    replaces, at 20, 22 and 24 m/s; 10 s later it speeds up to 25 m/s (ramps of 0.5 m/s^2).
    A follower 30 m behind the lead (the automatic driver's Gipps gap) then has the new car
    10.5, 14.5 and 18.5 m ahead."""
    n = round(duration_s / STEP_S) + 1
    t = np.arange(n) * STEP_S
    cruise = 25.0
    front = np.empty(n)
    speed = np.empty(n)
    lead_front, lead_v = start_gap_m(cruise) + LEAD_LENGTH_M, cruise
    pending = [(30.0, 16.0, 20.0), (70.0, 12.0, 22.0), (110.0, 8.0, 24.0)]
    since = math.inf
    for k in range(n):
        if pending and t[k] >= pending[0][0]:
            _, behind, v_in = pending.pop(0)
            lead_front, lead_v, since = lead_front - LEAD_LENGTH_M - behind, v_in, 0.0
        target = cruise if since >= 10.0 else lead_v
        if k > 0:
            lead_v += float(np.clip(target - lead_v, -0.5 * STEP_S, 0.5 * STEP_S))
            lead_front += lead_v * STEP_S
            since += STEP_S
        front[k], speed[k] = lead_front, lead_v
    return LeadScript("cut_ins", front, speed, "three cut-ins into the gap (25 m/s traffic)")


def emergency_stop_speed(duration_s: float = 80.0) -> np.ndarray:
    """25 m/s for 30 s, an emergency stop at -8 m/s^2, 10 s at rest, a relaunch at 1.5 m/s^2
    to 15 m/s."""
    n = round(duration_s / STEP_S) + 1
    t = np.arange(n) * STEP_S
    brake_end = 30.0 + 25.0 / 8.0
    v = np.where(t < 30.0, 25.0, np.maximum(25.0 - 8.0 * (t - 30.0), 0.0))
    go = t >= brake_end + 10.0
    v[go] = np.minimum(1.5 * (t[go] - brake_end - 10.0), 15.0)
    return v


def scripts(seed: int = 0, quick: bool = False) -> list[LeadScript]:
    """The leads of the check; ``quick`` shortens them."""
    rng = np.random.default_rng(seed)
    sg = 300.0 if quick else 1200.0
    return [
        epa_script("udds", 400.0 if quick else None),
        epa_script("hwfet", 300.0 if quick else None),
        script_from_speed(
            "stop_and_go",
            stop_and_go_speed(rng, sg),
            f"seeded synthetic stop and go (seed {seed}, {sg:.0f} s)",
        ),
        cut_in_script(),
        script_from_speed(
            "emergency_stop", emergency_stop_speed(), emergency_stop_speed.__doc__.split("\n")[0]
        ),
        climb_script(),
    ]


# ----------------------------------------------------------------------------- one run


@dataclass(slots=True)
class RunResult:
    """One driver behind one lead: the per-tick trace and the contacts."""

    script: str
    driver: str
    driver_index: int
    frame: pd.DataFrame
    """Columns: time_s, speed_mps, accel_mps2, accel_pedal, brake_pedal, gap_m, lead_speed_mps,
    lead_accel_mps2, reaction, collision."""


class _Recorder:
    """Observer keeping the per-tick values the metrics need."""

    def __init__(self, driver: object) -> None:
        self.driver = driver
        self.rows: list[tuple] = []

    def start(self, world, stacks) -> None:
        self.world = world

    def step(self, steps) -> None:
        st = steps["ego"]
        lead = st.snapshot.leader
        state = getattr(self.driver, "state", None)
        reaction = getattr(getattr(state, "reaction", None), "value", "normal")
        world = self.world
        k = min(world.k, world.ticks - 1)
        self.rows.append(
            (
                st.time_s,
                st.output.speed_mps,
                st.output.long_accel_mps2,
                st.command.accel_pedal,
                st.command.brake_pedal,
                world.gap_m("ego"),
                float(world.lead_speed_mps[world.k]),
                world.lead_accel_mps2(k),
                reaction,
                bool(st.collisions),
                math.nan if lead is None else lead.gap_m,
            )
        )


def run_script(
    script: LeadScript,
    driver: str,
    seed: int = 0,
    driver_index: int = 0,
    plant: str = "vehicle",
    human=None,
) -> RunResult:
    """Drive ``script`` with the ``automatic`` or ``human`` driver (``human``: its
    ``HumanParams``; else driver ``driver_index`` of population ``seed``) on ``plant``."""
    from ua_sumo.datasets.car_following import AutomaticFollower, CarFollowingParams
    from ua_sumo.drivers.car_model import car_model
    from ua_sumo.drivers.human import HumanDriver
    from ua_sumo.drivers.population import draw_humans
    from ua_sumo.signals import EgoPose
    from ua_sumo.sim.loop import EgoStack, run_loop, start_egos
    from ua_sumo.sim.scripted import LeadTraceWorld
    from ua_sumo.sim.world import EgoBody
    from ua_sumo.vehicle import make_plant

    road = None
    if script.grade != 0.0:
        # As long as the scripted world's own road: room to run 45 m/s past the lead's end.
        length = float(ORIGIN_M + script.front_m.max()) + script.duration_s * 45.0 + 500.0
        road = climb_road(math.ceil(length / 100.0) * 100.0, script.grade)
    world = LeadTraceWorld(
        ORIGIN_M + script.front_m, script.speed_mps, LEAD_LENGTH_M, STEP_S, road=road
    )
    body = EgoBody()
    half = 0.5 * body.length_m
    the_plant = make_plant(plant)
    if driver == "automatic":
        ego_driver = AutomaticFollower(CarFollowingParams(plant=plant), half)
    elif driver == "human":
        params = human if human is not None else draw_humans(seed, driver_index + 1)[-1]
        rng = np.random.default_rng([seed, driver_index])
        ego_driver = HumanDriver(params, rng, car=car_model(the_plant))
    else:
        raise ValueError(f"unknown driver {driver!r}; known: {', '.join(DRIVERS)}")
    v0 = float(script.speed_mps[0])
    start = EgoPose(ORIGIN_M - half, world.road.lane_lateral_m(0), 0.0, v0)
    stack = EgoStack("ego", the_plant, ego_driver, start, body)
    recorder = _Recorder(ego_driver)
    start_egos(world, [stack])
    run_loop(world, [stack], world.ticks, [recorder], stop_on_collision=False)
    frame = pd.DataFrame(
        recorder.rows,
        columns=[
            "time_s",
            "speed_mps",
            "accel_mps2",
            "accel_pedal",
            "brake_pedal",
            "gap_m",
            "lead_speed_mps",
            "lead_accel_mps2",
            "reaction",
            "collision",
            "seen_gap_m",
        ],
    )
    return RunResult(script.name, driver, driver_index, frame)


# ----------------------------------------------------------------------------- climbs


def climb_power_table(
    grade: float = 0.07, speeds_mps: Sequence[float] = (25.0, 30.0, 33.0, 36.0, 38.0)
) -> pd.DataFrame:
    """What holding a speed on ``grade`` takes of the full vehicle, from its parameters
    (``midsize_sedan()``): the power at the wheels, m g (sin + C_rr cos) v + rho C_D A v^3 / 2,
    beside the full-load power each gear gives at the wheels at that speed (full-load torque
    times engine speed times the driveline efficiency; the converter taken as locked; NaN
    beyond the redline) [kW]."""
    from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2
    from ua_sumo.vehicle.params import midsize_sedan

    if not (math.isfinite(grade) and abs(grade) < 1.0):
        raise ValueError(f"grade must be a finite rise over run below 1, got {grade}")
    car = midsize_sedan()
    body, engine, box, tyre = car.body, car.engine, car.gearbox, car.tyre
    theta = math.atan(grade)
    rows = []
    for v in speeds_mps:
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"speeds must be finite and >= 0, got {v}")
        force = (
            body.mass_kg
            * GRAVITY_MPS2
            * (math.sin(theta) + tyre.rolling_resistance * math.cos(theta))
            + 0.5 * AIR_DENSITY_KGPM3 * body.drag_coefficient * body.frontal_area_m2 * v * v
        )
        row = {"speed_mps": v, "need_kw": force * v / 1e3}
        for i, ratio in enumerate(box.ratios, start=1):
            omega = v / tyre.radius_m * ratio * box.final_drive
            rpm = omega * 60.0 / (2.0 * math.pi)
            torque = float(np.interp(rpm, engine.map_rpm, engine.full_load_torque_nm))
            ok = rpm <= engine.redline_rpm
            row[f"gear{i}_kw"] = torque * omega * box.efficiency / 1e3 if ok else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _climb_section(grade: float = 0.07) -> str:
    """The report's note on full throttle up a climb, from ``climb_power_table``."""
    t = climb_power_table(grade)
    gears = [c for c in t.columns if c.startswith("gear")]
    rows = []
    for _, r in t.iterrows():
        cells = [f"{r['speed_mps']:.0f}", f"{r['need_kw']:.1f}"]
        for g in gears:
            cells.append("-" if math.isnan(r[g]) else f"{r[g]:.0f} ({r['need_kw'] / r[g]:.0%})")
        rows.append("| " + " | ".join(cells) + " |")
    head = "| speed [m/s] | needed [kW] | " + " | ".join(f"gear {g[4:-3]}" for g in gears) + " |"
    rule = "|" + "---|" * (2 + len(gears))
    share = t["need_kw"] / t[gears].max(axis=1)
    top = t[gears[-1]].to_numpy()
    holds = "can" if share.max() < 1.0 else "cannot always"
    top_fails = t["speed_mps"][top < t["need_kw"].to_numpy()]
    top_note = (
        f"Top gear cannot hold {top_fails.min():.0f}-{top_fails.max():.0f} m/s "
        f"(it gives {np.nanmin(top):.0f}-{np.nanmax(top):.0f} kW there). "
        if top_fails.size
        else ""
    )
    return f"""## Full throttle on a {grade:.0%} climb: what the car needs

Holding {t["speed_mps"].min():.0f}-{t["speed_mps"].max():.0f} m/s on a {grade:.0%} grade takes
{t["need_kw"].min():.0f}-{t["need_kw"].max():.0f} kW at the wheels, {share.min():.0%}-{
        share.max():.0%} of what the best gear gives at full load: the car {holds} hold these
speeds below full throttle. {top_note}A shift schedule of speed and throttle alone goes up
at part throttle into a gear that cannot hold the speed: the car slows, the driver presses, the
gearbox kicks down, and so on. With a driver whose plan ignored the grade, that hunting gave the
full-throttle events on the climbs of issue 9's simulator set, not the power the speed needs.
The gearbox's grade logic now refuses such an upshift (`GearboxParams.grade_reserve_mps2`), and
the human uses at most `HumanParams.max_pull_share` of its car's pull; the `climb` lead counts
full throttle on a {grade:.0%} climb. (Needed: m g (sin + C_rr cos) v + rho C_D A v^3 / 2;
available: full-load torque times engine speed times the driveline efficiency, converter
locked; in brackets needed over available.)

{head}
{rule}
{chr(10).join(rows)}

"""


# ----------------------------------------------------------------------------- metrics


def _entries(flag: np.ndarray) -> int:
    """Number of times ``flag`` turns true."""
    f = np.asarray(flag, bool)
    return int(f[0]) + int(np.count_nonzero(f[1:] & ~f[:-1]))


def _lead_calm(lead_accel: np.ndarray, threshold_mps2: float, window_s: float = 5.0) -> np.ndarray:
    """True where the lead has not braked harder than ``threshold_mps2`` over the last
    ``window_s`` (the ego answering a harsh lead a moment later is not harsh braking)."""
    n = round(window_s / STEP_S)
    harsh = (np.asarray(lead_accel) < threshold_mps2).astype(float)
    recent = np.convolve(harsh, np.ones(n), mode="full")[: harsh.size]
    return recent == 0.0


def metrics(frame: pd.DataFrame) -> dict[str, float]:
    """The normal-driving figures of one run (see the module docstring)."""
    t = frame["time_s"].to_numpy()
    v = frame["speed_mps"].to_numpy()
    a = frame["accel_mps2"].to_numpy()
    gap = frame["gap_m"].to_numpy()
    lead_a = frame["lead_accel_mps2"].to_numpy()
    hours = (t[-1] - t[0] + STEP_S) / 3600.0
    moving = v > 2.0
    headway = np.where(moving, gap / np.maximum(v, 1e-6), np.inf)
    jerk = np.abs(np.diff(a)) / STEP_S
    out: dict[str, float] = {
        "hours": hours,
        "collisions": float(_entries(frame["collision"].to_numpy())),
        "collision_steps": float(frame["collision"].sum()),
        "min_gap_m": float(gap.min()),
        "min_time_headway_s": float(headway.min()),
        "p5_time_headway_s": float(np.percentile(headway[moving], 5)) if moving.any() else math.nan,
        "min_accel_mps2": float(a.min()),
        "max_accel_mps2": float(a.max()),
        "min_lead_accel_mps2": float(lead_a.min()),
    }
    for level in (4.0, 6.0):
        calm = _lead_calm(lead_a, -level)
        out[f"brake_{level:.0f}_per_h"] = _entries((a < -level) & calm) / hours
        out[f"brake_{level:.0f}_all_per_h"] = _entries(a < -level) / hours
    out["full_throttle_per_h"] = _entries(frame["accel_pedal"].to_numpy() >= 0.9) / hours
    for q in (50, 95, 99):
        out[f"jerk_p{q}_mps3"] = float(np.percentile(jerk, q))
    out["false_notices_per_h"] = _entries(frame["reaction"].to_numpy() == "noticed") / hours
    # Stops: the instants the car comes to rest; the largest |acceleration| from 0.1 s to 1 s
    # after each (at rest it should be zero: a spike is the car jolting or rolling back).
    rest = v < 0.05
    stops = np.flatnonzero(rest[1:] & ~rest[:-1]) + 1
    spikes = [np.abs(a[i + 5 : i + 50]).max() for i in stops if i + 5 < a.size]
    out["stops"] = float(len(stops))
    out["max_accel_at_stop_mps2"] = float(max(spikes)) if spikes else 0.0
    return out


def decel_shares(frames: Sequence[pd.DataFrame]) -> dict[str, float]:
    """Share of the moving time spent braking harder than 1, 2, 3, 4 m/s^2."""
    a = np.concatenate(
        [f["accel_mps2"].to_numpy()[f["speed_mps"].to_numpy() > 1.0] for f in frames]
    )
    return {f"below_-{x}": float(np.mean(a < -x)) for x in (1, 2, 3, 4)}


def headway_shares(frames: Sequence[pd.DataFrame]) -> dict[str, float]:
    """Share of the following time (speed > 5 m/s, gap < 100 m) at time headways below 0.5,
    1, 1.5 and 2 s, and the median."""
    hw = np.concatenate(
        [
            (f["gap_m"] / f["speed_mps"]).to_numpy()[
                (f["speed_mps"].to_numpy() > 5.0) & (f["gap_m"].to_numpy() < 100.0)
            ]
            for f in frames
        ]
    )
    out = {f"below_{x}s": float(np.mean(hw < x)) for x in (0.5, 1.0, 1.5, 2.0)}
    out["median_s"] = float(np.median(hw)) if hw.size else math.nan
    return out


# ----------------------------------------------------------------------------- report

REFERENCES = """\
Published figures to compare with (as the sources report them, not re-measured here; each was
found in a stored copy of the publication's abstract or text, named with it; what could not be
found that way is marked "quoted from memory"). Note that loop detectors measure front-to-front
headways; ours are time gaps (bumper to bumper over the follower's speed), shorter by the car's
length over the speed (about 0.2 s at 25 m/s).

Time headway
- Ayres, Li, Schleuning and Young, "Preferred time-headway of highway drivers", IEEE ITSC 2001
  (abstract; loop data of US-101 between San Francisco and Silicon Valley): in rush hour the
  headway varies between 1 and 2 s over a range of speeds; in all traffic conditions a lower
  limit of about 1 s, well under the 3 s recommended by driving manuals (the dissertation's
  three-second rule).
- "Car-following headways on freeways interpreted by the semi-Poisson headway distribution
  model" (abstract; 42,000 headways of one urban freeway lane at 900-2000 veh/h/lane): the
  followers' headways have a mean of 1.32 s and a standard deviation of 0.52 s, the same at
  every flow.
- Zhu et al., "Car-following headways in different driving situations: a naturalistic driving
  study" (abstract; 1,489 car-following events in 60,689 km of naturalistic driving in China):
  the headways are close to lognormal, and longer in slow-speed driving, at night, on surface
  roads and in dense traffic.
- Loulizi, Bichiou and Rakha, "Steady-state car-following time gaps: an empirical study using
  naturalistic driving data" (abstract; 168,053 time gaps of seven drivers): large variation
  within a driver (coefficients of variation up to 63.8 %) and between drivers.
- Vogel, "A comparison of headway and time to collision as safety indicators", Accident
  Analysis & Prevention 35 (2003) 427-433 (abstract and introduction): US driver training says
  no vehicle can be followed safely under 2 s; the share of small headways was about the same
  at every location of the junction studied. (The "median of about 1-1.5 s in dense traffic"
  that an earlier version of this report gave for it was quoted from memory and is not in
  what was found.)

Deceleration
- A thesis on deceleration events in the TeleFOT, OEM and UDRIVE naturalistic data (stored as
  "Detection of the deceleration events", section 4.2.1) reviews the thresholds in use: 0.3 g
  (2.94 m/s^2) for emergency-type braking (Naito et al. 2009, Miyajima et al. 2011), 2 m/s^2
  for comfortable deceleration in normal driving (Wu et al. 2009), 1.96-3.92 m/s^2 in Japan,
  3.0 m/s^2 (ITE) and 3.4 m/s^2 (AASHTO); and most drivers brake harder than 4.5 m/s^2 when
  they must stop for an unexpected object.
- Jansen and Wesseling, "Harsh braking by truck drivers" (UDRIVE, Humanist 2018; abstract):
  harsh braking events taken from 3.0 m/s^2; drivers' event rates are consistent across road
  types for thresholds up to 4.0 m/s^2.
- Hankey, Perez and McClafferty, "Description of the SHRP 2 Naturalistic Database and the
  Crash, Near-Crash, and Baseline Data Sets", VTTI 2016 (abstract): of a dozen trigger
  algorithms run on 5.5 million trips, the longitudinal-deceleration trigger found the largest
  share of valid crashes and near-crashes. (Its threshold, and the 100-Car study's, of about
  0.5-0.65 g are quoted from memory.)
- Emergency braking before real crashes: NHTSA/Volpe, "Description of light-vehicle pre-crash
  scenarios for safety applications based on vehicle-to-vehicle communications" (2013,
  abstract; event data recorders): average effective deceleration over 0.6 g in the
  lead-vehicle-moving and lead-vehicle-decelerating scenarios with braking 2-3 s before the
  crash; an SAE study of lead-vehicle-stopped rear-end crashes (NASS/CDS EDR cases, abstract):
  average braking 0.52 g, begun at a time to collision of 1.1-1.4 s.
- ACC: ISO 15622 limits the deceleration an ACC may command (the scope found says "within its
  limited deceleration capabilities"); the figures of about 3.5 m/s^2 averaged over 2 s and a
  jerk of 2.5 m/s^3, and the ACC field test of Fancher et al. (UMTRI / NHTSA DOT HS 808 849,
  1998: headway settings 1.1-2.0 s, the shorter ones used most), are quoted from memory.

So: everyday braking stays below about 2-3 m/s^2, braking beyond 4 m/s^2 belongs to sudden
stops, and drivers follow at time headways of about 1-2 s (mean about 1.3 s on freeways),
longer at low speed and on surface roads.
"""


def _table(rows: Sequence[dict], columns: Sequence[tuple[str, str, str]]) -> str:
    head = "| " + " | ".join(title for _, title, _ in columns) + " |"
    rule = "|" + "|".join("---" for _ in columns) + "|"
    lines = [head, rule]
    for r in rows:
        cells = []
        for key, _, fmt in columns:
            value = r[key]
            cells.append(value if isinstance(value, str) else format(value, fmt))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _plots(results: Sequence[RunResult], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    for name in dict.fromkeys(r.script for r in results):
        runs = [r for r in results if r.script == name]
        fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
        f0 = runs[0].frame
        axes[0].plot(f0["time_s"], f0["lead_speed_mps"], "k", lw=1.2, label="lead")
        for r in runs[:4]:
            label = f"{r.driver} {r.driver_index}"
            axes[0].plot(r.frame["time_s"], r.frame["speed_mps"], lw=0.8, label=label)
            axes[1].plot(r.frame["time_s"], r.frame["accel_mps2"], lw=0.6)
            axes[2].plot(r.frame["time_s"], r.frame["gap_m"].clip(upper=80), lw=0.8)
        axes[0].set_ylabel("speed [m/s]")
        axes[0].legend(loc="upper right", fontsize=7)
        axes[1].set_ylabel("accel [m/s^2]")
        axes[2].set_ylabel("gap [m] (clipped 80)")
        axes[2].set_xlabel("time [s]")
        fig.suptitle(name)
        fig.tight_layout()
        file = f"{name}.png"
        fig.savefig(out / file, dpi=90)
        plt.close(fig)
        names.append(file)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for driver in DRIVERS:
        frames = [r.frame for r in results if r.driver == driver]
        if not frames:
            continue
        a = np.concatenate([f["accel_mps2"].to_numpy()[f["speed_mps"] > 1.0] for f in frames])
        axes[0].hist(a, bins=np.linspace(-10, 5, 76), density=True, alpha=0.5, label=driver)
        hw = np.concatenate(
            [
                (f["gap_m"] / f["speed_mps"]).to_numpy()[(f["speed_mps"] > 5) & (f["gap_m"] < 100)]
                for f in frames
            ]
        )
        axes[1].hist(hw, bins=np.linspace(0, 5, 51), density=True, alpha=0.5, label=driver)
    axes[0].set_yscale("log")
    axes[0].set_xlabel("acceleration while moving [m/s^2]")
    axes[1].set_xlabel("time headway while following [s]")
    for ax in axes:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "distributions.png", dpi=90)
    plt.close(fig)
    names.append("distributions.png")
    return names


def _run_job(job: tuple[LeadScript, str, int, int]) -> RunResult:
    script, driver, seed, index = job
    return run_script(script, driver, seed, driver_index=index)


def run_check(
    seed: int = 0, humans: int = 4, quick: bool = False, workers: int = 1
) -> list[RunResult]:
    """Every lead with the automatic driver and ``humans`` drivers of population ``seed``, in
    ``workers`` processes (the runs are independent; the order of the results is the same)."""
    jobs = []
    for script in scripts(seed, quick):
        jobs.append((script, "automatic", seed, 0))
        jobs += [(script, "human", seed, i) for i in range(humans)]
    if workers <= 1:
        return [_run_job(job) for job in jobs]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from ua_sumo.drivers.car_model import car_model

    car_model("vehicle")  # measured (or loaded) once here; the workers load it from disk
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        return list(pool.map(_run_job, jobs))


def write_report(results: Sequence[RunResult], out: Path, command: str) -> Path:
    """REPORT.md, metrics.csv and the plots in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for r in results:
        m = metrics(r.frame)
        rows.append({"script": r.script, "driver": r.driver, "index": r.driver_index, **m})
    table = pd.DataFrame(rows)
    table.to_csv(out / "metrics.csv", index=False)
    plots = _plots(results, out)
    per = _table(
        rows,
        [
            ("script", "lead", ""),
            ("driver", "driver", ""),
            ("index", "#", "d"),
            ("collisions", "collisions", ".0f"),
            ("min_gap_m", "min gap [m]", ".1f"),
            ("min_time_headway_s", "min THW [s]", ".2f"),
            ("min_accel_mps2", "min a [m/s^2]", ".2f"),
            ("min_lead_accel_mps2", "lead min a", ".1f"),
            ("brake_4_per_h", "< -4 /h (lead calm)", ".1f"),
            ("brake_6_per_h", "< -6 /h (lead calm)", ".1f"),
            ("full_throttle_per_h", "full throttle /h", ".1f"),
            ("jerk_p95_mps3", "jerk p95", ".1f"),
            ("jerk_p99_mps3", "jerk p99", ".1f"),
            ("false_notices_per_h", "false notices /h", ".1f"),
            ("max_accel_at_stop_mps2", "max abs a at stop", ".2f"),
        ],
    )
    totals = []
    for driver in DRIVERS:
        sub = table[table["driver"] == driver]
        if sub.empty:
            continue
        hours = float(sub["hours"].sum())
        frames = [r.frame for r in results if r.driver == driver]
        calm4 = float((sub["brake_4_per_h"] * sub["hours"]).sum()) / hours
        calm6 = float((sub["brake_6_per_h"] * sub["hours"]).sum()) / hours
        totals.append(
            {
                "driver": driver,
                "hours": hours,
                "collisions": float(sub["collisions"].sum()),
                "brake4": calm4,
                "brake6": calm6,
                "full": float((sub["full_throttle_per_h"] * sub["hours"]).sum()) / hours,
                "notices": float((sub["false_notices_per_h"] * sub["hours"]).sum()) / hours,
                **{f"d_{k}": v for k, v in decel_shares(frames).items()},
                **{f"h_{k}": v for k, v in headway_shares(frames).items()},
            }
        )
    total_table = _table(
        totals,
        [
            ("driver", "driver", ""),
            ("hours", "hours", ".2f"),
            ("collisions", "collisions", ".0f"),
            ("brake4", "< -4 /h (lead calm)", ".2f"),
            ("brake6", "< -6 /h (lead calm)", ".2f"),
            ("full", "full throttle /h", ".2f"),
            ("notices", "false notices /h", ".2f"),
        ],
    )
    dist_table = _table(
        totals,
        [
            ("driver", "driver", ""),
            ("d_below_-1", "a < -1", ".3f"),
            ("d_below_-2", "a < -2", ".3f"),
            ("d_below_-3", "a < -3", ".4f"),
            ("d_below_-4", "a < -4", ".4f"),
            ("h_below_0.5s", "THW < 0.5 s", ".3f"),
            ("h_below_1.0s", "THW < 1 s", ".3f"),
            ("h_below_1.5s", "THW < 1.5 s", ".3f"),
            ("h_median_s", "median THW [s]", ".2f"),
        ],
    )
    text = f"""# Normal driving check

Command: `{command}`

Both drivers on the full vehicle (`make_plant("vehicle")`) behind scripted leads, through the
one loop (`ua_sumo.sim.loop`, `LeadTraceWorld`), no faults. Targets: no collisions, no false
UA notices, harsh braking only in answer to a harsh lead ("lead calm": the lead did not brake
harder than the threshold within the 5 s before).

Leads: {"; ".join(dict.fromkeys(r.script for r in results))}.

## Totals

{total_table}

## Per run

{per}

## Distributions (share of moving time; time headway while following: speed > 5 m/s, gap < 100 m)

{dist_table}

![distributions](distributions.png)

{_climb_section()}{REFERENCES}
## Runs

{chr(10).join(f"![{p}]({p})" for p in plots if p != "distributions.png")}
"""
    path = out / "REPORT.md"
    path.write_text(text)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m ua_sumo.normal_driving", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/normal_driving"))
    parser.add_argument("--seed", type=int, default=0, help="population and stop-and-go seed")
    parser.add_argument("--humans", type=int, default=4, help="human drivers per lead")
    parser.add_argument("--quick", action="store_true", help="shorter leads")
    parser.add_argument("--workers", type=int, default=1, help="processes for the runs")
    args = parser.parse_args(argv)
    if args.humans < 0:
        parser.error("--humans must be >= 0")
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    results = run_check(args.seed, args.humans, args.quick, args.workers)
    command = "python -m ua_sumo.normal_driving " + " ".join(argv if argv is not None else [])
    path = write_report(results, args.out, command.strip())
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
