"""Stand-in driver: IDM car following, a proportional pedal map, and lane keeping.

Used by the episode loop's own tests and as a fast baseline; the dissertation's driver (modified
Gipps, PID pedals, Stackelberg lane changes) lives in the other modules of this package. The
longitudinal law is the Intelligent Driver Model (Treiber et al. 2000); the wanted acceleration
is mapped to the accelerator pedal, or to the brake pedal below ``coast_decel_mps2``, never both.
Steering is a PD law on the lateral offset to the target lane's centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ua_sumo.signals import DriverCommand, PlantOutput, WorldSnapshot


@dataclass(frozen=True, slots=True)
class SimpleFollowerParams:
    """IDM and pedal-map parameters of the stand-in driver."""

    desired_speed_mps: float = 30.0
    """IDM desired speed v0 [m/s]."""
    time_headway_s: float = 1.6
    """IDM safe time headway T [s]."""
    min_gap_m: float = 2.5
    """IDM jam distance s0 [m]."""
    max_accel_mps2: float = 1.5
    """IDM maximum acceleration a [m/s^2]."""
    comfort_decel_mps2: float = 2.0
    """IDM comfortable deceleration b [m/s^2]."""
    pedal_per_accel: float = 0.25
    """Accelerator pedal per m/s^2 of wanted acceleration above coasting [1/(m/s^2)]."""
    brake_per_decel: float = 0.11
    """Brake pedal per m/s^2 of wanted deceleration beyond coasting [1/(m/s^2)]."""
    coast_decel_mps2: float = -0.3
    """Wanted acceleration below which the driver brakes instead of lifting [m/s^2]."""
    lateral_gain_radpm: float = 0.08
    """Steering-wheel angle per metre of lateral error [rad/m]."""
    heading_gain: float = 1.6
    """Steering-wheel angle per radian of heading error [-]."""


class SimpleFollower:
    """Stand-in driver (satisfies ``ua_sumo.components.Driver``)."""

    def __init__(self, params: SimpleFollowerParams | None = None, target_lane: int = 0) -> None:
        self.params = params or SimpleFollowerParams()
        self.target_lane = target_lane

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        self.target_lane = snapshot.lane_index

    def idm_accel(self, speed: float, gap: float | None, leader_speed: float) -> float:
        p = self.params
        free = 1.0 - (speed / p.desired_speed_mps) ** 4
        if gap is None:
            return p.max_accel_mps2 * free
        dv = speed - leader_speed
        s_star = p.min_gap_m + max(
            0.0,
            speed * p.time_headway_s
            + speed * dv / (2 * math.sqrt(p.max_accel_mps2 * p.comfort_decel_mps2)),
        )
        return p.max_accel_mps2 * (free - (s_star / max(gap, 0.1)) ** 2)

    def trace_row(self) -> dict[str, object]:
        return {
            "driver_mode": "idm",
            "driver_desired_speed_mps": self.params.desired_speed_mps,
            "driver_target_lane": self.target_lane,
        }

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        p = self.params
        lead = snapshot.leader
        wanted = self.idm_accel(
            snapshot.pose.speed_mps,
            None if lead is None else lead.gap_m,
            0.0 if lead is None else lead.speed_mps,
        )
        if wanted >= p.coast_decel_mps2:
            accel_pedal = min(1.0, max(0.0, (wanted - p.coast_decel_mps2) * p.pedal_per_accel))
            brake_pedal = 0.0
        else:
            accel_pedal = 0.0
            brake_pedal = min(1.0, (p.coast_decel_mps2 - wanted) * p.brake_per_decel)
        lane_centre = (self.target_lane - 0.5) * snapshot.lane_width_m
        error = lane_centre - snapshot.pose.lateral_m
        steer = p.lateral_gain_radpm * error - p.heading_gain * snapshot.pose.heading_rad
        return DriverCommand(accel_pedal, brake_pedal, max(-1.0, min(1.0, steer)))
