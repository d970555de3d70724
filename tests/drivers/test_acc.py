"""ACC-like longitudinal model (section 3.3.1): three-second following and mode hysteresis."""

import math

import numpy as np
import pytest

from ua_sumo.drivers.acc import (
    AccParams,
    AccState,
    Mode,
    acc_step,
    force_to_pedals,
    next_mode,
    time_headway_s,
    upper_desired_speed_mps,
)
from ua_sumo.signals import PlantInput
from ua_sumo.vehicle.point_mass import PointMassPlant

P = AccParams()
DT = 0.02
LEADER_LENGTH_M = 4.5


def drive(lead_speed, duration_s, x0_gap_m, v0, free_speed=30.0, p=P, headway_s=None):
    """ACC in a point-mass car behind a leader whose speed is ``lead_speed(t)``."""
    plant = PointMassPlant()
    out = plant.reset(v0, 0.0)
    state = AccState()
    x, lead_x = 0.0, x0_gap_m + LEADER_LENGTH_M
    log = []
    for k in range(int(duration_s / DT)):
        t = k * DT
        lv = lead_speed(t)
        gap = lead_x - LEADER_LENGTH_M - x
        state, cmd = acc_step(state, p, DT, out.speed_mps, free_speed, gap, lv, headway_s)
        v = out.speed_mps
        out = plant.step(PlantInput(cmd.accel_pedal, cmd.brake_pedal, 0.0, 0.0), DT)
        x += 0.5 * (v + out.speed_mps) * DT
        lead_x += lv * DT
        log.append((t, x, out.speed_mps, lead_x, lv, cmd.mode is Mode.FOLLOWING))
    return np.array(log)


def test_time_headway_is_eq_3_9():
    assert time_headway_s(60.0, 20.0) == pytest.approx(3.0)
    assert time_headway_s(10.0, 0.0) == math.inf
    with pytest.raises(ValueError, match="finite"):
        time_headway_s(math.nan, 10.0)


def test_free_driving_reaches_the_desired_speed():
    log = drive(lambda t: 40.0, 60.0, 1000.0, 20.0, free_speed=27.0)
    assert not log[:, 5].any()
    assert log[-1, 2] == pytest.approx(27.0, abs=0.1)


def test_steady_following_keeps_at_least_three_seconds():
    # Catch up on a 20 m/s leader from 25 m/s and 80 m; after the transient the car follows.
    log = drive(lambda t: 20.0, 120.0, 80.0, 25.0)
    steady = log[log[:, 0] > 90.0]
    assert steady[:, 5].all()
    assert steady[:, 2] == pytest.approx(20.0, abs=0.05)
    # Eq. 3.9 with front-bumper positions, and the bumper gap regulated to t0.
    th_positions = (steady[:, 3] - steady[:, 1]) / steady[:, 2]
    th_bumper = (steady[:, 3] - LEADER_LENGTH_M - steady[:, 1]) / steady[:, 2]
    assert th_positions.min() >= 3.0
    assert th_bumper == pytest.approx(3.0, abs=0.03)


def test_following_keeps_a_given_headway_with_the_modes_of_t0():
    # The driver's own headway (the rational copy's estimate): 1.5 s instead of t0 = 3 s; the
    # modes still switch at t0 and t0 + t_eps (Fig. 3.4).
    log = drive(lambda t: 20.0, 120.0, 80.0, 25.0, headway_s=1.5)
    steady = log[log[:, 0] > 90.0]
    assert steady[:, 5].all()
    th_bumper = (steady[:, 3] - LEADER_LENGTH_M - steady[:, 1]) / steady[:, 2]
    assert th_bumper == pytest.approx(1.5, abs=0.03)
    # None is t0, bit for bit.
    s = AccState(Mode.FOLLOWING, 1.0, 0.5)
    assert acc_step(s, P, DT, 20.0, 30.0, 40.0, 19.0) == acc_step(
        s, P, DT, 20.0, 30.0, 40.0, 19.0, P.t0_s
    )
    assert (
        acc_step(s, P, DT, 20.0, 30.0, 40.0, 19.0)[1].desired_speed_mps
        < acc_step(s, P, DT, 20.0, 30.0, 40.0, 19.0, 1.5)[1].desired_speed_mps
    )


def test_mode_hysteresis_prevents_chattering():
    # Headway wandering around t0 by +-0.3 s: with t_eps = 0.5 one switch, without, many.
    rng = np.random.default_rng(0)
    headways = 3.0 + 0.3 * np.sin(np.linspace(0, 20 * np.pi, 2000)) + rng.normal(0, 0.05, 2000)
    headways[0] = 5.0

    def switches(p):
        mode, count = Mode.FREE, 0
        for th in headways:
            new = next_mode(mode, th, p)
            count += new is not mode
            mode = new
        return count

    assert switches(P) == 1
    assert switches(AccParams(t_eps_s=0.0)) > 20


def test_closed_loop_following_with_oscillating_leader_does_not_chatter():
    # Leader speed oscillates: the car stays in following mode after it is caught.
    log = drive(lambda t: 22.0 + 2.0 * math.sin(2 * math.pi * t / 20.0), 200.0, 70.0, 22.0)
    mode_changes = np.count_nonzero(np.diff(log[:, 5].astype(int)))
    assert mode_changes <= 1
    gaps = log[:, 3] - LEADER_LENGTH_M - log[:, 1]
    assert gaps.min() > 40.0


def test_pedal_map_uses_one_pedal():
    assert force_to_pedals(3000.0, P) == (0.5, 0.0)
    accel, brake = force_to_pedals(-P.max_brake_force_n / 2, P)
    assert accel == 0.0 and brake == pytest.approx(0.5)
    assert force_to_pedals(-1e9, P) == (0.0, 1.0)


def _acc_step_by_parts(state, p, dt, speed, free, gap, lead_v, th):
    """acc_step composed of its documented parts (the reference of the written-out step)."""
    if gap is not None and gap > p.lookahead_m:
        gap = lead_v = None
    headway = math.inf if gap is None else time_headway_s(gap, speed)
    mode = next_mode(state.mode, headway, p)
    desired = upper_desired_speed_mps(mode, free, speed, gap, lead_v, p, th)
    error = desired - speed
    raw = p.kp_per_s * error + p.ki_per_s2 * state.integral_m
    raw += p.kd * (error - state.prev_error_mps) / dt
    accel = min(max(raw, -p.max_decel_mps2), p.max_accel_mps2)
    saturated = accel != raw and (raw > 0) == (error > 0)
    integral = state.integral_m if saturated else state.integral_m + error * dt
    force = p.mass_kg * accel
    return AccState(mode, integral, error), (
        mode,
        desired,
        accel,
        force,
        *force_to_pedals(force, p),
    )


def test_acc_step_equals_its_parts_on_random_states():
    rng = np.random.default_rng(3)
    p = AccParams(kd=0.05)
    modes = seen = 0
    for _ in range(3000):
        state = AccState(Mode.FREE if rng.random() < 0.5 else Mode.FOLLOWING,
                         rng.normal(0, 20), rng.normal(0, 3))  # fmt: skip
        speed = float(rng.choice([rng.uniform(0, 40), 0.0]))
        gap = None if rng.random() < 0.2 else float(rng.uniform(0, 260))
        lead_v = None if gap is None else float(rng.uniform(0, 40))
        th = None if rng.random() < 0.3 else float(rng.uniform(0.5, 3))
        args = (state, p, 0.02, speed, float(rng.uniform(5, 40)), gap, lead_v, th)
        new, out = acc_step(*args)
        ref_state, ref_out = _acc_step_by_parts(*args)
        assert new == ref_state
        assert (out.mode, out.desired_speed_mps, out.accel_mps2, out.force_n, out.accel_pedal,
                out.brake_pedal) == ref_out  # fmt: skip
        modes += new.mode is not state.mode
        seen += out.brake_pedal > 0
    assert modes > 100 and seen > 100  # switches and braking were met
