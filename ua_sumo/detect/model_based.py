"""The model-based UA detector of chapter 3 (section 3.4, eq. 3.32-3.35, Fig. 3.17-3.22).

A rational adaptive copy of the ego (``ua_sumo.detect.rational``) drives beside the real car from
the car's sensed state and the sensed neighbours; the detector compares where the copy is with
where the car is. Every step, at tick k (DESIGN order: the detector runs after the plant):

1. sense: the surround sensor turns the tick's snapshot into a ``NeighbourReading`` (the car's
   localised pose at the start of the tick and the four neighbour targets);
2. compare: D_fx = car s - copy s and D_fy = car lateral - copy lateral (both at the start of
   the tick); the detector value of eq. 3.35, ``sqrt(w1 D_fx^2 + w2 D_fy^2)``;
3. every ``window_s`` (3 s): ex of eq. 3.32 (the window's mean D_fx), ey of eq. 3.33 (the car's
   lane changes minus the copy's in the window), the aggressiveness update of eq. 3.34, and the
   copy reset to the measured state (pose from the localiser, velocities from the previous
   tick's ``SensorReading``: the state at the start of the tick);
4. predict: the copy drives over the tick.

Readings of the print (chosen to agree with the text and figures):

* Signs of 3.32-3.33. Printed as model - car; the text says q rises under UA (the car runs ahead
  of the rational copy) and that positive q is aggressive (more lane changes). We use car - model
  for both, so that UA and extra lane changes raise q.
* Decay of q. "If the real driving behavior does not deviate obviously from the predictive
  driving behavior, Ag will decay to zero due to the integral term": with 3.34 as printed q stays
  constant when ex = ey = 0. We add a forgetting factor exp(-window_s / q_decay_s) on
  q(t_{k-1}), the smallest change that makes q decay to zero (Fig. 3.20: it "keeps increasing
  and reaches a big value before it decays"). q is clipped to the aggressiveness limits (+-3).
* The warning. Eq. 3.35 is symmetric; UA pushes the car ahead of the copy, while a driver who
  brakes harder than the rational model falls behind it. With ``forward_only`` (default) the
  score is the value while D_fx > 0 and 0 otherwise; the warning is score >= ``threshold``.
  Chosen at the operating point (model report, 24 episodes, each circuit held out, thresholds
  at <= 10 false alarms per hour on the other two): one-sided with w2 = 4 found 3 of 32 UA
  events at 6.9 false alarms/h; the symmetric value (w2 = 1) needs 13-17.5 m there and found
  1 of 32 at 13.7/h, although its event-level ROC AUC is higher (0.87 against 0.73: the
  human's answer to UA often leaves the car behind the copy, but normal driving does that too,
  and more often at large values). Measured again on 48 fresh episodes (72 UA events, 0.84 h
  of normal rows): one-sided 6/72 at 13.1/h, symmetric 7/72 at 8.3/h (thresholds 18-23 m),
  within each other's intervals. Both are far from useful; the report says why.
* A lane change of the car is its measured lane changing with a hysteresis of
  ``lane_hysteresis_m`` past the lane line (the localiser's noise must not count as changes).

How each constant was chosen is written beside it in ``ModelBasedParams``.

``ModelBasedDetector`` is the loop's detector (name ``mbdet``); ``detect_trace`` is the offline
path over a trace: it replays the same core from the trace's ``meas_*`` columns and the
detector's own sensed columns (``mbdet_sense_*``, ``mbdet_map_*``) and, given the parameters the
trace was recorded with, gives identical columns, bit for bit from the first tick (tested with
noisy sensors and on a faithful driver with exact ones). The trace records which parameters
those were as a fingerprint (``mbdet_params_crc``, ``params_fingerprint``); called without
parameters, ``detect_trace`` refuses a trace recorded with other than the defaults, instead of
replaying another detector (the default bumpless reset against a recorded printed reading
differs by 2 m in the first window: issue 11's "offline differs from online").
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ua_sumo.components import Detection
from ua_sumo.detect import _rational_kernel as _K
from ua_sumo.detect.rational import MeasuredState, RationalCopy, RationalParams, RoadInfo
from ua_sumo.sensors.neighbours import (
    LocaliserParams,
    NeighbourReading,
    NeighbourSensor,
    NeighbourSensorParams,
    reading_columns,
    row_keys,
)
from ua_sumo.trace import Column
from ua_sumo.vehicle._jit import HAVE_NUMBA

if TYPE_CHECKING:
    from ua_sumo.sensors.suite import SensorReading
    from ua_sumo.signals import WorldSnapshot


@dataclass(frozen=True, slots=True)
class ModelBasedParams:
    """Constants of the model-based detector (the dissertation gives none of their values)."""

    rational: RationalParams = field(default_factory=RationalParams)
    """The rational driver and its single-track car."""
    sensing: NeighbourSensorParams = field(default_factory=NeighbourSensorParams)
    """The surround sensor the detector reads."""
    localiser: LocaliserParams = field(default_factory=LocaliserParams)
    """The ego's own localisation."""
    window_s: float = 3.0
    """Window of ex, ey and of the copy's reset (section 3.4: "every three seconds") [s]."""
    kpx_per_m: float = 0.05
    """K_px of eq. 3.34 [1/m]: with K_ix, one window whose mean lead jumps from 0 to 5 m (a 3-s
    UA of about 2 m/s^2 leaves the car 9 m ahead at its end, 3 m on average) adds 0.75 to q."""
    kix_per_m: float = 0.1
    """K_ix of eq. 3.34 [1/m]: 5 m of mean lead in a window adds 0.5 to q."""
    kdx_per_m: float = 0.01
    """K_dx of eq. 3.34 [1/m]: small, the second difference of a noisy ex is mostly noise."""
    kiy_per_change: float = 0.5
    """K_iy of eq. 3.34 [1 per lane change]: one unexplained lane change adds 0.5 to q, as much
    as 5 m of lead (the text: "ey is dominant")."""
    q_decay_s: float = 20.0
    """Time constant of q's forgetting (our reading of "decays to zero") [s]: without deviation
    q falls to a third in 20 s, about the length of one UA episode's recovery in Fig. 3.20."""
    q_limit: float = 3.0
    """q is kept within +-q_limit (the population's +-3 std, ``AggressivenessParams``) [-]."""
    w1_per_m2: float = 1.0
    """w1 of eq. 3.35 [1/m^2]: the value is in metres of longitudinal error."""
    w2_per_m2: float = 4.0
    """w2 of eq. 3.35 [1/m^2]: a lateral metre counts as two longitudinal ones. In normal
    driving on the circuits D_fy spreads about an eighth of D_fx, so the value follows D_fx,
    where UA acts, while an unexplained lane change (D_fy up to a lane width, 3.5 m: value
    7 m) nears the threshold. Measured beside w2 = 1 for the symmetric value only (event-level
    AUC 0.856 with 4, 0.871 with 1, 0.867 with 0): the weight matters little."""
    threshold: float = 8.0
    """Warning threshold on the score [m-equivalent]: the report's choice (the lowest with at
    most 10 false-alarm events per hour of normal driving on two circuits, each circuit held
    out in turn: 7.25, 8 and 8 m on 48 fresh episodes with the copy's headway estimate and
    bumpless mode switch, the median 8 m; 9-10 m before them on 24 mostly older episodes;
    23.5-24 m with the copy's PID carried over its resets as printed)."""
    score_kind: str = "position"
    """What the warning scores: ``"position"``, the value of 3.35 (the chapter's detector), or
    ``"speed"``, the car's speed less the copy's, D_v, while D_fx > 0 (our addition, scored in
    the model report beside the default: on the report's 48 episodes, each circuit held out,
    15 of 72 UA events at 7.1 false alarms/h, precision 0.71, against 6 of 72 at 13.1/h,
    precision 0.35, for the position. A UA surplus shows in the speed at once, in the position
    only as it accumulates, and the 3-s resets cut both short)."""
    speed_threshold_mps: float = 4.55
    """Warning threshold on the speed score [m/s]: the lowest with at most 10 false alarms
    per hour on two circuits' normal driving, each circuit held out in turn (4.55 m/s in all
    three folds on the report's 48 episodes)."""
    forward_only: bool = True
    """Warn only while the car is ahead of the copy (UA accelerates); False: the symmetric
    value of 3.35 (measured worse at the operating point, see the module's notes)."""
    bumpless_reset: bool = True
    """At each reset the copy's lower PID restarts at the car's measured acceleration (mean of
    the last ``accel_average_s``) instead of carrying its own integral: a human who lets the
    car slow on a climb is not a deviation, a sudden surplus after the reset is. False: the
    reading as printed (the copy's driver state carries on). Chosen by measurement (report)."""
    accel_average_s: float = 0.5
    """Averaging of the accelerometer for the bumpless reset (its noise is 0.2 m/s^2) [s]."""
    lane_hysteresis_m: float = 0.2
    """A lane change counts when the sensed centre is this far past the lane line [m]."""

    def __post_init__(self) -> None:
        for name in ("window_s", "q_decay_s", "q_limit", "lane_hysteresis_m", "accel_average_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ModelBasedParams.{name} must be finite and > 0, got {v}")
        if self.score_kind not in ("position", "speed"):
            raise ValueError(f"ModelBasedParams.score_kind must be 'position' or 'speed', "
                             f"got {self.score_kind!r}")  # fmt: skip
        for name in ("kpx_per_m", "kix_per_m", "kdx_per_m", "kiy_per_change", "threshold",
                     "speed_threshold_mps"):  # fmt: skip
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"ModelBasedParams.{name} must be finite, got {v}")
        for name in ("w1_per_m2", "w2_per_m2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ModelBasedParams.{name} must be finite and >= 0, got {v}")
        if self.window_s < 2 * self.rational.dt_s:
            raise ValueError("ModelBasedParams.window_s must span at least two steps")

    @property
    def q_forget(self) -> float:
        """Factor on q(t_{k-1}) per window [-]."""
        return math.exp(-self.window_s / self.q_decay_s)


ONLINE_ONLY = ("sensing", "localiser")
"""Parameters that act before the sensed columns are recorded (the offline path reads those)."""


def params_fingerprint(params: ModelBasedParams) -> int:
    """CRC-32 of the parameters the core uses (all but ``ONLINE_ONLY``): recorded in the trace
    as ``<name>_params_crc``, so a replay can tell whether it runs the recorded detector."""
    used = tuple((f.name, getattr(params, f.name)) for f in fields(params)
                 if f.name not in ONLINE_ONLY)  # fmt: skip
    return zlib.crc32(repr(used).encode())


def detector_value(dfx_m: float, dfy_m: float, w1: float, w2: float) -> float:
    """Eq. 3.35: sqrt(w1 D_fx^2 + w2 D_fy^2)."""
    return math.sqrt(w1 * dfx_m * dfx_m + w2 * dfy_m * dfy_m)


def update_q(
    q: float, ex: tuple[float, float, float], ey: float, p: ModelBasedParams
) -> float:  # fmt: skip
    """Eq. 3.34 with forgetting: ``ex`` = (e_x(t_k), e_x(t_{k-1}), e_x(t_{k-2}))."""
    e0, e1, e2 = ex
    q_new = (
        p.q_forget * q
        + p.kpx_per_m * (e0 - e1)
        + p.kix_per_m * e0
        + p.kdx_per_m * (e0 - 2.0 * e1 + e2)
        + p.kiy_per_change * ey
    )
    return min(max(q_new, -p.q_limit), p.q_limit)


@dataclass(frozen=True, slots=True)
class StepInput:
    """What the core needs at one step: the sensed surround, the map, the car's velocities at
    the start of the tick (the previous tick's ``SensorReading``)."""

    time_s: float
    nb: NeighbourReading
    road: RoadInfo
    speed_mps: float
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    accel_mps2: float = math.nan
    """The car's measured longitudinal acceleration (NaN: not valid) [m/s^2]."""


OUTPUT_FIELDS = (
    ("warning", "bool", "-", "model-based UA warning (score >= threshold)"),
    (
        "score",
        "f8",
        "m",
        "the warning's score: the value of 3.35, or D_v in m/s with score_kind "
        "'speed' (forward_only: only while D_fx > 0)",
    ),
    ("value", "f8", "m", "detector value of eq. 3.35"),
    ("dfx_m", "f8", "m", "car minus copy position along the road (D_fx)"),
    ("dfy_m", "f8", "m", "car minus copy lateral position (D_fy)"),
    ("pred_s_m", "f8", "m", "copy's predicted position along the road"),
    ("pred_lateral_m", "f8", "m", "copy's predicted lateral position"),
    ("ex_m", "f8", "m", "ex of the last closed window (eq. 3.32, car - model)"),
    ("ey", "f8", "-", "ey of the last closed window (eq. 3.33, car - model)"),
    ("q", "f8", "-", "estimated aggressiveness of the driver (eq. 3.34)"),
    ("window_end", "bool", "-", "a window closed and the copy was reset at this step"),
    ("dv_mps", "f8", "m/s", "car minus copy speed (D_v, at the start of the tick)"),
)


class ModelBasedCore:
    """The detector's maths with its explicit state; the same for the online and offline paths.

    ``compiled`` (default: when numba is installed) runs each step as one compiled kernel
    (``detect._rational_kernel``: the copy's whole step with eq. 3.32-3.35), the same floats
    as this class's Python (``compiled=False``, the reference; tested in lockstep). The
    compiled core keeps its state in arrays: ``q`` is read and set through them, the Python
    copy (``copy``) exists only in the reference."""

    def __init__(self, params: ModelBasedParams, compiled: bool | None = None) -> None:
        self.params = params
        self.compiled = HAVE_NUMBA if compiled is None else bool(compiled)
        self._kernel = _K.CoreKernel(params) if self.compiled else None
        self.copy = RationalCopy(params.rational)
        self.reset()

    @property
    def q(self) -> float:
        """The estimated aggressiveness of eq. 3.34."""
        return float(self._kernel.st[_K.S_Q]) if self._kernel is not None else self._q

    @q.setter
    def q(self, value: float) -> None:
        if self._kernel is not None:
            self._kernel.st[_K.S_Q] = value
        else:
            self._q = value

    def reset(self) -> None:
        if self._kernel is not None:
            self._kernel.reset()
            return
        self.copy = RationalCopy(self.params.rational)
        self.q = 0.0
        self.ex_hist = (0.0, 0.0, 0.0)
        self.ey = 0.0
        self.window_start_s = math.nan
        self.sum_dfx = 0.0
        self.n = 0
        self.car_changes = 0
        self.model_changes = 0
        self.car_lane = -1
        self.copy_lane = -1
        n = max(1, round(self.params.accel_average_s / self.params.rational.dt_s))
        self.accels = np.zeros(n)
        self.n_accel = 0

    def _reset_copy(
        self, time_s: float, nb: NeighbourReading, road: RoadInfo, vx_mps: float, vy_mps: float,
        yaw_rate_radps: float,
    ) -> None:  # fmt: skip
        m = MeasuredState(nb.s_m, nb.lateral_m, nb.heading_rad, vx_mps, vy_mps, yaw_rate_radps)
        accel = None
        if self.params.bumpless_reset and self.n_accel:
            accel = float(self.accels[: min(self.n_accel, len(self.accels))].mean())
        self.copy.reset_to(time_s, m, self.q, nb, road, accel)
        self.window_start_s = time_s
        self.sum_dfx = 0.0
        self.n = 0
        self.car_changes = 0
        self.model_changes = 0

    def _lane(self, lane: int, lateral_m: float) -> int:
        """Lane with hysteresis: it changes only ``lane_hysteresis_m`` past the line."""
        h = self.params.lane_hysteresis_m
        if lane < 0:
            return 1 if lateral_m > 0.0 else 0
        if lane == 0 and lateral_m > h:
            return 1
        if lane == 1 and lateral_m < -h:
            return 0
        return lane

    def step(self, x: StepInput) -> tuple:
        """One step; returns the values of ``OUTPUT_FIELDS`` in order."""
        return self.step_values(
            x.time_s, x.nb, x.road, x.speed_mps, x.vx_mps, x.vy_mps, x.yaw_rate_radps,
            x.accel_mps2,
        )  # fmt: skip

    def step_values(
        self, time_s: float, nb: NeighbourReading, road: RoadInfo, speed_mps: float,
        vx_mps: float, vy_mps: float, yaw_rate_radps: float, accel_mps2: float = math.nan,
    ) -> tuple:  # fmt: skip
        """``step`` on the fields of a ``StepInput`` (the online path builds none)."""
        if self._kernel is not None:
            motion = (speed_mps, vx_mps, vy_mps, yaw_rate_radps, accel_mps2)
            geometry = (road.grade, road.curvature_1pm, road.speed_limit_mps, road.lane_width_m)
            return self._kernel.step(time_s, nb.row_values(), geometry, motion)
        p = self.params
        if math.isfinite(accel_mps2):
            self.accels[self.n_accel % len(self.accels)] = accel_mps2
            self.n_accel += 1
        lane = self._lane(self.car_lane, nb.lateral_m)
        window_end = False
        if not self.copy.started:
            self.car_lane = self.copy_lane = lane
            self._reset_copy(time_s, nb, road, vx_mps, vy_mps, yaw_rate_radps)
            dfx = dfy = dv = 0.0
        else:
            pose = self.copy.pose
            dv = speed_mps - pose.speed_mps
            copy_lane = self._lane(self.copy_lane, pose.lateral_m)
            # model_lc(t) and car_lc(t) of eq. 3.33: a lane entered at this step.
            self.car_changes += lane != self.car_lane
            self.model_changes += copy_lane != self.copy_lane
            self.car_lane, self.copy_lane = lane, copy_lane
            dfx = nb.s_m - pose.s_m
            dfy = nb.lateral_m - pose.lateral_m
            self.sum_dfx += dfx
            self.n += 1
            if time_s - self.window_start_s >= p.window_s - 1e-9:
                ex = self.sum_dfx / self.n  # (3.32)
                self.ey = float(self.car_changes - self.model_changes)  # (3.33)
                self.ex_hist = (ex, self.ex_hist[0], self.ex_hist[1])
                self.q = update_q(self.q, self.ex_hist, self.ey, p)  # (3.34)
                self._reset_copy(time_s, nb, road, vx_mps, vy_mps, yaw_rate_radps)
                self.copy_lane = self.car_lane  # the copy restarts where the car is
                window_end = True
        value = detector_value(dfx, dfy, p.w1_per_m2, p.w2_per_m2)  # (3.35)
        speed = p.score_kind == "speed"
        score = (dv if speed else value) if (not p.forward_only or dfx > 0.0) else 0.0
        pred = self.copy.pose
        self.copy.step(time_s, nb, speed_mps, road)
        return (
            score >= (p.speed_threshold_mps if speed else p.threshold), score, value, dfx, dfy,
            pred.s_m, pred.lateral_m, self.ex_hist[0], self.ey, self.q, window_end, dv,
        )  # fmt: skip


SENSE = "sense"
MAP_FIELDS = (
    ("snapshot_time_s", "f8", "s", "time of the snapshot the detector read (start of the tick)"),
    ("map_grade", "f8", "-", "road grade at the ego (map)"),
    ("map_curvature_1pm", "f8", "1/m", "road curvature at the ego (map)"),
    ("map_speed_limit_mps", "f8", "m/s", "speed limit (map)"),
    ("map_lane_width_m", "f8", "m", "lane width (map)"),
)


PARAMS_CRC = "params_crc"


def model_based_columns(name: str) -> tuple[Column, ...]:
    cols = [Column(f"{name}_{f}", t, u, d) for f, t, u, d in OUTPUT_FIELDS]
    doc = "fingerprint of the detector's parameters (params_fingerprint)"
    cols.append(Column(f"{name}_{PARAMS_CRC}", "i8", "-", doc))
    cols += [Column(f"{name}_{f}", t, u, d) for f, t, u, d in MAP_FIELDS]
    cols += [Column(*c) for c in reading_columns(f"{name}_{SENSE}")]
    return tuple(cols)


class ModelBasedDetector:
    """The model-based detector in the loop's detector slot (``Detector`` protocol)."""

    def __init__(
        self, params: ModelBasedParams | None = None, name: str = "mbdet",
        compiled: bool | None = None,
    ) -> None:  # fmt: skip
        """``compiled``: the core's kernel or its Python reference (``ModelBasedCore``)."""
        self.params = params or ModelBasedParams()
        self.name = name
        self.columns = model_based_columns(name)
        # The keys of a step's values, in the order of its row: outputs, fingerprint, map,
        # sensed (``NeighbourReading.row_values``).
        self._keys = (
            *(f"{name}_{f[0]}" for f in OUTPUT_FIELDS), f"{name}_{PARAMS_CRC}",
            *(f"{name}_{f[0]}" for f in MAP_FIELDS), *row_keys(f"{name}_{SENSE}"),
        )  # fmt: skip
        self._crc = params_fingerprint(self.params)
        self.sensor = NeighbourSensor(self.params.sensing, self.params.localiser)
        self.core = ModelBasedCore(self.params, compiled)
        self._prev: tuple[float, float, float, float, float] | None = None
        self._dt = self.params.rational.dt_s
        self._road: RoadInfo | None = None
        """The last step's map data, kept while the road's values do not change."""
        self._geometry: tuple[float, float, float, float] = (math.nan,) * 4
        """``_road``'s values in its field order (the kernel's arguments and the row's)."""

    def reset(self, rng: np.random.Generator) -> None:
        self.sensor.reset(rng)
        self.core.reset()
        self._prev = None
        self._road = None

    def _road_of(self, s: WorldSnapshot) -> RoadInfo:
        """The map data at the ego: the last step's while its values hold (most steps)."""
        r = self._road
        if (
            r is None
            or r.grade != s.grade
            or r.curvature_1pm != s.curvature_1pm
            or r.speed_limit_mps != s.speed_limit_mps
            or r.lane_width_m != s.lane_width_m
        ):
            r = self._road = RoadInfo.of(s)
            self._geometry = (r.grade, r.curvature_1pm, r.speed_limit_mps, r.lane_width_m)
        return r

    def step(
        self, reading: SensorReading, snapshot: WorldSnapshot, context: Mapping[str, object]
    ) -> Detection:
        del context  # the copy is driven by the model, not by the car's pedals
        nb = self.sensor.step(snapshot)
        road = self._road_of(snapshot)
        now = _velocities(
            reading.speed_mps, reading.vx_mps, reading.vy_mps, reading.yaw_rate_radps,
            reading.long_accel_mps2,
        )  # fmt: skip
        prev = self._prev if self._prev is not None else _back_one_tick(now, self._dt)
        self._prev = now
        sensed = nb.row_values()
        t = snapshot.time_s
        kernel = self.core._kernel
        # The compiled core straight on the row's values (its own values, no tuple built).
        if kernel is not None:
            out = kernel.step(t, sensed, self._geometry, prev)
        else:
            out = self.core.step_values(t, nb, road, *prev)
        row = (*out, self._crc, t, *self._geometry, *sensed)
        return Detection(bool(out[0]), float(out[1]), dict(zip(self._keys, row, strict=True)))


Motion = tuple[float, float, float, float, float]
"""(speed, vx, vy, yaw rate, longitudinal acceleration) of a reading."""


def _velocities(speed: float, vx: float, vy: float, r: float, accel: float) -> Motion:
    """The reading's motion with fall-backs for invalid channels: vx from the wheel speed, vy
    and r zero; an invalid acceleration stays NaN (the core then skips it)."""
    speed = speed if math.isfinite(speed) else (vx if math.isfinite(vx) else 0.0)
    vx = vx if math.isfinite(vx) else speed
    vy = vy if math.isfinite(vy) else 0.0
    r = r if math.isfinite(r) else 0.0
    return speed, vx, vy, r, accel


def _back_one_tick(now: Motion, dt_s: float) -> Motion:
    """The first step has no previous reading: the state at the start of the tick is the
    reading moved back one tick by the measured acceleration (a_x = dv_x/dt - v_y r)."""
    speed, vx, vy, r, accel = now
    a = accel if math.isfinite(accel) else 0.0
    dv = (a + vy * r) * dt_s
    return speed - dv, vx - dv, vy, r, accel


def detect_trace(
    frame: pd.DataFrame, params: ModelBasedParams | None = None, name: str = "mbdet",
    compiled: bool | None = None,
) -> pd.DataFrame:  # fmt: skip
    """The detector's output columns over a recorded trace, offline (same decisions as
    ``ModelBasedDetector`` stepping through the same readings). Needs the trace's
    ``meas_speed_mps``, ``meas_vx_mps``, ``meas_vy_mps``, ``meas_yaw_rate_radps`` columns and the
    detector's own ``<name>_sense_*`` and ``<name>_map_*`` columns (recorded online), so it can
    also rerun with other parameters (weights, gains, threshold) on the same sensed inputs.
    ``params=None`` means the defaults and is refused on a trace whose ``<name>_params_crc``
    says it was recorded with others (pass those to replay it; older traces lack the column).
    ``compiled``: the core's kernel or its Python reference (``ModelBasedCore``), the same
    columns."""
    p = params or ModelBasedParams()
    crc = f"{name}_{PARAMS_CRC}"
    if params is None and crc in frame.columns:
        recorded = sorted({int(v) for v in frame[crc].to_numpy()})
        if recorded != [params_fingerprint(p)]:
            raise ValueError(f"detect_trace: the trace was recorded with other ModelBasedParams "
                             f"than the defaults (fingerprint {recorded}, defaults "
                             f"{params_fingerprint(p)}); pass them as params")  # fmt: skip
    prefix = f"{name}_{SENSE}"
    need = ["meas_speed_mps", "meas_vx_mps", "meas_vy_mps", "meas_yaw_rate_radps"]
    need += ["meas_long_accel_mps2"]
    need += [f"{name}_{f[0]}" for f in MAP_FIELDS] + [c[0] for c in reading_columns(prefix)]
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ValueError(f"detect_trace: the trace lacks columns {missing[:5]} (and others?)")
    core = ModelBasedCore(p, compiled)
    cols = {c: frame[c].to_numpy() for c in need}
    rows = [dict(zip(need, vals, strict=True)) for vals in zip(*cols.values(), strict=True)]
    out = []
    prev = None
    for row in rows:
        now = _velocities(
            float(row["meas_speed_mps"]), float(row["meas_vx_mps"]),
            float(row["meas_vy_mps"]), float(row["meas_yaw_rate_radps"]),
            float(row["meas_long_accel_mps2"]),
        )  # fmt: skip
        t, *geometry = (float(row[f"{name}_{f[0]}"]) for f in MAP_FIELDS)
        nb = NeighbourReading.from_row(row, prefix, t)
        road = RoadInfo(*geometry)
        if prev is None:
            prev = _back_one_tick(now, p.rational.dt_s)
        out.append(core.step(StepInput(t, nb, road, *prev)))
        prev = now
    data = {f"{name}_{f[0]}": [o[i] for o in out] for i, f in enumerate(OUTPUT_FIELDS)}
    return pd.DataFrame(data, index=frame.index)


__all__ = [
    "OUTPUT_FIELDS",
    "ModelBasedCore",
    "ModelBasedDetector",
    "ModelBasedParams",
    "StepInput",
    "detect_trace",
    "detector_value",
    "model_based_columns",
    "params_fingerprint",
    "update_q",
]
