"""Record one episode to a Rerun ``.rrd`` file: road, vehicles and timelines.

The file holds, on one ``sim_time`` duration timeline in integer nanoseconds:

``/world/road/...``
    Static geometry at the road's elevation: the lane markings (the two road edges at
    +-lane_width from the centre line as solid white lines, the lane divider on the road centre
    line, the SUMO edge shape, as a dashed white line), the centre lines of lanes 0 and 1 as thin
    translucent guides (not markings), and a flat-shaded surface mesh coloured by grade (red
    uphill, blue downhill; the legend says so), drawn :data:`SURFACE_DROP_M` below the lines so
    they stay visible.
``/world/ego/<vehicle_id>``
    Each ego (``is_ego`` rows of the vehicle table) as a labelled box under a moving
    ``Transform3D`` (translation = box centre, rotation = heading and the road's pitch), so a
    3-D view can track it. Its colour follows the trace: normal, UA active, collision.
``/world/neighbours``
    All other vehicles as one Boxes3D entity, one batch per logged time, cars and trucks in two
    colours; a batch may be empty, and a pause in the neighbour log longer than 1.5 of its usual
    interval clears the boxes.
``/world/chase_camera``
    A pinhole camera :data:`EYE_BACK_M` behind and :data:`EYE_UP_M` above the first ego, looking
    :data:`EYE_AHEAD_M` ahead of it along its (smoothed) heading. The 3-D view tracks it, which
    gives a chase view at every time: a tracked *camera* sets the eye pose exactly, whereas a
    tracked box only keeps the eye's world direction and puts it 1.5 bounding radii from the box
    (the viewer's ``handle_tracking_entity``), i.e. inside a car-sized box, and turns no corner.
``/timeline/<group>/<column>``
    Every numeric (or boolean, as 0/1) trace column as a scalar series, and the driver's
    reaction as its code (:data:`REACTION_CODES`); groups: ``speed``, ``acceleration``,
    ``pedals``, ``steering``, ``gaps``, ``faults``, ``driver``, ``detector`` (each detector's
    warning, classifier scores and thresholds, logged at the steps where it decided a point),
    ``assist`` (the brake assist), ``sensor_flags``, ``other``.
``/events``
    Text log of UA onsets and ends, detector warnings, the driver's reactions, the brake
    assist's engine cut, reconnection, pull-off message and extra braking, collisions and lane
    changes.
``/legend``
    A text document saying what the colours mean (road grade, vehicles, the ego's states).

Everything is sent in columns (``send_columns``), none of it per step, and no wall-clock
timeline is written. The blueprint is saved into the file.

The vehicle table is long-form: ``time_s, vehicle_id, x_m, y_m, z_m, heading_rad, length_m,
width_m, height_m, is_ego``: ``x_m, y_m`` the centre of the footprint, ``z_m`` the height of the
road there (SUMO's ``getPosition3D`` or the road's ``frame_at``), heading counter-clockwise from
+x. Every box is drawn resting on the road surface: its bottom face on the road at the footprint
centre, pitched by the slope of the road along the vehicle's heading, ``atan(grade cos(heading -
road heading))`` (grade = rise over run, as ``ua_sumo.road``). A vehicle farther than
:data:`OFF_ROAD_M` from the road's centre line (or :data:`OFF_ROAD_DZ_M` above or below it), for
example on a crossing street, keeps its table height and no pitch.

This is the only module of ua_sumo that imports rerun.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ua_sumo.trace import VEHICLE_COLUMNS

FloatArray = NDArray[np.float64]
ArrayLikeFloat = Sequence[float] | FloatArray | pd.Series

TIMELINE = "sim_time"
"""Name of the simulation-time timeline (a duration, integer ns)."""

SURFACE_DROP_M = 0.05
"""How far the road surface mesh lies below the line strips [m], so the lines are not hidden."""

GRADE_FULL_COLOUR = 0.08
"""Grade at which the surface colour saturates (8 %, the steepest designed grade) [-]."""

NEIGHBOUR_PAUSE_FACTOR = 1.5
"""A pause in the neighbour log longer than this many median intervals clears the boxes."""

EYE_BACK_M = 30.0
"""Distance of the chase camera behind the ego, along its smoothed heading [m]."""
EYE_UP_M = 10.0
"""Height of the chase camera above the ego [m]."""
EYE_AHEAD_M = 30.0
"""The chase camera looks at this point ahead of the ego, so the road ahead is in view [m]."""
EYE_FOV_Y_RAD = math.radians(50.0)
"""Vertical field of view of the chase camera [rad]."""
EYE_HEADING_SMOOTHING_S = 1.0
"""Width of the centred moving average of the heading the camera follows [s]; lane changes and
steering corrections then do not swing a camera 45 m behind the car."""
CHASE_CAMERA = "/world/chase_camera"
"""Entity path of the chase camera the 3-D view tracks."""

ROAD_SAMPLE_STEP_M = 1.0
"""Spacing of the centre-line samples used to put boxes on the road [m]."""
OFF_ROAD_M = 15.0
"""A box farther than this from the road's centre line (horizontally) is not on this road [m]."""
OFF_ROAD_DZ_M = 3.0
"""A box more than this above or below the nearest road point is not on this road [m]."""

EGO_COLOUR = (240, 130, 10, 255)
EGO_UA_COLOUR = (220, 30, 200, 255)
EGO_COLLISION_COLOUR = (200, 0, 0, 255)
NEIGHBOUR_COLOUR = (70, 200, 220, 255)
TRUCK_COLOUR = (40, 120, 60, 255)
TRUCK_LENGTH_M = 7.0
"""Neighbours longer than this are drawn in the truck colour [m]."""
CAMERA_COLOUR = (255, 255, 255, 60)
LANE_CENTRE_COLOUR = (120, 170, 255, 90)
"""Lane centre lines: translucent thin guides, unlike any marking."""
LANE_CENTRE_RADIUS_M = 0.03
MARKING_COLOUR = (245, 245, 245, 255)
MARKING_RADIUS_M = 0.08
DASH_M = 3.0
"""Length of one dash of the lane divider [m] (followed by a gap of :data:`DASH_GAP_M`)."""
DASH_GAP_M = 9.0

WARNING_HOLD_S = 1.0
"""The ego's label shows a detector warning for this long after it [s] (a warning is one step)."""
LEGEND_MARGIN_FRACTION = 0.35
"""The time plots start this share of the episode before 0 s, so the legend (top left) sits
over empty plot, not over the first seconds."""

REACTION_CODES = {"normal": 0, "noticed": 1, "shock": 2, "braking": 3}
"""Plotted code of the driver's reaction to UA (``driver_reaction``)."""


TRACE_REQUIRED_COLUMNS = ("time_s",)
"""Columns the trace must have; every other numeric column is logged when present."""

_SERIES_COLOURS = {
    "speed_mps": (230, 120, 20),
    "accel_mps2": (230, 120, 20),
    "accel_pedal": (40, 170, 40),
    "accel_pedal_cmd": (150, 220, 150),
    "brake_pedal": (200, 40, 40),
    "brake_pedal_cmd": (240, 150, 150),
    "leader_gap_m": (40, 100, 220),
    "follower_gap_m": (140, 170, 240),
    "adjacent_leader_gap_m": (20, 160, 160),
    "adjacent_follower_gap_m": (140, 210, 210),
    "throttle": (220, 30, 200),
    "ua_active": (220, 30, 200),
    "ua_gp_error": (150, 0, 140),
    "collision": (200, 0, 0),
    "driver_reaction": (40, 100, 220),
}


class RoadGeometry(Protocol):
    """What the recorder needs of a road (``ua_sumo.road.Road`` has it)."""

    @property
    def length_m(self) -> float: ...

    @property
    def lane_width_m(self) -> float: ...

    def lane_polyline_3d(self, lane_index: int) -> FloatArray: ...

    def to_xyz(self, s_m: FloatArray, lateral_m: float) -> FloatArray: ...


# --------------------------------------------------------------------------- helpers


def timeline_group(column: str) -> str:
    """The ``/timeline/<group>`` a trace column is logged under.

    Fault columns come first because some carry other words (``drive_wheel_speed_offset_mps``
    is a fault, not a speed), pedals before acceleration (``accel_pedal``).
    """
    if column.endswith("_valid") or column == "meas_gps_fresh":
        return "sensor_flags"
    if column.startswith("assist_"):
        return "assist"
    if column == "driver_reaction":
        return "driver"
    if column.endswith(DETECTOR_SUFFIXES):
        return "detector"
    if column.startswith("ua_") or any(
        w in column for w in ("fault", "collision", "offset", "effectiveness", "assist")
    ):
        return "faults"
    if "gap" in column:
        return "gaps"
    if "pedal" in column or "throttle" in column:
        return "pedals"
    if "steering" in column:
        return "steering"
    if "speed" in column:
        return "speed"
    if "accel" in column or "jerk" in column:
        return "acceleration"
    return "other"


DETECTOR_SUFFIXES = (
    "_decided", "_warning", "_score", "_point_time_s", "_rise_score", "_shift_score",
    "_rise_threshold", "_peak_threshold", "_shift_threshold",
)  # fmt: skip
"""Suffixes of a detector's trace columns (``ua_sumo.detect.online.detector_columns``)."""


def detector_names(columns: Sequence[str]) -> list[str]:
    """Names of the detectors whose columns the trace has (each has ``<name>_decided``)."""
    return [c[: -len("_decided")] for c in columns if c.endswith("_decided")]


def time_ns(time_s: ArrayLikeFloat) -> NDArray[np.int64]:
    """Seconds to integer nanoseconds, rounded (the same rounding for every entity)."""
    return np.round(np.asarray(time_s, dtype=np.float64) * 1e9).astype(np.int64)


def _time_column(ns: NDArray[np.int64]) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def has_display(environ: dict[str, str] | None = None) -> bool:
    """True when an X11 or Wayland display is named in the environment."""
    env = os.environ if environ is None else environ
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def viewer_command(path: Path) -> list[str]:
    """Command line that opens a recording in the Rerun viewer."""
    return [sys.executable, "-m", "rerun", str(path)]


# --------------------------------------------------------------------------- validation


def _check_trace(trace: pd.DataFrame) -> NDArray[np.int64]:
    if not isinstance(trace, pd.DataFrame):
        raise TypeError(f"trace must be a pandas DataFrame, got {type(trace).__name__}")
    missing = [c for c in TRACE_REQUIRED_COLUMNS if c not in trace.columns]
    if missing:
        raise ValueError(f"trace lacks column(s) {missing}")
    if len(trace) == 0:
        raise ValueError("trace has no rows")
    t = trace["time_s"].to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError("trace column time_s has NaN or infinite values")
    ns = time_ns(t)
    if np.any(np.diff(ns) <= 0):
        raise ValueError("trace column time_s must be strictly increasing")
    return ns


def _check_vehicles(vehicles: pd.DataFrame) -> pd.DataFrame:
    if not isinstance(vehicles, pd.DataFrame):
        raise TypeError(f"vehicles must be a pandas DataFrame, got {type(vehicles).__name__}")
    missing = [c for c in VEHICLE_COLUMNS if c not in vehicles.columns]
    if missing:
        raise ValueError(f"vehicles table lacks column(s) {missing}")
    v = vehicles.loc[:, list(VEHICLE_COLUMNS)].copy()
    numeric = [c for c in VEHICLE_COLUMNS if c not in ("vehicle_id", "is_ego")]
    for c in numeric:
        values = pd.to_numeric(v[c], errors="raise").to_numpy(dtype=np.float64)
        if not np.all(np.isfinite(values)):
            raise ValueError(f"vehicles column {c} has NaN or infinite values")
        v[c] = values
    for c in ("length_m", "width_m", "height_m"):
        if np.any(v[c].to_numpy() <= 0.0):
            raise ValueError(f"vehicles column {c} must be positive")
    if v["is_ego"].isna().any():
        raise ValueError("vehicles column is_ego has missing values")
    v["is_ego"] = v["is_ego"].astype(bool)
    v["vehicle_id"] = v["vehicle_id"].astype(str)
    v["time_ns"] = time_ns(v["time_s"].to_numpy())
    dup = v.duplicated(["time_ns", "vehicle_id"])
    if dup.any():
        row = v.loc[dup].iloc[0]
        raise ValueError(
            f"vehicles table lists {row['vehicle_id']!r} twice at time {row['time_s']} s"
        )
    flips = v.groupby("vehicle_id")["is_ego"].nunique()
    if (flips > 1).any():
        raise ValueError(f"vehicle(s) {list(flips[flips > 1].index)} are ego only at some times")
    return v.sort_values(["time_ns", "vehicle_id"], kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------- road


def road_lines(road: RoadGeometry) -> dict[str, FloatArray]:
    """The road's line strips, (N, 3) each: lane centres, divider, edges."""
    lane0 = np.asarray(road.lane_polyline_3d(0), dtype=np.float64)
    lane1 = np.asarray(road.lane_polyline_3d(1), dtype=np.float64)
    for name, line in (("lane 0", lane0), ("lane 1", lane1)):
        if line.ndim != 2 or line.shape[1] != 3 or len(line) < 2:
            raise ValueError(f"road {name} polyline must have shape (N >= 2, 3), got {line.shape}")
        if not np.all(np.isfinite(line)):
            raise ValueError(f"road {name} polyline has NaN or infinite values")
    w = float(road.lane_width_m)
    if not (math.isfinite(w) and w > 0.0):
        raise ValueError(f"road lane_width_m must be positive, got {w!r}")
    s = np.linspace(0.0, float(road.length_m), len(lane0))
    return {
        "lane_0": lane0,
        "lane_1": lane1,
        "divider": np.asarray(road.to_xyz(s, 0.0), dtype=np.float64),
        "edge_right": np.asarray(road.to_xyz(s, -w), dtype=np.float64),
        "edge_left": np.asarray(road.to_xyz(s, w), dtype=np.float64),
    }


def grade_colours(centre: FloatArray) -> NDArray[np.uint8]:
    """RGBA per centre-line point: grey when flat, towards red uphill and blue downhill.

    The grade is dz over the horizontal distance between neighbouring points (central
    differences), the road's rise-over-run convention.
    """
    run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(centre[:, :2], axis=0).T))])
    grade = np.gradient(centre[:, 2], run) if run[-1] > 0.0 else np.zeros(len(centre))
    u = np.clip(grade / GRADE_FULL_COLOUR, -1.0, 1.0)[:, None]
    grey = np.array([150.0, 150.0, 150.0])
    up, down = np.array([200.0, 80.0, 60.0]), np.array([60.0, 100.0, 200.0])
    rgb = np.where(u >= 0.0, grey + u * (up - grey), grey - u * (down - grey))
    rgba = np.concatenate([rgb, np.full((len(centre), 1), 255.0)], axis=1)
    return np.round(rgba).astype(np.uint8)


def dashes(line: FloatArray, dash_m: float = DASH_M, gap_m: float = DASH_GAP_M) -> list[FloatArray]:
    """The dashes of a dashed marking along ``line`` (N, 3): pieces ``dash_m`` long every
    ``dash_m + gap_m`` of (3-D) length, each with its end points interpolated on the line."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    run = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for a in np.arange(0.0, run[-1], dash_m + gap_m):
        b = min(a + dash_m, run[-1])
        inside = (run > a) & (run < b)
        s = np.concatenate([[a], run[inside], [b]])
        out.append(np.stack([np.interp(s, run, line[:, k]) for k in range(3)], axis=1))
    return out


def _log_road(rec: rr.RecordingStream, road: RoadGeometry) -> None:
    lines = road_lines(road)
    for name in ("lane_0", "lane_1"):
        rec.log(
            f"/world/road/{name}",
            rr.LineStrips3D(
                [lines[name]], colors=[LANE_CENTRE_COLOUR], radii=[LANE_CENTRE_RADIUS_M]
            ),
            static=True,
        )
    rec.log(
        "/world/road/divider",
        rr.LineStrips3D(
            dashes(lines["divider"]), colors=[MARKING_COLOUR], radii=[MARKING_RADIUS_M]
        ),
        static=True,
    )
    for name in ("edge_right", "edge_left"):
        rec.log(
            f"/world/road/{name}",
            rr.LineStrips3D([lines[name]], colors=[MARKING_COLOUR], radii=[MARKING_RADIUS_M]),
            static=True,
        )
    right, left = lines["edge_right"], lines["edge_left"]
    n = len(right)
    vertices = np.concatenate([right, left]) - np.array([0.0, 0.0, SURFACE_DROP_M])
    i = np.arange(n - 1)
    # Counter-clockwise seen from above (right edge, forward, left edge): normals point up.
    tris = np.concatenate(
        [np.stack([i, i + 1, n + i], axis=1), np.stack([i + 1, n + i + 1, n + i], axis=1)]
    )
    colour = grade_colours(lines["divider"])
    rec.log(
        "/world/road/surface",
        rr.Mesh3D(
            vertex_positions=vertices,
            triangle_indices=tris.astype(np.uint32),
            vertex_colors=np.concatenate([colour, colour]),
        ),
        static=True,
    )


# --------------------------------------------------------------------------- boxes on the road


class RoadSurface:
    """The road's centre line sampled every :data:`ROAD_SAMPLE_STEP_M`, with a 3-D search tree.

    ``s`` arc length [m], ``xyz`` (N, 3) centre-line points [m], ``heading`` [rad, ccw from +x]
    and ``grade`` (rise over run, central differences) per sample.
    """

    def __init__(self, road: RoadGeometry, step_m: float = ROAD_SAMPLE_STEP_M) -> None:
        length = float(road.length_m)
        if not (math.isfinite(length) and length > 0.0):
            raise ValueError(f"road length_m must be positive, got {length!r}")
        n = max(2, math.ceil(length / step_m) + 1)
        self.s = np.linspace(0.0, length, n)
        self.xyz = np.asarray(road.to_xyz(self.s, 0.0), dtype=np.float64)
        if self.xyz.shape != (n, 3) or not np.all(np.isfinite(self.xyz)):
            raise ValueError("road to_xyz must give finite (N, 3) points")
        dx, dy = np.gradient(self.xyz[:, 0]), np.gradient(self.xyz[:, 1])
        self.heading = np.arctan2(dy, dx)
        run = np.concatenate(
            [[0.0], np.cumsum(np.hypot(np.diff(self.xyz[:, 0]), np.diff(self.xyz[:, 1])))]
        )
        self.grade = np.gradient(self.xyz[:, 2], run)
        self._tree = cKDTree(self.xyz)

    def under(
        self, xyz: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        """(road height, grade, road heading, on road) below each point of ``xyz`` (M, 3).

        The nearest sample (in 3-D, so that the table height picks the level where roads cross)
        is refined by projecting onto its tangent, and height and grade are interpolated there.
        """
        _, i = self._tree.query(xyz)
        h = self.heading[i]
        tangent = np.stack([np.cos(h), np.sin(h)], axis=1)
        d = xyz[:, :2] - self.xyz[i, :2]
        along = np.einsum("ij,ij->i", d, tangent)
        across = np.abs(d[:, 0] * tangent[:, 1] - d[:, 1] * tangent[:, 0])
        s = np.clip(self.s[i] + along, self.s[0], self.s[-1])
        z = np.interp(s, self.s, self.xyz[:, 2])
        grade = np.interp(s, self.s, self.grade)
        on_road = (across <= OFF_ROAD_M) & (np.abs(xyz[:, 2] - z) <= OFF_ROAD_DZ_M)
        return z, grade, h, on_road


def pitch_on_road(
    grade: FloatArray, road_heading_rad: FloatArray, heading_rad: FloatArray
) -> FloatArray:
    """Nose-up pitch [rad] of a vehicle on a road of ``grade`` (rise over run, uphill positive
    along the road's direction): the slope along the vehicle's heading, ``atan(grade cos(dpsi))``
    with ``dpsi`` the heading relative to the road (a car driving against the road's direction
    up a hill points down)."""
    return np.arctan(grade * np.cos(heading_rad - road_heading_rad))


def box_quaternions(heading_rad: FloatArray, pitch_rad: FloatArray) -> FloatArray:
    """Quaternions (x, y, z, w) of yaw ``heading_rad`` about +z after a nose-up pitch.

    Nose up is a rotation by ``-pitch`` about the body y axis (left), so the product
    ``q_z(heading) * q_y(-pitch)`` takes body +x to ``(cos p cos h, cos p sin h, sin p)``.
    """
    sz, cz = np.sin(0.5 * heading_rad), np.cos(0.5 * heading_rad)
    sy, cy = np.sin(-0.5 * pitch_rad), np.cos(-0.5 * pitch_rad)
    return np.stack([-sz * sy, cz * sy, sz * cy, cz * cy], axis=1)


def place_boxes(surface: RoadSurface, v: pd.DataFrame) -> tuple[FloatArray, FloatArray]:
    """(box centres (N, 3), quaternions (N, 4)) of the vehicle rows, resting on the road.

    The box's bottom face touches the road at the footprint centre: the centre lies half the
    height above it along the pitched body's up axis ``(-sin p cos h, -sin p sin h, cos p)``.
    """
    xyz = v[["x_m", "y_m", "z_m"]].to_numpy(dtype=np.float64)
    heading = v["heading_rad"].to_numpy(dtype=np.float64)
    z_road, grade, road_heading, on_road = surface.under(xyz)
    z = np.where(on_road, z_road, xyz[:, 2])
    pitch = np.where(on_road, pitch_on_road(grade, road_heading, heading), 0.0)
    half_h = 0.5 * v["height_m"].to_numpy(dtype=np.float64)
    up = np.stack(
        [-np.sin(pitch) * np.cos(heading), -np.sin(pitch) * np.sin(heading), np.cos(pitch)], axis=1
    )
    centres = np.stack([xyz[:, 0], xyz[:, 1], z], axis=1) + half_h[:, None] * up
    return centres, box_quaternions(heading, pitch)


# --------------------------------------------------------------------------- chase camera


def smoothed_heading(time_s: FloatArray, heading_rad: FloatArray, window_s: float) -> FloatArray:
    """Centred moving average of the unwrapped heading over ``window_s``; shorter at the ends."""
    h = np.unwrap(np.asarray(heading_rad, dtype=np.float64))
    if len(h) < 3 or window_s <= 0.0:
        return h
    dt = float(np.median(np.diff(time_s)))
    half = int(round(0.5 * window_s / dt)) if dt > 0.0 else 0
    if half < 1:
        return h
    c = np.concatenate([[0.0], np.cumsum(h)])
    k = np.arange(len(h))
    lo, hi = np.maximum(k - half, 0), np.minimum(k + half + 1, len(h))
    return (c[hi] - c[lo]) / (hi - lo)


def chase_poses(
    target_xyz: FloatArray,
    heading_rad: FloatArray,
    back_m: float = EYE_BACK_M,
    up_m: float = EYE_UP_M,
    ahead_m: float = EYE_AHEAD_M,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(eye positions, look points, camera quaternions) of a chase camera, one per row.

    The eye is ``back_m`` behind the target along ``heading_rad`` and ``up_m`` above it and looks
    at the point ``ahead_m`` in front of it. The camera frame is RDF (x right, y down, z forward),
    the pinhole convention: its rotation has the world's right, down and forward as columns.
    """
    fwd_h = np.stack([np.cos(heading_rad), np.sin(heading_rad), np.zeros(len(heading_rad))], 1)
    eye = target_xyz - back_m * fwd_h + np.array([0.0, 0.0, up_m])
    look = target_xyz + ahead_m * fwd_h
    f = look - eye
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    r = np.cross(f, np.array([0.0, 0.0, 1.0]))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    d = np.cross(f, r)
    return eye, look, _matrix_to_quaternion(np.stack([r, d, f], axis=2))


def _matrix_to_quaternion(m: FloatArray) -> FloatArray:
    """Quaternions (x, y, z, w) of rotation matrices (N, 3, 3); w >= 0 branch with sign fix.

    Camera rotations here never turn by more than 180 deg, so the trace-based formula with the
    largest-diagonal fallback is enough.
    """
    q = np.zeros((len(m), 4))
    for k, a in enumerate(m):
        tr = a[0, 0] + a[1, 1] + a[2, 2]
        if tr > 0.0:
            w = 0.5 * math.sqrt(1.0 + tr)
            q[k] = [
                (a[2, 1] - a[1, 2]) / (4 * w),
                (a[0, 2] - a[2, 0]) / (4 * w),
                (a[1, 0] - a[0, 1]) / (4 * w),
                w,
            ]
        else:
            i = int(np.argmax(np.diag(a)))
            j, n = (i + 1) % 3, (i + 2) % 3
            t = 0.5 * math.sqrt(1.0 + a[i, i] - a[j, j] - a[n, n])
            v = np.zeros(3)
            v[i] = t
            v[j] = (a[j, i] + a[i, j]) / (4 * t)
            v[n] = (a[n, i] + a[i, n]) / (4 * t)
            q[k] = [*v, (a[n, j] - a[j, n]) / (4 * t)]
    return q


def _chase_camera(ego: pd.DataFrame) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(eye positions, look points, quaternions) of the chase camera over the ego's rows."""
    t = ego["time_s"].to_numpy(dtype=np.float64)
    heading = smoothed_heading(t, ego["heading_rad"].to_numpy(), EYE_HEADING_SMOOTHING_S)
    return chase_poses(ego[PLACED_CENTRE].to_numpy(), heading)


def _log_chase_camera(
    rec: rr.RecordingStream, ego: pd.DataFrame, poses: tuple[FloatArray, FloatArray, FloatArray]
) -> None:
    eye, _, quat = poses
    rec.log(
        CHASE_CAMERA,
        rr.Pinhole(
            fov_y=EYE_FOV_Y_RAD,
            aspect_ratio=16.0 / 9.0,
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=1.0,
            color=CAMERA_COLOUR,
        ),
        static=True,
    )
    rec.send_columns(
        CHASE_CAMERA,
        indexes=[_time_column(ego["time_ns"].to_numpy())],
        columns=rr.Transform3D.columns(translation=eye, quaternion=quat),
    )


# --------------------------------------------------------------------------- vehicles


def ego_entity(vehicle_id: str) -> str:
    """Entity path of an ego vehicle."""
    return f"/world/ego/{rr.escape_entity_path_part(vehicle_id)}"


PLACED_CENTRE = ["cx_m", "cy_m", "cz_m"]
PLACED_QUATERNION = ["qx", "qy", "qz", "qw"]


def _placed(v: pd.DataFrame, surface: RoadSurface) -> pd.DataFrame:
    """The vehicle table with each box's centre and rotation on the road."""
    centres, quats = place_boxes(surface, v)
    out = v.copy()
    out[PLACED_CENTRE] = centres
    out[PLACED_QUATERNION] = quats
    return out


def _log_egos(rec: rr.RecordingStream, v: pd.DataFrame, traced: str | None) -> None:
    """One moving transform and one static box per ego, labelled with its id. The label is
    sent on the timeline, not as static data (static data would hide the timeline's labels):
    the ``traced`` ego's labels come from its trace (``_log_ego_state``)."""
    for vid, rows in v.loc[v["is_ego"]].groupby("vehicle_id", sort=True):
        path = ego_entity(str(vid))
        dims = rows[["length_m", "width_m", "height_m"]].to_numpy()
        if np.ptp(dims, axis=0).max() > 1e-9:
            raise ValueError(f"ego {vid!r} changes its box dimensions during the episode")
        rec.log(
            path,
            rr.Boxes3D(half_sizes=[0.5 * dims[0]], fill_mode="solid", show_labels=True),
            static=True,
        )
        if str(vid) != traced:
            rec.send_columns(
                path,
                indexes=[_time_column(rows["time_ns"].to_numpy()[:1])],
                columns=rr.Boxes3D.columns(labels=[str(vid)]),
            )
        rec.send_columns(
            path,
            indexes=[_time_column(rows["time_ns"].to_numpy())],
            columns=rr.Transform3D.columns(
                translation=rows[PLACED_CENTRE].to_numpy(),
                quaternion=rows[PLACED_QUATERNION].to_numpy(),
            ),
        )


def neighbour_batches(v: pd.DataFrame) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(time_ns, batch length) of the neighbour boxes, empty batches for pauses included.

    The neighbour log has its own rate (e.g. 10 Hz); where it pauses for longer than
    :data:`NEIGHBOUR_PAUSE_FACTOR` median intervals (no neighbour at all near the ego), an empty
    batch one median interval after the last sample clears the boxes.
    """
    nb = v.loc[~v["is_ego"]]
    if nb.empty:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    times, counts = np.unique(nb["time_ns"].to_numpy(), return_counts=True)
    if len(times) < 2:
        return times, counts
    step = np.diff(times)
    median = int(np.median(step))
    pause = step > NEIGHBOUR_PAUSE_FACTOR * median
    clear_at = times[:-1][pause] + median
    all_t = np.concatenate([times, clear_at])
    all_n = np.concatenate([counts, np.zeros(len(clear_at), np.int64)])
    order = np.argsort(all_t, kind="stable")
    return all_t[order], all_n[order]


def _log_neighbours(rec: rr.RecordingStream, v: pd.DataFrame) -> int:
    nb = v.loc[~v["is_ego"]]
    times, lengths = neighbour_batches(v)
    if len(times) == 0:
        return 0
    colours = np.where(
        (nb["length_m"].to_numpy() > TRUCK_LENGTH_M)[:, None],
        np.array(TRUCK_COLOUR, np.uint8),
        np.array(NEIGHBOUR_COLOUR, np.uint8),
    )
    # Ids stay in the hover text; drawn labels would crowd the view in dense traffic.
    rec.log(
        "/world/neighbours",
        rr.Boxes3D.from_fields(fill_mode="solid", show_labels=False),
        static=True,
    )
    rec.send_columns(
        "/world/neighbours",
        indexes=[_time_column(times)],
        columns=rr.Boxes3D.columns(
            centers=nb[PLACED_CENTRE].to_numpy(),
            half_sizes=0.5 * nb[["length_m", "width_m", "height_m"]].to_numpy(),
            quaternions=nb[PLACED_QUATERNION].to_numpy(),
            colors=colours,
            labels=nb["vehicle_id"].to_numpy(dtype=str),
        ).partition(lengths),
    )
    return len(nb)


# --------------------------------------------------------------------------- trace


def _numeric_columns(trace: pd.DataFrame) -> list[str]:
    """Columns logged as timelines: numeric and boolean ones, and the driver's reaction.

    A detector's parameter fingerprint (``*_params_crc``) is an identifier, not a signal: a flat
    line of a checksum says nothing in the viewer."""
    return [
        c
        for c in trace.columns
        if c != "time_s"
        and not c.endswith("_params_crc")
        and (
            pd.api.types.is_numeric_dtype(trace[c])
            or pd.api.types.is_bool_dtype(trace[c])
            or c == "driver_reaction"
        )
    ]


def reaction_codes(values: pd.Series) -> FloatArray:
    """The driver's reaction as :data:`REACTION_CODES` (NaN for a value not listed)."""
    return values.map(REACTION_CODES).to_numpy(dtype=np.float64, na_value=np.nan)


def _detector_rows(trace: pd.DataFrame, column: str) -> NDArray[np.bool_] | None:
    """Rows at which a detector column is logged: where the detector decided a point (its
    outputs mean nothing between decisions); None: every row."""
    if column.endswith(("_threshold", "_decided")):
        return None
    for name in detector_names(trace.columns):
        if column.startswith(f"{name}_"):
            return trace[f"{name}_decided"].to_numpy(dtype=bool)
    return None


def _log_timelines(rec: rr.RecordingStream, trace: pd.DataFrame, ns: NDArray[np.int64]) -> None:
    for c in _numeric_columns(trace):
        path = f"/timeline/{timeline_group(c)}/{c}"
        if c == "driver_reaction":
            values = reaction_codes(trace[c])
        else:
            values = trace[c].to_numpy(dtype=np.float64, na_value=np.nan)
        rows = _detector_rows(trace, c) if timeline_group(c) == "detector" else None
        index_ns = ns if rows is None else ns[rows]
        if rows is not None:
            values = values[rows]
        style = {"names": [c]}
        if c in _SERIES_COLOURS:
            style["colors"] = [_SERIES_COLOURS[c]]
        rec.log(path, rr.SeriesLines(**style), static=True)
        rec.send_columns(
            path, indexes=[_time_column(index_ns)], columns=rr.Scalars.columns(scalars=values)
        )


def _flag(trace: pd.DataFrame, column: str) -> NDArray[np.bool_] | None:
    if column not in trace.columns:
        return None
    values = trace[column]
    if values.isna().any():
        raise ValueError(f"trace column {column} has missing values")
    return values.to_numpy(dtype=bool)


def _edges(flag: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(rows where ``flag`` turns on, rows where it turns off); on at row 0 counts as an onset."""
    d = np.diff(np.concatenate([[False], flag]).astype(np.int8))
    return np.flatnonzero(d > 0), np.flatnonzero(d < 0)


def _changes(trace: pd.DataFrame, column: str) -> list[tuple[int, object, object]]:
    """(row, old, new) wherever ``column`` changes value from one row to the next."""
    values = trace[column].to_numpy()
    rows = np.flatnonzero(values[1:] != values[:-1]) + 1
    return [(int(k), values[k - 1], values[k]) for k in rows]


def trace_events(trace: pd.DataFrame, episode_name: str = "") -> list[tuple[int, str, str]]:
    """(row, level, text) of the episode's events, in row order.

    Start and end of the episode (so a quiet episode still says what it was), UA onsets and
    ends, brake-fault onsets and ends, collision onsets, lane changes and driver-mode changes.
    """
    n = len(trace)
    name = f" {episode_name}" if episode_name else ""
    events: list[tuple[int, str, str]] = [(0, "INFO", f"episode{name} starts")]
    ua = _flag(trace, "ua_active")
    if ua is not None:
        on, off = _edges(ua)
        events += [(int(k), "WARN", "UA active") for k in on]
        events += [(int(k), "INFO", "UA ended") for k in off]
    brake = _flag(trace, "brake_fault_active")
    if brake is not None:
        on, off = _edges(brake)
        events += [(int(k), "WARN", "brake fault active") for k in on]
        events += [(int(k), "INFO", "brake fault ended") for k in off]
    events += _detector_events(trace)
    events += _assist_events(trace)
    if "driver_reaction" in trace.columns:
        events += [
            (k, "INFO" if b == "normal" else "WARN", f"driver reaction {a} -> {b}")
            for k, a, b in _changes(trace, "driver_reaction")
        ]
    hit = _flag(trace, "collision")
    if hit is not None:
        events += [(int(k), "ERROR", "collision") for k in _edges(hit)[0]]
    if "lane" in trace.columns:
        events += [(k, "INFO", f"lane change {a} -> {b}") for k, a, b in _changes(trace, "lane")]
    if "driver_mode" in trace.columns:
        events += [
            (k, "DEBUG", f"driver mode {a} -> {b}") for k, a, b in _changes(trace, "driver_mode")
        ]
    collisions = 0 if hit is None else len(_edges(hit)[0])
    end_s = float(trace["time_s"].iloc[-1])
    events.append((n - 1, "INFO", f"episode ends at {end_s:.2f} s, {collisions} collision(s)"))
    # Stable sort: at one row, the start comes first and the end last.
    events.sort(key=lambda e: (e[0], e[2].startswith("episode") and "ends" in e[2]))
    return events


def _detector_events(trace: pd.DataFrame) -> list[tuple[int, str, str]]:
    """One WARN per detector warning, with the point it is about and the peak score."""
    out = []
    for name in detector_names(trace.columns):
        warn = _flag(trace, f"{name}_warning")
        if warn is None:
            continue
        score = trace.get(f"{name}_score")
        point = trace.get(f"{name}_point_time_s")
        for k in np.flatnonzero(warn):
            text = f"{name}: UA warning"
            if point is not None:
                text += f" about {float(point.iloc[k]):.2f} s"
            if score is not None:
                text += f", score {float(score.iloc[k]):.2f}"
            out.append((int(k), "WARN", text))
    return out


_ASSIST_FLAGS = (
    ("assist_engine_cut", "brake assist: engine cut", "brake assist: engine reconnected"),
    ("assist_pull_off", "brake assist: pull-off message", "brake assist: pull-off ended"),
    ("assist_braking", "brake assist: extra braking on", "brake assist: extra braking off"),
)


def _assist_events(trace: pd.DataFrame) -> list[tuple[int, str, str]]:
    """Engine cut and reconnection, pull-off message, extra pump braking on and off."""
    out = []
    for column, on_text, off_text in _ASSIST_FLAGS:
        flag = _flag(trace, column)
        if flag is None:
            continue
        on, off = _edges(flag)
        out += [(int(k), "WARN", on_text) for k in on]
        out += [(int(k), "INFO", off_text) for k in off]
    return out


def _log_events(
    rec: rr.RecordingStream, trace: pd.DataFrame, ns: NDArray[np.int64], episode_name: str
) -> None:
    events = trace_events(trace, episode_name)
    rows = np.array([e[0] for e in events])
    rec.send_columns(
        "/events",
        indexes=[_time_column(ns[rows])],
        columns=rr.TextLog.columns(text=[e[2] for e in events], level=[e[1] for e in events]),
    )


def ego_labels(trace: pd.DataFrame, ego_id: str) -> list[str]:
    """The ego's label per row: its id, the UA magnitude while UA acts (``UA 0.30``, so a
    mild UA is seen as such), and ``WARNING`` for :data:`WARNING_HOLD_S` after a detector
    warning."""
    n = len(trace)
    ua = _flag(trace, "ua_active")
    mag = (
        trace["ua_gp_error"].to_numpy(dtype=np.float64, na_value=0.0)
        if "ua_gp_error" in trace.columns
        else trace["fault_magnitude"].to_numpy(dtype=np.float64, na_value=0.0)
        if "fault_magnitude" in trace.columns
        else np.zeros(n)
    )
    warned = np.zeros(n, dtype=bool)
    t = trace["time_s"].to_numpy(dtype=np.float64)
    for name in detector_names(trace.columns):
        for k in np.flatnonzero(trace[f"{name}_warning"].to_numpy(dtype=bool)):
            warned |= (t >= t[k]) & (t < t[k] + WARNING_HOLD_S)
    labels = []
    for k in range(n):
        text = ego_id
        if ua is not None and ua[k]:
            text += f" | UA {mag[k]:.2f}"
        if warned[k]:
            text += " | WARNING"
        labels.append(text)
    return labels


def _log_ego_state(
    rec: rr.RecordingStream, ego_path: str, ego_id: str, trace: pd.DataFrame,
    ns: NDArray[np.int64],
) -> None:  # fmt: skip
    """Colour and label the traced ego by its state, sent only where the state changes."""
    n = len(trace)
    ua = _flag(trace, "ua_active")
    hit = _flag(trace, "collision")
    state = np.zeros(n, np.int8)
    if ua is not None:
        state[ua] = 1
    if hit is not None:
        state[hit] = 2
    change = np.concatenate([[0], np.flatnonzero(np.diff(state)) + 1])
    palette = np.array([EGO_COLOUR, EGO_UA_COLOUR, EGO_COLLISION_COLOUR], np.uint8)
    rec.send_columns(
        ego_path,
        indexes=[_time_column(ns[change])],
        columns=rr.Boxes3D.columns(colors=palette[state[change]]),
    )
    labels = np.array(ego_labels(trace, ego_id), dtype=object)
    moved = np.concatenate([[0], np.flatnonzero(labels[1:] != labels[:-1]) + 1])
    rec.send_columns(
        ego_path,
        indexes=[_time_column(ns[moved])],
        columns=rr.Boxes3D.columns(labels=labels[moved].astype(str)),
    )


LEGEND_MARKDOWN = """\
**Road surface**: grey flat; towards red uphill and blue downhill, full colour at ±8 % grade
(in the direction of travel). White lines: road edges (solid) and the lane divider (dashed);
thin blue lines: lane centres.

**Vehicles**: ego orange, magenta while UA acts, red after a collision; its label shows the UA
magnitude (`UA 0.30`) and `WARNING` for a second after a detector warning. Cars cyan, trucks
green.

**Plots**: driver reaction 0 normal, 1 noticed, 2 shock, 3 braking; `throttle` is what the
engine gets (the pedal plus any UA); a detector's score and thresholds are drawn at the points
it decided.
"""
"""What the colours and codes of the recording mean (``/legend``)."""


# --------------------------------------------------------------------------- blueprint


GROUP_TITLES = {
    "speed": "Speed [m/s]",
    "acceleration": "Acceleration [m/s²]",
    "pedals": "Pedals [0-1]",
    "gaps": "Gaps [m]",
    "faults": "Faults and driver reaction",
    "detector": "UA detector",
    "assist": "Brake assist",
    "driver": "Driver reaction (0-3)",
    "steering": "Steering wheel [rad]",
    "sensor_flags": "Sensor valid (0/1)",
    "other": "Other",
}
"""Title of each timeline group's plot."""

HEADLINE_SERIES = {
    "speed": ("speed_mps", "leader_speed_mps", "driver_desired_speed_mps"),
    "acceleration": ("accel_mps2",),
    "pedals": ("accel_pedal", "brake_pedal", "throttle"),
    "gaps": ("leader_gap_m", "follower_gap_m"),
    "faults": ("ua_active", "ua_gp_error", "collision", "brake_fault_active", "driver_reaction"),
    "assist": ("assist_engine_cut", "assist_pull_off", "assist_braking", "assist_brake"),
}
"""Series shown in the always-visible plots (where the trace has them); every series of every
group is in the tabbed plots below them. A plot with a dozen series is unreadable, and its
legend covers the curves. The faults plot also shows the driver's reaction (group
``driver``); each detector gets a plot of its warning, peak score and threshold beside the UA
label (:func:`detector_headline`)."""


def detector_headline(name: str) -> tuple[str, ...]:
    """The series of a detector's headline plot (the fault label is added beside them)."""
    return (f"{name}_warning", f"{name}_score", f"{name}_peak_threshold", f"{name}_rise_score")


def _time_axis(end_s: float) -> rrb.TimeAxis:
    """The plots' time axis from :data:`LEGEND_MARGIN_FRACTION` of the episode before 0 s to
    its end, so the legend in the top left corner covers no data."""
    start = -LEGEND_MARGIN_FRACTION * max(end_s, 1e-3)
    return rrb.TimeAxis(
        view_range=rr.TimeRange(
            start=rr.TimeRangeBoundary.absolute(seconds=start),
            end=rr.TimeRangeBoundary.absolute(seconds=end_s),
        )
    )


def _plot(name: str, origin: str, contents: list[str] | None, end_s: float) -> rrb.TimeSeriesView:
    extra = {} if contents is None else {"contents": contents}
    return rrb.TimeSeriesView(
        name=name, origin=origin, axis_x=_time_axis(end_s),
        plot_legend=rrb.PlotLegend(corner="LeftTop", visible=True), **extra,
    )  # fmt: skip


def _headline_views(columns: Sequence[str], end_s: float) -> list[rrb.TimeSeriesView]:
    present = set(columns)
    views = []
    for group, names in HEADLINE_SERIES.items():
        shown = [c for c in names if c in present and timeline_group(c) in (group, "driver")]
        if shown:
            paths = [f"/timeline/{timeline_group(c)}/{c}" for c in shown]
            views.append(_plot(GROUP_TITLES[group], "/timeline", paths, end_s))
        if group == "faults":
            for det in detector_names(columns):
                shown = [c for c in detector_headline(det) if c in present]
                paths = [f"/timeline/detector/{c}" for c in shown]
                if "ua_active" in present:
                    paths.append("/timeline/faults/ua_active")
                views.append(_plot(f"{GROUP_TITLES['detector']}: {det}", "/timeline", paths, end_s))
    return views


def _blueprint(
    columns: Sequence[str], eye: tuple[FloatArray, FloatArray] | None, end_s: float = 1.0
) -> rrb.Blueprint:
    """Chase view, events and legend on the left, headline plots and tabs of all series on the
    right; ``end_s`` is the episode's last time [s].

    With an ego, the 3-D eye tracks :data:`CHASE_CAMERA` and starts at its first pose ``eye``
    (position, look point), which is also where the eye stays if the tracking is cleared.
    """
    controls = None
    if eye is not None:
        position, target = eye
        controls = rrb.EyeControls3D(
            position=position,
            look_target=target,
            eye_up=[0.0, 0.0, 1.0],
            tracking_entity=CHASE_CAMERA,
        )
    scene = rrb.Spatial3DView(name="Road", origin="/world", eye_controls=controls)
    events = rrb.TextLogView(name="Events", origin="/events")
    legend = rrb.TextDocumentView(name="Legend", origin="/legend")
    groups = {timeline_group(c) for c in columns}
    plots: list = _headline_views(columns, end_s)
    every = [g for g in GROUP_TITLES if g in groups]
    if every:
        plots.append(
            rrb.Tabs(
                *[_plot(f"All: {GROUP_TITLES[g]}", f"/timeline/{g}", None, end_s) for g in every]
            )
        )
    left = rrb.Vertical(scene, rrb.Horizontal(events, legend, column_shares=[3, 2]),
                        row_shares=[3, 1])  # fmt: skip
    panels = (
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )
    if not plots:
        return rrb.Blueprint(left, *panels)
    shares = [1] * (len(plots) - 1) + [2 if len(plots) < 7 else 1]
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Vertical(*plots, row_shares=shares), column_shares=[3, 2]),
        *panels,
    )


# --------------------------------------------------------------------------- entry point


def record_episode(
    path: Path,
    road: RoadGeometry,
    trace: pd.DataFrame,
    vehicles: pd.DataFrame,
    *,
    episode_name: str,
    spawn_viewer: bool = False,
) -> Path:
    """Write an episode to the ``.rrd`` file ``path`` and return the path.

    ``trace`` is the episode's 50 Hz trace (``time_s`` plus any numeric columns: every one is
    logged under ``/timeline/<group>/<column>``; ``ua_active``, ``collision`` and ``lane``
    also give text events and the ego colour). ``vehicles`` is the long-form box table of
    :data:`VEHICLE_COLUMNS`; the trace describes the first ego in id order, which the 3-D
    view follows. ``episode_name`` becomes the recording id and name. With ``spawn_viewer``
    the Rerun viewer opens the file, only where a display exists ($DISPLAY or
    $WAYLAND_DISPLAY); without one it is silently skipped.
    """
    if not isinstance(episode_name, str) or not episode_name.strip():
        raise ValueError(f"episode_name must be a non-empty string, got {episode_name!r}")
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"recording path must end in .rrd, got {path.name!r}")
    ns = _check_trace(trace)
    v = _placed(_check_vehicles(vehicles), RoadSurface(road))
    columns = _numeric_columns(trace)
    ego_ids = sorted(v.loc[v["is_ego"], "vehicle_id"].unique())
    ego_id = str(ego_ids[0]) if ego_ids else None
    camera = None
    if ego_id is not None:
        ego_rows = v.loc[v["vehicle_id"] == ego_id]
        camera = _chase_camera(ego_rows)
    end_s = float(trace["time_s"].iloc[-1])
    blueprint = _blueprint(columns, None if camera is None else (camera[0][0], camera[1][0]), end_s)

    path.parent.mkdir(parents=True, exist_ok=True)
    # No automatic properties: they carry the wall-clock start time, and the same episode
    # should give the same recording content.
    rec = rr.RecordingStream("ua_sumo", recording_id=episode_name, send_properties=False)
    rec.save(path, default_blueprint=blueprint)
    rec.send_recording_name(episode_name)
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_road(rec, road)
    _log_egos(rec, v, ego_id)
    _log_neighbours(rec, v)
    _log_timelines(rec, trace, ns)
    _log_events(rec, trace, ns, episode_name)
    rec.log("/legend", rr.TextDocument(LEGEND_MARKDOWN, media_type="text/markdown"), static=True)
    if ego_id is not None:
        _log_chase_camera(rec, ego_rows, camera)
        _log_ego_state(rec, ego_entity(ego_id), ego_id, trace, ns)
    rec.flush()
    rec.disconnect()

    if spawn_viewer:
        open_viewer(path)
    return path


def open_viewer(path: Path) -> bool:
    """Open the Rerun viewer on ``path`` where a display exists; returns whether it did."""
    if not has_display():
        return False
    subprocess.Popen(
        viewer_command(path),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    return True
