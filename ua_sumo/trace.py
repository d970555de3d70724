"""The episode trace: one row per 50 Hz step. This module is the one place its schema lives.

Every column is listed in ``COLUMNS`` with its unit and meaning; ``TraceBuffer`` collects rows
into preallocated arrays during the episode (appending to Python lists per column costs more
than the whole SUMO step) and turns them into a pandas DataFrame at the end. Traces are written
as Parquet with the schema and the episode's metadata (seeds, config) in the file's key-value
metadata.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ua_sumo.sensors.channels import CHANNELS


@dataclass(frozen=True, slots=True)
class Column:
    name: str
    dtype: str
    unit: str
    doc: str


COLUMNS: tuple[Column, ...] = (
    Column("time_s", "f8", "s", "simulation time at the end of the step"),
    Column("step", "i4", "-", "step index from 0"),
    # ego pose and motion (true values, our plant)
    Column("s_m", "f8", "m", "arc length of the ego centre along the road centre line, no wrap"),
    Column("lateral_m", "f8", "m", "ego centre offset left of the road centre line"),
    Column("heading_rad", "f8", "rad", "ego heading relative to the road, ccw positive"),
    Column("x_m", "f8", "m", "ego centre, network x"),
    Column("y_m", "f8", "m", "ego centre, network y"),
    Column("z_m", "f8", "m", "ego centre, road elevation"),
    Column("lane", "i1", "-", "lane of the ego centre: 0 inner, 1 passing"),
    Column("grade", "f8", "-", "road grade at the ego, rise over run, uphill positive"),
    Column("curvature_1pm", "f8", "1/m", "road curvature at the ego, left positive"),
    Column("speed_mps", "f8", "m/s", "overall ego speed"),
    Column("vx_mps", "f8", "m/s", "ego longitudinal (body x) velocity"),
    Column("vy_mps", "f8", "m/s", "ego lateral (body y, left) velocity"),
    Column("vz_mps", "f8", "m/s", "ego vertical velocity, up positive"),
    Column("accel_mps2", "f8", "m/s^2", "ego longitudinal acceleration"),
    Column("yaw_rate_radps", "f8", "rad/s", "ego yaw rate, ccw positive"),
    # driver command and what reached the plant
    Column("accel_pedal_cmd", "f8", "-", "driver's accelerator pedal, fraction [0, 1]"),
    Column("brake_pedal_cmd", "f8", "-", "driver's brake pedal, fraction [0, 1]"),
    Column("steering_wheel_rad", "f8", "rad", "driver's steering-wheel angle, left positive"),
    Column("accel_pedal", "f8", "-", "accelerator pedal the ECU receives (GP_real, eq. 2.16)"),
    Column("brake_pedal", "f8", "-", "brake pedal reaching the brake system"),
    Column("throttle", "f8", "-", "throttle opening, fraction [0, 1]"),
    Column("engine_rpm", "f8", "rpm", "engine speed"),
    Column("gear", "i1", "-", "gear engaged (0 neutral)"),
    Column("engine_torque_nm", "f8", "N m", "engine output torque"),
    Column("brake_torque_nm", "f8", "N m", "total friction-brake torque"),
    # neighbours (NaN / empty when none within the look-ahead)
    Column("leader_id", "str", "-", "vehicle ahead in the ego's lane"),
    Column("leader_gap_m", "f8", "m", "bumper-to-bumper gap to the leader"),
    Column("leader_speed_mps", "f8", "m/s", "speed of the leader"),
    Column("follower_gap_m", "f8", "m", "gap from the follower in the ego's lane to the ego"),
    Column("follower_speed_mps", "f8", "m/s", "speed of the follower"),
    Column("adjacent_leader_gap_m", "f8", "m", "gap to the leader in the other lane"),
    Column("adjacent_follower_gap_m", "f8", "m", "gap from the follower in the other lane"),
    Column("sumo_speed_mps", "f8", "m/s", "ego speed as SUMO reports it"),
    Column("sumo_lane", "i1", "-", "ego lane as SUMO reports it"),
    Column("collision", "bool", "-", "ego in contact with another vehicle this step"),
    Column("collision_with", "str", "-", "ids of the vehicles in contact, ';'-separated"),
    # ground truth of the faults (filled by ua_sumo.faults; zero / 'none' when no fault)
    Column("ua_active", "bool", "-", "ground truth: unintended acceleration is acting"),
    Column("fault_kind", "str", "-", "ground truth: kind of the active fault, 'none' if none"),
    Column("fault_magnitude", "f8", "-", "ground truth: magnitude of the active fault"),
    Column("fault_event_id", "i4", "-", "ground truth: id of the active fault event, -1 if none"),
    Column("ua_gp_error", "f8", "-", "ground truth: scheduled gas-pedal error GP_err (2.16)"),
    Column("ua_engine_torque_offset_nm", "f8", "N m", "ground truth: engine-torque error (2.17)"),
    Column("ua_drive_wheel_speed_offset_mps", "f8", "m/s", "ground truth: drive-wheel kick (2.14)"),
    Column("brake_fault_active", "bool", "-", "ground truth: brake weakened or lost (2.15)"),
    Column("brake_effectiveness", "f8", "-", "ground truth: factor on the brake torque"),
    Column("combined_phase", "str", "-", "ground truth: phase of the combined fault (Fig. 2.8)"),
    # the driver's own state (the human driver fills these; defaults otherwise)
    Column("driver_reaction", "str", "-", "driver's reaction to UA: normal/noticed/shock/braking"),
    Column("driver_mode", "str", "-", "ACC-like mode of the driver: free or following"),
    Column("driver_desired_speed_mps", "f8", "m/s", "driver's desired speed (its estimate)"),
    Column("driver_target_lane", "i1", "-", "lane the driver is heading for"),
    Column("driver_lane_changing", "bool", "-", "a lane change is in progress"),
    Column("competitor_q_hat", "f8", "-", "estimated aggressiveness of the competitor (3.29)"),
    # the SUMO car that answers the ego's lane change (section 3.3.2), '' when none
    Column("competitor_id", "str", "-", "SUMO car playing the lane-change game against the ego"),
    Column("competitor_q", "f8", "-", "its true aggressiveness q"),
    Column("competitor_accel_cmd_mps2", "f8", "m/s^2", "acceleration it was commanded"),
    # sensors (section 2.3.4): measured values with noise, NaN where invalid
    *(
        col
        for spec in CHANNELS
        for col in (
            Column(f"meas_{spec.name}", "f8", spec.unit, f"measured {spec.name} (noisy)"),
            Column(f"meas_{spec.name}_valid", "bool", "-", f"{spec.name} reading is valid"),
        )
    ),
    Column("meas_grade_est_rad", "f8", "rad", "road slope from GPS velocities (eq. 2.21)"),
    Column("meas_grade_valid", "bool", "-", "the grade estimate is fresh and valid"),
    Column("meas_gps_fresh", "bool", "-", "the GPS produced a new fix this step"),
)

COLUMN_NAMES = tuple(c.name for c in COLUMNS)

VEHICLE_COLUMNS: tuple[str, ...] = (
    "time_s", "vehicle_id", "x_m", "y_m", "z_m", "heading_rad", "length_m", "width_m",
    "height_m", "is_ego",
)  # fmt: skip
"""The vehicle-box table of a recorded episode (long form, one row per vehicle and time): box
centre x, y [m], road height at it z [m], heading ccw from +x [rad], size [m], the ego flag."""
_BY_NAME = {c.name: c for c in COLUMNS}


def schema_markdown() -> str:
    """The schema as a Markdown table (for the README and data cards)."""
    rows = ["| column | unit | meaning |", "|---|---|---|"]
    rows += [f"| `{c.name}` | {c.unit} | {c.doc} |" for c in COLUMNS]
    return "\n".join(rows)


class TraceBuffer:
    """Collects trace rows, then builds the column arrays once at the end.

    A row comes as a tuple of the values of the buffer's ``fixed`` columns, in that order (what
    every row fills: a tuple is cheaper to build than a dict and is kept as it came), and a
    dict of any other columns; a value in the dict overrides the fixed one. ``to_frame`` fills
    each column's array from the rows, with the defaults for what a row did not fill: "" for
    text, NaN for floats, 0 else. Appending costs a list append, not a hundred array writes per
    tick."""

    def __init__(
        self, n_steps: int, extra: tuple[Column, ...] = (), fixed: tuple[str, ...] = ()
    ) -> None:
        self.columns = COLUMNS + extra
        names = [c.name for c in self.columns]
        missing = [f for f in fixed if f not in names]
        if missing or len(set(fixed)) != len(fixed):
            raise KeyError(f"fixed trace columns not in the schema or repeated: {list(fixed)}")
        self.fixed = tuple(fixed)
        self._fixed_rows: list[tuple] = []
        self._rows: list[dict[str, object]] = []
        self.capacity = n_steps

    def append(self, row: dict[str, object], fixed: tuple = ()) -> None:
        if len(self._rows) >= self.capacity:
            raise IndexError("trace buffer is full")
        if len(fixed) != len(self.fixed):
            raise ValueError(f"a row needs {len(self.fixed)} fixed values, got {len(fixed)}")
        self._fixed_rows.append(fixed)
        self._rows.append(row)

    def __len__(self) -> int:
        return len(self._rows)

    def to_frame(self) -> pd.DataFrame:
        rows, n = self._rows, len(self._rows)
        names = {c.name for c in self.columns}
        keys = set().union(*rows) if rows else set()
        unknown = keys - names
        if unknown:
            raise KeyError(f"trace rows hold columns the schema lacks: {sorted(unknown)}")
        fixed = dict(zip(self.fixed, zip(*self._fixed_rows, strict=True), strict=True)) if n else {}
        data = {}
        for c in self.columns:
            name = c.name
            fill = "" if c.dtype == "str" else math.nan if c.dtype == "f8" else 0
            values = fixed.get(name)
            if values is None:
                values = [r.get(name, fill) for r in rows]
            elif name in keys:
                values = [r.get(name, v) for r, v in zip(rows, values, strict=True)]
            if c.dtype == "str":
                data[name] = np.fromiter(values, dtype=object, count=n)
                continue
            arr = np.empty(n, dtype=np.dtype(c.dtype) if c.dtype != "f8" else float)
            arr[:] = values  # the casts of an array write
            data[name] = arr
        return pd.DataFrame(data)


def parquet_bytes(frame: pd.DataFrame, metadata: dict[str, object]) -> bytes:
    """A trace as Parquet file content, with its metadata (JSON under the key ``ua_sumo``)
    and the units of the schema's columns (``ua_sumo_units``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"ua_sumo"] = json.dumps(metadata, sort_keys=True, default=str).encode()
    units = {c.name: c.unit for c in COLUMNS if c.name in frame.columns}
    meta[b"ua_sumo_units"] = json.dumps(units, sort_keys=True).encode()
    table = table.replace_schema_metadata(meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def write_parquet(frame: pd.DataFrame, path: Path, metadata: dict[str, object]) -> Path:
    """Write a trace with its metadata; a crash mid-write never leaves a truncated file."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_bytes(parquet_bytes(frame, metadata))
    tmp.replace(path)
    return path


def read_metadata(path: Path) -> dict[str, object]:
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta.get(b"ua_sumo", b"{}"))


def columns(*names: str) -> tuple[Column, ...]:
    """The schema's columns of these names."""
    return tuple(column(n) for n in names)


def column(name: str) -> Column:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no trace column named {name!r}") from None


COMPETITOR_COLUMNS = columns("competitor_id", "competitor_q", "competitor_accel_cmd_mps2")
"""The lane-change competitor's state (``CompetitorController.trace_row``)."""


DRIVER_COLUMNS = columns(
    "driver_reaction",
    "driver_mode",
    "driver_desired_speed_mps",
    "driver_target_lane",
    "driver_lane_changing",
    "competitor_q_hat",
)
"""The driver's own state (``HumanDriver.trace_row`` fills them, the IDM stand-in some)."""
