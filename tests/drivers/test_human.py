"""The "human" driver in closed loop with the point-mass plant (lane changes disabled)."""

import math

import numpy as np
import pytest

from ua_sumo.drivers.car_model import car_model
from ua_sumo.drivers.human import (
    HumanDriver,
    HumanParams,
    Style,
    UaReactionParams,
    build_human_driver,
    pedal_changes_per_minute,
)
from ua_sumo.drivers.lead_traces import epa_cycle
from ua_sumo.drivers.population import draw_humans
from ua_sumo.signals import EgoPose, Neighbour, PlantInput, WorldSnapshot
from ua_sumo.vehicle import Vehicle
from ua_sumo.vehicle.pedal import pedal_for_force
from ua_sumo.vehicle.point_mass import PointMassPlant

DT = 0.02
LIMIT = 27.0
LENGTH = 4.5


def snapshot(t, x, v, a, lead=None, grade=0.0):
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
        grade=grade,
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


def run(
    params, seed, duration_s, lead=None, v0=20.0, ua=None, brake_effectiveness=1.0, pedal_ua=None
):
    """Closed loop; ``lead(t) -> (x, v)``; ``ua(t) -> engine torque offset`` [N m];
    ``pedal_ua(t) -> accelerator error GP_err`` (eq. 2.16) [0, 1]."""
    plant = PointMassPlant()
    driver = HumanDriver(params, np.random.default_rng(seed), car=car_model(plant))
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
        gp_err = pedal_ua(t) if pedal_ua else 0.0
        inp = PlantInput(
            min(cmd.accel_pedal + gp_err, 1.0),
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


def test_following_a_real_cycle_has_no_collision_and_no_false_ua_notice():
    for params in draw_humans(11, 4):
        t, x, v, acc, brk, gap, reaction = cols(run(params, 2, 400.0, hwfet_lead(), v0=10.0))
        assert gap.min() > 2.0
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
    # The foot reaches the brake after the pedal switch and presses it hard, as far as the
    # driver's strength (in panic) reaches.
    reach = min(ua.hard_brake, pedal_for_force(p.max_brake_force_n * p.panic_force_factor))
    assert brk[t > braking + p.pedals.pedal_switch_s + 0.5].max() == pytest.approx(reach, abs=0.01)
    assert not np.any((acc > 0) & (brk > 0))


def test_keeps_braking_harder_when_the_brake_is_ineffective():
    ua = UaReactionParams(brake_hard=False, soft_brake=0.4)
    p = HumanParams(ua=ua)
    rows = run(
        p, 4, 40.0, v0=25.0, ua=lambda t: 250.0 if t >= 20.0 else 0.0, brake_effectiveness=0.1
    )
    t, x, v, acc, brk, gap, reaction = cols(rows)
    assert "braking" in reaction
    # Full pedal, as far as the driver's strength (in panic) reaches.
    reach = pedal_for_force(p.max_brake_force_n * p.panic_force_factor)
    assert brk.max() == pytest.approx(min(1.0, reach), abs=0.01)
    assert brk.max() > ua.soft_brake + 0.2
    # With effective brakes the same soft driver stays at its moderate level.
    rows = run(p, 4, 40.0, v0=25.0, ua=lambda t: 250.0 if t >= 20.0 else 0.0)
    t, x, v, acc, brk, gap, reaction = cols(rows)
    assert "braking" in reaction
    # Only the reaction's own braking counts (after it, the driver brakes normally again).
    in_reaction = np.array(reaction) == "braking"
    assert brk[in_reaction].max() == pytest.approx(0.4, abs=0.02)


def test_styles_differ_in_pedal_changes_per_minute():
    """Fig. 2.11: driver two changes the accelerator far more often than driver one."""
    people = draw_humans(5, 30)
    smooth = next(h for h in people if h.style is Style.SMOOTH)
    frequent = next(h for h in people if h.style is Style.FREQUENT)

    def changes(params):
        _, _, _, acc, _, _, _ = cols(run(params, 6, 200.0, hwfet_lead(), v0=10.0))
        return pedal_changes_per_minute(acc)

    n_smooth, n_frequent = changes(smooth), changes(frequent)
    assert n_frequent > 2.0 * n_smooth
    assert n_frequent > 20.0


def test_pedal_changes_counts_reversals_with_hysteresis():
    t = np.arange(0.0, 60.0, DT)
    # A 0.5 Hz sine of amplitude 0.1: two reversals per period, 60 per minute.
    assert pedal_changes_per_minute(0.3 + 0.1 * np.sin(np.pi * t)) == pytest.approx(60, abs=1.5)
    # Wiggles below the swing do not count.
    assert pedal_changes_per_minute(0.3 + 0.005 * np.sin(np.pi * t)) == 0.0
    with pytest.raises(ValueError, match="finite"):
        pedal_changes_per_minute(np.array([0.1, math.nan]))


def test_ua_of_a_third_to_half_pedal_is_noticed_within_a_second_or_so():
    """Drawn drivers cruising at their desired speed notice a pedal error GP_err of 0.3-0.5.

    (0.2 at 30 m/s gives this plant about 0.5 m/s^2, near the notice threshold: some drivers
    then notice late or not at all, as the speed creeps up.)"""
    onset = 15.0
    delays = []
    for params in draw_humans(31, 6):
        v0 = params.desired_speed_factor * LIMIT
        for gp_err in (0.3, 0.4, 0.5):
            rows = run(params, 2, 20.0, v0=v0, pedal_ua=lambda t, u=gp_err: u * (t >= onset))
            t, *_, reaction = cols(rows)
            assert set(reaction[: int(onset / DT) - 1]) == {"normal"}
            delays.append(t[reaction.index("noticed")] - onset)
    delays = np.array(delays)
    assert 0.5 <= np.median(delays) <= 1.5
    assert delays.min() > 0.2 and delays.max() < 3.0


def test_grade_is_expected_not_noticed():
    """Rolling down a 7 % grade with the foot off is what the driver expects from the slope."""
    params = HumanParams(desired_speed_factor=1.2)
    plant = PointMassPlant()
    driver = HumanDriver(params, np.random.default_rng(0), car=car_model(plant))
    out = plant.reset(25.0, -0.07)
    x = 0.0
    driver.reset(snapshot(0.0, x, 25.0, 0.0, grade=-0.07), out)
    for k in range(1, 1500):
        g = -0.07 if k < 750 else 0.07
        cmd = driver.step(snapshot(k * DT, x, out.speed_mps, out.long_accel_mps2, grade=g), out)
        v = out.speed_mps
        out = plant.step(PlantInput(cmd.accel_pedal, cmd.brake_pedal, 0.0, g), DT)
        x += 0.5 * (v + out.speed_mps) * DT
        assert driver.state.reaction.value == "normal"
    assert out.speed_mps > 5.0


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


def test_trace_row_keys_and_factory():
    driver = build_human_driver(np.random.default_rng(3))
    assert driver.lateral is not None and driver.lateral.q == driver.params.aggressiveness_q
    out = PointMassPlant().reset(20.0, 0.0)
    driver.reset(snapshot(0.0, 0.0, 20.0, 0.0), out)
    driver.step(snapshot(0.02, 0.4, 20.0, 0.0), out)
    row = driver.trace_row()
    assert set(row) == {
        "driver_reaction",
        "driver_mode",
        "driver_desired_speed_mps",
        "driver_target_lane",
        "driver_lane_changing",
        "competitor_q_hat",
    }
    assert row["driver_reaction"] == "normal" and row["driver_mode"] == "free"
    assert row["driver_desired_speed_mps"] == pytest.approx(LIMIT)  # queue starts at the limit
    assert row["driver_target_lane"] == 0 and row["driver_lane_changing"] is False
    assert math.isnan(row["competitor_q_hat"])
    # The same generator state draws the same driver.
    again = build_human_driver(np.random.default_rng(3))
    assert again.params == driver.params
    assert build_human_driver(np.random.default_rng(4)).params != driver.params


# --------------------------------------------------------------- braking on the full vehicle


@pytest.mark.parametrize(("pedal", "speed"), [(0.05, 25.0), (0.1, 12.0), (0.2, 25.0)])
def test_brake_model_matches_the_full_vehicle(pedal, speed):
    # The driver's brake model (measured at 10, 20, 30 m/s for 0.6 s) predicts the full
    # vehicle's deceleration beyond coasting at other speeds and after a longer press.
    car = Vehicle()
    car.reset(speed, 0.0)
    for _ in range(50):
        out = car.step(PlantInput(0.0, pedal, 0.0, 0.0), DT)
    model = car_model("vehicle")
    decel = model.coast_accel_mps2(out.speed_mps, 0.0) - out.long_accel_mps2
    assert model.brake_pedal_for(decel, out.speed_mps) == pytest.approx(pedal, rel=0.12)


def test_cut_in_gets_early_moderate_braking():
    # A car cuts in 40 m ahead at 15 m/s while the ego drives 28 m/s (seen in SUMO traffic):
    # matching its speed half a second behind it needs about 2.8 m/s^2, not the ABS limit.
    v0, lead_v, lead_x0 = 28.0, 15.0, 40.0 + LENGTH
    driver = HumanDriver(HumanParams(desired_speed_factor=28.0 / LIMIT), np.random.default_rng(0))
    car = Vehicle()
    out = car.reset(v0, 0.0)
    x = 0.0
    driver.reset(snapshot(0.0, x, v0, 0.0, (lead_x0, lead_v)), out)
    accel, gaps, braking_from = [], [], None
    for k in range(1, int(15.0 / DT)):
        t = k * DT
        lead_x = lead_x0 + lead_v * t
        cmd = driver.step(snapshot(t, x, out.speed_mps, out.long_accel_mps2, (lead_x, lead_v)), out)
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


def test_up_a_climb_the_pedal_stays_off_the_floor_and_nothing_is_noticed():
    """On the full vehicle up a 7 % climb behind a lead that speeds up at 0.8 m/s^2 and then
    eases off: the driver uses at most ``max_pull_share`` of its car's pull (no full throttle,
    about two thirds of the pedal at most), keeps up, is not surprised by its own car, and does
    not fall back at the climb's coasting deceleration when the lead eases off at -0.5 m/s^2.
    With the whole pull allowed (share 1) the plan asks for what only full throttle gives."""
    from dataclasses import replace

    from ua_sumo.normal_driving import climb_script, metrics, run_script

    script = climb_script(0.07, 100.0)
    params = draw_humans(0, 1)[-1]
    f = run_script(script, "human", human=params).frame
    m = metrics(f)
    assert f["accel_pedal"].max() < 0.75
    assert m["false_notices_per_h"] == 0.0 and m["collisions"] == 0.0
    t = f["time_s"].to_numpy()
    v = f["speed_mps"].to_numpy()
    a = f["accel_mps2"].to_numpy()
    # It speeds up with the lead (at what two thirds of the pull gives: about 0.8 m/s^2).
    assert v[(t > 40.0) & (t < 45.0)].min() > 30.0
    # Easing off behind the lead: no lift-off to coasting's -1.1 m/s^2 and beyond (-1.23
    # when the lift that suits the level road acted on the climb; -0.94 now, the PID's own
    # overshoot of the reference's -0.5).
    easing = (t > 71.0) & (t < 85.0)
    assert a[easing].min() > -1.05
    assert abs(v[-1] - 25.0) < 1.5 and f["gap_m"].iloc[-1] < 70.0
    floor = run_script(script, "human", human=replace(params, max_pull_share=1.0)).frame
    assert floor["accel_pedal"].max() >= 0.9


def test_panic_presses_the_brake_harder_than_the_calm_foot_can():
    """Deliverable 4: braking against UA, the driver pushes beyond its calm strength
    (``panic_force_factor``): a soft reactor whose brakes do not work presses fully, as far as
    the panic force reaches, which is more pedal than its calm ``max_brake_force_n`` gives;
    with the factor 1 it stops at the calm reach."""
    from dataclasses import replace

    ua = UaReactionParams(brake_hard=False, soft_brake=0.4)
    p = HumanParams(ua=ua, max_brake_force_n=600.0, panic_force_factor=1.4)
    calm = pedal_for_force(p.max_brake_force_n)
    panic = pedal_for_force(p.max_brake_force_n * p.panic_force_factor)
    assert panic > calm + 0.05

    def pressed(params):
        rows = run(
            params, 4, 40.0, v0=25.0, ua=lambda t: 250.0 if t >= 20.0 else 0.0,
            brake_effectiveness=0.1,
        )  # fmt: skip
        return cols(rows)[4].max()

    assert pressed(p) == pytest.approx(panic, abs=0.01)
    assert pressed(replace(p, panic_force_factor=1.0)) == pytest.approx(calm, abs=0.01)


def _stop_and_go(t: float) -> float:
    """A leader's speed: standing, a launch, a cruise, a hard stop, standing, and again."""
    for t0, t1, v0, v1 in ((0, 2, 0, 0), (2, 8, 0, 14), (8, 14, 14, 14), (14, 16, 14, 0),
                           (16, 19, 0, 0), (19, 25, 0, 12), (25, 33, 12, 12), (33, 36, 12, 3),
                           (36, 45, 3, 9)):  # fmt: skip
        if t < t1:
            return v0 + (v1 - v0) * (t - t0) / (t1 - t0)
    return 9.0


def test_the_car_model_is_read_at_each_steps_own_speed_and_grade():
    """The driver locates its car model once per step (``CarModel.at``) and reads coasting
    and its pedal's pull from it. On the full vehicle, from a launch behind a stopped leader
    through stop-and-go, a hard stop, and grades that change from tick to tick, the bound it
    expects (``expected_accel_mps2``, eq. of the peak hold) equals the one computed here from
    a separate copy of the model at that step's speed and grade, and the surplus is felt
    minus expected, so the state's fields are in their places. A model slice kept from the
    step before fails this at once (test_car_model pins the slices' keying by speed and
    grade)."""
    plant = Vehicle()
    car = car_model("vehicle")
    fresh = type(car)(car.pedals, car.speeds_mps, car.grades, car.accel_table_mps2.copy(),
                      car.brake_pedals, car.brake_speeds_mps, car.brake_decel_table_mps2.copy(),
                      car.max_brake_decel_mps2)  # fmt: skip
    params = HumanParams()
    ua = params.ua
    driver = HumanDriver(params, np.random.default_rng(4), car=car)

    def grade_at(k: int) -> float:
        return 0.0 if k < 600 else 0.07 * math.sin(k * 0.37) if k < 1400 else -0.05

    out = plant.reset(0.0, 0.0)
    x, lead_x = 0.0, 12.0
    driver.reset(snapshot(0.0, x, 0.0, 0.0, (lead_x, 0.0)), out)
    grade_mattered = stopped = braked = 0
    for k in range(1, int(45.0 / DT)):
        t, g = k * DT, grade_at(k)
        lead_v = _stop_and_go(t)
        lead_x += lead_v * DT
        snap = snapshot(t, x, out.speed_mps, out.long_accel_mps2, (lead_x, lead_v), grade=g)
        before = driver.state
        cmd = driver.step(snap, out)
        s = driver.state
        v = max(out.speed_mps, 0.0)
        coast = fresh.coast_accel_mps2(v, g)
        now = fresh.accel_mps2(before.pedals.accel_pedal, v, g) - coast
        dt = t - before.time_s
        peak = max(now, now + (before.pedal_peak_mps2 - now) * math.exp(-dt / ua.peak_hold_s))
        assert s.expected_accel_mps2 == ua.expected_accel_mps2(coast, peak), k
        assert s.surplus_mps2 == out.long_accel_mps2 - s.expected_accel_mps2, k
        assert s.time_s == t and s.reaction.value == "normal"
        grade_mattered += coast != fresh.coast_accel_mps2(v, 0.0)
        stopped += out.speed_mps < 0.1
        braked += cmd.brake_pedal > 0.05
        inp = PlantInput(cmd.accel_pedal, cmd.brake_pedal, 0.0, g)
        v_old = out.speed_mps
        out = plant.step(inp, DT)
        x += 0.5 * (v_old + out.speed_mps) * DT
    assert grade_mattered > 500 and stopped > 100 and braked > 200


def test_the_pedal_noise_drawn_in_blocks_is_the_per_step_draw():
    """The pedal noise's normals come from the driver's generator a block at a time; across
    block boundaries (and a reset) they are the draws one call per step gives, and the
    jitter 0.0 + std * z is rng.normal(0.0, std) to the bit."""
    driver = HumanDriver(HumanParams(pedal_noise_std=0.03), np.random.default_rng(11))
    ref = np.random.default_rng(11)
    got = [driver._standard_normal() for _ in range(300)]
    driver.reset(snapshot(0.0, 0.0, 10.0, 0.0), PointMassPlant().reset(10.0, 0.0))
    got += [driver._standard_normal() for _ in range(400)]
    assert got == [ref.standard_normal() for _ in range(700)]
    again = np.random.default_rng(11)
    assert [0.0 + 0.03 * z for z in got] == [again.normal(0.0, 0.03) for _ in range(700)]
