"""Features of 2.20-2.24 and the lags tau_e, tau_b measured on the plants."""

import math

import numpy as np
import pytest

from ua_sumo.constants import GRAVITY_MPS2
from ua_sumo.detect.features import (
    FeatureParams,
    OnlineFeatures,
    PointSeries,
    feature_matrix,
    lag_filter,
    modified_acceleration,
)
from ua_sumo.detect.lags import estimate_lags
from ua_sumo.detect.sequential import classifier_width, expected_inputs
from ua_sumo.sensors.suite import SensorParams, SensorSuite
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle import make_plant

QUIET = SensorParams(
    speed_noise_std_mps=0.0, yaw_rate_noise_std_radps=0.0, long_accel_noise_std_mps2=0.0
)


def _drive(grade: float, steps: int = 100) -> np.ndarray:
    """Speed, accelerometer and MA (2.20 with the GPS grade of 2.21) at 0.25 gas from 20 m/s."""
    plant = make_plant("vehicle")
    out = plant.reset(20.0, grade)
    suite = SensorSuite(QUIET)
    suite.reset(np.random.default_rng(0))
    rows = []
    for k in range(steps):
        out = plant.step(PlantInput(0.25, 0.0, 0.0, grade), 0.02)
        r = suite.step((k + 1) * 0.02, out)
        rows.append(
            (
                r.speed_mps,
                r.long_accel_mps2,
                modified_acceleration(r.long_accel_mps2, r.grade_est_rad),
            )
        )
    return np.array(rows)


def test_modified_acceleration_removes_the_grade_on_the_full_vehicle():
    flat, climb = _drive(0.0), _drive(0.06)
    # The climb takes g sin(theta) = 0.59 m/s^2 off the accelerometer ...
    d_raw = np.mean(flat[50:, 1] - climb[50:, 1])
    assert d_raw == pytest.approx(GRAVITY_MPS2 * math.sin(math.atan(0.06)), abs=0.05)
    # ... and MA puts it back: within 0.05 m/s^2 of the flat road's (the speeds differ by
    # 0.2 m/s, the rolling resistance by the cosine).
    assert abs(np.mean(climb[50:, 2] - flat[50:, 2])) < 0.05
    assert modified_acceleration(-1.0, math.asin(1.0 / GRAVITY_MPS2)) == pytest.approx(0.0)


def _series(n: int, rng: np.random.Generator) -> PointSeries:
    t = np.arange(n) * 0.1
    return PointSeries(
        time_s=t,
        gp=np.clip(0.3 + 0.2 * np.sin(t), 0, 1),
        bp=np.clip(0.2 * np.cos(0.7 * t), 0, 1),
        engine_rpm=1500 + 500 * rng.random(n),
        speed_mps=10 + rng.random(n),
        long_accel_mps2=rng.standard_normal(n),
        grade_rad=0.02 * rng.standard_normal(n),
        ua=np.zeros(n, dtype=bool),
        magnitude=np.zeros(n),
    )


def test_feature_vector_layout_and_delays():
    p = FeatureParams(point_interval_s=0.1, engine_lag_s=0.16, brake_lag_s=0.1)
    assert p.names[:3] == ("gp_d_lag0", "gp_d_lag1", "gp_d_lag2")
    assert len(p.names) == 3 + 3 + 3 + 4 + 2  # 2.24 plus GR(t), GR(t - tau)
    n = 50
    s = _series(n, np.random.default_rng(0))
    # A gas pedal linear in time: the interpolated GP_d(t - tau_e - j tau) is exact.
    s = PointSeries(**{**{f: getattr(s, f) for f in s.__slots__}, "gp": 0.01 * np.arange(n)})
    f = feature_matrix(s, p)
    i = 30
    for j in range(3):
        assert f[i, j] == pytest.approx(0.01 * (i - (0.16 + 0.1 * j) / 0.1), abs=1e-12)
    # BP_d delayed by exactly one point: the value one point back.
    assert f[i, 3] == s.bp[i - 1] and f[i, 5] == s.bp[i - 3]
    assert f[i, 6] == s.speed_mps[i] ** 2 and f[i, 8] == s.speed_mps[i - 2] ** 2
    assert f[i, 12] == pytest.approx(s.ma[i - 3])
    assert f[i, 13] == s.engine_rpm[i] / s.speed_mps[i]
    # The first points lack history.
    assert np.isnan(f[: p.history_points()]).any(axis=1).all()
    assert np.isfinite(f[p.history_points() + 1 :]).all()


def test_online_features_are_identical_to_the_matrix():
    p = FeatureParams(point_interval_s=0.1)
    s = _series(80, np.random.default_rng(2))
    off = feature_matrix(s, p)
    on = OnlineFeatures(p)
    rows = np.array(
        [
            on.push(
                s.gp[i],
                s.bp[i],
                s.engine_rpm[i],
                s.speed_mps[i],
                s.long_accel_mps2[i],
                s.grade_rad[i],
            )  # fmt: skip
            for i in range(len(s))
        ]
    )
    np.testing.assert_array_equal(np.isnan(off), np.isnan(rows))
    assert np.array_equal(off[np.isfinite(off)], rows[np.isfinite(rows)])


def test_lag_estimate_recovers_the_point_mass_constants():
    est = estimate_lags(lambda: make_plant("point_mass"), gas_steps=((0.15, 0.3),),
                        brake_steps=(0.2,))  # fmt: skip
    # First-order lags of 0.3 s and 0.1 s; the speed's drift during the step shaves a little.
    assert est.engine_lag_s == pytest.approx(0.3, rel=0.06)
    assert est.brake_lag_s == pytest.approx(0.1, rel=0.03)


def test_feature_defaults_are_the_lags_of_the_full_vehicle():
    est = estimate_lags(lambda: make_plant("vehicle"))
    p = FeatureParams()
    assert est.engine_lag_s == pytest.approx(p.engine_lag_s, abs=0.02)
    assert est.brake_lag_s == pytest.approx(p.brake_lag_s, abs=0.01)
    # The engine responds more slowly than the brakes, as the text's ordering implies.
    assert est.engine_lag_s > est.brake_lag_s


def test_expected_only_inputs_layout_and_values():
    # Ours beyond 2.24: the pedals through their first-order lags, RPM, GR at every point back.
    p = FeatureParams(point_interval_s=0.1, engine_lag_s=0.2, brake_lag_s=0.1,
                      tap_spacing_points=3, lagged_pedal_taps=2, rpm_taps=1,
                      dense_gear_ratio_taps=4)  # fmt: skip
    assert p.names[15:] == ("gpf_lag0", "gpf_lag1", "bpf_lag0", "bpf_lag1", "rpm_lag0",
                            "grp_lag1", "grp_lag2", "grp_lag3", "grp_lag4")  # fmt: skip
    n = 60
    s = _series(n, np.random.default_rng(3))
    step = np.where(np.arange(n) >= 20, 1.0, 0.0)
    s = PointSeries(**{**{f: getattr(s, f) for f in s.__slots__}, "gp": step})
    f = feature_matrix(s, p)
    col = p.names.index
    # A gas step through a first-order lag of 0.2 s: 1 - exp(-t / 0.2) at the points after it,
    # 63 % one time constant (two points) after the step.
    for k in (1, 2, 5):
        assert f[19 + k, col("gpf_lag0")] == pytest.approx(1 - math.exp(-k * 0.1 / 0.2), rel=1e-12)
    assert f[21, col("gpf_lag0")] == pytest.approx(0.632, abs=0.001)
    assert f[24, col("gpf_lag1")] == f[21, col("gpf_lag0")]  # three points (0.3 s) back
    assert f[40, col("bpf_lag0")] == pytest.approx(lag_filter(s.bp, 1 - math.exp(-1.0))[40])
    assert f[40, col("rpm_lag0")] == s.engine_rpm[40]
    gr = s.engine_rpm / s.speed_mps
    assert [f[40, col(f"grp_lag{j}")] for j in range(1, 5)] == [gr[40 - j] for j in range(1, 5)]
    # The classifiers read the 2.24 columns only; the expected network reads the others too.
    assert classifier_width(p.names) == 15
    assert set(expected_inputs(p.names)) == set(range(len(p.names))) - {9, 10, 11, 12}
    # Online, the same values bit for bit.
    on = OnlineFeatures(p)
    rows = np.array([on.push(s.gp[i], s.bp[i], s.engine_rpm[i], s.speed_mps[i],
                             s.long_accel_mps2[i], s.grade_rad[i]) for i in range(n)])  # fmt: skip
    np.testing.assert_array_equal(np.isnan(f), np.isnan(rows))
    assert np.array_equal(f[np.isfinite(f)], rows[np.isfinite(rows)])


def test_expected_only_inputs_must_follow_the_classifiers_columns():
    with pytest.raises(ValueError, match="come last"):
        classifier_width(("gp_d_lag0", "rpm_lag0", "ma_lag0"))
    with pytest.raises(ValueError, match="dense_gear_ratio_taps"):
        FeatureParams(gear_ratio_taps=0, dense_gear_ratio_taps=2)
