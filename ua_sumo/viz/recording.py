"""Record one episode to a Rerun ``.rrd`` file: road, vehicles and timelines.

The file holds, on one ``sim_time`` duration timeline in integer nanoseconds:

``/world/road/...``
    Static geometry: the centre lines of lanes 0 and 1, the lane divider (the road centre line,
    the SUMO edge shape), the two road edges at +-lane_width from the centre line, all as 3-D
    line strips at the road's elevation, and a flat-shaded surface mesh coloured by grade
    (red uphill, blue downhill), drawn :data:`SURFACE_DROP_M` below the lines so they stay
    visible.
``/world/ego/<vehicle_id>``
    Each ego (``is_ego`` rows of the vehicle table) as a box under a moving ``Transform3D``
    (translation = box centre, yaw = heading), so a 3-D view can track it. Its colour follows
    the trace: normal, UA active, collision.
``/world/neighbours``
    All other vehicles as one Boxes3D entity, one batch per logged time; a batch may be empty,
    and a pause in the neighbour log longer than 1.5 of its usual interval clears the boxes.
``/timeline/<group>/<column>``
    Every numeric (or boolean, as 0/1) trace column as a scalar series; groups: ``speed``,
    ``acceleration``, ``pedals``, ``steering``, ``gaps``, ``faults``, ``other``.
``/events``
    Text log of UA onsets and ends, collisions and lane changes.

Everything is sent in columns (``send_columns``), none of it per step, and no wall-clock
timeline is written. The blueprint is saved into the file.

The vehicle table is long-form: ``time_s, vehicle_id, x_m, y_m, z_m, heading_rad, length_m,
width_m, height_m, is_ego``, with box centre positions and heading counter-clockwise from +x.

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

EYE_BACK_M = 45.0
"""Initial distance of the 3-D eye behind the ego, along its heading [m]."""
EYE_UP_M = 20.0
"""Initial height of the 3-D eye above the ego [m]."""

EGO_COLOUR = (230, 120, 20, 255)
EGO_UA_COLOUR = (220, 30, 200, 255)
EGO_COLLISION_COLOUR = (200, 0, 0, 255)
NEIGHBOUR_COLOUR = (90, 140, 200, 255)
TRUCK_COLOUR = (70, 90, 130, 255)
TRUCK_LENGTH_M = 7.0
"""Neighbours longer than this are drawn in the truck colour [m]."""
LANE_COLOUR = (240, 240, 240, 255)
DIVIDER_COLOUR = (250, 210, 60, 255)
EDGE_COLOUR = (30, 30, 30, 255)

VEHICLE_COLUMNS = (
    "time_s",
    "vehicle_id",
    "x_m",
    "y_m",
    "z_m",
    "heading_rad",
    "length_m",
    "width_m",
    "height_m",
    "is_ego",
)
"""Columns the vehicle table must have."""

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
    "ua_active": (220, 30, 200),
    "collision": (200, 0, 0),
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


def time_ns(time_s: ArrayLikeFloat) -> NDArray[np.int64]:
    """Seconds to integer nanoseconds, rounded (the same rounding for every entity)."""
    return np.round(np.asarray(time_s, dtype=np.float64) * 1e9).astype(np.int64)


def _time_column(ns: NDArray[np.int64]) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _yaw_quaternions(heading_rad: FloatArray) -> FloatArray:
    """Quaternions (x, y, z, w) of a rotation by ``heading_rad`` about +z."""
    half = 0.5 * heading_rad
    q = np.zeros((len(heading_rad), 4))
    q[:, 2] = np.sin(half)
    q[:, 3] = np.cos(half)
    return q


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


def _log_road(rec: rr.RecordingStream, road: RoadGeometry) -> None:
    lines = road_lines(road)
    colours = {
        "lane_0": LANE_COLOUR,
        "lane_1": LANE_COLOUR,
        "divider": DIVIDER_COLOUR,
        "edge_right": EDGE_COLOUR,
        "edge_left": EDGE_COLOUR,
    }
    for name, line in lines.items():
        rec.log(
            f"/world/road/{name}",
            rr.LineStrips3D([line], colors=[colours[name]], radii=[0.08]),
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


# --------------------------------------------------------------------------- vehicles


def ego_entity(vehicle_id: str) -> str:
    """Entity path of an ego vehicle."""
    return f"/world/ego/{rr.escape_entity_path_part(vehicle_id)}"


def _log_egos(rec: rr.RecordingStream, v: pd.DataFrame) -> list[str]:
    """One moving transform and static box per ego; returns the entity paths in id order."""
    paths = []
    for vid, rows in v.loc[v["is_ego"]].groupby("vehicle_id", sort=True):
        path = ego_entity(str(vid))
        dims = rows[["length_m", "width_m", "height_m"]].to_numpy()
        if np.ptp(dims, axis=0).max() > 1e-9:
            raise ValueError(f"ego {vid!r} changes its box dimensions during the episode")
        rec.log(path, rr.Boxes3D(half_sizes=[0.5 * dims[0]], fill_mode="solid"), static=True)
        rec.send_columns(
            path,
            indexes=[_time_column(rows["time_ns"].to_numpy())],
            columns=rr.Transform3D.columns(
                translation=rows[["x_m", "y_m", "z_m"]].to_numpy(),
                quaternion=_yaw_quaternions(rows["heading_rad"].to_numpy()),
            ),
        )
        paths.append(path)
    return paths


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
            centers=nb[["x_m", "y_m", "z_m"]].to_numpy(),
            half_sizes=0.5 * nb[["length_m", "width_m", "height_m"]].to_numpy(),
            quaternions=_yaw_quaternions(nb["heading_rad"].to_numpy()),
            colors=colours,
            labels=nb["vehicle_id"].to_numpy(dtype=str),
        ).partition(lengths),
    )
    return len(nb)


# --------------------------------------------------------------------------- trace


def _numeric_columns(trace: pd.DataFrame) -> list[str]:
    return [
        c
        for c in trace.columns
        if c != "time_s"
        and (pd.api.types.is_numeric_dtype(trace[c]) or pd.api.types.is_bool_dtype(trace[c]))
    ]


def _log_timelines(rec: rr.RecordingStream, trace: pd.DataFrame, ns: NDArray[np.int64]) -> None:
    index = [_time_column(ns)]
    for c in _numeric_columns(trace):
        path = f"/timeline/{timeline_group(c)}/{c}"
        values = trace[c].to_numpy(dtype=np.float64, na_value=np.nan)
        style = {"names": [c]}
        if c in _SERIES_COLOURS:
            style["colors"] = [_SERIES_COLOURS[c]]
        rec.log(path, rr.SeriesLines(**style), static=True)
        rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(scalars=values))


def _flag(trace: pd.DataFrame, column: str) -> NDArray[np.bool_] | None:
    if column not in trace.columns:
        return None
    values = trace[column]
    if values.isna().any():
        raise ValueError(f"trace column {column} has missing values")
    return values.to_numpy(dtype=bool)


def trace_events(trace: pd.DataFrame) -> list[tuple[int, str, str]]:
    """(row, level, text) for UA onsets/ends, collision onsets and lane changes, in row order."""
    events: list[tuple[int, str, str]] = []
    ua = _flag(trace, "ua_active")
    if ua is not None:
        edges = np.flatnonzero(np.diff(np.concatenate([[False], ua]).astype(np.int8)))
        for k in edges:
            events.append((int(k), "WARN", "UA active") if ua[k] else (int(k), "INFO", "UA ended"))
    hit = _flag(trace, "collision")
    if hit is not None:
        for k in np.flatnonzero(hit & ~np.concatenate([[False], hit[:-1]])):
            events.append((int(k), "ERROR", "collision"))
    if "lane" in trace.columns:
        lane = trace["lane"].to_numpy()
        for k in np.flatnonzero(lane[1:] != lane[:-1]) + 1:
            events.append((int(k), "INFO", f"lane change {lane[k - 1]} -> {lane[k]}"))
    events.sort(key=lambda e: e[0])
    return events


def _log_events(rec: rr.RecordingStream, trace: pd.DataFrame, ns: NDArray[np.int64]) -> None:
    events = trace_events(trace)
    if not events:
        return
    rows = np.array([e[0] for e in events])
    rec.send_columns(
        "/events",
        indexes=[_time_column(ns[rows])],
        columns=rr.TextLog.columns(text=[e[2] for e in events], level=[e[1] for e in events]),
    )


def _log_ego_state_colour(
    rec: rr.RecordingStream, ego_path: str, trace: pd.DataFrame, ns: NDArray[np.int64]
) -> None:
    """Colour the traced ego by its state, sent only where the state changes."""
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


# --------------------------------------------------------------------------- blueprint


def _blueprint(
    groups: set, ego_path: str | None, eye: tuple[FloatArray, FloatArray] | None
) -> rrb.Blueprint:
    controls = None
    if eye is not None:
        position, target = eye
        controls = rrb.EyeControls3D(
            position=position,
            look_target=target,
            eye_up=[0.0, 0.0, 1.0],
            tracking_entity=ego_path,
        )
    scene = rrb.Spatial3DView(name="Road", origin="/world", eye_controls=controls)
    events = rrb.TextLogView(name="Events", origin="/events")
    titles = {
        "speed": "Speed [m/s]",
        "acceleration": "Acceleration [m/s²]",
        "pedals": "Pedals [0-1]",
        "gaps": "Gaps [m]",
        "faults": "Faults (0/1)",
        "steering": "Steering wheel [rad]",
        "other": "Other",
    }
    main = [g for g in ("speed", "acceleration", "pedals", "gaps") if g in groups]
    extra = [g for g in ("faults", "steering", "other") if g in groups]
    plots = [rrb.TimeSeriesView(name=titles[g], origin=f"/timeline/{g}") for g in main]
    if extra:
        plots.append(
            rrb.Tabs(*[rrb.TimeSeriesView(name=titles[g], origin=f"/timeline/{g}") for g in extra])
        )
    left = rrb.Vertical(scene, events, row_shares=[3, 1])
    if not plots:
        return rrb.Blueprint(left, rrb.TimePanel(timeline=TIMELINE))
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Vertical(*plots), column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE),
    )


def _initial_eye(v: pd.DataFrame, ego_id: str | None) -> tuple[FloatArray, FloatArray] | None:
    """Eye :data:`EYE_BACK_M` behind and :data:`EYE_UP_M` above the first ego pose."""
    rows = v.loc[v["vehicle_id"] == ego_id] if ego_id is not None else v
    if rows.empty:
        return None
    first = rows.iloc[0]
    target = np.array([first["x_m"], first["y_m"], first["z_m"]])
    h = float(first["heading_rad"]) if ego_id is not None else 0.0
    back = np.array([-EYE_BACK_M * math.cos(h), -EYE_BACK_M * math.sin(h), EYE_UP_M])
    return target + back, target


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
    v = _check_vehicles(vehicles)
    groups = {timeline_group(c) for c in _numeric_columns(trace)}
    ego_ids = sorted(v.loc[v["is_ego"], "vehicle_id"].unique())
    ego_id = str(ego_ids[0]) if ego_ids else None
    ego_path = ego_entity(ego_id) if ego_id is not None else None
    blueprint = _blueprint(groups, ego_path, _initial_eye(v, ego_id))

    path.parent.mkdir(parents=True, exist_ok=True)
    # No automatic properties: they carry the wall-clock start time, and the same episode
    # should give the same recording content.
    rec = rr.RecordingStream("ua_sumo", recording_id=episode_name, send_properties=False)
    rec.save(path, default_blueprint=blueprint)
    rec.send_recording_name(episode_name)
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_road(rec, road)
    _log_egos(rec, v)
    _log_neighbours(rec, v)
    _log_timelines(rec, trace, ns)
    _log_events(rec, trace, ns)
    if ego_path is not None:
        _log_ego_state_colour(rec, ego_path, trace, ns)
    rec.flush()
    rec.disconnect()

    if spawn_viewer and has_display():
        subprocess.Popen(
            viewer_command(path),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    return path
