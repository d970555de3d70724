"""The "human" driver in closed loop with the point-mass plant (lane changes disabled)."""

import math

import numpy as np
import pytest

from ua_sumo.drivers.human import HumanDriver, HumanParams, UaReactionParams
from ua_sumo.drivers.lead_traces import epa_cycle
from ua_sumo.drivers.population import draw_humans
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, WorldSnapshot
from ua_sumo.vehicle.point_mass import PointMassPlant

DT = 0.02
LIMIT = 27.0
LENGTH = 4.5


def snapshot(t, x, v, a, lead=None):
    leader = None
    if lead is not None:
        lead_x, lead_v = lead
        leader = Neighbour("lead", lead_x - LENGTH - x, lead_v, 0.0, 0, LENGTH)
    return WorldSnapshot(
        time_s=t,
        ego_id="ego",
        pose=EgoPose(x, -1.75, 0.0, v),
        accel_mps2=a,
        lane_index=0,
        grade=0.0,
        curvature_1pm=0.0,
        speed_limit_mps=LIMIT,
        lane_width_m=3.5,
        leader=leader,
        follower=None,
        adjacent_lane_index=1,
        adjacent_leader=None,
        adjacent_follower=None,
        sumo_speed_mps=v,
        sumo_lane_index=0,
    )


def run(params, seed, duration_s, lead=None, v0=20.0, ua=None, brake_effectiveness=1.0):
    """Closed loop; ``lead(t) -> (x, v)``; ``ua(t) -> engine torque offset`` [N m]."""
    driver = HumanDriver(params, np.random.default_rng(seed))
    plant = PointMassPlant()
    out = plant.reset(v0, 0.0)
    x = 0.0
    driver.reset(snapshot(0.0, x, v0, 0.0, lead(0.0) if lead else None), out)
    rows = []
    for k in range(1, int(duration_s / DT)):
        t = k * DT
        cmd = driver.step(
            snapshot(t, x, out.speed_mps, out.long_accel_mps2, lead(t) if lead else None), out
        )
        torque = ua(t) if ua else 0.0
        inp = PlantInput(
            cmd.accel_pedal,
            cmd.brake_pedal,
            cmd.steering_wheel_rad,
            0.0,
            engine_torque_offset_nm=torque,
            brake_effectiveness=brake_effectiveness,
        )
        v = out.speed_mps
        out = plant.step(inp, DT)
        x += 0.5 * (v + out.speed_mps) * DT
        gap = lead(t)[0] - LENGTH - x if lead else math.inf
        rows.append(
            (
                t,
                x,
                out.speed_mps,
                cmd.accel_pedal,
                cmd.brake_pedal,
                gap,
                driver.state.reaction.value,
            )
        )
    return rows


def cols(rows):
    t, x, v, acc, brk, gap, _ = (np.array(c) for c in zip(*rows, strict=True))
    return t, x, v, acc, brk, gap, [r[6] for r in rows]


def hwfet_lead(offset_m=30.0):
    c = epa_cycle("hwfet")
    return lambda t: (
        offset_m + float(c.position_at(t + 60.0)) - float(c.position_at(60.0)),
        float(c.speed_at(t + 60.0)),
    )


def test_free_driving_reaches_desired_speed_with_one_pedal():
    p = HumanParams(desired_speed_factor=1.1)
    t, x, v, acc, brk, gap, reaction = cols(run(p, 1, 90.0, v0=15.0))
    assert v[-500:].mean() == pytest.approx(1.1 * LIMIT, abs=0.5)
    assert not np.any((acc > 0) & (brk > 0))
    assert set(reaction) == {"normal"}


def test_reacts_to_ua_notice_shock_then_brake():
    ua = UaReactionParams(reaction_delay_s=0.8, shock_s=1.0, brake_hard=True)
    p = HumanParams(ua=ua)
    onset = 30.0
    rows = run(p, 3, 45.0, v0=25.0, ua=lambda t: 250.0 if t >= onset else 0.0)
    t, x, v, acc, brk, gap, reaction = cols(rows)
    noticed = t[reaction.index("noticed")]
    shock = t[reaction.index("shock")]
    braking = t[reaction.index("braking")]
    assert 0.0 < noticed - onset < 1.0
    assert shock - noticed == pytest.approx(0.8, abs=2 * DT)
    assert braking - shock == pytest.approx(1.0, abs=2 * DT)
    in_shock = (t >= shock + p.pedals.pedal_lag_s * 5) & (t < braking)
    assert np.all(acc[in_shock] < 0.01) and np.all(brk[in_shock] == 0.0)
    # The foot reaches the brake after the pedal switch and presses it hard.
    assert brk[t > braking + p.pedals.pedal_switch_s + 0.5].max() >= 0.85
    assert not np.any((acc > 0) & (brk > 0))


def test_same_seed_same_drive_other_seed_other_drive():
    a, b = draw_humans(21, 1)[0], draw_humans(22, 1)[0]
    ra = run(a, 7, 60.0, hwfet_lead(), v0=10.0)
    assert run(a, 7, 60.0, hwfet_lead(), v0=10.0) == ra
    rb = run(b, 7, 60.0, hwfet_lead(), v0=10.0)
    _, xa, _, acc_a, *_ = cols(ra)
    _, xb, _, acc_b, *_ = cols(rb)
    assert np.abs(xa - xb).max() > 0.3
    assert np.abs(acc_a - acc_b).max() > 0.05


def test_step_before_reset_and_nan_input_fail_clearly():
    driver = HumanDriver(HumanParams(), np.random.default_rng(0))
    out = PointMassPlant().reset(10.0, 0.0)
    with pytest.raises(RuntimeError, match="reset"):
        driver.step(snapshot(0.02, 0.0, 10.0, 0.0), out)
    driver.reset(snapshot(0.0, 0.0, 10.0, 0.0), out)
    with pytest.raises(ValueError, match="not finite"):
        driver.step(snapshot(0.02, math.nan, 10.0, 0.0), out)
