"""The common interface of fault components, the fault-free component and composition.

In the runner's step order (driver -> faults -> mitigation -> plant -> sensors) a fault turns the
driver's ``DriverCommand`` and the road grade into the ``PlantInput`` the plant receives and says
what it did in a ``FaultLabel``. Several faults compose (UA and a weak brake): each acts on the
``PlantInput`` left by the one before it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ua_sumo.faults.labels import NO_FAULT_LABEL, CombinedPhase, FaultKind, FaultLabel
from ua_sumo.signals import DriverCommand, PlantInput, PlantOutput


def check_step_inputs(time_s: float, command: DriverCommand, grade: float) -> None:
    """Raise ValueError naming the first non-finite or out-of-range input."""
    # The common case in a few comparisons (NaN fails them); the full check names the cause.
    if (
        0.0 <= command.accel_pedal <= 1.0
        and 0.0 <= command.brake_pedal <= 1.0
        and math.isfinite(time_s)
        and math.isfinite(grade)
        and math.isfinite(command.steering_wheel_rad)
    ):
        return
    if not math.isfinite(time_s):
        raise ValueError(f"time_s must be finite, got {time_s}")
    if not math.isfinite(grade):
        raise ValueError(f"grade must be finite, got {grade}")
    for name in ("accel_pedal", "brake_pedal"):
        value = getattr(command, name)
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise ValueError(f"DriverCommand.{name} must be in [0, 1], got {value}")
    if not math.isfinite(command.steering_wheel_rad):
        raise ValueError(f"DriverCommand.steering_wheel_rad is not finite: {command}")


class Fault(ABC):
    """A fault component of the episode loop.

    ``reset(rng)`` starts an episode (a random schedule is drawn from ``rng`` there);
    ``step`` is called once per 50 Hz step with the driver's command, the plant output of the
    previous step (None on the first step) and the road grade."""

    @abstractmethod
    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode; all randomness of the episode comes from ``rng``."""

    @abstractmethod
    def apply(
        self,
        time_s: float,
        inp: PlantInput,
        command: DriverCommand,
        plant_prev: PlantOutput | None,
    ) -> tuple[PlantInput, FaultLabel]:
        """Act on ``inp`` (the driver's command as modified by earlier faults); ``command`` is
        the driver's own command, which triggers and conditions read."""

    def step(
        self,
        time_s: float,
        command: DriverCommand,
        plant_prev: PlantOutput | None,
        grade: float,
    ) -> tuple[PlantInput, FaultLabel]:
        """The ``PlantInput`` for this step and its ground-truth label."""
        check_step_inputs(time_s, command, grade)
        inp = PlantInput(
            command.accel_pedal, command.brake_pedal, command.steering_wheel_rad, grade
        )
        return self.apply(time_s, inp, command, plant_prev)


class NoFault(Fault):
    """Passes the driver's command through unchanged."""

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def apply(self, time_s, inp, command, plant_prev):
        return inp, NO_FAULT_LABEL


class CompositeFault(Fault):
    """Several faults acting in order on the same step.

    Each member draws from its own child generator (``rng.spawn``), so adding a member does not
    change the schedules of the others. Labels merge: ``ua_active`` and ``brake_fault_active``
    are or-ed, pedal and torque errors and wheel-speed offsets add (as their effects do, up to
    the GP_max bound), brake effectiveness multiplies; kind and phase come from the first member
    with an active UA. UA event ids are renumbered 0, 1, ... across members in order of onset.
    """

    def __init__(self, faults: Sequence[Fault]) -> None:
        if not faults:
            raise ValueError("CompositeFault needs at least one fault")
        self.faults = tuple(faults)
        self._event_ids: dict[tuple[int, int], int] = {}
        self._merged: tuple[list[FaultLabel], FaultLabel] | None = None

    def reset(self, rng: np.random.Generator) -> None:
        for fault, child in zip(self.faults, rng.spawn(len(self.faults)), strict=True):
            fault.reset(child)
        self._event_ids = {}
        self._merged = None

    def apply(self, time_s, inp, command, plant_prev):
        labels = []
        for fault in self.faults:
            inp, label = fault.apply(time_s, inp, command, plant_prev)
            labels.append(label)
        # The members hand on the same label objects tick after tick while nothing changes
        # (labels are frozen): the merge of the same objects is the last merge.
        last = self._merged
        if last is not None and all(a is b for a, b in zip(labels, last[0], strict=True)):
            return inp, last[1]
        merged = self._merge(labels)
        self._merged = (labels, merged)
        return inp, merged

    def _merge(self, labels: list[FaultLabel]) -> FaultLabel:
        active = [(i, lab) for i, lab in enumerate(labels) if lab.ua_active]
        brake = [lab for lab in labels if lab.brake_fault_active]
        effectiveness = math.prod(lab.brake_effectiveness for lab in labels)
        merged = FaultLabel(
            brake_fault_active=bool(brake),
            brake_effectiveness=effectiveness,
            combined_phase=next(
                (lab.combined_phase for lab in labels if lab.combined_phase != "none"),
                CombinedPhase.NONE,
            ),
        )
        if not active:
            return merged
        first_member, first = active[0]
        key = (first_member, first.ua_event_id)
        event_id = self._event_ids.setdefault(key, len(self._event_ids))
        return replace(
            merged,
            ua_active=True,
            ua_kind=first.ua_kind,
            ua_event_id=event_id,
            ua_gp_error=sum(lab.ua_gp_error for _, lab in active),
            ua_engine_torque_offset_nm=sum(lab.ua_engine_torque_offset_nm for _, lab in active),
            ua_drive_wheel_speed_offset_mps=sum(
                lab.ua_drive_wheel_speed_offset_mps for _, lab in active
            ),
        )


def ua_label(kind: FaultKind, event_id: int, **fields: float) -> FaultLabel:
    """Label of an active UA event of ``kind``."""
    return FaultLabel(ua_active=True, ua_kind=kind, ua_event_id=event_id, **fields)
