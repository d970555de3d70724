"""The rational adaptive copy of the ego (section 3.4, Fig. 3.17-3.18).

"An adaptive driver model was combined with the simplified vehicle model to predict the future
positions of this vehicle." The copy is a second, rational driver in the ego's place, driving a
second car of its own:

* longitudinal: the ACC-like model of eq. 3.9 (``ua_sumo.drivers.acc``), free speed from the
  desired-speed estimator of eq. 3.30-3.31 fed by the car's measured speed;
* lateral: the lane-change decisions of the Stackelberg game (eq. 3.10-3.28) and the steering of
  ``ua_sumo.drivers.lane_change``, with the estimated aggressiveness q of the ego's driver as its
  own (that is what makes the copy adaptive, Fig. 3.18);
* the car: the single-track model of eq. 3.1-3.8 (``ua_sumo.vehicle.single_track``), one RK4 step
  per 50 Hz tick, its heading and offset carried along the road by the curvilinear kinematics of
  ``ua_sumo.sim.pose`` (the road's curvature and grade are map data).

It sees the world only through the surround sensor (``ua_sumo.sensors.neighbours``): the sensed
cars are placed relative to the copy's own position (the car's sensed position plus the range),
so a copy that falls behind the real car sees a longer gap to the same leader, and a copy in the
other lane than the car sees the car's adjacent-lane cars as its own lane's.

Readings and choices (the dissertation does not give them):

* The ACC's force F_x = m a (eq. 3.2's input) gets a feed-forward of the car's air drag (2.22) and
  of the grade: the rational driver knows the resistance of its car, so in steady driving the copy
  holds its speed instead of decaying until the PID's slow integral catches up.
* Car following keeps the driver's own headway, estimated like the desired speed (3.30-3.31,
  ``desired_speed.update_headway``), not eq. 3.9's 3 s (our addition: the humans of the
  circuits follow at 1-2.5 s, and a copy keeping 3 s fell behind whenever a leader appeared);
  the modes still switch at t0 and t0 + t_eps (Fig. 3.4). ``RationalParams.headway=None``
  is the model as printed.
* At a switch between free driving and car following the lower PID goes on from its last
  command (a bumpless transfer, our addition, ``RationalParams.bumpless_mode_switch``).
* The copy's vehicle state is reset to the measured state every window (``reset_to``); its driver
  state (ACC mode and integral, the lateral driver's manoeuvre) carries on across a reset, except
  that a lateral driver in another lane than the car is restarted in the car's lane. So a copy
  that is the same model as the real driver stays the real driver exactly (tested), instead of
  losing its integral every 3 s.

``RationalDriver`` is the same model as a ``Driver`` of the loop on a ``SingleTrackPlant``, with the
plant's pedal map inverted so that the plant gets the copy's F_x: the faithful driver of the tests.

The detector runs the copy's step compiled (``detect._rational_kernel``, with
``ModelBasedCore``): this module's Python, with ``drivers.lane_change``, ``drivers.acc`` and
``drivers.desired_speed``, is its reference, written out there operation for operation. A change
here must be made there too (``tests/detect/test_rational_kernel.py`` runs both in lockstep and
fails on any difference).
"""

from __future__ import annotations

import collections
import functools
import math
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2, STEP_S
from ua_sumo.drivers.acc import AccParams, AccState, Mode, acc_step
from ua_sumo.drivers.desired_speed import (
    DesiredSpeedParams,
    DesiredSpeedState,
    HeadwayParams,
    initial_desired_speed,
    initial_headway,
    update_desired_speed,
    update_headway,
)
from ua_sumo.drivers.lane_change import LateralDriver, LateralParams
from ua_sumo.sensors.neighbours import (
    LocaliserParams,
    NeighbourReading,
    NeighbourSensor,
    NeighbourSensorParams,
)
from ua_sumo.signals import DriverCommand, EgoPose, Neighbour, PlantOutput, WorldSnapshot
from ua_sumo.sim.pose import advance_pose
from ua_sumo.vehicle._jit import njit
from ua_sumo.vehicle.single_track import SingleTrackParams, SingleTrackState, derivatives


@dataclass(frozen=True, slots=True)
class RationalParams:
    """The rational driver model and the car it drives."""

    acc: AccParams = field(default_factory=AccParams)
    """Longitudinal ACC-like model (eq. 3.9, Fig. 3.4-3.5)."""
    lateral: LateralParams = field(default_factory=LateralParams)
    """Lane-change game and steering (section 3.3.2)."""
    desired: DesiredSpeedParams = field(default_factory=DesiredSpeedParams)
    """Desired-speed estimator (eq. 3.30-3.31)."""
    headway: HeadwayParams | None = field(default_factory=HeadwayParams)
    """Estimator of the driver's following headway, made like 3.30-3.31 (our addition); the
    ACC keeps the estimate in car following. None: eq. 3.9's t0 as printed."""
    bumpless_mode_switch: bool = True
    """When the ACC switches between free driving and car following (Fig. 3.4) its lower PID
    goes on from its last command instead of jumping (our addition; a bumpless transfer). The
    desired speed steps there, from the free speed to the follower's or back, by up to the gap
    between the desired-speed estimate and the car's speed: with the integral the bumpless reset
    set against the free error (the car at 21 m/s, the estimate at 29), a leader appearing at
    2 s made the copy brake at -6 m/s^2 while the human braked at -1 (normal driving, model
    report). False: the PID as printed."""
    vehicle: SingleTrackParams = field(default_factory=SingleTrackParams)
    """The single-track car (eq. 3.1-3.8)."""
    dt_s: float = STEP_S
    """Step of the model [s]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError(f"RationalParams.dt_s must be > 0, got {self.dt_s}")


@dataclass(frozen=True, slots=True)
class MeasuredState:
    """The real car's state as the sensors give it (what the copy is reset to)."""

    s_m: float
    lateral_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float


class _Body:
    """The two plant values the lateral driver reads (``PlantOutput.vx_mps``, ``vy_mps``);
    one per model, refilled every step (the lateral driver keeps no reference to it)."""

    __slots__ = ("vx_mps", "vy_mps")

    def __init__(self) -> None:
        self.vx_mps = 0.0
        self.vy_mps = 0.0


def place_neighbours(
    nb: NeighbourReading, car_speed_mps: float, own_s_m: float, own_lane: int, ego_len_m: float
) -> tuple[Neighbour | None, Neighbour | None, Neighbour | None, Neighbour | None]:
    """(leader, follower, adjacent leader, adjacent follower) of a car at ``own_s_m`` in lane
    ``own_lane``, built from the sensed targets (nearest per lane and side wins, the first of
    equals). A leader of the car that the copy has passed is behind the copy, and the reverse."""
    # Slots in the order of the result: own lane ahead, own lane behind, other lane ahead, ...
    # Each slot's nearest target is found first, its ``Neighbour`` built once at the end.
    best: list = [None, None, None, None]
    s_m = nb.s_m
    for car, ahead in ((nb.leader, True), (nb.follower, False), (nb.adjacent_leader, True),
                       (nb.adjacent_follower, False)):  # fmt: skip
        if not car.valid:
            continue
        half = 0.5 * (ego_len_m + car.length_m)
        if ahead:
            centre = s_m + car.range_m + half
            speed = car_speed_mps + car.range_rate_mps
        else:
            centre = s_m - car.range_m - half
            speed = car_speed_mps - car.range_rate_mps
        # Bumper gap to the copy, on whichever side of it the target now is.
        forward = centre >= own_s_m
        gap = centre - half - own_s_m if forward else own_s_m - (centre + half)
        k = (0 if car.lane == own_lane else 2) + (0 if forward else 1)
        old = best[k]
        if old is None or gap < old[0]:
            best[k] = (gap, speed, car)
    return (  # an empty slot (None) stays None
        best[0] and _neighbour(best[0]), best[1] and _neighbour(best[1]),
        best[2] and _neighbour(best[2]), best[3] and _neighbour(best[3]),
    )  # fmt: skip


def _neighbour(found: tuple) -> Neighbour:
    """The ``Neighbour`` of ``place_neighbours``' (gap, speed, sensed car) of a slot."""
    gap, speed, car = found
    return Neighbour(
        _track_id(car.track), gap, max(speed, 0.0), car.accel_mps2, car.lane, car.length_m
    )


@functools.lru_cache(maxsize=4096)
def _track_id(track: int) -> str:
    """The vehicle id of a sensed track (built once per track, not every step)."""
    return f"track{track}"


@dataclass(frozen=True, slots=True)
class RoadInfo:
    """Map data at the ego: static road geometry, not a measurement of any car."""

    grade: float
    curvature_1pm: float
    speed_limit_mps: float
    lane_width_m: float

    @staticmethod
    def of(snapshot: WorldSnapshot) -> RoadInfo:
        return RoadInfo(
            snapshot.grade, snapshot.curvature_1pm, snapshot.speed_limit_mps, snapshot.lane_width_m
        )


class Decision(NamedTuple):
    """What the rational driver does in one step (an immutable named tuple: one is built every
    50 Hz step, in a third of a frozen dataclass's time)."""

    force_n: float
    """Longitudinal tyre force F_x (eq. 3.2's input) [N]."""
    delta_rad: float
    """Road-wheel steering angle [rad]."""
    steering_wheel_rad: float
    mode: Mode
    lane_change: bool
    """The driver is changing lanes this step."""


class RationalModel:
    """The rational driver's decisions with their state: ACC-like longitudinal model, lateral
    game and steering, desired-speed estimator. ``decide`` is the one step both the copy and the
    faithful ``RationalDriver`` use."""

    def __init__(self, params: RationalParams, q: float = 0.0) -> None:
        self.params = params
        self.lateral = LateralDriver(params.lateral, q, np.random.default_rng(0))
        self.acc = AccState()
        self.desired: DesiredSpeedState | None = None
        self.headway: DesiredSpeedState | None = None
        """The headway queue (``desired_speed.update_headway``), None without the estimate."""
        self.align_accel_mps2: float | None = None
        """When set, the next step's lower PID starts bumpless at this acceleration."""
        self._last_command_mps2: float | None = None
        """The ACC's last commanded acceleration (for the bumpless mode switch)."""
        self._body = _Body()
        v = params.vehicle
        self._half_rho_a = 0.5 * AIR_DENSITY_KGPM3 * v.drag_area_m2
        self._mg = v.mass_kg * GRAVITY_MPS2
        self._slope_grade = math.nan
        """The grade whose slope force ``_slope_n`` holds (NaN: none yet; NaN != NaN)."""
        self._slope_n = 0.0

    def _align(self, speed: float, free: float, gap: float | None, lead_v: float | None) -> None:
        """Bumpless start of the lower PID (Fig. 3.5): its integral set so that the command
        equals the measured acceleration (the PID's output of the car's own driver, within
        the car's limits); used once, at the copy's reset."""
        p = self.params.acc
        target = self.align_accel_mps2
        self.align_accel_mps2 = None
        if not math.isfinite(target) or p.ki_per_s2 <= 0.0:
            return
        target = min(max(target, -p.max_decel_mps2), p.max_accel_mps2)
        dry, out = acc_step(self.acc, p, self.params.dt_s, speed, free, gap, lead_v, self._th())
        error = out.desired_speed_mps - speed
        integral = (target - p.kp_per_s * error) / p.ki_per_s2
        self.acc = AccState(self.acc.mode, integral, error)
        del dry

    def _th(self) -> float | None:
        """The headway the ACC keeps in car following (None: its own t0)."""
        return self.headway.estimate_mps if self.headway is not None else None

    def start(self, snapshot: WorldSnapshot | CopySnapshot) -> None:
        self.acc = AccState()
        self._last_command_mps2 = None
        self.lateral.reset(snapshot)
        self.desired = initial_desired_speed(
            snapshot.speed_limit_mps, self.params.desired, snapshot.time_s
        )
        hp = self.params.headway
        self.headway = initial_headway(hp, snapshot.time_s) if hp is not None else None

    def decide(
        self,
        snapshot: WorldSnapshot | CopySnapshot,
        vx_mps: float,
        vy_mps: float,
        car_speed_mps: float,
        car_headway: tuple[float, float] = (math.inf, math.nan),
    ) -> Decision:
        """One step from ``snapshot`` (the driver's own pose and sensed neighbours);
        ``car_speed_mps`` is the real car's measured speed, which the desired-speed estimator
        records (eq. 3.30: "the velocities of the car"), ``car_headway`` the real car's
        measured (time headway, range rate) to its own-lane leader (``car_headway``), which
        the headway estimator records."""  # fmt: skip
        p = self.params
        desired = self.desired
        if desired is None:
            raise RuntimeError("RationalModel.start must be called before decide")
        time_s = snapshot.time_s
        finite_t = time_s - time_s == 0.0
        hw = self.headway
        # The estimators' updates return their state unchanged until a sample is due (all but
        # one step in 50 and 150): called only then, or to raise on a non-finite input.
        if hw is not None and p.headway is not None:
            if not finite_t or hw.due(time_s):
                hw = self.headway = update_headway(hw, p.headway, time_s, *car_headway)
        free = desired.estimate_mps
        body = self._body
        body.vx_mps, body.vy_mps = vx_mps, vy_mps
        dec = self.lateral.step(snapshot, body, free)  # type: ignore[arg-type]
        leader = snapshot.leader
        adj = snapshot.adjacent_leader
        if dec.changing and dec.target_lane != snapshot.lane_index and adj is not None:
            if adj.gap_m > 0.0 and (leader is None or adj.gap_m < leader.gap_m):
                leader = adj
        speed = snapshot.pose.speed_mps
        if leader is not None:
            gap, lead_v = leader.gap_m, leader.speed_mps
        else:
            gap = lead_v = None
        if self.align_accel_mps2 is not None:
            if math.isfinite(self.align_accel_mps2):
                self._last_command_mps2 = self.align_accel_mps2
            self._align(speed, free, gap, lead_v)
        before = self.acc
        th = hw.estimate_mps if hw is not None else None  # self._th()
        self.acc, out = acc_step(before, p.acc, p.dt_s, speed, free, gap, lead_v, th)
        last = self._last_command_mps2
        if p.bumpless_mode_switch and out.mode is not before.mode and last is not None:
            # The mode switched: redo the step with the PID aligned to its last command.
            self.acc, self.align_accel_mps2 = before, last
            self._align(speed, free, gap, lead_v)
            self.acc, out = acc_step(self.acc, p.acc, p.dt_s, speed, free, gap, lead_v, th)
        accel = self._last_command_mps2 = out.accel_mps2
        if dec.accel_request_mps2 is not None:
            accel = min(accel, dec.accel_request_mps2)
        v = p.vehicle
        # 0.5 rho A v_x |v| and m g sin(atan(grade)), the same operations in the same order.
        drag = self._half_rho_a * vx_mps * math.hypot(vx_mps, vy_mps)
        grade = snapshot.grade
        if grade != self._slope_grade:
            self._slope_grade = grade
            self._slope_n = self._mg * math.sin(math.atan(grade))
        force = v.mass_kg * accel + drag + self._slope_n
        # The car's limits (the plant's full-pedal drive force and power, full brake).
        full = min(v.max_drive_force_n, v.max_drive_power_w / max(vx_mps, 1.0))
        force = min(max(force, -v.max_brake_force_n), full)
        mode = self.acc.mode
        due = not finite_t or desired.due(time_s)
        if due or car_speed_mps - car_speed_mps != 0.0:
            self.desired = update_desired_speed(
                desired, p.desired, time_s, car_speed_mps, mode is Mode.FOLLOWING,
                dec.model_disagrees,
            )  # fmt: skip
        sw = dec.steering_wheel_rad
        return _new_tuple(Decision, (force, sw / v.steering_ratio, sw, mode, dec.changing))


def car_headway(nb: NeighbourReading, car_speed_mps: float) -> tuple[float, float]:
    """The real car's measured (time headway [s], range rate [m/s]) to its sensed own-lane
    leader; (inf, NaN) when none is seen or the car is nearly standing."""
    lead = nb.leader
    if not lead.valid or lead.lane != nb.lane or car_speed_mps < 1.0:
        return math.inf, math.nan
    return lead.range_m / car_speed_mps, lead.range_rate_mps


CopySnapshot = collections.namedtuple("CopySnapshot", [f.name for f in fields(WorldSnapshot)])
CopySnapshot.__doc__ = """What the rational driver knows at the start of a step: the fields of
``WorldSnapshot`` in its order (made from them), as an immutable named tuple. The copy builds one
every step; the rational model and the lateral driver read it by the same names (a tuple is
built in a fifth of a 16-field frozen dataclass's time, 1-2 us against 6-8)."""


_new_tuple = tuple.__new__


def copy_snapshot(
    time_s: float, pose: EgoPose, accel_mps2: float, lane: int, road: RoadInfo,
    neighbours: tuple[Neighbour | None, Neighbour | None, Neighbour | None, Neighbour | None],
) -> CopySnapshot:  # fmt: skip
    """The ``CopySnapshot`` of the rational driver at ``pose`` with sensed ``neighbours``."""
    lead, fol, adj_lead, adj_fol = neighbours
    # In the field order, straight through tuple.__new__ (it is built every step).
    return _new_tuple(CopySnapshot, (
        time_s, "rational", pose, accel_mps2, lane, road.grade, road.curvature_1pm,
        road.speed_limit_mps, road.lane_width_m, lead, fol, 1 - lane, adj_lead, adj_fol,
        pose.speed_mps, lane,
    ))  # fmt: skip


def lane_of(lateral_m: float) -> int:
    """Lane of a centre at ``lateral_m`` (the lane line is the road centre line)."""
    return 1 if lateral_m > 0.0 else 0


class RationalCopy:
    """The copy: the rational model driving its own single-track car beside the real one."""

    def __init__(self, params: RationalParams | None = None) -> None:
        self.params = params or RationalParams()
        self.model = RationalModel(self.params)
        self._v = (0.0, 0.0, 0.0)
        """The car's body velocities (v_x, v_y, yaw rate), kept as floats: a
        ``SingleTrackState`` per step cost more than the rest of the copy's bookkeeping."""
        self.pose = EgoPose(0.0, 0.0, 0.0, 0.0)
        self.accel_mps2 = 0.0
        self.started = False
        self._kernel_params = kernel_params(self.params.vehicle)
        self._ego_len = self.params.lateral.ego_length_m

    @property
    def lane(self) -> int:
        return lane_of(self.pose.lateral_m)

    @property
    def body(self) -> SingleTrackState:
        """The copy's car (its body states; the position is ``pose``)."""
        return SingleTrackState(0.0, 0.0, 0.0, *self._v)

    @body.setter
    def body(self, b: SingleTrackState) -> None:
        self._v = (b.vx_mps, b.vy_mps, b.yaw_rate_radps)

    def reset_to(
        self, time_s: float, m: MeasuredState, q: float, nb: NeighbourReading, road: RoadInfo,
        accel_mps2: float | None = None,
    ) -> None:  # fmt: skip
        """Put the copy's car on the measured state; the model takes aggressiveness ``q``;
        with ``accel_mps2`` its lower PID restarts bumpless at that acceleration."""
        self._v = (m.vx_mps, m.vy_mps, m.yaw_rate_radps)
        self.pose = EgoPose(m.s_m, m.lateral_m, m.heading_rad, math.hypot(m.vx_mps, m.vy_mps))
        self.model.lateral.q = float(q)
        snap = self._snapshot(time_s, nb, m.vx_mps, road)
        if not self.started:
            self.model.start(snap)
            self.started = True
        else:
            st = self.model.lateral.state
            # The car ended up in a lane the copy's manoeuvre does not lead to.
            if st is not None and snap.lane_index not in (st.origin_lane, st.target_lane):
                self.model.lateral.reset(snap)
        self.model.align_accel_mps2 = accel_mps2

    def _snapshot(
        self, time_s: float, nb: NeighbourReading, car_speed_mps: float, road: RoadInfo
    ) -> CopySnapshot:
        pose = self.pose
        lane = 1 if pose.lateral_m > 0.0 else 0  # lane_of
        neighbours = place_neighbours(nb, car_speed_mps, pose.s_m, lane, self._ego_len)
        return copy_snapshot(time_s, pose, self.accel_mps2, lane, road, neighbours)

    def _decide(
        self, time_s: float, nb: NeighbourReading, car_speed_mps: float, road: RoadInfo
    ) -> Decision:
        """The rational driver's decision at the start of the step."""
        if not self.started:
            raise RuntimeError("RationalCopy.reset_to must be called before step")
        pose = self.pose  # _snapshot, written out (one call less per step)
        lane = 1 if pose.lateral_m > 0.0 else 0  # lane_of
        neighbours = place_neighbours(nb, car_speed_mps, pose.s_m, lane, self._ego_len)
        snap = copy_snapshot(time_s, pose, self.accel_mps2, lane, road, neighbours)
        vx, vy, _ = self._v
        return self.model.decide(snap, vx, vy, car_speed_mps, car_headway(nb, car_speed_mps))

    def step(
        self, time_s: float, nb: NeighbourReading, car_speed_mps: float, road: RoadInfo
    ) -> EgoPose:
        """Advance the copy over one step; returns its predicted pose at the end."""
        d = self._decide(time_s, nb, car_speed_mps, road)
        pose = self.pose
        vx, vy, w = self._v
        vx, vy, w, ax, s_m, lat_m, head, speed = _copy_kernel(
            vx, vy, w, d.force_n, d.delta_rad, self.params.dt_s, self._kernel_params, road.grade,
            pose.s_m, pose.lateral_m, pose.heading_rad, road.curvature_1pm,
        )  # fmt: skip
        self._v = (vx, vy, w)
        self.accel_mps2 = ax
        self.pose = EgoPose(s_m, lat_m, head, speed)
        return self.pose

    def step_reference(
        self, time_s: float, nb: NeighbourReading, car_speed_mps: float, road: RoadInfo
    ) -> EgoPose:
        """``step`` in plain Python (``body_rk4`` and ``advance_pose``): the reference the
        compiled kernel is tested against, bit for bit."""
        p, b = self.params, self.body
        d = self._decide(time_s, nb, car_speed_mps, road)
        new = body_rk4(b, d.force_n, d.delta_rad, p.dt_s, p.vehicle, road.grade)
        if new.vx_mps < 0.0:
            # The rational driver stops; it does not reverse.
            new = SingleTrackState(new.x_m, new.y_m, new.yaw_rad, 0.0, 0.0, 0.0)
        ax = (new.vx_mps - b.vx_mps) / p.dt_s - new.vy_mps * new.yaw_rate_radps
        self.body, self.accel_mps2 = new, ax
        self.pose = _advance(self.pose, new, road.curvature_1pm, p.dt_s)
        return self.pose


def kernel_params(p: SingleTrackParams) -> np.ndarray:
    """The single-track constants ``_copy_kernel`` reads, in its order."""
    return np.array([
        p.min_speed_mps, p.cornering_stiffness_front_n_per_rad,
        p.cornering_stiffness_rear_n_per_rad, p.cg_to_front_m, p.cg_to_rear_m, p.mass_kg,
        p.yaw_inertia_kgm2, p.drag_area_m2, AIR_DENSITY_KGPM3, GRAVITY_MPS2,
    ])  # fmt: skip


@njit
def _body_derivs(vx, vy, w, fx, delta, k, slope):  # pragma: no cover - compiled
    # single_track.derivatives' body rows, term for term in its order (bit-identical results).
    v = max(vx, k[0])
    cf, cr, lf, lr, m, iz = k[1], k[2], k[3], k[4], k[5], k[6]
    beta = vy / v  # (3.7)
    drag = 0.5 * k[8] * k[7] * vx * math.hypot(vx, vy)
    dvx = (fx - drag - slope) / m + w * vy  # (3.2)
    dvy = (-lf * cf + lr * cr) * w / (m * v) - (cf + cr) * beta / m + cf * delta / m - w * vx
    dw = (-(lf * lf) * cf - (lr * lr) * cr) * w / (iz * v) - (lf * cf - lr * cr) * beta / iz
    dw += lf * cf * delta / iz  # (3.6)
    return dvx, dvy, dw


@njit
def _copy_kernel(vx, vy, w, fx, delta, dt, k, grade, s, d, psi, kappa):  # pragma: no cover
    """One step of the copy's car, compiled: ``body_rk4``, the stop, the longitudinal
    acceleration and ``advance_pose``, the same operations in the same order."""
    slope = k[5] * k[9] * math.sin(math.atan(grade))
    h = 0.5 * dt
    a1, b1, c1 = _body_derivs(vx, vy, w, fx, delta, k, slope)
    a2, b2, c2 = _body_derivs(vx + h * a1, vy + h * b1, w + h * c1, fx, delta, k, slope)
    a3, b3, c3 = _body_derivs(vx + h * a2, vy + h * b2, w + h * c2, fx, delta, k, slope)
    a4, b4, c4 = _body_derivs(vx + dt * a3, vy + dt * b3, w + dt * c3, fx, delta, k, slope)
    g = dt / 6.0
    nvx = vx + g * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    nvy = vy + g * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    nw = w + g * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    if nvx < 0.0:
        nvx, nvy, nw = 0.0, 0.0, 0.0
    ax = (nvx - vx) / dt - nvy * nw
    c, sn = math.cos(psi), math.sin(psi)
    s_dot = (nvx * c - nvy * sn) / (1.0 - kappa * d)
    d_dot = nvx * sn + nvy * c
    psi_dot = nw - kappa * s_dot
    return (nvx, nvy, nw, ax, s + s_dot * dt, d + d_dot * dt, psi + psi_dot * dt,
            math.hypot(nvx, nvy))  # fmt: skip


def body_rk4(
    s: SingleTrackState, fx_n: float, delta_rad: float, dt_s: float, p: SingleTrackParams,
    grade: float,
) -> SingleTrackState:  # fmt: skip
    """One RK4 step of the body states (v_x, v_y, omega) of eq. 3.2-3.7 with inputs held: the
    same derivatives as ``single_track.rk4_step``; the earth-frame position is not integrated
    (the copy's pose moves along the road by ``advance_pose``), which saves a third of the work."""
    vx, vy, w = s.vx_mps, s.vy_mps, s.yaw_rate_radps
    h = 0.5 * dt_s

    def f(a: float, b: float, c: float) -> tuple[float, float, float]:
        return derivatives(SingleTrackState(0.0, 0.0, 0.0, a, b, c), fx_n, delta_rad, p, grade)[3:]

    k1 = f(vx, vy, w)
    k2 = f(vx + h * k1[0], vy + h * k1[1], w + h * k1[2])
    k3 = f(vx + h * k2[0], vy + h * k2[1], w + h * k2[2])
    k4 = f(vx + dt_s * k3[0], vy + dt_s * k3[1], w + dt_s * k3[2])
    g = dt_s / 6.0
    return SingleTrackState(
        0.0,
        0.0,
        0.0,
        vx + g * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        vy + g * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        w + g * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
    )


def _advance(pose: EgoPose, b: SingleTrackState, curvature_1pm: float, dt_s: float) -> EgoPose:
    # The loop's own pose update, so that a faithful copy moves exactly as the real car.
    return advance_pose(pose, b.vx_mps, b.vy_mps, b.yaw_rate_radps, curvature_1pm, dt_s)


class RationalDriver:
    """The rational model as the loop's ``Driver`` of a ``SingleTrackPlant``: the faithful driver
    whose car the copy must follow exactly. It senses the world with its own (exact by default)
    ``NeighbourSensor`` and localiser, like the copy does."""

    def __init__(
        self,
        params: RationalParams | None = None,
        q: float = 0.0,
        sensing: NeighbourSensorParams | None = None,
    ) -> None:
        self.params = params or RationalParams()
        self.model = RationalModel(self.params, q)
        exact = NeighbourSensorParams.exact()
        self.sensor = NeighbourSensor(sensing or exact, LocaliserParams.exact())
        self.sensor.reset(np.random.default_rng(0))
        self._accel = 0.0

    def _snapshot(
        self, snapshot: WorldSnapshot, speed: float
    ) -> tuple[CopySnapshot, NeighbourReading]:
        nb = self.sensor.step(snapshot)
        pose = snapshot.pose
        lane = lane_of(pose.lateral_m)
        ego_len = self.params.lateral.ego_length_m
        neighbours = place_neighbours(nb, speed, pose.s_m, lane, ego_len)
        snap = copy_snapshot(
            snapshot.time_s, pose, self._accel, lane, RoadInfo.of(snapshot), neighbours
        )
        return snap, nb

    def reset(self, snapshot: WorldSnapshot, plant: PlantOutput) -> None:
        self._accel = 0.0
        self.model.start(self._snapshot(snapshot, plant.vx_mps)[0])

    def step(self, snapshot: WorldSnapshot, plant: PlantOutput) -> DriverCommand:
        self._accel = plant.long_accel_mps2
        snap, nb = self._snapshot(snapshot, plant.vx_mps)
        speed = snapshot.pose.speed_mps
        th = car_headway(nb, speed)
        d = self.model.decide(snap, plant.vx_mps, plant.vy_mps, speed, th)
        accel_pedal, brake_pedal = pedals_for_force(d.force_n, plant.vx_mps, self.params.vehicle)
        return DriverCommand(accel_pedal, brake_pedal, d.steering_wheel_rad)


def pedals_for_force(force_n: float, vx_mps: float, p: SingleTrackParams) -> tuple[float, float]:
    """Pedals that make ``SingleTrackPlant`` apply ``force_n`` (its pedal map inverted; exact
    while neither pedal saturates)."""
    v = max(vx_mps, 0.0)
    if force_n >= 0.0:
        full = min(p.max_drive_force_n, p.max_drive_power_w / max(v, 1.0))
        return min(force_n / full, 1.0), 0.0
    full = p.max_brake_force_n * math.tanh(v / 0.1)
    return 0.0, min(-force_n / full, 1.0) if full > 0.0 else 1.0


__all__ = [
    "Decision",
    "MeasuredState",
    "RationalCopy",
    "RationalDriver",
    "RationalModel",
    "RationalParams",
    "RoadInfo",
    "CopySnapshot",
    "car_headway",
    "copy_snapshot",
    "lane_of",
    "pedals_for_force",
    "place_neighbours",
]
