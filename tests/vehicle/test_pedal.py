"""The brake pedal's travel-force characteristic, holding forces and driver strength (issue 9)."""

import math

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.drivers.population import PopulationParams
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle, VehicleParams
from ua_sumo.vehicle.manoeuvres import holding_force_n, without_vacuum
from ua_sumo.vehicle.params import BrakeParams
from ua_sumo.vehicle.pedal import pedal_for_force, pedal_force_n

LBF_N = 4.448222


def test_pedal_is_the_old_linear_pedal_up_to_the_knee_then_progressive():
    br = BrakeParams()
    travel = np.linspace(0.0, 1.0, 1001)
    force = np.array([pedal_force_n(b, br) for b in travel])
    below = travel <= br.pedal_knee
    # Normal braking lies below the knee: the force there is the earlier 500 N x travel.
    np.testing.assert_allclose(force[below], 500.0 * travel[below], rtol=0, atol=1e-9)
    assert force[-1] == pytest.approx(br.full_pedal_force_n)
    assert np.all(np.diff(force) > 0.0)  # strictly rising: one force per travel
    # Continuous in slope at the knee (no kink a driver's PID would feel), steeper beyond.
    slope = np.diff(force) / np.diff(travel)
    knee = int(np.searchsorted(travel, br.pedal_knee))
    assert slope[knee] == pytest.approx(500.0, rel=0.02)
    assert slope[-1] > 4.0 * slope[knee - 1]
    # The inverse gives back the travel everywhere and saturates at the end stop.
    back = np.array([pedal_for_force(f, br) for f in force])
    np.testing.assert_allclose(back, travel, atol=1e-9)
    assert pedal_for_force(5000.0, br) == 1.0
    with pytest.raises(ValueError, match="pedal force"):
        pedal_for_force(-1.0, br)
    with pytest.raises(ValueError, match="pedal_knee"):
        BrakeParams(pedal_knee=1.0)


def test_line_pressure_of_normal_braking_is_unchanged():
    # At 0.2 of travel (100 N, a firm normal stop) the booster multiplies the pushrod force
    # by 6 below its run-out: p = 6 x 100 N x 4 / A_mc, as with the earlier 500 N pedal.
    car = Vehicle()
    car.reset(0.0, 0.0)
    for _ in range(100):
        car.step(PlantInput(0.0, 0.2, 0.0, 0.0), STEP_S)
    br = car.params.brakes
    expected = br.boost_ratio * 500.0 * 0.2 * br.pedal_ratio / br.master_cylinder_area_m2
    assert car.state.brake_pressure_pa == pytest.approx(expected, rel=1e-3)


def test_force_to_hold_the_car_against_full_throttle():
    vp = VehicleParams()
    with_vac = holding_force_n(vp)
    no_vac = holding_force_n(without_vacuum(vp))
    # Section 1.3.2 (NHTSA): 15-43 lbf with vacuum, 175 lbf on average without.
    assert 15 * LBF_N <= with_vac <= 43 * LBF_N  # measured 149 N (34 lbf)
    assert no_vac == pytest.approx(890.0, rel=0.05)  # measured 889 N (200 lbf)
    assert no_vac > 500.0  # the end stop of the earlier pedal: no driver could hold it


def _strength_n(pop: PopulationParams, z: float, panic: bool) -> float:
    """Force of a driver ``z`` standard deviations from the mean strength [N]."""
    f = pop.max_brake_force_n
    factor = pop.panic_force_factor.mean if panic else 1.0
    return min(max(f.mean + z * f.std, f.low), f.high) * factor


def _speed_after_braking(force_n: float, seconds: float = 20.0) -> float:
    """A car at 20 m/s with the throttle stuck wide open and no booster vacuum; the driver
    brakes with ``force_n`` on the pedal. Speed at the end [m/s]."""
    car = Vehicle(without_vacuum(VehicleParams()))
    car.reset(20.0, 0.0)
    inp = PlantInput(1.0, pedal_for_force(force_n), 0.0, 0.0)
    out = None
    for _ in range(round(seconds / STEP_S)):
        out = car.step(inp, STEP_S)
        if out.vx_mps < 0.05:
            break
    return out.vx_mps


def test_strong_driver_stops_the_car_at_full_throttle_without_vacuum_and_a_weak_one_cannot():
    pop = PopulationParams()
    strong = _strength_n(pop, 1.0, panic=True)  # 1050 N x 1.25
    weak = _strength_n(pop, -1.0, panic=True)  # 550 N x 1.25
    assert _speed_after_braking(strong) < 0.05
    # The weak driver slows the car until the converter's torque, growing as the gearbox
    # shifts down, balances the brake: it keeps rolling at 2.3 m/s and never stops.
    assert _speed_after_braking(weak) > 1.5
    # With the earlier 500 N end stop even the strongest driver held it only near 12 m/s.
    assert _speed_after_braking(500.0) > 10.0
    assert math.isfinite(strong) and strong > holding_force_n(without_vacuum(VehicleParams()))
