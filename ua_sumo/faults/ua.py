"""UA as a pedal, torque or wheel-speed error (eq. 2.14, 2.16, 2.17) and the weak brake (2.15).

How one UA error of magnitude ``m`` reaches the plant, by mechanism:

* ``UA_PEDAL`` (eq. 2.16): GP_real = min(GP_d + GP_err, GP_max), GP_err = m, GP_max = 1 (the
  dissertation's "one hundred" percent). The bound acts only while an error acts, so with the
  fault off GP_real equals GP_d exactly.
* ``UA_TORQUE`` (eq. 2.17): T_engine = T_GPd + T_error with
  T_error = T(min(GP_d + GP_err, GP_max), rpm) - T(GP_d, rpm), through a nonlinear engine map
  T ("The map between GP_error and T_error is nonlinear"); the pedal the ECU sees stays GP_d.
* ``UA_WHEEL_SPEED`` (eq. 2.14): real V_frontwheel = V_frontwheel + m, m = 0.1 m/s in the
  dissertation, given to the plant as ``drive_wheel_speed_offset_mps`` on every step of the
  event. The full vehicle reads it as the drive tyres' rims turning that much faster than the
  wheels while it is set (extra slip and traction for as long as the event lasts: about
  +0.4 m/s^2 at 20 m/s for 0.1 m/s); a one-step event gives only a small kick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ua_sumo.faults.base import Fault, ua_label
from ua_sumo.faults.labels import NO_FAULT_LABEL, FaultKind, FaultLabel
from ua_sumo.faults.schedule import (
    BlockScheduleParams,
    FaultEvent,
    FaultSchedule,
    draw_block_schedule,
)
from ua_sumo.signals import PlantInput, PlantOutput

UA_MECHANISMS = (FaultKind.UA_PEDAL, FaultKind.UA_TORQUE, FaultKind.UA_WHEEL_SPEED)

IDLE_RPM = 750.0
"""Engine speed assumed for the torque map before the first plant output exists [rpm]."""


class EngineTorqueMap(Protocol):
    """Engine torque as a function of pedal (throttle demand) and engine speed."""

    def torque_nm(self, pedal: float, engine_rpm: float) -> float: ...


@dataclass(frozen=True, slots=True)
class ProgressiveTorqueMap:
    """Stand-in nonlinear pedal-to-torque map, T = T_max (1 - exp(-k p)) / (1 - exp(-k)).

    Concave like a real throttle progression (most torque in the first part of the travel),
    independent of rpm. Not from the dissertation, which gives no map: pass the vehicle's own
    engine map when one exists."""

    max_torque_nm: float = 220.0
    """Torque at full pedal [N m] (a 2.4-L four-cylinder class engine)."""
    progression: float = 3.0
    """Curvature k of the map; 0 would be linear [-]."""

    def torque_nm(self, pedal: float, engine_rpm: float) -> float:
        k = self.progression
        return self.max_torque_nm * (1.0 - math.exp(-k * pedal)) / (1.0 - math.exp(-k))


class GridTorqueMap:
    """Engine torque interpolated bilinearly on a (pedal, rpm) grid, clamped at its edges:
    the adapter for a vehicle's own map, e.g.
    ``GridTorqueMap(p.map_throttle, p.map_rpm, p.torque_map_nm)`` from the engine parameters."""

    def __init__(self, pedal_grid, rpm_grid, torque_nm) -> None:
        self.pedal_grid = np.asarray(pedal_grid, dtype=float)
        self.rpm_grid = np.asarray(rpm_grid, dtype=float)
        self.table_nm = np.asarray(torque_nm, dtype=float)
        shape = (self.pedal_grid.size, self.rpm_grid.size)
        if self.table_nm.shape != shape:
            raise ValueError(f"torque table has shape {self.table_nm.shape}, grids need {shape}")
        for name, grid in (("pedal_grid", self.pedal_grid), ("rpm_grid", self.rpm_grid)):
            if grid.size < 2 or not np.all(np.diff(grid) > 0):
                raise ValueError(f"{name} must have at least 2 strictly increasing values")

    def torque_nm(self, pedal: float, engine_rpm: float) -> float:
        # Interpolate along rpm on every pedal row, then along pedal.
        rows = [np.interp(engine_rpm, self.rpm_grid, row) for row in self.table_nm]
        return float(np.interp(pedal, self.pedal_grid, rows))


@dataclass(frozen=True, slots=True)
class UaParams:
    """How a scheduled UA error is applied."""

    mechanism: FaultKind = FaultKind.UA_PEDAL
    """``UA_PEDAL`` (eq. 2.16), ``UA_TORQUE`` (2.17) or ``UA_WHEEL_SPEED`` (2.14)."""
    gp_max: float = 1.0
    """Upper bound GP_max of the pedal signal the ECU receives (eq. 2.16: one hundred
    percent) [0, 1]."""

    def __post_init__(self) -> None:
        if self.mechanism not in UA_MECHANISMS:
            names = [str(m) for m in UA_MECHANISMS]
            raise ValueError(f"unknown UA mechanism {self.mechanism!r}; use one of {names}")
        # Accept the plain names a TOML config carries.
        object.__setattr__(self, "mechanism", FaultKind(self.mechanism))
        if not (math.isfinite(self.gp_max) and 0.0 < self.gp_max <= 1.0):
            raise ValueError(f"gp_max must be in (0, 1], got {self.gp_max}")


def apply_ua_error(
    inp: PlantInput,
    magnitude: float,
    event_id: int,
    params: UaParams,
    torque_map: EngineTorqueMap,
    plant_prev: PlantOutput | None,
    kind: FaultKind | None = None,
    label: FaultLabel | None = None,
) -> tuple[PlantInput, FaultLabel]:
    """Apply one UA error of ``magnitude`` to ``inp`` by ``params.mechanism``.

    ``kind`` overrides the label's kind (the combined fault labels its pedal error
    ``COMBINED``). ``label``, when given, is this event's label from an earlier tick, handed
    on for a pedal or wheel-speed error (whose label is the same at every tick of the event;
    a torque error's varies with the engine speed)."""
    label_kind = kind or params.mechanism
    i = inp
    # PlantInput built field by field (dataclasses.replace looks the fields up at every call,
    # several times the cost at 50 Hz); the same values.
    if params.mechanism is FaultKind.UA_PEDAL:
        gp_real = min(inp.accel_pedal + magnitude, params.gp_max)
        out = PlantInput(gp_real, i.brake_pedal, i.steering_wheel_rad, i.grade,
                         i.engine_torque_offset_nm, i.drive_wheel_speed_offset_mps,
                         i.brake_effectiveness, i.assist_brake, i.throttle_limit)  # fmt: skip
        return out, label or ua_label(label_kind, event_id, ua_gp_error=magnitude)
    if params.mechanism is FaultKind.UA_TORQUE:
        rpm = plant_prev.engine_rpm if plant_prev is not None else IDLE_RPM
        gp_d = inp.accel_pedal
        t_error = torque_map.torque_nm(min(gp_d + magnitude, params.gp_max), rpm)
        t_error -= torque_map.torque_nm(gp_d, rpm)
        t_error = max(t_error, 0.0)
        out = PlantInput(i.accel_pedal, i.brake_pedal, i.steering_wheel_rad, i.grade,
                         i.engine_torque_offset_nm + t_error, i.drive_wheel_speed_offset_mps,
                         i.brake_effectiveness, i.assist_brake, i.throttle_limit)  # fmt: skip
        return out, ua_label(
            label_kind, event_id, ua_gp_error=magnitude, ua_engine_torque_offset_nm=t_error
        )
    offset = inp.drive_wheel_speed_offset_mps + magnitude
    out = PlantInput(i.accel_pedal, i.brake_pedal, i.steering_wheel_rad, i.grade,
                     i.engine_torque_offset_nm, offset, i.brake_effectiveness, i.assist_brake,
                     i.throttle_limit)  # fmt: skip
    return out, label or ua_label(label_kind, event_id, ua_drive_wheel_speed_offset_mps=magnitude)


class ScheduledUaFault(Fault):
    """UA errors at scheduled times: a fixed ``FaultSchedule``, or one drawn at every
    ``reset`` from ``BlockScheduleParams`` (random onsets in 3-s blocks, section 2.3.3)."""

    def __init__(
        self,
        schedule: FaultSchedule | BlockScheduleParams | None = None,
        params: UaParams | None = None,
        torque_map: EngineTorqueMap | None = None,
    ) -> None:
        self.schedule_source = schedule if schedule is not None else BlockScheduleParams()
        self.params = params or UaParams()
        self.torque_map = torque_map or ProgressiveTorqueMap()
        self._schedule: FaultSchedule | None = None
        self._cursor = 0
        self._last_time_s = -math.inf
        self._event: FaultEvent | None = None
        self._label: FaultLabel | None = None

    @property
    def schedule(self) -> FaultSchedule:
        """The schedule of the current episode (drawn at ``reset``)."""
        if self._schedule is None:
            raise RuntimeError("ScheduledUaFault.schedule is drawn at reset(rng); call it first")
        return self._schedule

    def reset(self, rng: np.random.Generator) -> None:
        if isinstance(self.schedule_source, FaultSchedule):
            self._schedule = self.schedule_source
        else:
            self._schedule = draw_block_schedule(rng, self.schedule_source)
        self._cursor = 0
        self._last_time_s = -math.inf
        self._event = None
        self._label = None

    def _event_at(self, time_s: float) -> FaultEvent | None:
        if time_s < self._last_time_s:
            raise ValueError(f"time went back from {self._last_time_s} s to {time_s} s")
        self._last_time_s = time_s
        events = self.schedule.events
        # Time only moves forward in an episode: advance a cursor instead of searching.
        while self._cursor < len(events) and time_s >= events[self._cursor].end_s - 1e-9:
            self._cursor += 1
        if self._cursor < len(events) and events[self._cursor].covers(time_s):
            return events[self._cursor]
        return None

    def apply(self, time_s, inp, command, plant_prev):
        event = self._event_at(time_s)
        if event is None:
            return inp, NO_FAULT_LABEL
        # One label object per event (where it does not vary): built once, and the trace reads
        # its columns once.
        out, label = apply_ua_error(
            inp, event.magnitude, event.event_id, self.params, self.torque_map, plant_prev,
            label=self._label if event is self._event else None,
        )  # fmt: skip
        self._event, self._label = event, label
        return out, label


class BrakeFault(Fault):
    """Weak brake: the friction-brake torque times ``effectiveness`` (eq. 2.15: one half),
    during the windows of ``schedule`` or, with no schedule, the whole episode. Event
    magnitudes in the schedule are not used."""

    def __init__(self, effectiveness: float = 0.5, schedule: FaultSchedule | None = None) -> None:
        if not (math.isfinite(effectiveness) and 0.0 <= effectiveness <= 1.0):
            raise ValueError(f"brake effectiveness must be in [0, 1], got {effectiveness}")
        self.effectiveness = effectiveness
        self.schedule = schedule
        # The same label at every tick the brake is weak (one object: a composite's merge and
        # the trace reuse what they made of it).
        self._label = FaultLabel(brake_fault_active=True, brake_effectiveness=effectiveness)

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def apply(self, time_s, inp, command, plant_prev):
        if self.schedule is not None and self.schedule.event_at(time_s) is None:
            return inp, NO_FAULT_LABEL
        i = inp
        out = PlantInput(i.accel_pedal, i.brake_pedal, i.steering_wheel_rad, i.grade,
                          i.engine_torque_offset_nm, i.drive_wheel_speed_offset_mps,
                          i.brake_effectiveness * self.effectiveness, i.assist_brake,
                          i.throttle_limit)  # fmt: skip
        return out, self._label
