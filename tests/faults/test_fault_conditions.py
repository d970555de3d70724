"""The UA test conditions of section 2.5.2: square pulses gated by what the driver does."""

import math

import pytest

from ua_sumo.faults import (
    CompositeFault,
    ConditionUaFault,
    ConditionUaParams,
    UaCondition,
    condition_fault,
    pedal_ramp,
)
from ua_sumo.signals import DriverCommand


def mixed_driver(t):
    """Cycles of 4 s: gas, coast, brake, coast (no pedal), each 1 s."""
    phase = int((t + 1e-9) % 4.0)
    return DriverCommand(0.3 if phase == 0 else 0.0, 0.4 if phase == 2 else 0.0)


def pulses(times, labels):
    """(onset index, length in steps, amplitude) of each UA pulse."""
    out, k = [], 0
    while k < len(labels):
        if labels[k].ua_active:
            first = k
            while k < len(labels) and labels[k].ua_event_id == labels[first].ua_event_id:
                k += 1
            out.append((first, k - first, labels[first].ua_gp_error))
        else:
            k += 1
    return out


@pytest.mark.parametrize(
    "condition, allowed",
    [
        (UaCondition.NO_PEDAL, lambda c: c.accel_pedal == 0.0 and c.brake_pedal == 0.0),
        (UaCondition.BRAKE_PRESSED, lambda c: c.brake_pedal > 0.0),
    ],
)
def test_onsets_only_where_the_condition_holds(drive, condition, allowed):
    fault = condition_fault(ConditionUaParams(condition=condition, onset_rate_per_s=1.0))
    times, inputs, labels = drive(fault, mixed_driver, 400.0, seed=4)
    found = pulses(times, labels)
    assert len(found) > 20
    for first, n, amplitude in found:
        assert allowed(mixed_driver(times[first]))
        assert n == 150 or first + n == len(labels)  # 3-s pulses run to their end
        assert amplitude == 0.5
    for t, inp, lab in zip(times, inputs, labels, strict=True):
        gp_d = mixed_driver(t).accel_pedal
        assert inp.accel_pedal == (min(gp_d + 0.5, 1.0) if lab.ua_active else gp_d)
    if condition is UaCondition.BRAKE_PRESSED:
        assert isinstance(fault, CompositeFault)
        assert {inp.brake_effectiveness for inp in inputs} == {0.5}
    else:
        assert {inp.brake_effectiveness for inp in inputs} == {1.0}


def test_gas_increasing_onsets_fall_on_the_ramp(drive):
    def ramp_driver(t):
        # Ramps of 5 s up, then 5 s holding, repeated.
        cycle = (t + 1e-9) % 10.0
        return DriverCommand(pedal_ramp(min(cycle, 5.0), start_s=0.0, rate_per_s=0.1), 0.0)

    params = ConditionUaParams(condition="gas_increasing", onset_rate_per_s=1.0, min_gap_s=0.0)
    fault = ConditionUaFault(params)
    times, _, labels = drive(fault, ramp_driver, 300.0, seed=1)
    found = pulses(times, labels)
    assert len(found) > 15
    for first, _, _ in found:
        cycle = (times[first] + 1e-9) % 10.0
        assert 0.0 < cycle < 5.0 + 1e-9


def test_onset_rate_gives_the_mean_waiting_time(drive):
    rate = 0.2
    params = ConditionUaParams(onset_rate_per_s=rate, duration_s=1.0, min_gap_s=2.0)
    fault = ConditionUaFault(params)
    times, _, labels = drive(fault, lambda t: DriverCommand(0.0, 0.0), 4000.0, seed=3)
    found = pulses(times, labels)
    # Each wait runs from the end of the gap after one pulse to the next onset.
    waits = [
        times[b[0]] - (times[a[0]] + 1.0 + 2.0) for a, b in zip(found, found[1:], strict=False)
    ]
    assert min(waits) >= -1e-9
    mean, n = sum(waits) / len(waits), len(waits)
    # Exponential waits: standard error of the mean 1/(rate sqrt(n)); 4 sigma.
    assert mean == pytest.approx(1.0 / rate, abs=4.0 / (rate * math.sqrt(n)))


def test_pedal_ramp():
    assert pedal_ramp(1.0, start_s=2.0) == 0.0
    assert pedal_ramp(4.0, start_s=2.0, rate_per_s=0.1, initial=0.1) == pytest.approx(0.3)
    assert pedal_ramp(100.0, start_s=2.0, final=0.8) == 0.8
    with pytest.raises(ValueError, match="initial"):
        pedal_ramp(0.0, initial=0.9, final=0.5)


def test_bad_condition_params_are_refused():
    with pytest.raises(ValueError, match="unknown UA condition"):
        ConditionUaParams(condition="gas_released")
    with pytest.raises(ValueError, match="amplitude"):
        ConditionUaParams(amplitude=0.0)
    with pytest.raises(ValueError, match="onset_rate_per_s"):
        ConditionUaParams(onset_rate_per_s=-1.0)
