"""Background traffic: who drives on the circuit, and how their desired speeds drift.

Pure planning code (no SUMO import): the SUMO boundary turns the plan into vehicles.

Section 2.3.2 of the dissertation drives the virtual cars' desired speeds from real freeway data
(Mobile Century, I-880) that change over time. Here each vehicle draws a base desired-speed
factor (SUMO's ``speedFactor``, a multiple of the speed limit) from a truncated normal, and the
factor then drifts as an Ornstein-Uhlenbeck process around that base,

    dF = -(F - F_base) / T_c dt + sigma_F sqrt(2 / T_c) dW,

whose stationary standard deviation is sigma_F and correlation time T_c: a driver who slows
for a while and speeds up again, like the per-vehicle speed traces of a freeway. SUMO's lane
changer (SL2015 with ``lcKeepRight``) overtakes on the passing lane and returns to the inner lane.

Density. Section 2.3.2 notes that UA is most dangerous in dense traffic, so the start plan places
any density from free flow to a standing jam: each lane is a ring of vehicles (and the ego's slot)
whose common speed is the equilibrium speed of SUMO's Krauss car-following model for the lane's
spacing (``equilibrium_gap_m``), capped at the insertion speed of the config. The jam density is
set by the vehicle lengths and minimum gaps (``jam_density_veh_per_km_lane``); a higher density is
refused with that limit named. The triangular equilibrium fundamental diagram that follows from
the same model (``equilibrium_flow_veh_per_h_lane``) is what ``ua_sumo.sim.fundamental`` measures
SUMO's traffic against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True, slots=True)
class VehicleClassParams:
    """One class of background vehicle (SUMO vType attributes)."""

    length_m: float
    width_m: float
    max_accel_mps2: float
    comfort_decel_mps2: float
    emergency_decel_mps2: float
    max_speed_mps: float
    speed_factor_mean: float
    """Mean desired speed over the speed limit [-]."""
    speed_factor_sd: float
    """Standard deviation of the desired-speed factor between vehicles [-]."""
    min_gap_m: float = 2.5
    reaction_time_s: float = 1.0
    """SUMO's tau: the desired time headway of the car-following model [s]."""
    keep_right: float = 1.0
    """Eagerness to return to the inner lane (SUMO lcKeepRight) [-]. For cars 8: at 8
    veh/km/lane on flat_hill the passing lane held 44 % of the traffic with SUMO's default 1,
    about 30 % with 4 while the drivers' slowdowns were redrawn every action step; with them
    held 1 s (``TrafficParams.imperfection_step_s``) more drivers pass: 41 % with 4, 39.5 %
    with 6, 38 % with 8 (median time in the passing lane 42, 37, 31.5 s)."""
    vclass: str = "passenger"


CAR = VehicleClassParams(
    length_m=4.7,
    width_m=1.8,
    max_accel_mps2=2.6,
    comfort_decel_mps2=4.5,
    emergency_decel_mps2=9.0,
    max_speed_mps=55.0,
    speed_factor_mean=1.0,
    speed_factor_sd=0.10,
    keep_right=8.0,
)
"""A passenger car (SUMO's default passenger vType, speeds spread as on a freeway)."""

TRUCK = VehicleClassParams(
    length_m=12.0,
    width_m=2.5,
    max_accel_mps2=1.1,
    comfort_decel_mps2=4.0,
    emergency_decel_mps2=7.0,
    max_speed_mps=25.0,
    speed_factor_mean=0.85,
    speed_factor_sd=0.05,
    min_gap_m=3.0,
    keep_right=3.0,
    vclass="truck",
)
"""A heavy truck (SUMO's truck vType, capped at 90 km/h)."""


@dataclass(frozen=True, slots=True)
class TrafficParams:
    """Background traffic on the two-lane circuit."""

    density_veh_per_km_lane: float = 8.0
    """Vehicles per km per lane at the start [1/km]."""
    truck_share: float = 0.1
    """Fraction of trucks among the background vehicles [-]."""
    passing_lane_share: float = 0.35
    """Fraction of vehicles that start in the passing lane [-]."""
    speed_drift_sd: float = 0.06
    """Stationary standard deviation of each vehicle's desired-speed drift [-]."""
    speed_drift_time_s: float = 60.0
    """Correlation time of the desired-speed drift [s]."""
    speed_update_s: float = 1.0
    """How often the desired speeds are updated in SUMO [s]."""
    insert_speed_mps: float = 20.0
    """Highest speed of the background vehicles when they are inserted at the start [m/s].
    Each lane starts at one speed: this, or the car-following equilibrium speed of the lane's
    density where that is lower, or what the slowest vehicle in the lane may drive."""
    ego_clearance_m: float = 80.0
    """Room kept around the ego's start, either lane, where the density leaves it: no
    background vehicle's front closer than this to the ego's centre [m]. In dense traffic the
    ego gets the equilibrium gaps of its slot in the queue instead."""
    min_speed_factor: float = 0.6
    max_speed_factor: float = 1.4
    car_follow_model: Literal["KraussPS", "Krauss"] = "KraussPS"
    """SUMO car-following model of the background vehicles: ``KraussPS`` feels the grade (trucks
    slow on a climb); plain ``Krauss`` ignores it but steps dense traffic faster (1,700
    vehicles at 80 % of jam density on oval_climb, 0.1 s steps: 17 against 57 ms per step
    without sublanes, 58 against 143 with; ``benchmarks/bench_density.py`` at 0.02 s steps:
    70 against 92 ms per tick at 100 veh/km/lane). Both keep the same safe gap, so the
    insertion plan holds for either."""

    imperfection: float = 0.7
    """SUMO's Krauss ``sigma``, the drivers' imperfection [0, 1]: below its safe speed a driver
    slows at random by up to ``imperfection`` x its acceleration, held for
    ``imperfection_step_s``."""
    imperfection_step_s: float = 1.0
    """SUMO's ``sigmaStep``: how long one random slowdown is held [s]. Redrawn every 0.2-s
    action step (SUMO's default) the slowdowns average out: with sigma 0.5 the waves above the
    critical density stayed at 0.2-0.5 m/s. Held for 1 s (as with SUMO's classic 1-s step),
    measured on oval_climb (``ua_sumo.sim.fundamental``, 60 s settling, 240 s sampled, seed 1):

    | sigma | flow at 27 /km/lane | at 40 /km/lane: amplitude, stopped | at 60: amplitude, stopped |
    |---|---|---|---|
    | 0.5 | | 1.8 m/s, 0 % | |
    | 0.6 | 2,030 veh/h/lane | 2.8 m/s, 0 % | 1.8 m/s, 0 % |
    | 0.65 | 2,010 | 2.5 m/s, 0 % | |
    | 0.7 | 1,871 | | 3.0 m/s, 1.9 % |
    | 0.75 | 1,708 (broken down) | 7.0 m/s, 0.9 % | |
    | 1.0 | | 8.5 m/s, 11.6 % (1,176 veh/h/lane) | |

    0.7 keeps the flow at the critical density in the freeway band (1,800-2,400 veh/h/lane,
    ``ua_sumo.sim.fundamental.REFERENCES``) and lets vehicles stop in the waves of a dense
    queue; 0.75 and more break the flow down at the critical density already. No collision in
    any of these runs."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.imperfection <= 1.0:
            raise ValueError(f"traffic.imperfection must be in [0, 1], got {self.imperfection}")
        if not (math.isfinite(self.imperfection_step_s) and self.imperfection_step_s > 0):
            raise ValueError(
                f"traffic.imperfection_step_s must be > 0, got {self.imperfection_step_s}"
            )
        if self.density_veh_per_km_lane < 0:
            raise ValueError("traffic.density_veh_per_km_lane must be >= 0")
        if self.car_follow_model not in ("KraussPS", "Krauss"):
            raise ValueError(
                "traffic.car_follow_model must be KraussPS or Krauss, "
                f"got {self.car_follow_model!r}"
            )
        for name in ("truck_share", "passing_lane_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"traffic.{name} must be in [0, 1]")


def vtype_imperfection_xml(params: TrafficParams) -> str:
    """The vType attributes of the drivers' imperfection (``TrafficParams.imperfection``), for
    the SUMO boundary to put in every background vType."""
    return f'sigma="{params.imperfection}" sigmaStep="{params.imperfection_step_s}"'


@dataclass(frozen=True, slots=True)
class PlannedVehicle:
    vehicle_id: str
    vclass: str
    s_m: float
    """Start position of the vehicle's front along the road [m]."""
    lane_index: int
    speed_factor: float
    speed_mps: float
    """Insertion speed [m/s]."""


# ---------------------------------------------------------------- the car-following equilibrium

_INSERT_GAP_MARGIN_M = 0.1
"""Extra net gap per vehicle at insertion [m]: the equilibrium gap is SUMO's insertion limit
exactly, and positions on the network are rounded to 1 cm."""


def jam_spacing_m(cls: VehicleClassParams) -> float:
    """Front-to-front distance taken by one standing vehicle of ``cls`` in a queue [m]."""
    return cls.length_m + cls.min_gap_m


def equilibrium_gap_m(
    speed_mps: float, follower: VehicleClassParams, leader_decel_mps2: float
) -> float:
    """Net gap at which SUMO's Krauss follower holds ``speed_mps`` behind a leader driving as
    fast [m] (the gap SUMO measures: leader's back to follower's front, less the follower's
    minGap).

    Krauss keeps a gap from which the follower, after its reaction time tau, can stop behind a
    leader that brakes at once: g + v^2 / (2 b_l) = v tau + v^2 / (2 b_f). SUMO credits the leader
    with braking at max(b_f, b_l), so the square term counts only where the follower brakes the
    weaker (a truck behind a car): g = v tau + v^2 / 2 (1 / b_f - 1 / max(b_f, b_l)).
    SUMO's discrete (Euler) stopping distances each fall short of these by about v dt / 2, which
    cancels. Checked against libsumo's ``getFollowSpeed`` fixed point in the tests.
    """
    b_f = follower.comfort_decel_mps2
    b_l = max(b_f, leader_decel_mps2)
    return speed_mps * follower.reaction_time_s + 0.5 * speed_mps**2 * (1.0 / b_f - 1.0 / b_l)


def equilibrium_speed_mps(
    gap_m: float, follower: VehicleClassParams, leader_decel_mps2: float
) -> float:
    """The speed at which a net gap of ``gap_m`` is the Krauss equilibrium gap (inverse of
    ``equilibrium_gap_m``; the desired speed caps it in traffic) [m/s]."""
    if gap_m <= 0.0:
        return 0.0
    b_f = follower.comfort_decel_mps2
    a = 0.5 * (1.0 / b_f - 1.0 / max(b_f, leader_decel_mps2))
    tau = follower.reaction_time_s
    if a == 0.0:
        return gap_m / tau
    return 2.0 * gap_m / (tau + math.sqrt(tau * tau + 4.0 * a * gap_m))


def _mix(params: TrafficParams) -> tuple[tuple[float, VehicleClassParams], ...]:
    return ((1.0 - params.truck_share, CAR), (params.truck_share, TRUCK))


def _mean_spacing_and_tau(params: TrafficParams) -> tuple[float, float]:
    """Mean jam spacing [m] and reaction time [s] of the car/truck mix."""
    mix = _mix(params)
    return (
        sum(share * jam_spacing_m(c) for share, c in mix),
        sum(share * c.reaction_time_s for share, c in mix),
    )


def jam_density_veh_per_km_lane(params: TrafficParams) -> float:
    """Vehicles per km of one lane standing bumper to bumper, minimum gaps kept [1/km]: 1000 over
    the mean jam spacing of the car/truck mix (138.9 for cars alone, 125.3 with 10 % trucks)."""
    return 1000.0 / _mean_spacing_and_tau(params)[0]


def free_speed_mps(params: TrafficParams, speed_limit_mps: float) -> float:
    """Mean desired speed of the mix on a road with ``speed_limit_mps`` [m/s]."""
    return sum(
        share * min(c.speed_factor_mean * speed_limit_mps, c.max_speed_mps)
        for share, c in _mix(params)
    )


def equilibrium_flow_veh_per_h_lane(
    density_veh_per_km_lane: float, params: TrafficParams, speed_limit_mps: float
) -> float:
    """Flow of the homogeneous Krauss equilibrium at a density (the triangular fundamental
    diagram: free branch q = rho v_free, congested branch q = (1 - rho l_jam) / tau) [veh/h].

    Approximate for the mix: it uses the mean jam spacing and reaction time, drops the square
    term of a truck behind a car, and ignores SUMO's random dawdling (sigma), which lowers the
    flow that SUMO traffic actually carries.
    """
    rho = density_veh_per_km_lane / 1000.0
    if rho <= 0.0:
        return 0.0
    spacing, tau = _mean_spacing_and_tau(params)
    speed = min(free_speed_mps(params, speed_limit_mps), max(0.0, (1.0 / rho - spacing) / tau))
    return 3600.0 * rho * speed


def congested_wave_speed_mps(params: TrafficParams) -> float:
    """Slope of the congested branch of ``equilibrium_flow_veh_per_h_lane``, the speed at which
    kinematic waves travel in the queue [m/s]: minus the mean jam spacing over the mean reaction
    time (-7.98 m / 1 s with 10 % trucks, -29 km/h)."""
    spacing, tau = _mean_spacing_and_tau(params)
    return -spacing / tau


def critical_density_veh_per_km_lane(params: TrafficParams, speed_limit_mps: float) -> float:
    """Density where the two branches of ``equilibrium_flow_veh_per_h_lane`` meet [1/km]."""
    spacing, tau = _mean_spacing_and_tau(params)
    return 1000.0 / (free_speed_mps(params, speed_limit_mps) * tau + spacing)


# ---------------------------------------------------------------- the start plan


@dataclass(frozen=True, slots=True)
class EgoSlot:
    """What the plan keeps room for: the ego, at the start, in either lane."""

    length_m: float = 4.8
    min_gap_m: float = 2.5
    decel_mps2: float = 9.0
    """The braking SUMO's followers credit the ego with (its real maximum) [m/s^2]."""


def _lane_counts(params: TrafficParams, total: int, lane_length_m: float, limit: float):
    """Inner- and passing-lane counts: the passing lane gets its share, and more once the inner
    lane would pass the critical density (drivers keep right only while the right lane flows;
    near capacity both lanes fill alike)."""
    n_pass = round(total * params.passing_lane_share)
    n_crit = math.floor(critical_density_veh_per_km_lane(params, limit) * lane_length_m / 1000.0)
    n_inner = min(total - n_pass, max(math.ceil(total / 2), n_crit))
    return n_inner, total - n_inner


def _lane_layout(
    classes: list[VehicleClassParams],
    jitter: np.ndarray,
    params: TrafficParams,
    road_length_m: float,
    ego: EgoSlot,
    speed_cap_mps: float,
) -> tuple[np.ndarray, float]:
    """Fronts (ahead of the ego's centre, in order) and the common insertion speed of one lane.

    The lane is a ring of the ego's slot and the vehicles in order. The speed is the Krauss
    equilibrium of the ring: the v at which the equilibrium gaps of every follower/leader pair
    (``equilibrium_gap_m``) and the jam spacings fill the lane exactly, capped at
    ``speed_cap_mps``. Slack left under the cap goes first to the ego's clearance (up to
    ``ego_clearance_m`` between the ego's centre and the nearest fronts), then evenly to all the
    gaps (the ego's included), with the seeded jitter moving vehicles inside their own slack only.
    """
    n = len(classes)
    lengths = np.array([ego.length_m] + [c.length_m for c in classes])
    min_gaps = np.array([ego.min_gap_m] + [c.min_gap_m for c in classes])
    decels = np.array([CAR.comfort_decel_mps2] + [c.comfort_decel_mps2 for c in classes])
    taus = np.array([CAR.reaction_time_s] + [c.reaction_time_s for c in classes])
    # SUMO's followers judge the ego by its real braking, the ego is judged as a car.
    leader_decels = np.roll(decels, -1)
    leader_decels[-1] = ego.decel_mps2
    square = 0.5 * (1.0 / decels - 1.0 / np.maximum(decels, leader_decels))
    fixed = float(np.sum(lengths + min_gaps))
    room = road_length_m - fixed
    if room < 0.0:
        raise ValueError(
            f"traffic density {params.density_veh_per_km_lane}/km/lane does not fit: "
            f"{n} vehicles of this draw need {fixed:.0f} m standing bumper to bumper on a "
            f"{road_length_m:.0f} m lane (jam density "
            f"{jam_density_veh_per_km_lane(params):.1f}/km/lane)"
        )
    # The margin shrinks only where a lane at its jam density has no room for it.
    margin = min(_INSERT_GAP_MARGIN_M, room / (n + 1))
    room -= (n + 1) * margin
    # sum(G_i(v)) = room, G_i(v) = tau_i v + square_i v^2: one quadratic for the whole ring.
    a, b = float(square.sum()), float(taus.sum())
    v_eq = room / b if a == 0.0 else 2.0 * room / (b + math.sqrt(b * b + 4.0 * a * room))
    speed = min(v_eq, speed_cap_mps)
    gaps = taus * speed + square * speed**2 + margin
    slack = road_length_m - float(np.sum(lengths + min_gaps + gaps))
    # Clearance around the ego: its centre to the front of the first vehicle ahead, and to the
    # front of the last one behind (that one's gap is gaps[-1]).
    ahead_now = 0.5 * ego.length_m + min_gaps[0] + gaps[0] + lengths[1]
    want_ahead = max(0.0, params.ego_clearance_m - ahead_now)
    want_behind = max(0.0, params.ego_clearance_m - (0.5 * ego.length_m + min_gaps[-1] + gaps[-1]))
    want = want_ahead + want_behind
    share = min(1.0, slack / want) if want > 0.0 else 0.0
    extra_ahead, extra_behind = want_ahead * share, want_behind * share
    slack -= extra_ahead + extra_behind
    # The rest evenly over all n + 1 gaps, the ego's two included: in light traffic the ego
    # sits in a gap like any other (not at the clearance with a platoon spread behind it).
    inner = slack / (n + 1)
    gaps += inner
    gaps[0] += extra_ahead
    gaps[-1] += extra_behind
    # fronts: ego's centre + half the ego + its gap + each vehicle in turn.
    backs = np.empty(n)
    fronts = np.empty(n)
    pos = 0.5 * ego.length_m + min_gaps[0] + gaps[0]
    for i in range(n):
        backs[i] = pos
        fronts[i] = pos + lengths[i + 1]
        pos = fronts[i] + min_gaps[i + 1] + gaps[i + 1]
    spacing = road_length_m / (n + 1)
    amp = min(0.2 * spacing, 0.5 * inner)
    shift = jitter / 0.2 * amp
    if n:
        shift[0] = max(shift[0], 0.0)  # never into the ego's clearance
        shift[-1] = min(shift[-1], 0.0)
    return fronts + shift, speed


def plan_vehicles(
    params: TrafficParams,
    road_length_m: float,
    ego_s_m: float,
    rng: np.random.Generator,
    *,
    speed_limit_mps: float,
    ego: EgoSlot | None = None,
) -> list[PlannedVehicle]:
    """Spread the background vehicles over both lanes of the circuit around the ego's slot, at
    the speed that the density allows (``_lane_layout``).

    Any density from zero to the jam density (``jam_density_veh_per_km_lane``) is placed; a
    higher one is refused with the limit named. Insertion speeds are capped by
    ``insert_speed_mps`` and, per lane, by 98 % of what the slowest vehicle in it may drive on a
    road with ``speed_limit_mps`` (SUMO refuses a vehicle inserted faster than that).
    """
    ego = ego or EgoSlot()
    jam = jam_density_veh_per_km_lane(params)
    if params.density_veh_per_km_lane > jam:
        raise ValueError(
            f"traffic density {params.density_veh_per_km_lane}/km/lane is above the jam density "
            f"{jam:.1f}/km/lane of this mix (bumper to bumper with minimum gaps: car "
            f"{jam_spacing_m(CAR):.1f} m, truck {jam_spacing_m(TRUCK):.1f} m, "
            f"{100 * params.truck_share:.0f} % trucks): too dense to insert"
        )
    total = round(params.density_veh_per_km_lane * road_length_m / 1000.0 * 2)
    plan: list[PlannedVehicle] = []
    counts = _lane_counts(params, total, road_length_m, speed_limit_mps)
    for lane, count in zip((0, 1), counts, strict=True):
        if count == 0:
            continue
        jitter = rng.uniform(-0.2, 0.2, count)
        trucks = rng.random(count) < params.truck_share
        classes = [TRUCK if t else CAR for t in trucks]
        factors = []
        for cls in classes:
            factor = rng.normal(cls.speed_factor_mean, cls.speed_factor_sd)
            factors.append(float(np.clip(factor, params.min_speed_factor, params.max_speed_factor)))
        slowest = min(
            min(f * speed_limit_mps, c.max_speed_mps) for f, c in zip(factors, classes, strict=True)
        )
        cap = min(params.insert_speed_mps, 0.98 * slowest)
        fronts, speed = _lane_layout(classes, jitter, params, road_length_m, ego, cap)
        for i in range(count):
            plan.append(
                PlannedVehicle(
                    vehicle_id=f"bg{lane}_{i:03d}",
                    vclass="truck" if trucks[i] else "car",
                    s_m=float((ego_s_m + fronts[i]) % road_length_m),
                    lane_index=lane,
                    speed_factor=factors[i],
                    speed_mps=speed,
                )
            )
    return plan


def drift_speed_factors(
    factors: np.ndarray,
    base: np.ndarray,
    params: TrafficParams,
    dt_s: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """One exact Ornstein-Uhlenbeck step of the desired-speed factors over ``dt_s``."""
    decay = math.exp(-dt_s / params.speed_drift_time_s)
    noise = params.speed_drift_sd * math.sqrt(1.0 - decay * decay)
    new = base + (factors - base) * decay + noise * rng.standard_normal(factors.shape)
    return np.clip(new, params.min_speed_factor, params.max_speed_factor)
