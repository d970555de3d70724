"""Typed messages passed between the components of one 50 Hz step.

The episode runner (``ua_sumo.sim.episode``) wires the components in the order of DESIGN.md:

    WorldSnapshot -> driver -> DriverCommand -> faults -> mitigation -> PlantInput
    -> plant -> PlantOutput -> pose to SUMO -> sensors -> detectors -> trace row

Everything here is plain frozen data with SI units (pedals and throttle are fractions in
[0, 1]; the dissertation writes them in percent). No module here imports SUMO or rerun.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ua_sumo.slots import quick_init as _quick_init

# --------------------------------------------------------------------------- world


@_quick_init
@dataclass(frozen=True, slots=True)
class Neighbour:
    """A background vehicle next to the ego, as SUMO reports it."""

    vehicle_id: str
    gap_m: float
    """Bumper-to-bumper gap along the road [m] (leader: ego front to its rear; follower:
    its front to the ego's rear). SUMO's minGap is not subtracted."""
    speed_mps: float
    accel_mps2: float
    lane_index: int
    """0 = inner (right) lane, 1 = passing (left) lane."""
    length_m: float


@_quick_init
@dataclass(frozen=True, slots=True)
class EgoPose:
    """The ego on the road in road (Frenet) coordinates: what is written into SUMO."""

    s_m: float
    """Arc length of the ego's centre along the road centre line (the SUMO edge shape, between
    the two lanes) [m], counted without wrap-around (it keeps growing on a circuit)."""
    lateral_m: float
    """Offset of the ego's centre to the left of the road centre line [m]
    (-lane_width/2 = inner lane centre, +lane_width/2 = passing lane centre)."""
    heading_rad: float
    """Heading relative to the road direction, counter-clockwise positive [rad]."""
    speed_mps: float
    """Speed of the body along its heading [m/s]."""


@_quick_init
@dataclass(frozen=True, slots=True)
class WorldSnapshot:
    """What the ego's driver and detectors know about the world at the start of a step."""

    time_s: float
    ego_id: str
    pose: EgoPose
    accel_mps2: float
    """Ego longitudinal acceleration of the last step [m/s^2]."""
    lane_index: int
    """Lane of the ego's centre: 0 inner, 1 passing."""
    grade: float
    """Road grade at the ego, rise over run, positive uphill [-] (0.06 = 6 %)."""
    curvature_1pm: float
    """Signed curvature of the road at the ego, positive turning left [1/m]."""
    speed_limit_mps: float
    lane_width_m: float
    leader: Neighbour | None
    """Nearest vehicle ahead in the ego's lane (None: free road within the look-ahead)."""
    follower: Neighbour | None
    adjacent_lane_index: int
    adjacent_leader: Neighbour | None
    adjacent_follower: Neighbour | None
    sumo_speed_mps: float
    """The ego's speed as SUMO reports it (equals ``pose.speed_mps`` when takeover works)."""
    sumo_lane_index: int
    """The ego's lane as SUMO reports it."""


# --------------------------------------------------------------------------- commands


@_quick_init
@dataclass(frozen=True, slots=True)
class DriverCommand:
    """What the driver does with the controls."""

    accel_pedal: float
    """Accelerator pedal position, fraction of travel [0, 1]."""
    brake_pedal: float
    """Brake pedal position, fraction of travel [0, 1]."""
    steering_wheel_rad: float = 0.0
    """Steering-wheel angle, counter-clockwise (left) positive [rad]."""


@_quick_init
@dataclass(frozen=True, slots=True)
class PlantInput:
    """What reaches the vehicle after faults and mitigation have acted on the driver's command."""

    accel_pedal: float
    """Accelerator pedal position the ECU receives (GP_real of eq. 2.16) [0, 1]."""
    brake_pedal: float
    """Brake pedal position [0, 1]."""
    steering_wheel_rad: float
    grade: float
    """Road grade, rise over run, positive uphill [-]."""
    engine_torque_offset_nm: float = 0.0
    """UA as an engine-torque error T_error (eq. 2.17) [N m]."""
    drive_wheel_speed_offset_mps: float = 0.0
    """UA as an instantaneous increase of the drive-wheel speed (eq. 2.14) [m/s]."""
    brake_effectiveness: float = 1.0
    """Factor on the friction-brake torque (eq. 2.15: 0.5 halved, 0 lost) [-]."""
    assist_brake: float = 0.0
    """Extra brake demand independent of the pedal and booster (brake assist), fraction of
    the maximum brake pressure [0, 1]."""
    throttle_limit: float = 1.0
    """Upper bound on the throttle the ECU may open (brake assist cuts engine power) [0, 1]."""

    @staticmethod
    def from_command(cmd: DriverCommand, grade: float) -> PlantInput:
        return PlantInput(cmd.accel_pedal, cmd.brake_pedal, cmd.steering_wheel_rad, grade)


# --------------------------------------------------------------------------- plant


@_quick_init
@dataclass(frozen=True, slots=True)
class PlantOutput:
    """True state of the ego after a step: the 11 sensor channels of section 2.3.4 and more.

    Body-frame velocities use x forward and y to the left (ISO); the dissertation's SAE frame
    has y to the right, so lateral quantities change sign against its equations.
    """

    # The 11 channels of section 2.3.4 (true values, before sensor noise).
    accel_pedal: float
    throttle: float
    """Throttle opening [0, 1]."""
    brake_pedal: float
    steering_wheel_rad: float
    engine_rpm: float
    speed_mps: float
    """Overall velocity, the magnitude of the body velocity [m/s]."""
    yaw_rate_radps: float
    """Counter-clockwise positive [rad/s]."""
    long_accel_mps2: float
    """Longitudinal acceleration dVx/dt - Vy*r of the body [m/s^2] (no gravity component)."""
    vx_mps: float
    vy_mps: float
    vz_mps: float
    """Vertical (earth) velocity, up positive [m/s]."""
    # Powertrain and chassis.
    gear: int
    """Gear engaged (0 neutral, -1 reverse)."""
    engine_torque_nm: float
    wheel_torque_nm: np.ndarray = field(default_factory=lambda: np.zeros(4))
    """Net drive/brake torque on each wheel FL, FR, RL, RR [N m]."""
    tyre_fx_n: np.ndarray = field(default_factory=lambda: np.zeros(4))
    tyre_fy_n: np.ndarray = field(default_factory=lambda: np.zeros(4))
    tyre_fz_n: np.ndarray = field(default_factory=lambda: np.zeros(4))
    brake_torque_nm: float = 0.0
    """Total friction-brake torque on the four wheels [N m]."""
