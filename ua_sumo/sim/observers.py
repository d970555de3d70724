"""Observers of the loop: what is kept of each tick, outside the loop body.

``TraceRecorder`` builds one trace row per ego and tick (schema: ``ua_sumo.trace``; detector and
mitigation columns appended as their slots declare them), ``VehicleBoxRecorder`` the vehicle
boxes of a Rerun recording, ``OversampleRecorder`` the oversampled noisy channels of the
smoothing unit (section 2.4.1).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np
import pandas as pd

from ua_sumo.faults.labels import NO_FAULT_LABEL
from ua_sumo.sensors.suite import TRACE_KEYS
from ua_sumo.sim.loop import EgoStack, EgoStep
from ua_sumo.sim.world import World
from ua_sumo.trace import COLUMN_NAMES, VEHICLE_COLUMNS, TraceBuffer

_BASE = (
    "time_s", "step", "s_m", "lateral_m", "heading_rad", "x_m", "y_m", "z_m", "lane", "grade",
    "curvature_1pm", "speed_mps", "vx_mps", "vy_mps", "vz_mps", "accel_mps2", "yaw_rate_radps",
    "accel_pedal_cmd", "brake_pedal_cmd", "steering_wheel_rad", "accel_pedal", "brake_pedal",
    "throttle", "engine_rpm", "gear", "engine_torque_nm", "brake_torque_nm", "leader_id",
    "leader_gap_m", "leader_speed_mps", "follower_gap_m", "follower_speed_mps",
    "adjacent_leader_gap_m", "adjacent_follower_gap_m", "sumo_speed_mps", "sumo_lane",
    "collision", "collision_with",
)  # fmt: skip
"""The columns every tick fills from the ego's step, in the order of ``TraceRecorder``'s row."""
_LABEL = tuple(NO_FAULT_LABEL.as_row())
"""The fault label's columns (``FaultLabel.as_row``)."""
FIXED_COLUMNS = _BASE + _LABEL + TRACE_KEYS
"""The trace columns a ``TraceRecorder`` row fills positionally (``TraceBuffer``'s fixed part);
the driver's, the responders', the mitigation's and the detectors' come as a dict."""
_NO_SENSORS = tuple(False if k.endswith(("_valid", "_fresh")) else math.nan for k in TRACE_KEYS)
"""The sensor columns of a tick without sensors: NaN, and False for the flags."""


_OUTPUT_VALUES = operator.attrgetter(
    "speed_mps", "vx_mps", "vy_mps", "vz_mps", "long_accel_mps2", "yaw_rate_radps",
    "throttle", "engine_rpm", "gear", "engine_torque_nm", "brake_torque_nm",
)  # fmt: skip
"""The plant output's trace values, read in one call (the output itself is not kept: its
per-wheel arrays would stay alive with it)."""


class TraceRecorder:
    """One trace per ego: a row per tick with the columns of ``ua_sumo.trace.COLUMNS``, then
    the columns the ego's mitigation and detectors declare (``<detector>_warning``,
    ``<detector>_score`` and their own).

    Per tick it keeps only what the row is made of: the tick's frozen records (pose, snapshot,
    command, faulted input, fault label, sensor reading, contacts), the pose's road frame, the
    plant output's trace values and the columns read from the components' state now (the
    driver's, the responders', the mitigation's and the detectors'). The rows themselves are
    built when a frame is asked for, outside the loop: the same values, as the records cannot
    change."""

    def __init__(self, n_steps: int) -> None:
        self.n_steps = n_steps
        self._buffers: dict[str, TraceBuffer] = {}
        self._pending: dict[str, list[tuple]] = {}
        self._stacks: dict[str, EgoStack] = {}
        self._label = None
        self._label_values: tuple = ()
        self._det_keys: dict[str, tuple[str, str]] = {}
        self._egos: dict[str, list] = {}

    def start(self, world: World, stacks: Sequence[EgoStack]) -> None:
        self._road = world.road
        for s in stacks:
            extra = [c for src in s.sources for c in src.columns if c.name not in COLUMN_NAMES]
            extra += list(s.columns)
            names = [c.name for c in extra]
            if len(set(names)) != len(names) or set(names) & set(COLUMN_NAMES):
                raise ValueError(f"ego {s.ego_id!r}: trace columns declared twice: {names}")
            self._buffers[s.ego_id] = TraceBuffer(self.n_steps, tuple(extra), FIXED_COLUMNS)
            self._pending[s.ego_id] = []
            self._stacks[s.ego_id] = s
            # Per ego, what each tick reads: its pending records, its stack's sources and the
            # count of ticks kept (the buffer's rows and the pending ones).
            self._egos[s.ego_id] = [self._pending[s.ego_id], tuple(s.sources), 0]

    def step(self, steps: Mapping[str, EgoStep]) -> None:
        road = self._road
        det_keys = self._det_keys
        for ego_id, e in steps.items():
            ego = self._egos[ego_id]
            pending, sources, kept = ego
            if kept >= self.n_steps:
                raise IndexError("trace buffer is full")
            ego[2] = kept + 1  # the ticks kept: those pending and those in the buffer
            rest: dict[str, object] = {}
            for source in sources:
                rest.update(source.values())
            rest.update(e.mitigation_values)
            for name, det in e.detections.items():
                keys = det_keys.get(name)
                if keys is None:  # the column names, formatted once per detector
                    keys = det_keys[name] = (f"{name}_warning", f"{name}_score")
                rest[keys[0]] = det.warning
                rest[keys[1]] = det.score
                values = det.values
                # A read-only view's copy is its mapping's (a dict): a dict merges in one C
                # pass, a view key by key. The same items in the same order.
                rest.update(values.copy() if type(values) is MappingProxyType else values)
            pose = e.pose
            # The pose's frame: the contact check asked for it this tick (road.frame_at's
            # memo answers without computing).
            pending.append((
                e.time_s, e.step, pose, road.frame_at(pose.s_m, pose.lateral_m), e.snapshot,
                e.command, e.faulted, _OUTPUT_VALUES(e.output), e.label, e.reading,
                e.collisions, rest,
            ))  # fmt: skip

    def _flush(self, ego_id: str) -> None:
        """Build the rows of the ticks kept since the last frame."""
        road, buffer, pending = self._road, self._buffers[ego_id], self._pending[ego_id]
        nan = math.nan
        for time_s, step, pose, frame, snap, cmd, inp, out, label, reading, hits, rest in pending:
            x, y, z, _, _, _ = frame
            lead, fol = snap.leader, snap.follower
            adj_lead, adj_fol = snap.adjacent_leader, snap.adjacent_follower
            if label is not self._label:
                # Without a fault every tick carries the same label object.
                row = label.as_row()
                self._label, self._label_values = label, tuple(row[k] for k in _LABEL)
            fixed = (
                time_s,
                step,
                pose.s_m,
                pose.lateral_m,
                pose.heading_rad,
                x,
                y,
                z,
                road.lane_of(pose.lateral_m),
                snap.grade,
                snap.curvature_1pm,
                *out[:6],  # speed, vx, vy, vz, long_accel, yaw rate
                cmd.accel_pedal,
                cmd.brake_pedal,
                cmd.steering_wheel_rad,
                inp.accel_pedal,
                inp.brake_pedal,
                *out[6:],  # throttle, engine rpm, gear, engine and brake torque
                "" if lead is None else lead.vehicle_id,
                nan if lead is None else lead.gap_m,
                nan if lead is None else lead.speed_mps,
                nan if fol is None else fol.gap_m,
                nan if fol is None else fol.speed_mps,
                nan if adj_lead is None else adj_lead.gap_m,
                nan if adj_fol is None else adj_fol.gap_m,
                snap.sumo_speed_mps,
                snap.sumo_lane_index,
                bool(hits),
                ";".join(sorted({h.other_id for h in hits})) if hits else "",
                *self._label_values,
                *(reading.trace_values() if reading is not None else _NO_SENSORS),
            )
            buffer.append(rest, fixed)
        pending.clear()

    def frame(self, ego_id: str) -> pd.DataFrame:
        self._flush(ego_id)
        return self._buffers[ego_id].to_frame()


class VehicleBoxRecorder:
    """The vehicle-box table of a Rerun recording: every ego at every tick, the other
    vehicles at ``log_hz``."""

    def __init__(self, log_hz: float) -> None:
        self.log_hz = log_hz
        self._rows: list[tuple] = []

    def start(self, world: World, stacks: Sequence[EgoStack]) -> None:
        self._world = world
        self._every = max(1, round(1.0 / (self.log_hz * world.step_s)))
        self._bodies = {s.ego_id: s.body for s in stacks}
        self._road = world.road

    def step(self, steps: Mapping[str, EgoStep]) -> None:
        t = self._world.time_s
        k = next(iter(steps.values())).step
        if k % self._every == 0:
            for vid, (bx, by, bz, bh, bl, bw) in self._world.vehicle_boxes().items():
                if vid not in self._bodies:
                    self._rows.append((t, vid, bx, by, bz, bh, bl, bw, False))
        for ego_id, e in steps.items():
            body = self._bodies[ego_id]
            x, y, z, road_heading, _, _ = self._road.frame_at(e.pose.s_m, e.pose.lateral_m)
            heading = road_heading + e.pose.heading_rad
            self._rows.append((t, ego_id, x, y, z, heading, body.length_m, body.width_m, True))

    def frame(self) -> pd.DataFrame:
        v = pd.DataFrame(self._rows, columns=[c for c in VEHICLE_COLUMNS if c != "height_m"])
        v["height_m"] = np.where(v["length_m"] > 8.0, 3.5, 1.5)  # truck / car
        return v[list(VEHICLE_COLUMNS)]


class OversampleRecorder:
    """Per ego and tick, the oversampled noisy channels as columns ``<channel>_os<k>``
    (oldest sample first)."""

    def __init__(self) -> None:
        self._rows: dict[str, list[np.ndarray]] = {}
        self._times: dict[str, list[float]] = {}

    def start(self, world: World, stacks: Sequence[EgoStack]) -> None:
        self._params = {}
        for s in stacks:
            if s.sensors is None:
                raise ValueError(f"ego {s.ego_id!r} has no sensors to oversample")
            self._params[s.ego_id] = s.sensors.params
            self._rows[s.ego_id] = []
            self._times[s.ego_id] = []

    def step(self, steps: Mapping[str, EgoStep]) -> None:
        for ego_id, e in steps.items():
            self._rows[ego_id].append(e.reading.oversampled.ravel())
            self._times[ego_id].append(e.time_s)

    def frame(self, ego_id: str) -> pd.DataFrame:
        sp = self._params[ego_id]
        names = [f"{c}_os{k}" for c in sp.oversampled_channels for k in range(sp.oversample_factor)]
        frame = pd.DataFrame(np.array(self._rows[ego_id]).reshape(-1, len(names)), columns=names)
        frame.insert(0, "time_s", np.array(self._times[ego_id], dtype=float))
        return frame
