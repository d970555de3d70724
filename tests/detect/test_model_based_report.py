"""The model-based report: its event counting on hand-made labels, and the --quick command."""

import numpy as np
import pytest

from ua_sumo.detect.model_report import (
    Episode,
    Scores,
    Spec,
    false_alarm_events,
    grace_mask,
    plan,
    score_detector,
)


def test_grace_follows_each_event_end_only():
    ua = np.array([0, 1, 1, 0, 0, 0, 0, 1, 0, 0], bool)
    g = grace_mask(ua, 2)
    assert g.tolist() == [False, False, False, True, True, False, False, False, True, True]


def test_false_alarm_events_count_runs_outside_ua_and_grace():
    ua = np.array([0, 0, 1, 1, 0, 0, 0, 0, 0, 0], bool)
    w = np.array([1, 1, 1, 0, 1, 0, 1, 1, 0, 1], bool)
    grace = grace_mask(ua, 1)  # row 4
    # Runs outside UA and grace: rows 0-1, rows 6-7, row 9.
    assert false_alarm_events(ua, w, grace) == 3
    # Flipping the warnings off outside UA leaves none.
    assert false_alarm_events(ua, w & ua, grace) == 0


def test_scores_of_a_detector_over_episodes():
    import pandas as pd

    t = np.arange(1, 501) * 0.02
    ua = np.zeros(500, bool)
    ua[100:250] = True  # one 3-s event
    ua[400:450] = True  # one 1-s event, missed
    w = np.zeros(500, bool)
    w[130] = True  # detected 0.6 s after onset (one row earlier counts as the onset)
    w[300:305] = True  # within 3 s (150 rows) after the first event: not a false alarm
    frame = pd.DataFrame({"time_s": t, "ua_active": ua})
    ep = Episode(Spec("x", "r", 0, 0, 10.0), frame)
    ep.warnings["d"] = w
    sc = score_detector([ep], "d", np.random.default_rng(0))
    assert (sc.n_events, sc.n_detected) == (2, 1)
    # Row 300 lies within 3 s (150 rows) after the first event's end (row 250): its own.
    assert sc.n_false_alarms == 0
    assert sc.reaction_s[0] == pytest.approx(0.62)
    w2 = w.copy()
    w2[60:70] = True  # before any event: a false alarm
    ep.warnings["d"] = w2
    assert score_detector([ep], "d", np.random.default_rng(0)).n_false_alarms == 1
    s = Scores(10, 7, 2, 0.5, (1.0, 0.5, 1.5))
    assert s.detection_rate == 0.7 and s.precision == pytest.approx(7 / 9)
    assert s.fa_per_h == 4.0
    lo, hi = s.fa_interval()
    assert lo < 4.0 < hi and lo == pytest.approx(0.4844, abs=1e-3)


def test_plan_covers_every_case_on_every_road():
    specs = plan(False, 1)
    assert len(specs) == 3 * (6 + 2)
    assert {s.road for s in specs} == {"oval_climb", "twisty_rolling", "flat_hill"}
    assert len({s.stem for s in specs}) == len(specs)
    assert [s.case for s in plan(True, 1)] == ["normal", "ua7"]


@pytest.mark.slow
@pytest.mark.sumo
def test_quick_report_runs(tmp_path):
    from ua_sumo.detect.model_report import main

    assert main(["--quick", "--out", str(tmp_path), "--workers", "0"]) == 0
    text = (tmp_path / "REPORT.md").read_text()
    assert "Fig. 3.19" in text and "Fig. 3.21" in text
    assert (tmp_path / "distributions_roc.png").stat().st_size > 10_000


def _episode(ua, warnings):
    import pandas as pd

    n = len(ua)
    frame = pd.DataFrame({"time_s": np.arange(1, n + 1) * 0.02, "ua_active": ua})
    ep = Episode(Spec("x", "r", 0, 0, n * 0.02), frame)
    ep.warnings.update(warnings)
    return ep


def test_paired_gain_is_the_difference_of_the_pooled_rates():
    from ua_sumo.detect.model_report import paired_gain

    ua = np.zeros(1000, bool)
    ua[100:250] = ua[600:750] = True
    a = np.zeros(1000, bool)
    a[120] = a[620] = True  # detects both
    b = np.zeros(1000, bool)
    b[130] = True  # detects one, and raises a false alarm
    b[500:510] = True
    eps = [_episode(ua, {"a": a, "b": b}) for _ in range(4)]
    g = paired_gain(eps, "a", "b", np.random.default_rng(0), n_boot=200)
    assert g["dr"][0] == pytest.approx(0.5)
    # Normal rows: 1000 - 300 UA - 2 x 150 grace = 400 rows = 8 s per episode.
    assert g["fa_per_h"][0] == pytest.approx(-4 / (4 * 8.0 / 3600.0))
    # Identical episodes: every resample gives the same difference.
    assert g["dr"][1] == pytest.approx(0.5) and g["dr"][2] == pytest.approx(0.5)
    # A detector against itself gains nothing.
    assert paired_gain(eps, "a", "a", np.random.default_rng(0), n_boot=50)["dr"] == (0, 0, 0)


def test_the_gas_increasing_case_has_the_simulator_sets_fault_settings():
    import tomllib
    from pathlib import Path

    from ua_sumo.config import from_mapping
    from ua_sumo.detect.model_report import GAS_INCREASING_FAULTS, cases
    from ua_sumo.faults.config import FaultConfig

    path = Path(__file__).parents[2] / "experiments" / "condition_gas_increasing.toml"
    table = tomllib.loads(path.read_text())["faults"]
    assert from_mapping(FaultConfig, table, "faults") == GAS_INCREASING_FAULTS
    case = cases()["gas_increasing"]
    assert case.faults == GAS_INCREASING_FAULTS and case.gas_ramps


def test_miss_text_counts_events_over_their_roads_threshold():
    import pandas as pd

    from ua_sumo.detect.model_report import _miss_text

    n = 1000
    ua = np.zeros(n, bool)
    ua[100:250] = ua[600:750] = True
    value = np.full(n, 1.0)
    value[200] = 12.0  # event 1 peaks over the 10 m threshold, car behind the copy
    value[700] = 6.0  # event 2 stays under it, car ahead
    dfx = np.where(np.arange(n) < 400, -value, value)
    reaction = np.array(["normal"] * n, dtype=object)
    reaction[150:200] = "braking"  # the driver answers event 1 only
    ends = np.zeros(n, bool)
    ends[::150] = True
    frame = pd.DataFrame({
        "time_s": np.arange(1, n + 1) * 0.02, "ua_active": ua, "mbdet_value": value,
        "mbdet_dfx_m": dfx, "driver_reaction": reaction, "accel_pedal_cmd": 0.1,
        "brake_pedal_cmd": 0.2, "mbdet_window_end": ends, "mbdet_ex_m": 1.0,
    })  # fmt: skip
    ep = Episode(Spec("ua3", "r", 0, 0, n * 0.02), frame)
    text = "\n".join(_miss_text([ep], {"r": 10.0}))
    assert "Over 2 UA events: the peak detector value inside the event reaches the " in text
    assert "threshold in 1;" in text and "median peak is 0.90 of the threshold" in text
    assert "(D_fx < 0) in 1 events" in text
    assert "| driver answered (1) | 1 | 0 |" in text
    assert "| driver did not answer (1) | 0 | 1 |" in text
    # A lower threshold on that road detects both.
    assert "threshold in 2;" in "\n".join(_miss_text([ep], {"r": 5.0}))


def test_normal_windows_are_classified_by_their_cause():
    import pandas as pd

    from ua_sumo.detect.model_report import window_classes

    n = 750  # four closed 3-s windows, ending at rows 150, 300, 450, 600
    ends = np.zeros(n, bool)
    ends[::150] = True
    dfy = np.zeros(n)
    dfy[200] = 2.0  # window 2 (rows 151-300): a lane change of one of the two
    lead_range = np.full(n, 200.0)
    lead_range[301:451] = 40.0  # window 3: 2 s behind a leader at 20 m/s
    ua = np.zeros(n, bool)
    ua[460] = True  # window 4: left out
    ex = np.zeros(n)
    ex[[150, 300, 450]] = [-0.5, 1.5, 2.5]
    score = np.zeros(n)
    score[100], score[250] = 6.0, 3.0
    frame = pd.DataFrame({
        "ua_active": ua, "mbdet_window_end": ends, "mbdet_dfy_m": dfy, "mbdet_score": score,
        "mbdet_ex_m": ex, "meas_speed_mps": 20.0, "mbdet_sense_leader_valid": True,
        "mbdet_sense_leader_lane": 0, "mbdet_sense_ego_lane": 0,
        "mbdet_sense_leader_range_m": lead_range,
    })  # fmt: skip
    w = window_classes(frame, grace_steps=150)
    assert w.kind.tolist() == ["free", "lateral", "following"]
    assert w.abs_ex_m.tolist() == [0.5, 1.5, 2.5]
    assert w.peak_score_m.tolist() == [6.0, 3.0, 0.0]
    # The leader in the other lane is no car following.
    frame["mbdet_sense_leader_lane"] = 1
    assert window_classes(frame, grace_steps=150).kind.tolist() == ["free", "lateral", "free"]


def test_cascade_matched_to_a_false_alarm_budget():
    """The matched threshold is the lowest of the front within the budget on the given
    episodes; none within it gives the highest."""
    import pandas as pd

    from ua_sumo.detect.model_report import match_false_alarms, warning_fa_per_h

    n = 180_000  # 1 h of rows at 50 Hz, no UA
    frame = pd.DataFrame({"time_s": np.arange(1, n + 1) * 0.02, "ua_active": np.zeros(n, bool)})
    ep = Episode(Spec("x", "r", 0, 0, 3600.0), frame)
    for key, alarms in (("seqdet", 6), ("seqdet@0.97", 3), ("seqdet@0.99", 1)):
        w = np.zeros(n, bool)
        w[np.linspace(1000, n - 1000, alarms).astype(int)] = True
        ep.warnings[key] = w
    assert warning_fa_per_h([ep], "seqdet@0.97") == pytest.approx(3.0)
    front = [(0.944, "seqdet"), (0.97, "seqdet@0.97"), (0.99, "seqdet@0.99")]
    assert match_false_alarms([ep], front, 3.0) == (0.97, "seqdet@0.97")
    assert match_false_alarms([ep], front, 2.9) == (0.99, "seqdet@0.99")
    assert match_false_alarms([ep], front, 10.0) == (0.944, "seqdet")
    assert match_false_alarms([ep], front, 0.5) == (0.99, "seqdet@0.99")
