"""Stops without acceleration spikes, standing still, rolling on a grade, launches (issue 9)."""

import math

import numpy as np
import pytest

from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2, STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle import _kernel as k
from ua_sumo.vehicle._jit import HAVE_NUMBA
from ua_sumo.vehicle.manoeuvres import brake_to_stop, one_step_spikes
from ua_sumo.vehicle.params import RPM_TO_RADPS

TYRE_LIMIT_MPS2 = 1.1 * GRAVITY_MPS2
"""Peak friction 1.0 at the nominal load, 10 % more per unit of relative unloading
(``TyreParams.mu_load_sensitivity``); no tyre in these manoeuvres drops below half its nominal
load, so no acceleration may exceed 1.05 g; 1.1 g leaves a margin."""


def _carcass_mode(car):
    """Stiffness of the car on its four carcass springs [N/m] and its angular frequency [1/s]."""
    c = 4.0 * car.params.tyre.long_carcass_stiffness_n_per_m
    return c, math.sqrt(c / car.params.body.mass_kg)


@pytest.mark.parametrize(("speed", "pedal"), [(15.0, 0.2), (15.0, 1.0), (5.0, 0.6)])
def test_stop_has_no_spike_and_the_car_stands_still(car, speed, pedal):
    # 0.2: a firm normal stop, tyres below their peak; 0.6 and 1.0: the wheels lock below the
    # ABS's 2 m/s and slide into the stop.
    r = brake_to_stop(car, speed, pedal, stand_s=3.0)
    a0 = r.stop_decel_mps2
    assert a0 > 5.0
    c, omega = _carcass_mode(car)
    # At the stop the braked wheels stick and the carcasses, deflected by the braking force
    # m a0 / c in all, spring back. Critically damped (``long_carcass_damping_ns_per_m``) from
    # rest, the acceleration rises as -a0 (1 - w t) exp(-w t): over one 20 ms sample by at
    # most 1 - (1 - w dt) exp(-w dt) = 0.83 a0, past zero by at most exp(-2) a0 = 0.14 a0.
    w_dt = omega * STEP_S
    assert r.max_step_jump_mps2 <= (1.0 - (1.0 - w_dt) * math.exp(-w_dt)) * a0 * 1.03
    assert r.overshoot_mps2 <= 0.2 * a0  # before issue 9: 0.55 a0 (the tyres threw it back)
    deflection = car.params.body.mass_kg * a0 / c
    # The car rocks back by the deflection the springs release, no further ...
    assert 0.8 * deflection <= r.rock_back_m <= 1.1 * deflection
    # ... at most as fast as the critically damped spring, deflection * w / e (the undamped
    # one would reach deflection * w; before issue 9 a locked stop reached 0.92 of that).
    assert r.back_speed_mps <= 1.1 * deflection * omega / math.e
    assert np.abs(r.accel_mps2).max() <= TYRE_LIMIT_MPS2
    assert one_step_spikes(r.accel_mps2, 1.0) == 0
    # Then it stands: the brake holds it (and the idle creep of D) exactly.
    assert r.final_speed_mps(2.0) < 1e-9
    assert car.state.wheel_speed_radps == (0.0, 0.0, 0.0, 0.0)
    assert abs(car.step(PlantInput(0.0, pedal, 0.0, 0.0), STEP_S).long_accel_mps2) < 1e-9


@pytest.mark.parametrize("accel_pedal", [0.3, 1.0])
def test_launch_from_a_stop_is_smooth(car, accel_pedal):
    car.reset(0.0, 0.0)
    for _ in range(50):
        car.step(PlantInput(0.0, 0.3, 0.0, 0.0), STEP_S)
    acc = np.array(
        [
            car.step(PlantInput(accel_pedal, 0.0, 0.0, 0.0), STEP_S).long_accel_mps2
            for _ in range(250)
        ]
    )
    assert car.state.vx_mps > 10.0
    assert acc.min() > -0.05  # never pulled backwards when the brake lets go
    assert acc.max() <= TYRE_LIMIT_MPS2
    # The rise is the converter taking up torque through the throttle lag, no jolt; the one-step
    # changes (measured 0.8 and 1.1 m/s^2, the largest at the 1-2 upshift) stay below 1.5.
    assert np.abs(np.diff(acc)).max() < 1.5
    assert one_step_spikes(acc, 1.0) == 0


def test_stop_and_go_stays_within_the_tyre_limit_without_spikes(car):
    car.reset(12.0, 0.0)
    acc = []
    for _ in range(3):  # brake hard to a stop, stand, pull away hard
        for pedal, seconds in (
            (PlantInput(0.0, 0.8, 0.0, 0.0), 4.0),
            (PlantInput(1.0, 0.0, 0.0, 0.0), 4.0),
        ):
            acc += [car.step(pedal, STEP_S).long_accel_mps2 for _ in range(round(seconds / STEP_S))]
    acc = np.array(acc)
    assert np.abs(acc).max() <= TYRE_LIMIT_MPS2
    assert one_step_spikes(acc, 1.0) == 0
    # At each stop the acceleration may jump by the carcass release (<= 0.83 of the 7.6 m/s^2
    # locked-wheel deceleration), never by more than the deceleration itself.
    assert np.abs(np.diff(acc)).max() < 7.0


def _creep_force_n(car, engine_speed_radps):
    """Drive force of the converter at stall (turbine at rest or turning backwards, speed
    ratio clamped to 0) in first gear: TR(0) (w_e / K(0))^2 i_1 i_fd eta / r [N]."""
    vp = car.params
    k0 = vp.converter.k_factor_rpm_per_sqrt_nm[0] * RPM_TO_RADPS
    t_turbine = vp.converter.stall_torque_ratio * (engine_speed_radps / k0) ** 2
    gb = vp.gearbox
    return t_turbine * gb.ratios[0] * gb.final_drive * gb.efficiency / vp.tyre.radius_m


@pytest.mark.parametrize("lever", ["N", "D"])
def test_rolls_back_on_a_grade_as_the_forces_balance(lever):
    grade = 0.25
    car = Vehicle()
    vp = car.params
    b, t = vp.body, vp.tyre
    car.reset(0.0, grade, lever=lever)
    for _ in range(100):
        car.step(PlantInput(0.0, 0.5, 0.0, grade), STEP_S)
    released = PlantInput(0.0, 0.0, 0.0, grade)
    for _ in range(50):  # 1 s: the brake pressure has gone, the car rolls back
        car.step(released, STEP_S)
    m_eff = (
        b.mass_kg + 2.0 * (b.wheel_inertia_front_kgm2 + b.wheel_inertia_rear_kgm2) / t.radius_m**2
    )
    gamma = math.atan(grade)
    for _ in range(50):
        v0 = car.state.vx_mps
        we = car.state.engine_speed_radps
        out = car.step(released, STEP_S)
        v = 0.5 * (v0 + out.vx_mps)
        assert v < -0.5
        # Rolling backwards: gravity pulls back; rolling resistance f_r m g cos(gamma), drag
        # and, in D, the converter's creep torque at stall (the turbine turns backwards) push
        # forwards. The body acceleration is their sum over the mass with the wheels' inertia.
        forces = (
            -b.mass_kg * GRAVITY_MPS2 * math.sin(gamma)
            + t.rolling_resistance * b.mass_kg * GRAVITY_MPS2 * math.cos(gamma)
            + 0.5 * AIR_DENSITY_KGPM3 * b.drag_coefficient * b.frontal_area_m2 * v * v
            + (
                _creep_force_n(car, 0.5 * (we + car.state.engine_speed_radps))
                if lever == "D"
                else 0.0
            )
        )
        assert (out.vx_mps - v0) / STEP_S == pytest.approx(forces / m_eff, rel=0.02)
    if lever == "D":  # the creep is a real part of the balance: about 1.3 kN at idle
        assert _creep_force_n(car, car.state.engine_speed_radps) > 1000.0


@pytest.mark.skipif(not HAVE_NUMBA, reason="the plain-Python kernel is the only one")
def test_plain_python_kernel_equals_the_compiled_one_through_a_locked_stop(monkeypatch):
    def run():
        car = Vehicle()
        car.reset(4.0, 0.0, steady=False)  # no pedal search: that is 1600 steps
        for inp in [PlantInput(0.0, 1.0, 0.0, 0.0)] * 60 + [PlantInput(0.6, 0.0, 0.0, 0.0)] * 20:
            car.step(inp, STEP_S)
        return car.state

    fast = run()
    monkeypatch.setattr(k, "advance", k.advance.py_func)  # Vehicle.step calls k.advance
    slow = run()
    assert fast.vx_mps > 0.3  # went through the stop and away again
    for name in (
        "vx_mps",
        "distance_m",
        "engine_speed_radps",
        "brake_pressure_pa",
        "long_accel_mps2",
    ):
        assert getattr(slow, name) == pytest.approx(getattr(fast, name), rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(slow.tyre_slip, fast.tyre_slip, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        slow.wheel_speed_radps, fast.wheel_speed_radps, rtol=1e-9, atol=1e-12
    )
