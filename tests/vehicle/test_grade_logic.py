"""Grade logic of the gearbox (``GearboxParams.grade_reserve_mps2``): up a climb the
automatic holds a gear that can deliver the road load instead of hunting between a 5th that
cannot and a kick-down; on a level road the shift points are those of the schedule."""

from __future__ import annotations

import numpy as np
import pytest

from ua_sumo.constants import AIR_DENSITY_KGPM3, GRAVITY_MPS2, STEP_S
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle import _kernel as k
from ua_sumo.vehicle.params import GearboxParams, VehicleParams

CLIMB = 0.07


def _car(reserve_mps2: float | None = None) -> Vehicle:
    if reserve_mps2 is None:
        return Vehicle()
    return Vehicle(VehicleParams(gearbox=GearboxParams(grade_reserve_mps2=reserve_mps2)))


def _reserve(car: Vehicle, gear: int, v: float, grade: float) -> float:
    return k.full_load_reserve_mps2(
        car._p, car._map_rpm, car._map_tq, car._ratios, gear, float(v), float(grade)
    )


def _cruise(car: Vehicle, target_mps: float, grade: float, seconds: float = 60.0):
    """Hold ``target_mps`` with a PI speed controller on the accelerator (a cruise control or
    a steady foot); the shifts counted, the gears and pedals of every step."""
    out = car.reset(target_mps, grade)
    integ, shifts, prev = out.accel_pedal, 0, car.state.gear_target
    gears, pedals, speeds = [], [], []
    for _ in range(round(seconds / STEP_S)):
        e = target_mps - out.vx_mps
        integ = min(max(integ + 0.05 * e * STEP_S, 0.0), 1.0)
        pedal = min(max(integ + 0.15 * e, 0.0), 1.0)
        out = car.step(PlantInput(pedal, 0.0, 0.0, grade), STEP_S)
        if car.state.gear_target != prev:
            shifts, prev = shifts + 1, car.state.gear_target
        gears.append(car.state.gear)
        pedals.append(pedal)
        speeds.append(out.vx_mps)
    return shifts, np.array(gears), np.array(pedals), np.array(speeds)


def _constant_pedal_shifts(car: Vehicle, pedal: float, grade: float, v0: float, seconds: float):
    car.reset(v0, grade, steady=False)
    shifts, prev = 0, car.state.gear_target
    for _ in range(round(seconds / STEP_S)):
        car.step(PlantInput(pedal, 0.0, 0.0, grade), STEP_S)
        if car.state.gear_target != prev:
            shifts, prev = shifts + 1, car.state.gear_target
    return shifts


@pytest.mark.parametrize("target", [25.0, 30.0])
def test_holding_speed_up_a_climb_does_not_hunt(target):
    car = _car()
    shifts, gears, pedals, speeds = _cruise(car, target, CLIMB)
    assert shifts == 0
    assert np.all(gears == 4)
    # The gear held delivers the road load with the reserve, at part throttle.
    assert _reserve(car, 4, target, CLIMB) >= car.params.gearbox.grade_reserve_mps2
    assert np.max(np.abs(speeds - target)) < 0.1
    assert pedals.max() < 0.35


@pytest.mark.parametrize("target", [25.0, 30.0])
def test_without_the_reserve_the_gearbox_hunts(target):
    """The flip: reserve 0 (the schedule of speed and throttle alone) shifts into a 5th that
    cannot hold the speed, kicks down, and again (about 16 shifts a minute)."""
    car = _car(0.0)
    shifts, gears, pedals, speeds = _cruise(car, target, CLIMB)
    assert shifts >= 10
    assert _reserve(car, 5, target, CLIMB) < 0.0  # 5th cannot hold it at all
    assert np.any(gears == 5)


def test_constant_part_throttle_on_a_climb_holds_its_gear():
    assert _constant_pedal_shifts(_car(), 0.3, CLIMB, 25.0, 60.0) == 0
    assert _constant_pedal_shifts(_car(0.0), 0.3, CLIMB, 25.0, 60.0) >= 3


def _upshift_speeds(car: Vehicle, pedal: float, seconds: float) -> list[tuple[int, float, float]]:
    """(from gear, speed, throttle state) at each upshift of a launch at constant pedal on a
    level road."""
    car.reset(0.0, 0.0)
    events, prev = [], car.state.gear_target
    for _ in range(round(seconds / STEP_S)):
        out = car.step(PlantInput(pedal, 0.0, 0.0, 0.0), STEP_S)
        s = car.state
        if s.gear_target != prev:
            events.append((prev, out.vx_mps, s.throttle))
            prev = s.gear_target
    return events


@pytest.mark.parametrize("pedal", [0.2, 0.5, 1.0])
def test_level_road_shift_points_are_the_schedule(pedal):
    gb = GearboxParams()
    events = _upshift_speeds(_car(), pedal, 75.0)
    plain = _upshift_speeds(_car(0.0), pedal, 75.0)
    assert len(events) == 4  # all four upshifts, 4-5 at 52 m/s under full throttle included
    np.testing.assert_allclose(np.array(events), np.array(plain), atol=1e-9)
    for n, (gear, v, thr) in enumerate(events):
        assert gear == n + 1
        lo, hi = gb.upshift_closed_mps[n], gb.upshift_open_mps[n]
        assert v == pytest.approx(lo + (hi - lo) * thr, abs=0.15)


def test_start_on_a_climb_is_in_a_gear_that_holds_the_speed():
    car = _car()
    out = car.reset(25.0, CLIMB)
    assert car.state.gear == 4
    assert out.accel_pedal < 0.3
    assert _car(0.0).reset(25.0, CLIMB, steady=False).gear == 5


def test_bad_reserve_is_refused():
    with pytest.raises(ValueError, match="grade_reserve_mps2"):
        VehicleParams(gearbox=GearboxParams(grade_reserve_mps2=-0.1))


@pytest.mark.parametrize(
    ("gear", "v", "grade"), [(4, 25.0, CLIMB), (5, 30.0, CLIMB), (3, 15.0, 0.0)]
)
def test_full_load_reserve_is_the_pull_left_over_the_road_load(gear, v, grade):
    """The reserve the grade logic reads is Newton's second law by hand: the wide-open torque
    at the engine speed the wheels give, through the gear, final drive and efficiency to the
    tyre, less the grade, rolling and air resistance, over the mass."""
    vp = VehicleParams()
    b, gb, e = vp.body, vp.gearbox, vp.engine
    ratio = gb.ratios[gear - 1] * gb.final_drive
    rpm = v / vp.tyre.radius_m * ratio * 60.0 / (2.0 * np.pi)
    torque = np.interp(rpm, e.map_rpm, e.full_load_torque_nm)
    gamma = np.arctan(grade)
    road = b.mass_kg * GRAVITY_MPS2 * (np.sin(gamma) + vp.tyre.rolling_resistance * np.cos(gamma))
    road += 0.5 * AIR_DENSITY_KGPM3 * b.drag_coefficient * b.frontal_area_m2 * v * v
    expected = (torque * ratio * gb.efficiency / vp.tyre.radius_m - road) / b.mass_kg
    assert _reserve(_car(), gear, v, grade) == pytest.approx(expected, rel=1e-9, abs=1e-9)
