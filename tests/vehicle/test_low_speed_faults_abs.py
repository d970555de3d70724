"""Standstill on brakes, roll-back, the eq. 2.14 wheel-speed fault, and ABS (issue 3 follow-up)."""

import dataclasses
import math

import numpy as np
import pytest

from ua_sumo.constants import GRAVITY_MPS2, STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle, VehicleParams
from ua_sumo.vehicle.tyre import tyre_forces

KMH = 1.0 / 3.6
GRADE = 0.25


def _speeds(car, inp, seconds):
    return np.array([car.step(inp, STEP_S).vx_mps for _ in range(round(seconds / STEP_S))])


def _grade_force_n(car, grade=GRADE):
    return car.params.body.mass_kg * GRAVITY_MPS2 * math.sin(math.atan(grade))


def test_braked_car_stands_still_on_a_grade_for_a_minute(car):
    car.reset(0.0, GRADE)
    v = _speeds(car, PlantInput(0.0, 0.4, 0.0, GRADE), 60.0)
    s = car.state
    assert np.abs(v[100:]).max() < 1e-3  # after 2 s: still, not the 1.6 cm/s creep of eq. 2.9
    assert s.wheel_speed_radps == (0.0, 0.0, 0.0, 0.0)  # the brakes stick
    # Static balance: the tyre forces carry the grade force (the idle creep of the converter
    # is held by the brakes, not by the tyres).
    out = car.step(PlantInput(0.0, 0.4, 0.0, GRADE), STEP_S)
    assert out.tyre_fx_n.sum() == pytest.approx(_grade_force_n(car), rel=0.01)
    # ... on a carcass deflection of a few millimetres: F / (4 c_x) = 2.2 mm, plus the short
    # roll-back while the pressure builds.
    assert -0.01 < s.distance_m < -0.002


def test_brake_sticks_only_within_its_torque_capacity():
    vp = VehicleParams()
    gain = 2.0 * (vp.brakes.front_gain_nm_per_pa + vp.brakes.rear_gain_nm_per_pa)
    need_nm = _grade_force_n(Vehicle()) * vp.tyre.radius_m
    results = {}
    for pedal in (0.05, 0.08):
        car = Vehicle()
        car.reset(0.0, GRADE, lever="N")
        v = _speeds(car, PlantInput(0.0, pedal, 0.0, GRADE), 5.0)
        out = car.step(PlantInput(0.0, pedal, 0.0, GRADE), STEP_S)
        results[pedal] = (car.state.brake_pressure_pa * gain, v[-1], out.brake_torque_nm)
    (cap_light, v_light, tb_light), (cap_firm, v_firm, tb_firm) = results[0.05], results[0.08]
    assert cap_light < need_nm < cap_firm
    assert v_light < -1.0  # rolls back through the too-weak brake, which gives all it has
    assert tb_light == pytest.approx(cap_light, rel=1e-9)
    assert abs(v_firm) < 1e-6  # held, with just the torque the grade asks for
    assert tb_firm == pytest.approx(need_nm, rel=1e-6)


def test_rolls_back_when_released_and_starts_uphill(car):
    car.reset(0.0, GRADE)
    _speeds(car, PlantInput(0.0, 0.4, 0.0, GRADE), 3.0)
    v = _speeds(car, PlantInput(0.0, 0.0, 0.0, GRADE), 3.0)
    assert v[-1] < -2.0  # idle creep in D does not hold a 25 % grade
    # Hill start: from the brake straight to full throttle; brief roll-back, then away.
    car.reset(0.0, GRADE)
    _speeds(car, PlantInput(0.0, 0.4, 0.0, GRADE), 3.0)
    x0 = car.state.distance_m
    accs = []
    for _ in range(round(4.0 / STEP_S)):
        accs.append(car.step(PlantInput(1.0, 0.0, 0.0, GRADE), STEP_S).long_accel_mps2)
    assert car.state.vx_mps > 3.0
    assert car.state.distance_m - x0 > 3.0
    assert max(np.abs(np.diff(accs[5:]))) < 1.5  # no chatter through standstill


def _twin_drive(speed, seconds_before=3.0, fault_s=0.4, dv=0.1):
    """Two identical cars at constant pedal; the second gets the eq. 2.14 offset at the end."""
    base, ua = Vehicle(), Vehicle()
    for c in (base, ua):
        c.reset(speed, 0.0)
    inp = PlantInput(0.15, 0.0, 0.0, 0.0)
    for _ in range(round(seconds_before / STEP_S)):
        base.step(inp, STEP_S)
        ua.step(inp, STEP_S)
    before = ua.step(inp, STEP_S)
    base.step(inp, STEP_S)
    kap = ua.state.tyre_slip
    faulty = dataclasses.replace(inp, drive_wheel_speed_offset_mps=dv)
    for _ in range(round(fault_s / STEP_S)):
        a0 = base.step(inp, STEP_S).long_accel_mps2
        a1 = ua.step(faulty, STEP_S).long_accel_mps2
    return before, kap, a1 - a0, ua, base


@pytest.mark.parametrize("speed", [10.0, 20.0])
def test_drive_wheel_speed_fault_adds_the_slip_stiffness_force(speed):
    before, kap, da, ua, base = _twin_drive(speed)
    vp = ua.params
    tp = np.array(vp.tyre.as_tuple())
    v = before.vx_mps
    # Extra slip dv / V_x (eq. 2.9 of the 0.1 m/s offset) on both front tyres, at their load
    # and operating slip; it accelerates the body and the rotating wheels.
    extra = sum(
        tyre_forces(before.tyre_fz_n[i], kap[i] + 0.1 / v, 0.0, tp)[0]
        - tyre_forces(before.tyre_fz_n[i], kap[i], 0.0, tp)[0]
        for i in (0, 1)
    )
    b = vp.body
    m_eff = b.mass_kg + 2 * (b.wheel_inertia_front_kgm2 + b.wheel_inertia_rear_kgm2) / (
        vp.tyre.radius_m**2
    )
    assert da == pytest.approx(extra / m_eff, rel=0.1)
    # Linear-range check of the same number: 2 C_kappa dv / (m V), C_kappa = 16 F_z.
    lin = 16.0 * (before.tyre_fz_n[0] + before.tyre_fz_n[1]) * 0.1 / v / m_eff
    assert da == pytest.approx(lin, rel=0.15)
    assert ua.energy.fault_work > 0.0 and base.energy.fault_work == 0.0


def test_drive_wheel_speed_fault_ends_cleanly_and_balances_energy():
    car, twin = Vehicle(), Vehicle()
    car.reset(15.0, 0.0)
    twin.reset(15.0, 0.0)
    ke0 = car.kinetic_energy_j
    plain = PlantInput(0.15, 0.0, 0.0, 0.0)
    fault = dataclasses.replace(plain, drive_wheel_speed_offset_mps=0.1)
    da = []
    for i in range(round(6.0 / STEP_S)):
        a1 = car.step(fault if 50 <= i < 150 else plain, STEP_S).long_accel_mps2
        da.append(a1 - twin.step(plain, STEP_S).long_accel_mps2)
    assert min(da[60:150]) > 0.4  # while it acts (prediction about 0.55 m/s^2 at 15 m/s)
    assert max(np.abs(da[160:])) < 0.05  # gone 0.2 s after it ends
    e = car.energy
    losses = e.brake_loss + e.rolling_loss + e.slip_loss + e.drag_loss
    gain = car.kinetic_energy_j - ke0 + e.grade_work
    assert e.fault_work > 1e3
    assert e.drive + e.fault_work == pytest.approx(gain + losses, rel=0.01)


def _stop_distance(abs_enabled, v0=100 * KMH):
    vp = VehicleParams(brakes=dataclasses.replace(VehicleParams().brakes, abs_enabled=abs_enabled))
    car = Vehicle(vp)
    car.reset(v0, 0.0)
    for _ in range(round(10.0 / STEP_S)):
        if car.step(PlantInput(0.0, 1.0, 0.0, 0.0), STEP_S).vx_mps < 0.05:
            break
    return car, car.state.distance_m


def test_abs_stops_near_peak_friction_and_locked_wheels_stop_longer():
    v0 = 100 * KMH
    car, d_abs = _stop_distance(True)
    tp = car.params.tyre
    ideal = v0**2 / (2 * tp.mu_nominal * GRAVITY_MPS2)
    assert 0.97 * ideal <= d_abs <= 1.10 * ideal
    car, d_lock = _stop_distance(False)
    assert car.state.wheel_speed_radps == (0.0, 0.0, 0.0, 0.0)  # all four locked
    # Locked wheels slide at the Magic Formula's value at slip -1.
    fz0 = tp.nominal_load_n
    mu_lock = -tyre_forces(fz0, -1.0, 0.0, np.array(tp.as_tuple()))[0] / fz0
    assert mu_lock == pytest.approx(0.77, abs=0.01)
    assert d_lock == pytest.approx(v0**2 / (2 * mu_lock * GRAVITY_MPS2), rel=0.08)
    assert d_lock > 1.15 * d_abs
