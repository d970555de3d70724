"""Sensors of section 2.3.3-2.3.4 and 2.4.1-2.4.2: 11 channels at 50 Hz with noise and validity
flags, oversampled noisy channels, GPS velocities and the GPS grade estimate (eq. 2.21)."""

from ua_sumo.sensors.channels import CHANNEL_NAMES, CHANNELS, ChannelSpec
from ua_sumo.sensors.gps import (
    GpsFix,
    GpsParams,
    GpsReceiver,
    GradeEstimator,
    GradeEstimatorParams,
    earth_velocity,
    grade_angle_from_gps,
)
from ua_sumo.sensors.suite import SensorParams, SensorReading, SensorSuite

__all__ = [
    "CHANNELS",
    "CHANNEL_NAMES",
    "ChannelSpec",
    "GpsFix",
    "GpsParams",
    "GpsReceiver",
    "GradeEstimator",
    "GradeEstimatorParams",
    "SensorParams",
    "SensorReading",
    "SensorSuite",
    "earth_velocity",
    "grade_angle_from_gps",
]
