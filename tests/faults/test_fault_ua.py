"""UA as pedal, torque and wheel-speed errors (eq. 2.14, 2.16, 2.17) and the weak brake (2.15)."""

import math

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.faults import (
    BlockScheduleParams,
    BrakeFault,
    CompositeFault,
    FaultKind,
    FaultSchedule,
    NoFault,
    ProgressiveTorqueMap,
    ScheduledUaFault,
    UaParams,
)
from ua_sumo.faults.labels import NO_FAULT_LABEL
from ua_sumo.faults.ua import UA_MECHANISMS
from ua_sumo.signals import DriverCommand, PlantInput, PlantOutput
from ua_sumo.vehicle.point_mass import PointMassPlant


def wavy_pedal(t: float) -> DriverCommand:
    """A driver sweeping the gas pedal over its whole travel, into the GP_max bound."""
    return DriverCommand(0.5 + 0.5 * math.sin(0.7 * t), 0.0, 0.01)


def test_labels_and_pedal_follow_a_hand_schedule_exactly(drive):
    sched = FaultSchedule.from_windows([(2.0, 3.0, 0.3), (8.0, 6.0, 0.5)])
    times, inputs, labels = drive(ScheduledUaFault(sched), wavy_pedal, 20.0)
    active = np.array([lab.ua_active for lab in labels])
    # Steps 100..249 and 400..699: exactly 150 and 300 steps.
    expected = np.zeros(len(times), bool)
    expected[100:250] = True
    expected[400:700] = True
    np.testing.assert_array_equal(active, expected)
    for t, inp, lab in zip(times, inputs, labels, strict=True):
        gp_d = wavy_pedal(t).accel_pedal
        assert inp.accel_pedal <= 1.0
        if lab.ua_active:
            e = 0.3 if lab.ua_event_id == 0 else 0.5
            assert lab.ua_kind is FaultKind.UA_PEDAL
            assert lab.ua_gp_error == e == lab.magnitude
            assert inp.accel_pedal == min(gp_d + e, 1.0)
        else:
            assert lab.ua_event_id == -1 and lab.magnitude == 0.0
            assert inp == PlantInput.from_command(wavy_pedal(t), 0.0)
    # The sweep reached the bound while the error acted, so the min() of eq. 2.16 was used.
    assert sum(inp.accel_pedal == 1.0 for inp in inputs) > 10
    assert {lab.ua_event_id for lab in labels} == {-1, 0, 1}


def test_drawn_schedule_is_played_exactly(drive):
    fault = ScheduledUaFault(BlockScheduleParams(start_s=2.0, horizon_s=62.0))
    times, inputs, labels = drive(fault, wavy_pedal, 70.0, seed=11)
    sched = fault.schedule
    assert len(sched.events) >= 2
    steps = np.arange(len(times))
    for ev in sched.events:
        first, n = round(ev.onset_s / STEP_S), round(ev.duration_s / STEP_S)
        assert n % 150 == 0
        ids = [labels[k].ua_event_id for k in steps[first : first + n]]
        assert ids == [ev.event_id] * n
        assert not labels[first - 1].ua_active
        assert labels[first + n].ua_event_id != ev.event_id
        assert labels[first].ua_gp_error == ev.magnitude
    n_active = sum(lab.ua_active for lab in labels)
    assert n_active == round(sched.total_duration_s / STEP_S)
    # Same seed, same schedule; other seed, other schedule.
    again = ScheduledUaFault(BlockScheduleParams(start_s=2.0, horizon_s=62.0))
    again.reset(np.random.default_rng(11))
    other = ScheduledUaFault(BlockScheduleParams(start_s=2.0, horizon_s=62.0))
    other.reset(np.random.default_rng(12))
    assert again.schedule == sched != other.schedule


def test_no_fault_passes_the_command_through(drive):
    times, inputs, labels = drive(NoFault(), wavy_pedal, 5.0)
    for t, inp, lab in zip(times, inputs, labels, strict=True):
        assert inp == PlantInput.from_command(wavy_pedal(t), 0.0)
        assert not lab.ua_active and lab.ua_event_id == -1


def test_gp_max_bounds_the_pedal_only_while_an_error_acts(drive):
    sched = FaultSchedule.from_windows([(1.0, 3.0, 0.5)])
    fault = ScheduledUaFault(sched, UaParams(gp_max=0.8))
    times, inputs, labels = drive(fault, lambda t: DriverCommand(0.9, 0.0), 6.0)
    for inp, lab in zip(inputs, labels, strict=True):
        assert inp.accel_pedal == (0.8 if lab.ua_active else 0.9)


def torque_output(rpm: float) -> PlantOutput:
    return PlantOutput(0, 0, 0, 0, rpm, 20.0, 0, 0, 20.0, 0, 0, gear=3, engine_torque_nm=80.0)


def test_torque_offset_is_the_nonlinear_map_difference_of_eq_2_17():
    tmap = ProgressiveTorqueMap()
    fault = ScheduledUaFault(
        FaultSchedule.from_windows([(0.0, 3.0, 0.3)]), UaParams(mechanism="ua_torque")
    )
    fault.reset(np.random.default_rng(0))
    offsets = []
    for k, gp_d in enumerate((0.0, 0.4, 0.8, 1.0)):
        inp, lab = fault.step(k * STEP_S, DriverCommand(gp_d, 0.0), torque_output(2500.0), 0.0)
        expected = tmap.torque_nm(min(gp_d + 0.3, 1.0), 2500.0) - tmap.torque_nm(gp_d, 2500.0)
        assert inp.engine_torque_offset_nm == pytest.approx(expected, rel=1e-12)
        assert lab.ua_engine_torque_offset_nm == inp.engine_torque_offset_nm
        assert inp.accel_pedal == gp_d  # the ECU sees the driver's pedal
        assert lab.ua_kind is FaultKind.UA_TORQUE and lab.ua_gp_error == 0.3
        offsets.append(inp.engine_torque_offset_nm)
    # Concave map: the same pedal error gives less torque higher up; none at full pedal.
    assert offsets[0] > offsets[1] > offsets[2] > 0.0 == offsets[3]
    assert tmap.torque_nm(1.0, 3000.0) == pytest.approx(tmap.max_torque_nm)
    assert tmap.torque_nm(0.0, 3000.0) == 0.0


def test_wheel_speed_offset_of_eq_2_14(drive):
    fault = ScheduledUaFault(
        FaultSchedule.from_windows([(1.0, 0.02, 0.1)]),
        UaParams(mechanism=FaultKind.UA_WHEEL_SPEED),
    )
    times, inputs, labels = drive(fault, lambda t: DriverCommand(0.2, 0.0), 2.0)
    kicked = [inp.drive_wheel_speed_offset_mps for inp in inputs]
    assert kicked.count(0.1) == 1 and kicked.count(0.0) == len(kicked) - 1
    assert [lab.magnitude for lab in labels if lab.ua_active] == [0.1]


def test_halved_brake_of_eq_2_15(drive):
    brake = lambda t: DriverCommand(0.0, 0.6)  # noqa: E731
    _, inputs, labels = drive(BrakeFault(), brake, 2.0)
    assert {inp.brake_effectiveness for inp in inputs} == {0.5}
    assert all(lab.brake_fault_active and not lab.ua_active for lab in labels)
    windowed = BrakeFault(0.5, FaultSchedule.from_windows([(0.5, 1.0, 0.0)]))
    _, inputs, labels = drive(windowed, brake, 2.0)
    eff = [inp.brake_effectiveness for inp in inputs]
    assert eff[:25] == [1.0] * 25 and eff[25:75] == [0.5] * 50 and eff[75:] == [1.0] * 25
    assert [lab.brake_fault_active for lab in labels] == [e == 0.5 for e in eff]


def test_composite_merges_ua_and_weak_brake_and_renumbers_events(drive):
    ua_a = ScheduledUaFault(FaultSchedule.from_windows([(1.0, 3.0, 0.2), (10.0, 3.0, 0.2)]))
    ua_b = ScheduledUaFault(FaultSchedule.from_windows([(5.0, 3.0, 0.3)]))
    fault = CompositeFault([ua_a, ua_b, BrakeFault(0.5)])
    cmd = lambda t: DriverCommand(0.1, 0.2)  # noqa: E731
    times, inputs, labels = drive(fault, cmd, 15.0)
    assert all(lab.brake_fault_active and lab.brake_effectiveness == 0.5 for lab in labels)
    assert all(inp.brake_effectiveness == 0.5 for inp in inputs)
    onsets = {}
    for t, lab in zip(times, labels, strict=True):
        if lab.ua_active:
            onsets.setdefault(lab.ua_event_id, t)
    assert sorted(onsets) == [0, 1, 2]
    assert [round(onsets[i], 6) for i in range(3)] == [1.0, 5.0, 10.0]
    gp = {lab.ua_event_id: inp.accel_pedal for inp, lab in zip(inputs, labels, strict=True)}
    assert gp[0] == pytest.approx(0.3) and gp[1] == pytest.approx(0.4)


def test_composite_members_draw_from_independent_streams():
    def member():
        return ScheduledUaFault(BlockScheduleParams(horizon_s=120.0))

    alone = CompositeFault([member()])
    with_brake = CompositeFault([member(), member()])
    alone.reset(np.random.default_rng(5))
    with_brake.reset(np.random.default_rng(5))
    assert alone.faults[0].schedule == with_brake.faults[0].schedule
    assert with_brake.faults[0].schedule != with_brake.faults[1].schedule


@pytest.mark.parametrize("mechanism, min_rise", [("ua_pedal", 1.2), ("ua_torque", 0.5)])
def test_ua_raises_the_plant_acceleration(drive_car, mechanism, min_rise):
    sched = FaultSchedule.from_windows([(4.0, 3.0, 0.5)])
    pedal = lambda t: DriverCommand(0.2, 0.0)  # noqa: E731
    base = drive_car(PointMassPlant(), NoFault(), pedal, 10.0, 20.0, seed=2)
    fault = ScheduledUaFault(sched, UaParams(mechanism=mechanism))
    ua = drive_car(PointMassPlant(), fault, pedal, 10.0, 20.0, seed=2)
    # Identical before the onset, clearly higher once the engine lag (0.3 s) has passed: a
    # 0.5 pedal error at 20 m/s adds 3000 N of drive force, about 2 m/s^2 on 1450 kg, less as
    # the speed builds (the drive is power-limited); the torque map adds about 0.8 m/s^2.
    np.testing.assert_array_equal(ua[:200], base[:200])
    rise = ua[250:350] - base[250:350]
    assert rise.min() > min_rise


@pytest.mark.parametrize(
    "cmd, message",
    [
        (DriverCommand(float("nan"), 0.0), "accel_pedal"),
        (DriverCommand(0.2, 1.5), "brake_pedal"),
    ],
)
def test_bad_commands_are_refused(cmd, message):
    fault = ScheduledUaFault(FaultSchedule())
    fault.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match=message):
        fault.step(0.0, cmd, None, 0.0)


def test_bad_params_and_time_going_back_are_refused():
    with pytest.raises(ValueError, match="unknown UA mechanism"):
        UaParams(mechanism="ua_magic")
    with pytest.raises(ValueError, match="gp_max"):
        UaParams(gp_max=1.2)
    with pytest.raises(ValueError, match="effectiveness"):
        BrakeFault(1.5)
    fault = ScheduledUaFault(FaultSchedule())
    with pytest.raises(RuntimeError, match="reset"):
        _ = fault.schedule
    fault.reset(np.random.default_rng(0))
    fault.step(1.0, DriverCommand(0.0, 0.0), None, 0.0)
    with pytest.raises(ValueError, match="time went back"):
        fault.step(0.5, DriverCommand(0.0, 0.0), None, 0.0)
    with pytest.raises(ValueError, match="grade"):
        fault.step(2.0, DriverCommand(0.0, 0.0), None, float("nan"))


def test_grid_torque_map_interpolates_the_vehicle_engine_map():
    from ua_sumo.faults import GridTorqueMap
    from ua_sumo.vehicle.params import EngineParams

    p = EngineParams()
    tmap = GridTorqueMap(p.map_throttle, p.map_rpm, p.torque_map_nm)
    table = p.torque_map_nm
    # On grid nodes it returns the table; between nodes it is linear in each direction.
    assert tmap.torque_nm(p.map_throttle[2], p.map_rpm[3]) == pytest.approx(table[2, 3])
    mid_rpm = 0.5 * (p.map_rpm[3] + p.map_rpm[4])
    assert tmap.torque_nm(p.map_throttle[2], mid_rpm) == pytest.approx(
        0.5 * (table[2, 3] + table[2, 4])
    )
    assert tmap.torque_nm(1.0, p.map_rpm[-1] + 500.0) == pytest.approx(table[-1, -1])
    with pytest.raises(ValueError, match="shape"):
        GridTorqueMap(p.map_throttle, p.map_rpm, table[:, :-1])


def test_label_row_follows_the_trace_schema():
    from ua_sumo.faults import NO_FAULT_LABEL, FaultLabel
    from ua_sumo.trace import COLUMN_NAMES

    row = NO_FAULT_LABEL.as_row()
    for name in ("ua_active", "fault_kind", "fault_magnitude", "fault_event_id"):
        assert name in COLUMN_NAMES and name in row
    assert (row["fault_kind"], row["fault_magnitude"], row["fault_event_id"]) == ("none", 0, -1)
    ua = FaultLabel(True, FaultKind.UA_PEDAL, 3, ua_gp_error=0.4).as_row()
    assert (ua["fault_kind"], ua["fault_magnitude"], ua["fault_event_id"]) == ("ua_pedal", 0.4, 3)
    weak = FaultLabel(brake_fault_active=True, brake_effectiveness=0.5).as_row()
    assert (weak["ua_active"], weak["fault_kind"], weak["fault_magnitude"]) == (False, "brake", 0.5)


def test_ua_raises_the_acceleration_of_the_full_vehicle(drive_car):
    from ua_sumo.vehicle.plant import Vehicle

    pedal = lambda t: DriverCommand(0.2, 0.0)  # noqa: E731
    base = drive_car(Vehicle(), NoFault(), pedal, 8.0, 20.0)
    fault = ScheduledUaFault(FaultSchedule.from_windows([(4.0, 3.0, 0.5)]))
    ua = drive_car(Vehicle(), fault, pedal, 8.0, 20.0)
    np.testing.assert_array_equal(ua[:200], base[:200])
    # Measured about +1.0 m/s^2 (at least +0.85) 1-3 s into a 0.5 pedal error at 20 m/s.
    assert (ua[250:350] - base[250:350]).min() > 0.6


@pytest.mark.parametrize("mechanism", list(UA_MECHANISMS))
def test_one_label_object_per_event_and_the_input_of_replace(mechanism):
    # A pedal or wheel-speed error hands on one label object for all the ticks of an event (a
    # new one for the next event; a torque error's label varies, so it is built each tick),
    # and the input is field for field what dataclasses.replace gives.
    from dataclasses import replace

    fault = ScheduledUaFault(
        FaultSchedule.from_windows([(1.0, 0.5, 0.3), (2.0, 0.5, 0.4)]), UaParams(mechanism)
    )
    fault.reset(np.random.default_rng(0))
    prev = PlantOutput(0.3, 0.3, 0.0, 0.0, 2500.0, 20.0, 0.0, 0.0, 20.0, 0.0, 0.0, 3, 100.0)
    labels = {}
    for k in range(150):
        t = k * STEP_S
        cmd = DriverCommand(0.2 + 0.001 * k, 0.05, 0.01)
        base = PlantInput(cmd.accel_pedal, 0.05, 0.01, 0.02, brake_effectiveness=0.7,
                          assist_brake=0.1, throttle_limit=0.9)  # fmt: skip
        inp, lab = fault.apply(t, base, cmd, replace(prev, engine_rpm=2000.0 + 10 * k))
        if not lab.ua_active:
            assert lab is NO_FAULT_LABEL and inp is base
            continue
        labels.setdefault(lab.ua_event_id, []).append(lab)
        m = 0.3 if lab.ua_event_id == 0 else 0.4
        if mechanism is FaultKind.UA_PEDAL:
            assert inp == replace(base, accel_pedal=min(base.accel_pedal + m, 1.0))
        elif mechanism is FaultKind.UA_WHEEL_SPEED:
            assert inp == replace(base, drive_wheel_speed_offset_mps=m)
        else:
            assert inp == replace(base, engine_torque_offset_nm=lab.ua_engine_torque_offset_nm)
            assert lab.ua_engine_torque_offset_nm > 0.0
    assert sorted(labels) == [0, 1] and all(len(v) == 25 for v in labels.values())
    for event_labels in labels.values():
        assert all(lab == event_labels[0] or mechanism is FaultKind.UA_TORQUE
                   for lab in event_labels)  # fmt: skip
        shared = all(lab is event_labels[0] for lab in event_labels)
        assert shared == (mechanism is not FaultKind.UA_TORQUE)
    assert labels[0][0] is not labels[1][0]


def test_composite_reuses_its_merge_only_while_the_members_labels_stay():
    # The same member labels give the last merged label back (one object); any change merges
    # anew. Labels equal those of a merge at every tick, and the weak brake's input is what
    # dataclasses.replace gives.
    from dataclasses import replace

    def make():
        ua = ScheduledUaFault(FaultSchedule.from_windows([(0.5, 0.5, 0.2), (1.5, 0.5, 0.3)]))
        torque = ScheduledUaFault(
            FaultSchedule.from_windows([(1.2, 0.2, 0.1)]), UaParams(FaultKind.UA_TORQUE)
        )
        fault = CompositeFault([ua, torque, BrakeFault(0.5)])
        fault.reset(np.random.default_rng(0))
        return fault

    cached, fresh = make(), make()
    prev = PlantOutput(0.3, 0.3, 0.0, 0.0, 2500.0, 20.0, 0.0, 0.0, 20.0, 0.0, 0.0, 3, 100.0)
    labels = []
    for k in range(120):
        t, cmd = k * STEP_S, DriverCommand(0.2, 0.1, 0.0)
        inp, lab = cached.step(t, cmd, prev, 0.01)
        fresh._merged = None  # merge anew at every tick
        want_inp, want = fresh.step(t, cmd, prev, 0.01)
        assert lab == want and inp == want_inp
        labels.append(lab)
    base = PlantInput(0.2, 0.1, 0.0, 0.01)
    assert BrakeFault(0.5).step(0.0, DriverCommand(0.2, 0.1), None, 0.01)[0] == replace(
        base, brake_effectiveness=0.5
    )
    quiet, first = labels[:25], labels[25:50]
    assert all(lab is quiet[0] for lab in quiet) and all(lab is first[0] for lab in first)
    assert quiet[0] is not first[0] and first[0].ua_active and not quiet[0].ua_active
    torque = [lab for lab in labels if lab.ua_engine_torque_offset_nm > 0.0]
    assert len(torque) == 10 and len({id(lab) for lab in torque}) == 10
