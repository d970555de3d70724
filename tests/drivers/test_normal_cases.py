"""Cases A-D of issue 9 on the full vehicle, through the one loop (``ua_sumo.normal_driving``).

The numbers before the fixes are in each docstring; the bounds fail with the old drivers."""

import numpy as np
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.drivers.human import HumanParams
from ua_sumo.normal_driving import (
    LEAD_LENGTH_M,
    LeadScript,
    _integrate,
    metrics,
    run_script,
    script_from_speed,
)


def _ticks(duration_s):
    return np.arange(round(duration_s / STEP_S) + 1) * STEP_S


def test_case_d_automatic_driver_brakes_towards_its_reference():
    """Case D: lead at 34 m/s for 60 s, then -1.4 m/s^2 to 4 m/s. The driver that could only
    lift off ran 45 m ahead of its Gipps car, first braked at a gap of -1.1 m and hit the lead
    (259 collision steps). Now it brakes with the reference, moderately."""
    t = _ticks(100.0)
    lead = np.where(t < 60.0, 34.0, np.maximum(34.0 - 1.4 * (t - 60.0), 4.0))
    m = metrics(run_script(script_from_speed("case_d", lead, "case D"), "automatic").frame)
    assert m["collision_steps"] == 0
    assert m["min_gap_m"] > 5.0
    assert m["min_accel_mps2"] > -4.0  # the lead brakes at 1.4; ABS is -9.8
    assert m["full_throttle_per_h"] == 0.0


def test_case_c_automatic_driver_is_smooth_behind_a_gentle_stop_and_go():
    """Case C: a gentle stop-and-go lead (|a| <= 0.8 m/s^2, 0 to 10 m/s every 40 s). The old
    driver swung between pedal 0.8 and -9.65 m/s^2; now no throttle-ABS oscillation."""
    t = _ticks(120.0)
    lead = 5.0 - 5.0 * np.cos(2.0 * np.pi * t / 40.0)
    run = run_script(script_from_speed("case_c", lead, "case C"), "automatic")
    m = metrics(run.frame)
    assert m["collision_steps"] == 0 and m["min_gap_m"] > 3.0
    assert m["min_accel_mps2"] > -3.0
    assert m["max_accel_mps2"] < 2.5
    assert run.frame["accel_pedal"].max() < 0.5
    assert m["brake_4_all_per_h"] == 0.0
    assert m["max_accel_at_stop_mps2"] < 1.0


@pytest.fixture(scope="module")
def case_b():
    """Case B: a lead stopped 6 m ahead launches after 5 s at 1.5 m/s^2 to 15 m/s."""
    t = _ticks(80.0)
    lead = np.clip(1.5 * (t - 5.0), 0.0, 15.0)
    return run_script(script_from_speed("case_b", lead, "case B"), "human", human=HumanParams())


def test_case_b_human_launches_behind_a_lead_without_noticing_ua(case_b):
    """Case B: the old human made 15 false notices in 80 s, went through shock, stopped,
    relaunched and ended 720 m behind; now it follows the launch as a driver does."""
    f = case_b.frame
    m = metrics(f)
    assert m["false_notices_per_h"] == 0.0
    assert set(f["reaction"]) == {"normal"}
    assert m["collision_steps"] == 0 and m["min_gap_m"] > 2.0
    assert f["gap_m"].iloc[-1] < 60.0  # about 1.5-2 s behind at 15 m/s
    assert f["speed_mps"].iloc[-1] == pytest.approx(15.0, abs=1.5)
    assert m["min_accel_mps2"] > -3.0 and m["max_accel_mps2"] < 3.0


def test_human_holds_the_brake_at_a_stop_and_pulls_away_only_with_room():
    """Stopped 3.5 m behind a stopped lead for 20 s, then the lead leaves at 1.5 m/s^2. Without
    a brake hold the creep (0.6-0.8 m/s^2) rolled the car into the lead, and it relaunched
    into the lead 3.5 m ahead."""
    t = _ticks(40.0)
    v = np.clip(1.5 * (t - 20.0), 0.0, 10.0)
    front = 3.5 + LEAD_LENGTH_M + _integrate(v)
    run = run_script(LeadScript("stopped", front, v, "stopped lead"), "human", human=HumanParams())
    f = run.frame
    waiting = f[f["time_s"] < 20.0]
    moved = np.trapezoid(waiting["speed_mps"], waiting["time_s"])
    assert moved < 0.1
    assert (waiting["brake_pedal"].iloc[25:] > 0.03).all()
    assert (waiting["accel_pedal"] == 0.0).all()
    assert metrics(f)["collision_steps"] == 0
    # It pulls away once the lead has left room, and follows.
    start = f.loc[f["speed_mps"] > 0.5, "time_s"].iloc[0]
    assert 20.0 < start < 25.0
    assert f["gap_m"].iloc[-1] > 6.0 and f["speed_mps"].iloc[-1] > 7.0


def _stop_and_go_runs(human_for=lambda p: p):
    """Population drivers 0 and 1 of seed 0 behind the first 190 s of the check's seeded stop and
    go (six stops behind a lead braking at 0.6-2 m/s^2)."""
    from ua_sumo.drivers.population import draw_humans
    from ua_sumo.normal_driving import stop_and_go_speed

    lead = stop_and_go_speed(np.random.default_rng(0), 190.0)
    script = script_from_speed("stop_and_go", lead, "seeded stop and go")
    return [
        run_script(script, "human", 0, driver_index=i, human=human_for(p))
        for i, p in enumerate(draw_humans(0, 2))
    ]


def test_human_brakes_harshly_only_in_answer_to_a_harsh_lead():
    """Stop and go on the full vehicle with a calm lead (never below -2 m/s^2): the human used
    to brake beyond -4 m/s^2 in the last metres before most standstills (eq. 2.10 asking 40-50 %
    of full braking at 2-3 m/s, the early braking aiming at exactly the standstill gap, the PID
    pressing the accelerator while the lead was stopping): 24-36 such events per hour, down to
    -4.9 m/s^2. Now its braking for a leader is held to 1.5 times what the kinematics need."""
    for run in _stop_and_go_runs():
        f = run.frame
        m = metrics(f)
        assert m["min_lead_accel_mps2"] > -2.0
        assert m["brake_4_all_per_h"] == 0.0  # the old driver: 24-36 per hour
        assert m["collision_steps"] == 0 and m["min_gap_m"] > 1.0
        assert m["false_notices_per_h"] == 0.0
        assert m["stops"] >= 5  # it does come to rest behind the lead


@pytest.mark.slow
def test_without_the_kinematic_cap_the_human_brakes_harshly_at_stops():
    """The flip of the test above: without the cap and the lift-off the same drivers brake
    beyond -4 m/s^2 behind the same calm lead."""
    from dataclasses import replace

    runs = _stop_and_go_runs(
        lambda p: replace(p, leader_need_factor=np.inf, anticipation_lift_decel_mps2=np.inf)
    )
    assert min(metrics(r.frame)["min_accel_mps2"] for r in runs) < -4.0


def test_climb_power_table_holds_the_physics():
    """The report's note on full throttle up a 7 % climb: power needed against what each gear
    gives at full load, from the plant's parameters."""
    import math

    from ua_sumo.normal_driving import climb_power_table
    from ua_sumo.vehicle.params import midsize_sedan

    car = midsize_sedan()
    t = climb_power_table(0.07, (0.0, 30.0)).set_index("speed_mps")
    assert t.loc[0.0, "need_kw"] == 0.0
    # 1450 kg up 7 % with C_rr 0.012 and C_D A 0.616 m^2 at 30 m/s: 993 + 170 + 340 N.
    theta = math.atan(0.07)
    grade_n = car.body.mass_kg * 9.80665 * (math.sin(theta) + 0.012 * math.cos(theta))
    drag_n = 0.5 * 1.225 * 0.28 * 2.2 * 900.0
    assert t.loc[30.0, "need_kw"] == pytest.approx((grade_n + drag_n) * 30.0 / 1e3, rel=2e-3)
    # Fourth gear at 30 m/s: 3006 rpm, 205 N m at full load, 92 % through the driveline.
    omega = 30.0 / 0.315 * 1.02 * 3.24
    assert t.loc[30.0, "gear4_kw"] == pytest.approx(205.0 * omega * 0.92 / 1e3, rel=5e-3)
    assert t.loc[30.0, "gear4_kw"] > t.loc[30.0, "need_kw"] > t.loc[30.0, "gear5_kw"]
    assert math.isnan(t.loc[30.0, "gear1_kw"])  # beyond the redline
    flat = climb_power_table(0.0, (30.0,)).iloc[0]
    assert flat["need_kw"] < 0.3 * flat["gear4_kw"]
    with pytest.raises(ValueError, match="grade"):
        climb_power_table(float("nan"))
