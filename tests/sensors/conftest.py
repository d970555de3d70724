"""Hand-made plant outputs for the sensor tests."""

import math

import pytest

from ua_sumo.signals import PlantOutput


def plant_output(**overrides) -> PlantOutput:
    """A car at 20 m/s on a 5 % grade, mid-range values on every channel."""
    values = dict(
        accel_pedal=0.3,
        throttle=0.35,
        brake_pedal=0.2,
        steering_wheel_rad=0.5,
        engine_rpm=2500.0,
        speed_mps=20.0,
        yaw_rate_radps=0.05,
        long_accel_mps2=0.8,
        vx_mps=20.0,
        vy_mps=0.3,
        vz_mps=20.0 * math.sin(math.atan(0.05)),
        gear=3,
        engine_torque_nm=120.0,
    )
    values.update(overrides)
    return PlantOutput(**values)


@pytest.fixture
def make_output():
    return plant_output
