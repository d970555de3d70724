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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    """Eagerness to return to the inner lane (SUMO lcKeepRight) [-]. For cars 4: with SUMO's
    default 1 the passing lane held 44 % of the traffic at 8 veh/km/lane on flat_hill, with 4
    about 30 %, as on a rural two-lane freeway at low density."""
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
    keep_right=4.0,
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
    """Speed of every background vehicle when it is inserted at the start [m/s] (lowered to
    what the slowest of them may drive on the road, where that is less)."""
    ego_clearance_m: float = 80.0
    """No background vehicle starts closer than this to the ego, either lane [m]."""
    min_speed_factor: float = 0.6
    max_speed_factor: float = 1.4

    def __post_init__(self) -> None:
        if self.density_veh_per_km_lane < 0:
            raise ValueError("traffic.density_veh_per_km_lane must be >= 0")
        for name in ("truck_share", "passing_lane_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"traffic.{name} must be in [0, 1]")


@dataclass(frozen=True, slots=True)
class PlannedVehicle:
    vehicle_id: str
    vclass: str
    s_m: float
    """Start position of the vehicle's front along the road [m]."""
    lane_index: int
    speed_factor: float


def plan_vehicles(
    params: TrafficParams, road_length_m: float, ego_s_m: float, rng: np.random.Generator
) -> list[PlannedVehicle]:
    """Spread the background vehicles over both lanes of the circuit, clear of the ego."""
    total = round(params.density_veh_per_km_lane * road_length_m / 1000.0 * 2)
    n_pass = round(total * params.passing_lane_share)
    plan: list[PlannedVehicle] = []
    usable = road_length_m - 2 * params.ego_clearance_m
    for lane, count in ((0, total - n_pass), (1, n_pass)):
        if count == 0:
            continue
        spacing = usable / count
        if spacing * 0.6 < params.insert_speed_mps + 20.0:
            raise ValueError(
                f"traffic density {params.density_veh_per_km_lane}/km/lane leaves {spacing:.1f} m "
                "per vehicle: too dense to insert"
            )
        jitter = rng.uniform(-0.2, 0.2, count) * spacing
        offsets = params.ego_clearance_m + spacing * (np.arange(count) + 0.5) + jitter
        trucks = rng.random(count) < params.truck_share
        for i in range(count):
            cls = TRUCK if trucks[i] else CAR
            factor = rng.normal(cls.speed_factor_mean, cls.speed_factor_sd)
            factor = float(np.clip(factor, params.min_speed_factor, params.max_speed_factor))
            plan.append(
                PlannedVehicle(
                    vehicle_id=f"bg{lane}_{i:03d}",
                    vclass="truck" if trucks[i] else "car",
                    s_m=float((ego_s_m + offsets[i]) % road_length_m),
                    lane_index=lane,
                    speed_factor=factor,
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
