"""The simulator-set protocols: their intervals, and the command on a small scripted set."""

import math

import numpy as np
import pytest

from ua_sumo.detect import sim_protocol as sp
from ua_sumo.detect.features import PointSeries


def test_poisson_interval_matches_the_exact_garwood_values():
    lo, hi = sp.poisson_interval(0, 1.0)
    assert lo == 0.0 and hi == pytest.approx(3.6889, abs=1e-4)
    lo, hi = sp.poisson_interval(4, 2.0)  # 4 events in 2 h: 2 per hour
    assert lo == pytest.approx(1.0899 / 2.0, abs=1e-4) and hi == pytest.approx(
        10.2416 / 2.0, abs=1e-4
    )
    assert all(math.isnan(x) for x in sp.poisson_interval(1, 0.0))


def _fold(errors, detected, fa, hours, rt):
    return sp.FoldResult("f", errors, detected, fa, hours, np.array(rt), np.zeros(errors),
                         np.zeros(errors, bool))  # fmt: skip


def test_summary_pools_counts_and_gives_fold_intervals():
    folds = [_fold(10, 9, 1, 1.0, [0.5, 0.7]), _fold(10, 7, 0, 1.0, [0.9])]
    s = sp.summarise(folds)
    assert s["errors"] == 20 and s["detected"] == 16 and s["false_alarms"] == 1
    assert s["dr"] == pytest.approx(0.8) and s["precision"] == pytest.approx(16 / 17)
    assert s["fa_per_h"] == pytest.approx(0.5)
    assert s["rt_median"][0] == pytest.approx(0.7)
    mean, half = s["fold_dr"]
    assert mean == pytest.approx(0.8)
    # t(0.975, 1) = 12.706; sd of (0.9, 0.7) = 0.1414; half width 12.706 * 0.1414 / sqrt(2).
    assert half == pytest.approx(12.7062 * math.sqrt(0.02) / math.sqrt(2), rel=1e-4)
    assert folds[1].precision == 1.0 and math.isnan(_fold(0, 0, 0, 1.0, []).detection_rate)


def test_split_command_writes_a_report(tmp_path, drives, steps_per_point):
    ep = tmp_path / "scripted" / "episodes"
    ep.mkdir(parents=True)
    for i, tr in enumerate(drives[:4]):
        tr.frame.to_parquet(ep / f"ep{i:04d}.parquet")
        tr.oversampled.to_parquet(ep / f"ep{i:04d}.oversampled.parquet")
    out = tmp_path / "report"
    args = ["split", str(tmp_path / "scripted"), "--out", str(out), "--repeats", "2",
            "--train-trials", "3", "--epochs", "40", "--cusum", "event",
            "--rows-per-point", str(steps_per_point)]  # fmt: skip
    assert sp.main(args) == 0
    text = (out / "REPORT.md").read_text()
    assert "Table 2.7, row 1" in text and "97.21%" in text  # the dissertation beside ours
    # A row per fold in the per-fold table and in the validation tables of the peak-threshold
    # choice and of the second path's choice.
    assert text.count("| repeat ") == 6 and (out / "folds.png").stat().st_size > 0
    assert "## The second warning path: the chain with and without it" in text
    assert "| with it |" in text and "| without the second path |" in text
    assert "Paired, with minus without" in text
    assert "## The peak threshold: event-level against point-wise choice" in text
    assert "| event-level choice |" in text and "| point-wise choice |" in text
    assert "Paired, event minus point-wise" in text
    # The false-alarm table, and the paired table of the hold-off (on at 0.1-s points), twice.
    assert "## Where the false alarms come from" in text and "hold-off 4.0 s" in text
    assert text.count("| condition at the point | normal h (share) |") == 2
    assert "| without stages 4-5 |" in text and "| with them |" in text


def test_miss_table_counts_errors_by_headroom_pedal_and_speed():
    f = _fold(4, 2, 0, 1.0, [0.5, 0.6])
    f.extra["events"] = {
        "found": np.array([True, False, True, False]),
        # 0.4 on a free pedal; 0.3 on a pedal at 0.98 leaves 0.02; ...
        "headroom": np.minimum(np.array([0.4, 0.3, 0.2, 0.1]), 1 - np.array([0.0, 0.98, 0.5, 0.0])),
        "pedal": np.array(["none", "gas", "gas", "brake"]),
        "speed": np.array([5.0, 25.0, 15.0, 35.0]),
    }
    lines = sp.miss_lines([f])
    text = "\n".join(lines)
    assert "| headroom min(GP_err, 1 - GP_d) 0.0-0.05 | 1 | 0 | 0.00%" in text
    assert "| headroom min(GP_err, 1 - GP_d) 0.3-0.5 | 1 | 1 | 100.00%" in text
    assert "| pedal pressed: gas | 2 | 1 | 50.00%" in text
    assert "| pedal pressed: brake | 1 | 0 |" in text
    assert "| speed at onset [m/s] 30-60 | 1 | 0 |" in text
    assert sp.miss_lines([_fold(1, 1, 0, 1.0, [0.5])]) == []  # no event facts: no table


def _conditions_series():
    """60 points of 0.1 s: gas steady, then rising (from 20), brake (40-44); a downshift-like
    GR jump at 30 (2000 -> 3000 rpm at 15 m/s); UA at 50-52; speed 2 m/s from 55; 5 % grade
    from 10 to 19."""
    n = 60
    gp = np.full(n, 0.2)
    gp[20:40] = 0.2 + 0.01 * np.arange(20)  # +0.1 per 1 s
    bp = np.zeros(n)
    bp[40:45] = 0.3
    rpm = np.where(np.arange(n) < 30, 2000.0, 3000.0)
    v = np.full(n, 15.0)
    v[55:] = 2.0
    grade = np.zeros(n)
    grade[10:20] = math.atan(0.05)
    ua = np.zeros(n, bool)
    ua[50:53] = True
    return PointSeries(0.1 * np.arange(n), gp, bp, rpm, v, np.zeros(n), grade, ua, np.zeros(n))


def test_point_conditions_label_pedal_shift_speed_grade_and_errors(trained):
    c = sp.point_conditions(_conditions_series(), trained.model, 0.1, "smooth")
    assert c["pedal"][5] == "gas steady" and c["pedal"][35] == "gas rising"
    assert c["pedal"][42] == "brake" and c["pedal"][47] == "gas falling"  # 0.39 -> 0.2
    # The GR jump shows at points 30-32 (span 0.3 s); 0.5 s either side is 'near'.
    shift = c["shift"] == "gear shift within 0.5 s"
    assert shift[25] and shift[37] and not shift[24] and not shift[38]
    assert c["speed"][10] == "10-20" and c["speed"][56] == "0-3"
    assert c["grade"][15] == ">= 4" and c["grade"][5] == "-1 to 1"
    err = c["error"]
    assert err[39] == "farther from errors" and err[40] == "within 1 s before an error"
    assert err[49] == "within 1 s before an error" and err[53] == "within 3 s after an error"
    assert set(c["residual"]) == {"unknown"}  # the fixture's model has no residual network
    assert set(c["style"]) == {"smooth"}


def test_false_alarm_section_pools_the_folds_by_condition():
    f = _fold(1, 1, 2, 1.0, [0.5])
    n = 4
    f.extra.update(
        ua=np.array([0, 0, 1, 0], bool), warn=np.array([1, 0, 1, 1], bool),
        conditions={k: np.array(["x"] * n, dtype=object) for k in sp.FA_CONDITIONS},
    )  # fmt: skip
    f.extra["conditions"]["pedal"] = np.array(["brake", "gas rising", "brake", "gas rising"])
    text = "\n".join(sp.false_alarm_lines([f], 900.0))  # 3 normal points of 0.25 h
    assert "| brake | 0.25 (33.33%) | 1 | 50.00% " in text
    assert "| gas rising | 0.50 (66.67%) | 1 | 50.00% " in text and "| 2.0 (0.1-11.1) |" in text
    assert "| no pedal |" not in text  # empty bins are left out
    assert sp.false_alarm_lines([_fold(1, 1, 0, 1.0, [0.5])], 0.1) == []
