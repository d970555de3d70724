"""The human brakes like a person on the full vehicle (issue 4, item 5): a cut-in or a slow
car ahead gets early, moderate braking, and the driver's model of its brakes matches the car."""

import numpy as np
import pytest

from ua_sumo.drivers.human import HumanDriver, HumanParams, UaReactionParams
from ua_sumo.drivers.pedals import PedalParams
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, WorldSnapshot
from ua_sumo.vehicle import Vehicle

DT = 0.02
LIMIT = 30.0
LENGTH = 4.5


def _snapshot(t, x, v, a, lead_x, lead_v):
    gap = lead_x - LENGTH - x
    return WorldSnapshot(
        time_s=t,
        ego_id="ego",
        pose=EgoPose(x, -1.8, 0.0, v),
        accel_mps2=a,
        lane_index=0,
        grade=0.0,
        curvature_1pm=0.0,
        speed_limit_mps=LIMIT,
        lane_width_m=3.6,
        leader=Neighbour("lead", gap, lead_v, 0.0, 0, LENGTH),
        follower=None,
        adjacent_lane_index=1,
        adjacent_leader=None,
        adjacent_follower=None,
        sumo_speed_mps=v,
        sumo_lane_index=0,
    )


@pytest.mark.parametrize("pedal", [0.05, 0.1, 0.2])
def test_brake_model_matches_the_full_vehicle(pedal):
    # Deceleration less coasting, per pedal: the driver's brake_decel_per_pedal_mps2.
    v = 30.0
    car = Vehicle()
    car.reset(v, 0.0)
    for _ in range(50):
        out = car.step(PlantInput(0.0, pedal, 0.0, 0.0), DT)
    coast = -UaReactionParams().coast_accel_mps2(out.speed_mps, 0.0)
    gain = (-out.long_accel_mps2 - coast) / pedal
    assert gain == pytest.approx(PedalParams().brake_decel_per_pedal_mps2, rel=0.12)


def test_cut_in_gets_early_moderate_braking():
    # A car cuts in 40 m ahead at 15 m/s while the ego drives 28 m/s (seen in SUMO traffic):
    # matching its speed half a second behind it needs about 2.8 m/s^2, not the ABS limit.
    v0, lead_v, lead_x0 = 28.0, 15.0, 40.0 + LENGTH
    driver = HumanDriver(HumanParams(desired_speed_factor=28.0 / LIMIT), np.random.default_rng(0))
    car = Vehicle()
    out = car.reset(v0, 0.0)
    x = 0.0
    driver.reset(_snapshot(0.0, x, v0, 0.0, lead_x0, lead_v), out)
    accel, gaps, braking_from = [], [], None
    for k in range(1, int(15.0 / DT)):
        t = k * DT
        lead_x = lead_x0 + lead_v * t
        cmd = driver.step(_snapshot(t, x, out.speed_mps, out.long_accel_mps2, lead_x, lead_v), out)
        if braking_from is None and cmd.brake_pedal > 0.0:
            braking_from = t
        out = car.step(PlantInput(cmd.accel_pedal, cmd.brake_pedal, 0.0, 0.0), DT)
        x += out.vx_mps * DT
        accel.append(out.long_accel_mps2)
        gaps.append(lead_x - LENGTH - x)
    accel = np.array(accel)
    assert braking_from is not None and braking_from < 1.0  # the foot moves at once
    assert accel.min() > -5.0  # firm, not the ABS limit (about -9.8)
    assert min(gaps) > 8.0
    assert out.speed_mps == pytest.approx(lead_v, abs=1.5)
