"""Vehicle faults of section 2.2.6 and 2.3.3: UA and brake errors, their schedules and labels.

A fault component sits between the driver and the plant (``Fault.step``); every step it returns
the ``PlantInput`` the plant receives and a ``FaultLabel`` with the ground truth.
"""

from ua_sumo.faults.base import CompositeFault, Fault, NoFault
from ua_sumo.faults.combined import CombinedFault, CombinedFaultParams
from ua_sumo.faults.conditions import (
    ConditionUaFault,
    ConditionUaParams,
    UaCondition,
    condition_fault,
    pedal_ramp,
)
from ua_sumo.faults.labels import NO_FAULT_LABEL, CombinedPhase, FaultKind, FaultLabel
from ua_sumo.faults.schedule import (
    BlockScheduleParams,
    FaultEvent,
    FaultSchedule,
    draw_block_schedule,
    square_wave_schedule,
)
from ua_sumo.faults.ua import (
    BrakeFault,
    EngineTorqueMap,
    GridTorqueMap,
    ProgressiveTorqueMap,
    ScheduledUaFault,
    UaParams,
)

__all__ = [
    "NO_FAULT_LABEL",
    "BlockScheduleParams",
    "BrakeFault",
    "CombinedFault",
    "CombinedFaultParams",
    "CombinedPhase",
    "CompositeFault",
    "ConditionUaFault",
    "ConditionUaParams",
    "EngineTorqueMap",
    "Fault",
    "FaultEvent",
    "FaultKind",
    "FaultLabel",
    "FaultSchedule",
    "GridTorqueMap",
    "NoFault",
    "ProgressiveTorqueMap",
    "ScheduledUaFault",
    "UaCondition",
    "UaParams",
    "condition_fault",
    "draw_block_schedule",
    "pedal_ramp",
    "square_wave_schedule",
]
