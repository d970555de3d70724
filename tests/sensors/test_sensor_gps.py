"""GPS velocities and the grade estimate of eq. 2.21."""

import math

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.sensors import (
    GpsFix,
    GpsParams,
    GpsReceiver,
    GradeEstimator,
    GradeEstimatorParams,
    SensorParams,
    SensorSuite,
    earth_velocity,
    grade_angle_from_gps,
)
from ua_sumo.signals import PlantOutput


@pytest.mark.parametrize("grade", [-0.12, -0.05, 0.0, 0.03, 0.07, 0.15])
@pytest.mark.parametrize("speed", [3.0, 25.0])
def test_eq_2_21_is_exact_without_noise(grade, speed):
    theta = math.atan(grade)
    vx, vy, vz = earth_velocity(speed, 0.0, speed * math.sin(theta))
    assert vx == pytest.approx(speed * math.cos(theta), rel=1e-12)
    assert grade_angle_from_gps(vx, vy, vz) == pytest.approx(theta, abs=1e-12)


def test_eq_2_21_symmetries():
    # Odd in the vertical velocity, independent of the horizontal direction.
    up = grade_angle_from_gps(20.0, 1.0, 0.8)
    assert grade_angle_from_gps(20.0, 1.0, -0.8) == -up
    assert grade_angle_from_gps(-20.0, -1.0, 0.8) == up
    assert grade_angle_from_gps(20.0, 5.0, 0.0) == 0.0
    assert grade_angle_from_gps(0.0, 3.0, 3.0) == pytest.approx(math.pi / 4)


def test_receiver_rate_holds_between_fixes():
    gps = GpsReceiver(GpsParams(rate_hz=10.0))
    gps.reset(np.random.default_rng(0))
    fixes = [gps.step(k * STEP_S, 20.0, 0.0, 1.0) for k in range(50)]
    fresh = [f.fresh for f in fixes]
    assert fresh == [k % 5 == 0 for k in range(50)]
    for k in range(50):
        assert fixes[k].vz_mps == fixes[k - k % 5].vz_mps


def test_estimator_is_invalid_and_holds_at_low_speed():
    est = GradeEstimator(GradeEstimatorParams(min_speed_mps=2.0))
    assert est.step(0.0, GpsFix(1.0, 0.0, 0.1, True)) == (
        pytest.approx(math.nan, nan_ok=True),
        False,
    )
    theta, ok = est.step(0.02, GpsFix(10.0, 0.0, 0.5, True))
    assert ok and theta == pytest.approx(math.atan(0.05))
    assert est.step(0.04, GpsFix(0.5, 0.0, 0.4, True)) == (theta, False)
    assert est.step(0.06, GpsFix(10.0, 0.0, 0.0, False)) == (theta, False)


def road_grade(s_m: float) -> float:
    """A graded test road: +-6 % hills of 400 m wavelength, rise over run."""
    return 0.06 * math.sin(2 * math.pi * s_m / 400.0)


def drive_graded_road(params: SensorParams, seconds=120.0, seed=0):
    """A constant-acceleration car (8 -> 32 m/s) on the graded road; its true body vx is
    along the road and its vertical velocity v sin(theta)."""
    suite = SensorSuite(params)
    suite.reset(np.random.default_rng(seed))
    s, errors, speeds = 0.0, [], []
    for k in range(round(seconds / STEP_S)):
        v = 8.0 + 0.2 * k * STEP_S
        theta = math.atan(road_grade(s))
        out = PlantOutput(
            0.3,
            0.3,
            0.0,
            0.0,
            2500.0,
            v,
            0.0,
            0.2,
            v,
            0.0,
            v * math.sin(theta),
            gear=3,
            engine_torque_nm=100.0,
        )
        reading = suite.step(k * STEP_S, out)
        assert reading.grade_valid
        errors.append(reading.grade_est_rad - theta)
        speeds.append(v)
        s += v * math.cos(theta) * STEP_S
    return np.array(errors), np.array(speeds)


def test_grade_estimate_follows_the_graded_road():
    errors, speeds = drive_graded_road(SensorParams())
    # Stated tolerance: with the default GPS noise (0.05 m/s vertical) the raw eq. 2.21 error
    # is about 0.05/v rad: RMS below 0.004 rad (0.4 % grade) at 8-32 m/s, never above
    # 0.025 rad, no bias beyond 0.0005 rad.
    assert np.sqrt(np.mean(errors**2)) < 0.004
    assert np.abs(errors).max() < 0.025
    assert abs(errors.mean()) < 0.0005
    # The error shrinks with speed as the noise is divided by it.
    slow, fast = errors[speeds < 14].std(), errors[speeds > 26].std()
    assert slow / fast == pytest.approx(
        np.mean(speeds[speeds > 26]) / np.mean(speeds[speeds < 14]), rel=0.25
    )
    # Without noise the estimate is exact.
    quiet = SensorParams(gps=GpsParams(horizontal_noise_std_mps=0.0, vertical_noise_std_mps=0.0))
    errors0, _ = drive_graded_road(quiet, seconds=20.0)
    assert np.abs(errors0).max() < 1e-12


def test_low_pass_trades_noise_for_lag():
    raw, _ = drive_graded_road(SensorParams())
    smooth, _ = drive_graded_road(SensorParams(grade=GradeEstimatorParams(filter_tau_s=0.1)))
    assert np.diff(smooth).std() < 0.3 * np.diff(raw).std()
    assert np.sqrt(np.mean(smooth**2)) < 0.004
