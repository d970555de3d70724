"""The stand-in point-mass plant against closed-form results."""

import math

import pytest

from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle.point_mass import PointMassParams, PointMassPlant

DT = 0.02


def run(plant, inp, seconds):
    out = None
    for _ in range(round(seconds / DT)):
        out = plant.step(inp, DT)
    return out


def test_top_speed_balances_power_and_resistance():
    p = PointMassParams()
    plant = PointMassPlant(p)
    plant.reset(20.0, 0.0)
    out = run(plant, PlantInput(1.0, 0.0, 0.0, 0.0), 400)
    v = out.vx_mps
    drag = 0.5 * AIR_DENSITY_KGPM3 * p.drag_coefficient * p.frontal_area_m2 * v**2
    roll = p.rolling_resistance * p.mass_kg * GRAVITY_MPS2
    assert p.max_drive_power_w / v == pytest.approx(drag + roll, rel=1e-3)


def test_full_brake_stops_at_v2_over_2a():
    p = PointMassParams()
    plant = PointMassPlant(p)
    plant.reset(30.0, 0.0)
    dist, out = 0.0, None
    for _ in range(2000):
        out = plant.step(PlantInput(0.0, 1.0, 0.0, 0.0), DT)
        dist += out.vx_mps * DT
        if out.vx_mps == 0.0:
            break
    assert out.vx_mps == 0.0
    ideal = 30.0**2 / (2 * p.max_brake_force_n / p.mass_kg)
    # The brake lag adds about v0 * tau_b; drag and rolling resistance shorten it a little.
    assert ideal < dist < ideal + 30.0 * p.brake_lag_s * 1.2


def test_coasting_uphill_decelerates_by_g_sin_gamma():
    plant = PointMassPlant()
    plant.reset(20.0, 0.07)
    plant._drive_n = 0.0  # engine off: pure grade + resistance
    p = plant.params
    out = plant.step(PlantInput(0.0, 0.0, 0.0, 0.07), DT)
    gamma = math.atan(0.07)
    drag = 0.5 * AIR_DENSITY_KGPM3 * p.drag_coefficient * p.frontal_area_m2 * 20.0**2
    expected = -GRAVITY_MPS2 * (math.sin(gamma) + p.rolling_resistance * math.cos(gamma))
    expected -= drag / p.mass_kg
    assert out.long_accel_mps2 == pytest.approx(expected, rel=1e-3)


def test_torque_offset_accelerates_and_nan_is_rejected():
    a, b = PointMassPlant(), PointMassPlant()
    a.reset(20.0, 0.0)
    b.reset(20.0, 0.0)
    base = run(a, PlantInput(0.2, 0.0, 0.0, 0.0), 2.0)
    ua = run(b, PlantInput(0.2, 0.0, 0.0, 0.0, engine_torque_offset_nm=50.0), 2.0)
    assert ua.long_accel_mps2 > base.long_accel_mps2 + 0.3
    with pytest.raises(ValueError, match="accel_pedal"):
        a.step(PlantInput(float("nan"), 0.0, 0.0, 0.0), DT)


def test_wheel_speed_offset_pushes_by_slip_stiffness():
    p = PointMassParams()
    a, b = PointMassPlant(p), PointMassPlant(p)
    a.reset(20.0, 0.0)
    b.reset(20.0, 0.0)
    base = a.step(PlantInput(0.2, 0.0, 0.0, 0.0), DT)
    kick = b.step(PlantInput(0.2, 0.0, 0.0, 0.0, drive_wheel_speed_offset_mps=0.1), DT)
    extra = p.drive_slip_stiffness_n * 0.1 / 20.0 / p.mass_kg
    assert kick.long_accel_mps2 - base.long_accel_mps2 == pytest.approx(extra, rel=1e-6)
