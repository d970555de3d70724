"""The review additions of the recording: detector and brake-assist timelines and events, the
driver's reaction, the ego's label, the legend (issue items: what a look at the recordings
found)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_recording import DT_S, RingRoad, column, make_trace, make_vehicles, static_value

from ua_sumo.viz import record_episode
from ua_sumo.viz import recording as rec_mod


def review_trace() -> pd.DataFrame:
    """The test trace plus a detector deciding every 5 rows (warning at 1.2 s), a mild UA of
    0.3, the driver's reaction and the brake assist's columns."""
    trace = make_trace()
    n = len(trace)
    t = trace["time_s"].to_numpy()
    decided = (np.arange(n) % 5) == 4
    warn = np.zeros(n, bool)
    warn[np.argmin(np.abs(t - 1.18))] = True
    assert decided[warn].all()
    reaction = np.where(t < 1.3, "normal", np.where(t < 1.6, "noticed", "braking"))
    cut = (t >= 1.2) & (t < 1.7)
    return trace.assign(
        ua_gp_error=np.where(trace["ua_active"], 0.3, 0.0),
        throttle=trace["accel_pedal"] + np.where(trace["ua_active"], 0.3, 0.0),
        driver_reaction=reaction,
        seqdet_decided=decided,
        seqdet_warning=warn,
        seqdet_score=np.where(decided, 0.4 + 0.5 * warn, 0.0),
        seqdet_point_time_s=np.where(decided, t - 5 * DT_S, np.nan),
        seqdet_rise_score=np.where(decided, 0.2, np.nan),
        seqdet_shift_score=np.full(n, np.nan),
        seqdet_rise_threshold=0.1,
        seqdet_peak_threshold=0.8,
        seqdet_shift_threshold=np.nan,
        assist_engine_cut=cut,
        assist_warnings=np.where(t >= 1.2, 1, 0),
        assist_pull_off=np.zeros(n, bool),
        assist_braking=(t >= 1.5) & (t < 1.6),
        assist_brake=np.where((t >= 1.5) & (t < 1.6), 0.6, 0.0),
    )


def test_a_parameter_fingerprint_is_not_a_timeline():
    trace = pd.DataFrame(
        {
            "time_s": [0.0, 0.02],
            "mbdet_params_crc": [7, 7],
            "mbdet_q": [0.1, 0.2],
            "fused_mb_params_crc": [7, 7],
            "driver_reaction": ["none", "noticed"],
        }
    )
    assert rec_mod._numeric_columns(trace) == ["mbdet_q", "driver_reaction"]


def test_groups_of_the_new_columns():
    g = rec_mod.timeline_group
    assert g("seqdet_score") == g("seqdet_peak_threshold") == g("seqdet_warning") == "detector"
    assert g("assist_engine_cut") == g("assist_warnings") == "assist"
    assert g("driver_reaction") == "driver"
    assert rec_mod.detector_names(["x", "seqdet_decided", "mb_decided"]) == ["seqdet", "mb"]


def test_events_of_warnings_reactions_and_the_brake_assist():
    events = rec_mod.trace_events(review_trace())
    texts = [e[2] for e in events]
    t = review_trace()["time_s"].to_numpy()
    warn = [e for e in events if e[2].startswith("seqdet: UA warning")]
    assert len(warn) == 1 and warn[0][1] == "WARN"
    assert "score 0.90" in warn[0][2] and f"about {t[warn[0][0]] - 0.1:.2f} s" in warn[0][2]
    assert "driver reaction normal -> noticed" in texts
    assert "driver reaction noticed -> braking" in texts
    cut = [e for e in events if "engine cut" in e[2]]
    back = [e for e in events if "engine reconnected" in e[2]]
    assert [t[e[0]] for e in cut] == pytest.approx([1.2]) and [t[e[0]] for e in back] == [
        pytest.approx(1.7)
    ]
    assert "brake assist: extra braking on" in texts and "brake assist: extra braking off" in texts
    assert not any("pull-off" in x for x in texts)
    # Without the columns, none of these events.
    plain = [e[2] for e in rec_mod.trace_events(make_trace())]
    assert not any(("seqdet" in x) or ("assist" in x) or ("reaction" in x) for x in plain)


def test_ego_label_shows_ua_magnitude_and_a_held_warning():
    trace = review_trace()
    labels = rec_mod.ego_labels(trace, "ego")
    t = trace["time_s"].to_numpy()
    assert labels[0] == "ego"
    assert labels[np.argmin(np.abs(t - 1.1))] == "ego | UA 0.30"
    assert labels[np.argmin(np.abs(t - 1.5))] == "ego | UA 0.30 | WARNING"
    assert labels[np.argmin(np.abs(t - 2.1))] == "ego | WARNING"  # held 1 s after 1.18 s
    assert labels[np.argmin(np.abs(t - 2.3))] == "ego"


@pytest.fixture(scope="module")
def reviewed(tmp_path_factory):
    road = RingRoad()
    trace = review_trace()
    path = tmp_path_factory.mktemp("review") / "review.rrd"
    record_episode(path, road, trace, make_vehicles(road), episode_name="review")
    return path, trace


def test_detector_outputs_are_logged_where_it_decided(reviewed):
    path, trace = reviewed
    decided = trace["seqdet_decided"].to_numpy(bool)
    times, score = column(path, "/timeline/detector/seqdet_score", "Scalars:scalars")
    ns = np.round(trace["time_s"].to_numpy()[decided] * 1e9).astype(np.int64)
    np.testing.assert_array_equal(times, ns)
    np.testing.assert_array_equal([v[0] for v in score], trace["seqdet_score"][decided])
    # Thresholds on every row (a line), the reaction as its code.
    times, _ = column(path, "/timeline/detector/seqdet_peak_threshold", "Scalars:scalars")
    assert len(times) == len(trace)
    _, codes = column(path, "/timeline/driver/driver_reaction", "Scalars:scalars")
    expected = trace["driver_reaction"].map(rec_mod.REACTION_CODES).to_numpy(float)
    np.testing.assert_array_equal([v[0] for v in codes], expected)


def test_ego_labels_and_legend_are_in_the_file(reviewed):
    path, trace = reviewed
    times, labels = column(path, rec_mod.ego_entity("ego"), "Boxes3D:labels")
    shown = [lab[0] for lab in labels]
    assert shown[0] == "ego" and "ego | UA 0.30" in shown and "ego | UA 0.30 | WARNING" in shown
    # Sent only where the label changes.
    assert len(shown) == len(set(zip(times.tolist(), shown, strict=True))) < 10
    text = static_value(path, "/legend", "TextDocument:text")[0]
    assert "uphill" in text and "downhill" in text and "8 %" in text


def test_headline_plots_include_the_detector_beside_the_fault_label():
    trace = review_trace()
    views = rec_mod._headline_views(rec_mod._numeric_columns(trace), end_s=4.0)
    names = [str(v.name) for v in views]
    assert any("UA detector: seqdet" in n for n in names)
    assert any("Brake assist" in n for n in names)
    # Without a detector or assist columns, no such plots.
    plain = [str(v.name) for v in rec_mod._headline_views(list(make_trace().columns), 4.0)]
    assert not any(("detector" in n) or ("assist" in n) for n in plain)
