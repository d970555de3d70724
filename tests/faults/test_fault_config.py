"""The [faults] table builds the fault the configuration names, with its parameters."""

import numpy as np
import pytest

from ua_sumo.faults import BrakeFault, CombinedFault, CompositeFault, NoFault, ScheduledUaFault
from ua_sumo.faults.config import FaultConfig, build_fault
from ua_sumo.signals import DriverCommand

CRUISE = DriverCommand(0.2, 0.0)


def labels(fault, seconds, command=CRUISE):
    fault.reset(np.random.default_rng(4))
    return [fault.step(k * 0.02, command, None, 0.0) for k in range(round(seconds / 0.02))]


def test_kinds_map_to_components():
    assert isinstance(build_fault(FaultConfig(), 60.0), NoFault)
    assert isinstance(build_fault(FaultConfig(kind="ua_blocks"), 60.0), ScheduledUaFault)
    assert isinstance(build_fault(FaultConfig(kind="weak_brake"), 60.0), BrakeFault)
    assert isinstance(build_fault(FaultConfig(kind="combined"), 60.0), CombinedFault)
    both = build_fault(FaultConfig(kind="ua_blocks", with_weak_brake=True), 60.0)
    assert isinstance(both, CompositeFault)
    with pytest.raises(ValueError, match="magnitude"):
        FaultConfig(magnitude_min=0.4, magnitude_max=0.2)


def test_square_wave_timing_and_amplitude_from_config():
    cfg = FaultConfig(
        kind="ua_square", start_s=2.0, square_period_s=10.0, square_on_s=3.0, square_amplitude=0.4
    )
    steps = labels(build_fault(cfg, 30.0), 30.0)
    active = np.array([lab.ua_active for _, lab in steps])
    onsets = np.flatnonzero(np.diff(active.astype(int)) == 1) + 1
    np.testing.assert_allclose(onsets * 0.02, [2.0, 12.0, 22.0], atol=1e-9)
    assert active[100:250].all() and not active[250:600].any()  # 2-5 s on, off until 12 s
    assert {round(inp.accel_pedal, 9) for inp, lab in steps if lab.ua_active} == {0.6}


def test_combined_phase_lengths_from_config():
    cfg = FaultConfig(
        kind="combined",
        start_s=0.0,
        combined_trigger_probability=1.0,
        combined_ua_phase_s=1.0,
        combined_hesitation_s=2.0,
    )
    steps = labels(build_fault(cfg, 20.0), 6.0, command=DriverCommand(0.0, 0.3))
    phases = [str(lab.combined_phase) for _, lab in steps]
    assert phases.count("ua_brake_lost") == 50 and phases.count("hesitation") == 100
