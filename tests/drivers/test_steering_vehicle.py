"""The lateral driver on the full vehicle (``ua_sumo.vehicle.Vehicle``): lane keeping on the
circuits' curves and lane changes that end centred (issue 4, item 5)."""

import math

import numpy as np
import pytest

from ua_sumo.drivers.steering import (
    SteeringParams,
    SteeringState,
    steering_params_for,
    steering_step,
)
from ua_sumo.signals import EgoPose, PlantInput
from ua_sumo.sim.pose import advance_pose
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle.params import midsize_sedan

DT = 0.02
LW = 3.6
BODY = midsize_sedan().body
P = steering_params_for(BODY.steering_ratio, BODY.wheelbase_m)


def _drive(curvature, v=30.0, seconds=40.0, target=None, lateral0=-LW / 2):
    """Closed loop: steering driver + full vehicle + road-frame pose; a P speed keeper."""
    car = Vehicle()
    out = car.reset(v, 0.0)
    pedal = out.accel_pedal
    pose = EgoPose(0.0, lateral0, 0.0, v)
    st = SteeringState(reference_m=lateral0)
    lat, kap = [], []
    for k in range(int(seconds / DT)):
        kappa = curvature(k * DT * v)
        goal = lateral0 if target is None else target(k * DT)
        psi = pose.heading_rad
        rate = out.vx_mps * math.sin(psi) + out.vy_mps * math.cos(psi)
        sw, st = steering_step(
            st, P, goal, pose.lateral_m, psi, pose.speed_mps, kappa, LW, DT, rate
        )
        pedal = min(max(pedal + 0.01 * (v - out.speed_mps), 0.0), 1.0)
        out = car.step(PlantInput(pedal, 0.0, sw, 0.0), DT)
        pose = advance_pose(pose, out.vx_mps, out.vy_mps, out.yaw_rate_radps, kappa, DT)
        lat.append(pose.lateral_m)
        kap.append(kappa)
    return np.array(lat), np.array(kap)


def _circuit_curve(radius_m, transition_m=120.0, straight_m=100.0):
    """Straight, clothoid into a constant-radius arc (as the circuits' curves are built)."""

    def kappa(s):
        x = (s - straight_m) / transition_m
        return float(np.clip(x, 0.0, 1.0)) / radius_m

    return kappa


def test_defaults_are_the_full_vehicle():
    assert SteeringParams().steering_ratio == BODY.steering_ratio
    assert SteeringParams().wheelbase_m == pytest.approx(BODY.wheelbase_m)


@pytest.mark.parametrize("v, sw", [(20.0, 0.1), (30.0, 0.1), (30.0, 0.15)])
def test_understeer_gradient_matches_the_vehicle(v, sw):
    # Hold a steering angle until steady: K_us = (delta - L kappa) / a_y.
    car = Vehicle()
    out = car.reset(v, 0.0)
    pedal = out.accel_pedal
    for _ in range(400):
        pedal = min(max(pedal + 0.01 * (v - out.speed_mps), 0.0), 1.0)
        out = car.step(PlantInput(pedal, 0.0, sw, 0.0), DT)
    kappa = out.yaw_rate_radps / out.vx_mps
    k_us = (sw / BODY.steering_ratio - BODY.wheelbase_m * kappa) / (out.yaw_rate_radps * out.vx_mps)
    assert k_us == pytest.approx(P.understeer_gradient_radpmps2, rel=0.12)


@pytest.mark.parametrize("radius_m", [350.0, 500.0, 800.0, -350.0])
def test_keeps_lane_centre_in_curves_at_30_mps(radius_m):
    lat, kap = _drive(_circuit_curve(radius_m))
    dev = np.abs(lat + LW / 2)
    assert dev.max() < 0.3  # the transition included
    steady = np.abs(kap) >= 1 / abs(radius_m) - 1e-12
    assert steady.sum() > 1500
    assert dev[steady][-250:].max() < 0.06  # the integral removes what the model misses


@pytest.mark.parametrize("radius_m", [math.inf, 350.0, -500.0])
@pytest.mark.parametrize("direction", [1, -1])
def test_lane_change_ends_centred_without_overshoot(radius_m, direction):
    start, goal = -direction * LW / 2, direction * LW / 2
    kappa = 0.0 if math.isinf(radius_m) else 1.0 / radius_m
    t0 = 10.0  # the car has settled into the curve (it starts straight on the arc)
    lat, _ = _drive(
        lambda s: kappa, seconds=26.0, lateral0=start, target=lambda t: goal if t > t0 else start
    )
    beyond = direction * (lat - goal)
    assert beyond.max() < 0.1  # overshoot (the brief allows 0.4 m)
    t = np.arange(lat.size) * DT
    arrived = t[np.flatnonzero(np.abs(lat - goal) < 0.2)[0]] - t0
    assert 4.0 < arrived < 6.0  # naturalistic lane changes take 4-6 s
    assert np.abs(lat[t > t0 + 10.0] - goal).max() < 0.1
    assert np.abs(lat[(t > t0 - 2.0) & (t < t0)] - start).max() < 0.06
