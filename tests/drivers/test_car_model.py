"""The driver's model of its own car, measured from the plant (issue 9, item 2; case A)."""

import numpy as np
import pytest

from ua_sumo.constants import GRAVITY_MPS2
from ua_sumo.drivers.car_model import car_model
from ua_sumo.drivers.human import UaReactionParams
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle.point_mass import PointMassPlant

DT = 0.02


@pytest.fixture(scope="module")
def model():
    return car_model("vehicle")


def _launch(pedal: float, until_mps: float, grade: float = 0.0) -> float:
    """The full vehicle's acceleration when a launch at ``pedal`` passes ``until_mps``."""
    car = Vehicle()
    out = car.reset(0.0, grade)
    for _ in range(int(20.0 / DT)):
        out = car.step(PlantInput(pedal, 0.0, 0.0, grade), DT)
        if out.speed_mps >= until_mps:
            return out.long_accel_mps2
    raise AssertionError("the launch did not reach the speed")


def test_case_a_launch_and_creep_are_what_the_full_vehicle_does(model):
    """Case A: pedal 0.1 at 1 m/s gives 3.17 m/s^2 on the full vehicle; the hand-set model
    expected at most 1.01 (creep with no pedal: 0.64-0.8 against -0.12). The measured model
    (sampled every 0.1 s) is within 0.1 m/s^2 of both at the 50 Hz step, and the driver's bound
    (model plus margin, ``UaReactionParams.expected_accel_mps2``) covers them."""
    ua = UaReactionParams()
    felt = _launch(0.1, 1.0)
    assert felt == pytest.approx(3.17, abs=0.15)
    coast = model.coast_accel_mps2(1.0, 0.0)
    expected = model.accel_mps2(0.1, 1.0, 0.0)
    assert expected == pytest.approx(felt, abs=0.1)
    assert ua.expected_accel_mps2(coast, expected - coast) >= felt
    car = Vehicle()
    car.reset(0.0, 0.0)
    creep = max(car.step(PlantInput(0.0, 0.0, 0.0, 0.0), DT).long_accel_mps2 for _ in range(50))
    assert 0.5 < creep < 1.0
    assert model.coast_accel_mps2(0.0, 0.0) == pytest.approx(creep, abs=0.1)
    assert ua.expected_accel_mps2(model.coast_accel_mps2(0.0, 0.0), 0.0) >= creep


@pytest.mark.parametrize(("pedal", "speed"), [(0.0, 20.0), (0.2, 10.0), (1.0, 25.0)])
def test_grade_acts_as_gravity(model, pedal, speed):
    # Up or down 8 %, the steady acceleration moves by about g sin(atan 0.08) = 0.78 m/s^2.
    flat = model.accel_mps2(pedal, speed, 0.0)
    g_sin = GRAVITY_MPS2 * 0.08 / np.hypot(1.0, 0.08)
    assert flat - model.accel_mps2(pedal, speed, 0.08) == pytest.approx(g_sin, abs=0.15)
    assert model.accel_mps2(pedal, speed, -0.08) - flat == pytest.approx(g_sin, abs=0.15)


def test_more_pedal_never_less_and_the_inverses_agree(model):
    for v in (0.0, 3.0, 12.0, 30.0):
        a = [model.accel_mps2(p, v, 0.0) for p in np.linspace(0, 1, 21)]
        assert np.all(np.diff(a) >= -1e-9)
        for want in (a[2], 0.5 * (a[0] + a[-1])):
            assert model.accel_mps2(model.pedal_for_accel(want, v, 0.0), v, 0.0) == (
                pytest.approx(want, abs=0.02)
            )
        # Full pull may come before full travel (traction-limited in first gear).
        full = model.pedal_for_share(1.0, v, 0.0)
        assert model.accel_mps2(full, v, 0.0) == pytest.approx(a[-1], abs=1e-9)
        assert model.pedal_for_share(0.0, v, 0.0) == 0.0
    # Brakes: 3.1 m/s^2 beyond coasting at a tenth of the travel, the ABS limit (9.4-9.6)
    # from about 0.4 of it.
    assert model.brake_pedal_for(3.1, 20.0) == pytest.approx(0.1, abs=0.01)
    assert model.max_brake_decel_mps2 == pytest.approx(9.5, abs=0.2)
    assert 0.3 < model.full_brake_pedal < 0.5


def test_point_mass_model_meets_its_power_limit():
    # The stand-in at full power (120 kW) less drag and rolling resistance. A table value is the
    # upper envelope of the samples between its neighbours (18-24 m/s for 21 m/s): it lies
    # between the analytic value at 21 m/s and that at 18 m/s.
    plant = PointMassPlant()
    p = plant.params
    m = car_model(plant)

    def analytic(v):
        drag = 0.5 * 1.2 * p.drag_coefficient * p.frontal_area_m2 * v * v / p.mass_kg
        power = p.max_drive_power_w / (p.mass_kg * v)
        return power - drag - p.rolling_resistance * GRAVITY_MPS2

    assert analytic(21.0) - 0.05 <= m.accel_mps2(1.0, 21.0, 0.0) <= analytic(18.0) + 0.05
    assert car_model(PointMassPlant()) is m  # one measurement per parameter set
    assert car_model("vehicle") is car_model(Vehicle())


def test_the_car_model_is_kept_on_disk_and_read_back_equal(tmp_path, monkeypatch):
    """A Monte Carlo worker loads the measured model instead of measuring it again."""
    import ua_sumo.drivers.car_model as cm
    from ua_sumo.vehicle.point_mass import PointMassPlant

    monkeypatch.setenv("UA_SUMO_CACHE", str(tmp_path))
    monkeypatch.setattr(cm, "_CACHE", {})
    monkeypatch.setattr(cm, "_BY_NAME", {})
    measured = cm.car_model(PointMassPlant())
    (saved,) = tmp_path.glob("car_model_PointMassPlant_*.npz")
    monkeypatch.setattr(cm, "_CACHE", {})
    monkeypatch.setattr(cm, "measure_car_model", lambda *a, **k: pytest.fail("measured again"))
    loaded = cm.car_model(PointMassPlant())
    np.testing.assert_array_equal(loaded.accel_table_mps2, measured.accel_table_mps2)
    np.testing.assert_array_equal(loaded.brake_decel_table_mps2, measured.brake_decel_table_mps2)
    assert (loaded.pedals, loaded.speeds_mps, loaded.grades) == (
        measured.pedals, measured.speeds_mps, measured.grades)  # fmt: skip
    assert loaded.accel_mps2(0.3, 12.0, 0.02) == measured.accel_mps2(0.3, 12.0, 0.02)
    # Other parameters, another file.
    other = cm._disk_path(PointMassPlant, "other params")
    assert other != saved


@pytest.mark.parametrize("grade", [0.08, -0.08])
def test_the_bound_covers_the_car_held_steady_on_grades(model, grade):
    """Up and down 8 %, with the accelerator held at part pedal from a cruise, the car settles
    in the gear its gearbox holds there (the grade logic keeps 4th up the climb); the driver's
    bound from the model (``UaReactionParams.expected_accel_mps2``) is never below what the car
    then does, so a driver is not surprised by its own car on a grade."""
    ua = UaReactionParams()
    for pedal in (0.2, 0.3, 0.5):
        for v0 in (18.0, 24.0, 30.0):
            car = Vehicle()
            car.reset(v0, grade, steady=False)
            accels, speeds = [], []
            for _ in range(round(5.0 / DT)):
                out = car.step(PlantInput(pedal, 0.0, 0.0, grade), DT)
                accels.append(out.long_accel_mps2)
                speeds.append(out.speed_mps)
            felt = float(np.mean(accels[-50:]))
            v = float(np.mean(speeds[-50:]))
            coast = model.coast_accel_mps2(v, grade)
            bound = ua.expected_accel_mps2(coast, model.accel_mps2(pedal, v, grade) - coast)
            assert felt <= bound, (pedal, v0, felt, bound)


def _trilinear_reference(model, pedal: float, speed: float, grade: float) -> float:
    """The table read whole at each call (the lookup before the per-slice memo)."""
    from ua_sumo.drivers.car_model import _locate

    ip, fp = _locate(model.pedals, min(max(pedal, 0.0), 1.0), clamp=True)
    iv, fv = _locate(model.speeds_mps, max(speed, 0.0), clamp=True)
    ig, fg = _locate(model.grades, grade, clamp=False)
    t = model.accel_table_mps2.tolist()
    total = 0.0
    for dp, wp in ((0, 1.0 - fp), (1, fp)):
        if wp == 0.0:
            continue
        for dv, wv in ((0, 1.0 - fv), (1, fv)):
            if wv == 0.0:
                continue
            cell = t[ip + dp][iv + dv]
            total += wp * wv * (cell[ig] + fg * (cell[ig + 1] - cell[ig]))
    return total


def test_the_memoised_lookup_is_bit_identical_to_the_whole_table_read(model):
    """The per-(speed, grade) memo of ``accel_mps2`` gives exactly the trilinear sum: random
    points, table points, clamps and extrapolated grades, asked in an order that revisits
    slices after the memo has been cleared (more entries than it keeps)."""
    rng = np.random.default_rng(3)
    pedals = [*rng.uniform(-0.1, 1.1, 40), *model.pedals, 0.0, 1.0]
    slices = [
        (float(v), float(g))
        for v, g in zip(rng.uniform(-1, 40, 30), rng.uniform(-0.1, 0.1, 30), strict=True)
    ]
    slices += [(model.speeds_mps[3], 0.0), (0.0, model.grades[0]), (36.0, 0.12)]
    for _ in range(2):
        for v, g in slices:
            for p in pedals:
                assert model.accel_mps2(p, v, g) == _trilinear_reference(model, p, v, g)
    assert len(model._memo) <= 64


def _pedal_for_accel_reference(model, accel: float, speed: float, grade: float) -> float:
    """``pedal_for_accel`` as it was before ``CarModel.at``: each table pedal read whole."""
    prev_p, prev_a = 0.0, _trilinear_reference(model, 0.0, speed, grade)
    if accel <= prev_a:
        return 0.0
    for pedal in model.pedals[1:]:
        a = _trilinear_reference(model, pedal, speed, grade)
        if a >= accel:
            span = a - prev_a
            f = 1.0 if span <= 0.0 else (accel - prev_a) / span
            return prev_p + f * (pedal - prev_p)
        prev_p, prev_a = pedal, a
    return 1.0


def test_the_car_at_one_speed_and_grade_equals_the_whole_table_read(model):
    """``CarModel.at`` (one slice per speed and grade, its coasting, full pedal and pedal
    search kept) gives the same floats as reading the table whole: at a launch (0 m/s, below
    the table), a stop, table speeds and grades, the top clamp, extrapolated grades, and
    after the slice cache has been cleared. Two grades at one speed are two slices: a slice
    keyed by speed alone would give the first grade's values for the second, and fail."""
    rng = np.random.default_rng(5)
    points = [
        (float(v), float(g))
        for v, g in zip(rng.uniform(-1, 40, 80), rng.uniform(-0.12, 0.12, 80), strict=True)
    ]
    points += [(0.0, 0.0), (-0.3, 0.05), (0.5, -0.08), (12.5, 0.08), (36.0, 0.0), (45.0, -0.1)]
    points += [(20.0, 0.0), (20.0, 0.07), (20.0, -0.07)]  # one speed, three grades
    for _ in range(2):
        for v, g in points:
            at = model.at(v, g)
            assert at.coast == _trilinear_reference(model, 0.0, v, g)
            assert at.full == _trilinear_reference(model, 1.0, v, g)
            assert model.coast_accel_mps2(v, g) == at.coast
            for pedal in (0.0, 0.05, 0.13, 0.5, 0.99, 1.0, 1.2):
                assert at.accel(pedal) == _trilinear_reference(model, pedal, v, g)
            for want in np.linspace(at.coast - 1.0, at.full + 1.0, 9):
                ref = _pedal_for_accel_reference(model, float(want), v, g)
                assert model.pedal_for_accel(float(want), v, g) == ref
            for share in (-0.1, 0.0, 0.3, 0.7, 1.0):
                s = min(max(share, 0.0), 1.0)
                ref = 0.0 if s <= 0.0 else _pedal_for_accel_reference(
                    model, at.coast + s * (at.full - at.coast), v, g)  # fmt: skip
                assert model.pedal_for_share(share, v, g) == ref
    assert model.at(20.0, 0.07).coast != model.at(20.0, 0.0).coast
    assert len(model._memo) <= 64
