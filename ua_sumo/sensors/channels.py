"""The 11 data channels of section 2.3.4 and the range each sensor can report.

"The selected data channels are accelerator pedal position, throttle position, brake pedal
position, steering angle, rpm, overall velocity, yaw rate, longitudinal acceleration,
longitudinal velocity, lateral velocity and vertical velocity." The names are those of the first
11 fields of ``ua_sumo.signals.PlantOutput``. A true value outside its range (or NaN) is a fault
upstream, not a measurement: the sensor flags it invalid and reports NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One recorded channel."""

    name: str
    """Field name in ``PlantOutput`` and in the reading."""
    unit: str
    """Unit of the value ("1" for fractions)."""
    min_value: float
    """Lowest value the sensor reports [unit]."""
    max_value: float
    """Highest value the sensor reports [unit]."""
    gps: bool = False
    """Measured by the GPS receiver (section 2.3.4) rather than sampled from the car's bus."""

    def in_range(self, value: float) -> bool:
        return math.isfinite(value) and self.min_value <= value <= self.max_value


CHANNELS: tuple[ChannelSpec, ...] = (
    ChannelSpec("accel_pedal", "1", 0.0, 1.0),
    ChannelSpec("throttle", "1", 0.0, 1.0),
    ChannelSpec("brake_pedal", "1", 0.0, 1.0),
    # A steering wheel turns about 1.5 turns each way.
    ChannelSpec("steering_wheel_rad", "rad", -3.0 * math.pi, 3.0 * math.pi),
    ChannelSpec("engine_rpm", "rpm", 0.0, 10000.0),
    ChannelSpec("speed_mps", "m/s", 0.0, 100.0),
    # ESC gyro and accelerometer full scales: +-300 deg/s and +-2 g.
    ChannelSpec("yaw_rate_radps", "rad/s", -math.radians(300.0), math.radians(300.0)),
    ChannelSpec("long_accel_mps2", "m/s^2", -19.62, 19.62),
    ChannelSpec("vx_mps", "m/s", -100.0, 100.0, gps=True),
    ChannelSpec("vy_mps", "m/s", -100.0, 100.0, gps=True),
    ChannelSpec("vz_mps", "m/s", -100.0, 100.0, gps=True),
)
"""The 11 channels in the order of section 2.3.4."""

CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in CHANNELS)
CHANNEL_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHANNEL_NAMES)}
