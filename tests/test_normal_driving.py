"""The normal-driving check (issue 9, item 5): its metrics on hand-made traces, its leads, and
the report it writes."""

import numpy as np
import pandas as pd
import pytest

from ua_sumo.constants import STEP_S
from ua_sumo.normal_driving import (
    CLIMB_START_M,
    ORIGIN_M,
    RunResult,
    climb_road,
    climb_script,
    cut_in_script,
    emergency_stop_speed,
    epa_script,
    main,
    metrics,
    stop_and_go_speed,
    write_report,
)


def _frame(accel, lead_accel=None, speed=None, gap=None, pedal=None, reaction=None):
    n = len(accel)
    t = (np.arange(n) + 1) * STEP_S
    speed = np.full(n, 15.0) if speed is None else np.asarray(speed, float)
    return pd.DataFrame(
        {
            "time_s": t,
            "speed_mps": speed,
            "accel_mps2": np.asarray(accel, float),
            "accel_pedal": np.zeros(n) if pedal is None else pedal,
            "brake_pedal": np.zeros(n),
            "gap_m": np.full(n, 30.0) if gap is None else gap,
            "lead_speed_mps": speed,
            "lead_accel_mps2": np.zeros(n) if lead_accel is None else lead_accel,
            "reaction": ["normal"] * n if reaction is None else reaction,
            "collision": np.zeros(n, bool) if gap is None else np.asarray(gap) <= 0,
            "seen_gap_m": np.full(n, 30.0),
        }
    )


def test_harsh_braking_counts_only_when_the_lead_is_calm():
    # One hour; two brakings at -5 m/s^2: one on its own, one 2 s after the lead braked at -7.
    n = round(3600.0 / STEP_S)
    a = np.zeros(n)
    lead = np.zeros(n)
    a[1000:1100] = -5.0
    lead[50000:50050] = -7.0
    a[50100:50200] = -5.0
    m = metrics(_frame(a, lead))
    assert m["hours"] == pytest.approx(1.0)
    assert m["brake_4_all_per_h"] == pytest.approx(2.0)
    assert m["brake_4_per_h"] == pytest.approx(1.0)
    assert m["brake_6_all_per_h"] == 0.0
    assert m["min_accel_mps2"] == -5.0


def test_headway_notices_throttle_jerk_and_stop_spikes():
    n = 3000  # 60 s
    speed = np.full(n, 10.0)
    speed[2000:] = 0.0
    a = np.zeros(n)
    a[2010] = 1.5  # a jolt 0.2 s after the stop
    gap = np.full(n, 20.0)
    gap[500] = 5.0
    pedal = np.zeros(n)
    pedal[100:200] = 0.95
    pedal[300:400] = 0.95
    reaction = ["normal"] * n
    reaction[700:760] = ["noticed"] * 60
    m = metrics(_frame(a, speed=speed, gap=gap, pedal=pedal, reaction=reaction))
    assert m["min_time_headway_s"] == pytest.approx(0.5)
    assert m["min_gap_m"] == 5.0
    assert m["full_throttle_per_h"] == pytest.approx(2 * 60.0)
    assert m["false_notices_per_h"] == pytest.approx(60.0)
    assert m["stops"] == 1.0 and m["max_accel_at_stop_mps2"] == pytest.approx(1.5)
    assert m["jerk_p99_mps3"] == 0.0  # two samples of 75 m/s^3 in 3000
    gap[10:20] = -0.5
    assert metrics(_frame(a, speed=speed, gap=gap))["collisions"] == 1.0


def test_leads_are_what_they_say():
    udds = epa_script("udds")
    assert udds.duration_s == pytest.approx(1369.0)
    assert udds.speed_mps.max() == pytest.approx(56.7 * 0.44704, abs=0.01)
    sg = stop_and_go_speed(np.random.default_rng(3), 600.0)
    assert sg.min() == 0.0 and 4.0 <= sg.max() <= 15.0
    assert np.abs(np.diff(sg) / STEP_S).max() <= 2.0 + 1e-9
    assert np.array_equal(sg, stop_and_go_speed(np.random.default_rng(3), 600.0))
    stop = emergency_stop_speed()
    assert (np.diff(stop) / STEP_S).min() == pytest.approx(-8.0)
    cuts = cut_in_script()
    jumps = np.flatnonzero(np.diff(cuts.front_m) < 0)
    assert len(jumps) == 3  # the new car is nearer than the one it replaces
    assert cuts.speed_mps[jumps + 1].tolist() == pytest.approx([20.0, 22.0, 24.0], abs=0.02)
    climb = climb_script(0.07, 120.0)
    assert climb.grade == 0.07 and climb.duration_s == pytest.approx(120.0)
    accel = np.diff(climb.speed_mps) / STEP_S
    assert accel.max() == pytest.approx(0.8) and accel.min() == pytest.approx(-0.5)
    assert climb.speed_mps.max() == 32.0 and climb.speed_mps[-1] == 25.0


def test_climb_road_is_level_then_climbs():
    road = climb_road(3000.0, 0.07)
    assert road.at(ORIGIN_M).grade == pytest.approx(0.0, abs=1e-9)
    assert road.at(CLIMB_START_M + 400.0).grade == pytest.approx(0.07, abs=1e-9)
    assert road.at(2500.0).grade == pytest.approx(0.07, abs=1e-9)
    with pytest.raises(ValueError, match="grade"):
        climb_road(3000.0, 0.5)


def test_report_is_written(tmp_path):
    n = 1000
    frame = _frame(np.zeros(n))
    results = [RunResult("lead", "automatic", 0, frame), RunResult("lead", "human", 0, frame)]
    path = write_report(results, tmp_path, "python -m ua_sumo.normal_driving")
    text = path.read_text()
    assert "| automatic | 0.01 | 0 |" in text and "Ayres" in text
    assert (tmp_path / "lead.png").stat().st_size > 1000
    assert (tmp_path / "distributions.png").is_file()
    assert pd.read_csv(tmp_path / "metrics.csv").shape[0] == 2
    with pytest.raises(SystemExit):
        main(["--humans", "-1"])
