"""Gas-pedal ramp inputs over a driver (third real-time test of section 2.5.2)."""

import numpy as np
import pytest

from ua_sumo.drivers.gas_ramps import GasRampDriver, GasRampParams
from ua_sumo.signals import DriverCommand, EgoPose, Neighbour, PlantOutput, WorldSnapshot


class Constant:
    def reset(self, snapshot, plant):
        pass

    def step(self, snapshot, plant):
        return DriverCommand(0.2, 0.0, 0.01)


def snap(t, leader_gap=None):
    lead = None if leader_gap is None else Neighbour("a", leader_gap, 20.0, 0.0, 0, 4.7)
    return WorldSnapshot(
        t,
        "ego",
        EgoPose(0.0, -1.8, 0.0, 25.0),
        0.0,
        0,
        0.0,
        0.0,
        30.0,
        3.6,
        lead,
        None,
        1,
        None,
        None,
        25.0,
        0,
    )


PLANT = PlantOutput(0.2, 0.2, 0.0, 0.0, 2000.0, 25.0, 0.0, 0.0, 25.0, 0.0, 0.0, 5, 100.0)


def run(driver, seconds, leader_gap=None):
    driver.reset(snap(0.0), PLANT)
    return [driver.step(snap(k * 0.02, leader_gap), PLANT) for k in range(round(seconds / 0.02))]


def test_ramps_rise_at_the_rate_for_the_duration_then_hand_back():
    p = GasRampParams(mean_interval_s=5.0, duration_s=4.0, rate_per_s=0.06)
    cmds = run(GasRampDriver(Constant(), p, np.random.default_rng(3)), 120.0)
    pedal = np.array([c.accel_pedal for c in cmds])
    ramping = pedal > 0.2 + 1e-12
    starts = np.flatnonzero(np.diff(ramping.astype(int)) == 1) + 1
    ends = np.flatnonzero(np.diff(ramping.astype(int)) == -1) + 1
    assert len(starts) >= 8  # about 120 / (5 + 4) ramps
    for a, b in zip(starts, ends, strict=False):
        assert (b - a) * 0.02 == pytest.approx(4.0, abs=0.05)
        slope = np.diff(pedal[a:b]) / 0.02
        np.testing.assert_allclose(slope, 0.06, rtol=1e-9)
        assert pedal[b - 1] == pytest.approx(0.2 + 0.06 * (b - 1 - (a - 1)) * 0.02, abs=1e-9)
    assert all(c.brake_pedal == 0.0 and c.steering_wheel_rad == 0.01 for c in cmds)
    assert starts[0] * 0.02 >= p.start_s


def test_no_ramp_close_behind_a_leader_and_seeded():
    p = GasRampParams(mean_interval_s=2.0)
    cmds = run(GasRampDriver(Constant(), p, np.random.default_rng(1)), 30.0, leader_gap=20.0)
    assert all(c.accel_pedal == 0.2 for c in cmds)  # 20 m < 1.5 s x 25 m/s
    a = run(GasRampDriver(Constant(), p, np.random.default_rng(5)), 30.0)
    b = run(GasRampDriver(Constant(), p, np.random.default_rng(5)), 30.0)
    c = run(GasRampDriver(Constant(), p, np.random.default_rng(6)), 30.0)
    assert a == b and a != c
