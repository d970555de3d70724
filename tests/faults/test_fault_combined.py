"""The combined fault of Fig. 2.8: UA and zero brake torque on a brake press, hesitation, normal."""

import numpy as np
import pytest

from ua_sumo.faults import CombinedFault, CombinedFaultParams, CombinedPhase, FaultKind, NoFault
from ua_sumo.signals import DriverCommand
from ua_sumo.vehicle.point_mass import PointMassPlant


def presses(*windows):
    """A driver who brakes at 0.4 during the given (start, end) windows, coasts otherwise."""

    def command(t):
        braking = any(a - 1e-9 <= t < b - 1e-9 for a, b in windows)
        return DriverCommand(0.0, 0.4 if braking else 0.0)

    return command


def test_phases_brake_and_pedal_follow_fig_2_8(drive):
    fault = CombinedFault(CombinedFaultParams(trigger_probability=1.0))
    times, inputs, labels = drive(fault, presses((2.0, 4.0)), 8.0)
    phases = [lab.combined_phase for lab in labels]
    # Onset on the press at step 100: 75 steps UA with lost brake, 75 hesitation, then normal.
    assert phases[:100] == [CombinedPhase.NONE] * 100
    assert phases[100:175] == [CombinedPhase.UA_BRAKE_LOST] * 75
    assert phases[175:250] == [CombinedPhase.HESITATION] * 75
    assert phases[250:] == [CombinedPhase.NONE] * (len(times) - 250)
    magnitude = labels[100].ua_gp_error
    assert 0.0 <= magnitude < 0.5
    for k, (inp, lab) in enumerate(zip(inputs, labels, strict=True)):
        in_event = 100 <= k < 250
        assert lab.ua_active == lab.brake_fault_active == in_event
        if in_event:
            assert lab.ua_kind is FaultKind.COMBINED and lab.ua_event_id == 0
            assert inp.brake_effectiveness == 0.0 == lab.brake_effectiveness
            assert inp.accel_pedal == magnitude  # GP_d = 0 while braking or hesitating
        else:
            assert inp.brake_effectiveness == 1.0 and inp.accel_pedal == 0.0
    assert inputs[150].brake_pedal == 0.4  # the driver still presses; the brake does nothing


def test_triggers_only_on_a_new_press_after_the_gap(drive):
    params = CombinedFaultParams(trigger_probability=1.0, min_gap_s=3.0)
    # Press 1 triggers at 1 s (event to 4 s); press 2 at 5 s is within the gap (to 7 s);
    # press 3 at 7.5 s triggers. The long hold of press 1 never triggers twice.
    cmd = presses((1.0, 4.5), (5.0, 5.5), (7.5, 8.0))
    times, _, labels = drive(CombinedFault(params), cmd, 12.0)
    onsets = [
        t
        for t, a, b in zip(times[1:], labels, labels[1:], strict=False)
        if b.ua_active and not a.ua_active
    ]
    assert onsets == pytest.approx([1.0, 7.5])
    assert max(lab.ua_event_id for lab in labels) == 1


def periodic_presses(t):
    """Brake 0.4 for 0.5 s every 2 s."""
    return DriverCommand(0.0, 0.4 if (t + 1e-9) % 2.0 < 0.5 else 0.0)


def test_trigger_probability_and_seed(drive):
    params = CombinedFaultParams(
        trigger_probability=0.3, min_gap_s=0.0, ua_phase_s=0.5, hesitation_s=0.5
    )
    fault = CombinedFault(params)
    _, _, labels = drive(fault, periodic_presses, 2000.0, seed=9)
    # 1000 presses, binomial standard error sqrt(0.21 * 1000) = 14.5: 4 sigma.
    assert fault.n_events == pytest.approx(300, abs=58)
    again = CombinedFault(params)
    _, _, labels2 = drive(again, periodic_presses, 200.0, seed=9)
    ids = [lab.ua_event_id for lab in labels2]
    assert ids == [lab.ua_event_id for lab in labels[: len(ids)]] and max(ids) > 3
    never = CombinedFault(CombinedFaultParams(trigger_probability=0.0))
    _, _, labels3 = drive(never, periodic_presses, 60.0)
    assert not any(lab.ua_active for lab in labels3)


def test_the_car_accelerates_while_the_driver_brakes(drive_car):
    def brake_after_1s(t):
        return DriverCommand(0.0, 0.4 if t >= 1.0 - 1e-9 else 0.0)

    params = CombinedFaultParams(trigger_probability=1.0, magnitude_min=0.4, magnitude_max=0.4)
    base = drive_car(PointMassPlant(), NoFault(), brake_after_1s, 4.0, 15.0)
    faulty = drive_car(PointMassPlant(), CombinedFault(params), brake_after_1s, 4.0, 15.0)
    np.testing.assert_array_equal(base[:50], faulty[:50])
    # 1 s into the event: braking at 0.4 (about -3.5 m/s^2) against UA at 0.4 pedal, no brake.
    assert base[150:175].max() < -3.0
    assert faulty[150:175].min() > 1.0


def test_bad_params_are_refused():
    with pytest.raises(ValueError, match="trigger_probability"):
        CombinedFaultParams(trigger_probability=2.0)
    with pytest.raises(ValueError, match="magnitude"):
        CombinedFaultParams(magnitude_max=1.5)
    with pytest.raises(ValueError, match="ua_phase_s"):
        CombinedFaultParams(ua_phase_s=-1.0)
    with pytest.raises(RuntimeError, match="reset"):
        CombinedFault().step(0.0, DriverCommand(0.0, 0.5), None, 0.0)
