"""Invalid values are flagged, not passed on; bad configurations are refused."""

import math

import numpy as np
import pytest

from ua_sumo.sensors import SensorParams, SensorSuite
from ua_sumo.signals import DriverCommand


@pytest.fixture
def suite():
    s = SensorSuite()
    s.reset(np.random.default_rng(0))
    return s


@pytest.mark.parametrize(
    "field, value",
    [
        ("speed_mps", float("nan")),
        ("speed_mps", -1.0),
        ("accel_pedal", 1.2),
        ("engine_rpm", 20000.0),
        ("long_accel_mps2", float("inf")),
        ("yaw_rate_radps", 9.0),
    ],
)
def test_bad_true_values_are_flagged_and_reported_as_nan(suite, make_output, field, value):
    reading = suite.step(0.0, make_output(**{field: value}))
    assert reading.invalid_channels == (field,)
    assert math.isnan(getattr(reading, field))
    assert not reading.is_valid(field) and reading.is_valid("throttle")
    if field in SensorParams().oversampled_channels:
        i = SensorParams().oversampled_channels.index(field)
        assert np.isnan(reading.oversampled[i]).all()
    # The next good step is valid again, its oversampled values finite.
    good = suite.step(0.02, make_output())
    assert good.valid.all() and np.isfinite(good.oversampled).all()


def test_bad_gps_truth_is_flagged_and_the_grade_held(suite, make_output):
    first = suite.step(0.0, make_output())
    bad = suite.step(0.02, make_output(vz_mps=float("nan")))
    # The horizontal speed along the heading needs vz too (sqrt(vx^2 - vz^2)).
    assert bad.invalid_channels == ("vx_mps", "vz_mps")
    assert not bad.grade_valid and bad.grade_est_rad == first.grade_est_rad
    assert bad.as_row()["meas_vz_mps_valid"] is False


def test_pedal_channels_measure_the_drivers_pedals(suite, make_output):
    # The ECU received GP_real = 0.8 (eq. 2.16), the driver's foot is at 0.3.
    reading = suite.step(0.0, make_output(accel_pedal=0.8), DriverCommand(0.3, 0.0))
    assert reading.accel_pedal == 0.3 and reading.brake_pedal == 0.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"long_accel_noise_std_mps2": -0.1}, "long_accel_noise_std_mps2"),
        ({"speed_noise_std_mps": float("nan")}, "speed_noise_std_mps"),
        ({"oversample_factor": 0}, "oversample_factor"),
        ({"oversampled_channels": ("lat_accel",)}, "unknown channel"),
        ({"oversampled_channels": ("vz_mps",)}, "GPS"),
    ],
)
def test_bad_params_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SensorParams(**kwargs)


def test_reset_is_needed_and_time_must_be_finite(make_output):
    with pytest.raises(RuntimeError, match="reset"):
        SensorSuite().step(0.0, make_output())
    s = SensorSuite()
    s.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="time_s"):
        s.step(float("nan"), make_output())


def test_trace_values_are_each_channel_and_its_flag_then_the_grade(suite, make_output):
    # All valid (the shared flags) and with an invalid channel: every column of as_row is the
    # reading's own value, the flags are bools, and a reading's list is its own to change.
    from ua_sumo.sensors import CHANNEL_NAMES

    for k, out in enumerate((make_output(), make_output(throttle=float("nan")))):
        r = suite.step(0.02 * k, out)
        values = r.trace_values()
        want = []
        for i, name in enumerate(CHANNEL_NAMES):
            want += [getattr(r, name), bool(r.valid[i])]
        want += [r.grade_est_rad, r.grade_valid, r.gps_fresh]
        assert len(values) == len(want)
        for got, exp in zip(values, want, strict=True):
            assert got == exp or (math.isnan(got) and math.isnan(exp))
            assert type(got) is type(exp)
        values[1] = "changed"
        assert r.trace_values()[1] is bool(r.valid[0])
    assert r.as_row()["meas_throttle_valid"] is False and r.as_row()["meas_speed_mps_valid"]
