"""The [detector] and [mitigation] tables: validation up front and the episode summary's
detection counts."""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from ua_sumo.config import ConfigError
from ua_sumo.detect.default import default_weights_dir
from ua_sumo.experiment.config import config_differences, resolve_config
from ua_sumo.experiment.worker import detections

STEP = 0.02


def _trace(n: int, ua_spans, warn_steps) -> pd.DataFrame:
    t = np.arange(n) * STEP
    ua = np.zeros(n, dtype=bool)
    event = np.full(n, -1, dtype=np.int32)
    for k, (a, b) in enumerate(ua_spans):
        ua[a:b] = True
        event[a:b] = k
    warn = np.zeros(n, dtype=bool)
    warn[list(warn_steps)] = True
    return pd.DataFrame(
        {"time_s": t, "ua_active": ua, "fault_event_id": event, "seqdet_warning": warn}
    )


def test_detections_count_events_delays_and_false_alarms():
    # 60 s; UA events at 10-13 s and 40-43 s. Warnings: 0.5 s after the first onset (two
    # steps long: one warning), none in the second event, one inside the 1-s grace after the
    # second (counts as its detection), and two in normal driving (one two steps long).
    n = 3000
    trace = _trace(
        n,
        [(500, 650), (2000, 2150)],
        [525, 526, 2180, 100, 1200, 1201],
    )
    out = detections(trace, STEP, grace_s=1.0)
    assert out["seqdet_detected"] == 2
    assert out["seqdet_reaction_s"] == pytest.approx((0.5 + 3.6) / 2, abs=1e-9)
    assert out["seqdet_false_alarms"] == 2
    # normal time: 60 s minus two events of 3 s + 1 s grace each (both ends inclusive)
    normal_steps = n - 2 * (150 + 50)
    assert out["normal_driving_h"] == pytest.approx(normal_steps * STEP / 3600, rel=1e-3)
    assert out["seqdet_false_alarms_per_h"] == pytest.approx(2 / out["normal_driving_h"])


def test_detections_without_detector_columns_adds_nothing():
    trace = _trace(100, [(10, 20)], []).drop(columns="seqdet_warning")
    assert detections(trace, STEP) == {}


def test_missed_event_has_no_reaction_time():
    out = detections(_trace(500, [(100, 200)], [400]), STEP, grace_s=1.0)
    assert out["seqdet_detected"] == 0
    assert np.isnan(out["seqdet_reaction_s"])
    assert out["seqdet_false_alarms"] == 1


@pytest.mark.parametrize(
    ("overrides", "names"),
    [
        (["detector.kinds=['magic']"], "detector.kinds"),
        (["detector.kinds=['sequential', 'sequential']"], "twice"),
        (["detector.kinds=[]", "mitigation.kind=brake_assist"], "detector.kinds is empty"),
        (
            ["detector.kinds=['sequential']", "detector.sequential_weights=no/such/dir"],
            "detector.sequential_weights",
        ),
        (
            [
                "detector.kinds=['sequential']",
                "mitigation.kind=brake_assist",
                "mitigation.brake_assist.detector=mbdet",
            ],
            "mitigation.brake_assist.detector",
        ),
        (
            ["experiment.kind=car_following", "detector.kinds=['sequential']"],
            "car-following",
        ),
    ],
)
def test_bad_detector_and_mitigation_tables_are_refused_by_name(overrides, names):
    with pytest.raises(ConfigError, match=names):
        resolve_config(None, overrides)


def test_brake_assist_watching_a_configured_detector_is_accepted():
    config = resolve_config(
        None,
        [
            "detector.kinds=['sequential']",
            "mitigation.kind=brake_assist",
            "mitigation.brake_assist.detector=seqdet",
        ],
    )
    assert config.mitigation.brake_assist.detector == "seqdet"


def test_the_weights_a_detector_loads_are_in_the_fingerprint(tmp_path):
    # Retrained weights behind the same config are another experiment: an output folder of
    # the old weights must not take episodes of the new ones (the store compares fingerprints).
    shipped = default_weights_dir()
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        shutil.copytree(shipped, d)
    (b / "card.json").write_text((b / "card.json").read_text() + " ")

    def of(weights: str):
        return resolve_config(
            None, ["detector.kinds=['sequential']", f"detector.sequential_weights={weights}"]
        )

    def digest(config) -> str:
        return config.trace_config()["detector"]["weights_digest"]

    assert digest(of(str(a))) == digest(resolve_config(None))  # the same bytes
    assert digest(of(str(b))) != digest(of(str(a)))
    # Same config text, other weights in the folder: another fingerprint.
    before = of(str(b)).fingerprint()
    (b / "model.pt").write_bytes((a / "model.pt").read_bytes() + b"\0")
    assert of(str(b)).fingerprint() != before
    assert "detector.weights_digest" in config_differences(
        of(str(a)).trace_config(), of(str(b)).trace_config()
    )
    # The fused detector loads the shipped cascade; the model-based one loads no weights.
    fused = resolve_config(None, ["detector.kinds=['fused']"]).trace_config()["detector"]
    assert fused["weights_digest"] == digest(of(str(a)))
    none = resolve_config(None, ["detector.kinds=['model_based']"]).trace_config()
    assert "weights_digest" not in none["detector"]


@pytest.mark.sumo
def test_mitigation_table_reaches_the_loop():
    """The same episode with and without ``mitigation.kind = brake_assist``: with it the
    shipped detector's warnings cut the engine (the trace says so, and the throttle plate
    closes within a second of each cut while the plain car's stays open); without it there
    are no assist columns. (The car does not end slower here: the cut hides the UA from the
    driver, who notices it only without the assist; the stop-sign study measures that.)"""
    from ua_sumo.experiment.plan import episode_for, seeds_of
    from ua_sumo.sim.episode import run_episode

    base = [
        "episode.duration_s=14",
        "faults.start_s=1",
        "faults.block_probability=1.0",
        "faults.magnitude_min=0.45",
        "faults.magnitude_max=0.5",
        "traffic.density_veh_per_km_lane=2",
    ]
    runs = {}
    for kind in ("none", "brake_assist"):
        config = resolve_config(None, [*base, f"mitigation.kind={kind}"])
        params, _ = episode_for(config, 0)
        runs[kind] = run_episode(
            params,
            config.traffic,
            config.sumo,
            seeds_of(config, 0),
            faults=config.faults,
            sensors=config.sensors,
            detectors=config.detector,
            mitigation=config.mitigation,
        ).trace
    plain, assisted = runs["none"], runs["brake_assist"]
    assert "assist_engine_cut" not in plain
    assert plain["seqdet_warning"].any()
    cut = assisted["assist_engine_cut"].to_numpy(dtype=bool)
    assert cut.mean() > 0.1
    # Before the first warning the two runs are the same car.
    first = int(np.flatnonzero(assisted["seqdet_warning"].to_numpy(dtype=bool))[0])
    np.testing.assert_allclose(
        plain["speed_mps"].to_numpy()[:first], assisted["speed_mps"].to_numpy()[:first]
    )
    starts = np.flatnonzero(np.diff(np.concatenate(([0], cut.astype(np.int8)))) == 1)
    settled = np.zeros_like(cut)
    for a in starts:
        run_end = a + int(np.argmin(cut[a:])) if not cut[a:].all() else len(cut)
        settled[a + 50 : run_end] = True  # 1 s after the cut began (throttle lag)
    assert settled.sum() > 50
    assert assisted["throttle"].to_numpy()[settled].max() < 0.01
    assert plain["throttle"].to_numpy()[settled].min() > 0.2
