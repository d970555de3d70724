"""White noise of the configured level on each channel; oversampling (section 2.3.3, 2.4.1)."""

import math

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.sensors import CHANNEL_NAMES, GpsParams, SensorParams, SensorSuite, earth_velocity

NOISY = SensorParams(
    accel_pedal_noise_std=0.01,
    throttle_noise_std=0.02,
    brake_pedal_noise_std=0.015,
    steering_wheel_noise_std_rad=0.004,
    engine_rpm_noise_std=25.0,
    speed_noise_std_mps=0.05,
    yaw_rate_noise_std_radps=0.005,
    long_accel_noise_std_mps2=0.2,
    oversampled_channels=("long_accel_mps2", "engine_rpm"),
    gps=GpsParams(horizontal_noise_std_mps=0.03, vertical_noise_std_mps=0.06),
)
N_STEPS = 20000


def record(suite, outputs, seed=0):
    suite.reset(np.random.default_rng(seed))
    return [suite.step(k * STEP_S, out) for k, out in enumerate(outputs)]


def test_each_channel_has_the_configured_std_and_zero_mean(make_output):
    out = make_output()
    readings = record(SensorSuite(NOISY), [out] * N_STEPS)
    values = np.array([r.values for r in readings])
    gps_truth = earth_velocity(out.vx_mps, out.vy_mps, out.vz_mps)
    truth = [getattr(out, n) for n in CHANNEL_NAMES[:8]] + list(gps_truth)
    stds = [NOISY.noise_std(n) for n in CHANNEL_NAMES[:8]] + [0.03, 0.03, 0.06]
    for i, name in enumerate(CHANNEL_NAMES):
        err = values[:, i] - truth[i]
        # Standard errors: of the mean sigma/sqrt(N), of the std sigma/sqrt(2N); 4.5 sigma.
        assert abs(err.mean()) < 4.5 * stds[i] / math.sqrt(N_STEPS), name
        assert err.std() == pytest.approx(stds[i], rel=4.5 / math.sqrt(2 * N_STEPS)), name
    # White: no correlation between successive samples (standard error 1/sqrt(N)).
    e = values[:, 7] - truth[7]
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 4.5 / math.sqrt(N_STEPS)


def test_default_levels_leave_pedals_and_rpm_exact(make_output):
    out = make_output()
    readings = record(SensorSuite(), [out] * 200)
    for name in ("accel_pedal", "throttle", "brake_pedal", "steering_wheel_rad", "engine_rpm"):
        assert {getattr(r, name) for r in readings} == {getattr(out, name)}
    accel = np.array([r.long_accel_mps2 for r in readings])
    assert 0.1 < accel.std() < 0.3  # the default 0.2 m/s^2


def test_oversampled_samples_have_the_same_noise_and_end_at_the_50hz_value(make_output):
    out = make_output()
    readings = record(SensorSuite(NOISY), [out] * 4000)
    os = np.array([r.oversampled for r in readings])  # (steps, channels, samples)
    assert os.shape == (4000, 2, NOISY.oversample_factor)
    np.testing.assert_array_equal(os[:, 0, -1], [r.long_accel_mps2 for r in readings])
    np.testing.assert_array_equal(os[:, 1, -1], [r.engine_rpm for r in readings])
    err = os[:, 0, :] - out.long_accel_mps2
    n = err.size
    assert abs(err.mean()) < 4.5 * 0.2 / math.sqrt(n)
    assert err.std() == pytest.approx(0.2, rel=4.5 / math.sqrt(2 * n))
    # Sub-samples of one step are independent of each other.
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 4.5 / math.sqrt(4000)
    # Averaging the N sub-samples shrinks the noise by sqrt(N): what the smoothing unit uses.
    assert err.mean(axis=1).std() == pytest.approx(0.2 / math.sqrt(10), rel=0.1)


def test_oversampling_interpolates_the_truth_between_steps(make_output):
    quiet = SensorParams(
        speed_noise_std_mps=0.0,
        yaw_rate_noise_std_radps=0.0,
        long_accel_noise_std_mps2=0.0,
        oversample_factor=4,
    )
    outputs = [make_output(long_accel_mps2=a) for a in (1.0, 2.0, 2.0, 0.0)]
    readings = record(SensorSuite(quiet), outputs)
    i = quiet.oversampled_channels.index("long_accel_mps2")
    assert readings[0].oversampled[i].tolist() == [1.0] * 4  # nothing before the first step
    assert readings[1].oversampled[i].tolist() == [1.25, 1.5, 1.75, 2.0]
    assert readings[2].oversampled[i].tolist() == [2.0] * 4
    assert readings[3].oversampled[i].tolist() == [1.5, 1.0, 0.5, 0.0]


def test_same_seed_same_readings(make_output):
    outputs = [make_output(long_accel_mps2=0.01 * k) for k in range(100)]
    a = record(SensorSuite(NOISY), outputs, seed=5)
    b = record(SensorSuite(NOISY), outputs, seed=5)
    c = record(SensorSuite(NOISY), outputs, seed=6)
    va, vb, vc = (np.array([r.values for r in x]) for x in (a, b, c))
    np.testing.assert_array_equal(va, vb)
    assert not np.array_equal(va, vc)
