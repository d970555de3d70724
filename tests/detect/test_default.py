"""The shipped detector: its files, its loader, and that it finds UA on a drive it never saw."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ua_sumo.detect.default import (
    WEIGHT_FILES,
    default_sequential_detector,
    default_weights_dir,
    load_default,
)
from ua_sumo.detect.metrics import event_score
from ua_sumo.detect.online import SequentialUADetector, detect_trace
from ua_sumo.detect.synthetic import ScriptedDrive, scripted_drive

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_files_are_small_and_listed_as_package_data():
    folder = default_weights_dir()
    for name in (*WEIGHT_FILES, "CARD.md"):
        path = folder / name
        assert path.is_file(), name
        assert path.stat().st_size < 200_000, name
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = cfg["tool"]["setuptools"]["package-data"]["ua_sumo.detect"]
    assert {f"default/{n}" for n in (*WEIGHT_FILES, "CARD.md")} <= set(listed)


def test_card_says_what_made_the_weights():
    model, card = load_default()
    assert card["rows_per_point"] * card["row_interval_s"] == pytest.approx(
        model.features.point_interval_s
    )
    assert card["commit"] and card["command"].startswith("python -m ua_sumo.detect.train")
    assert card["data_run"]["experiment"] == "simulator"
    text = (default_weights_dir() / "CARD.md").read_text()
    assert card["command"] in text and str(card["seed"]) in text
    assert set(card["thresholds"]) >= {"rise", "peak"}
    assert model.peak.threshold == card["thresholds"]["peak"]

    def not_json(name: str):
        raise AssertionError(f"card.json holds {name}, which JSON has not")

    json.loads((default_weights_dir() / "card.json").read_text(), parse_constant=not_json)


def test_detector_from_the_shipped_weights_or_a_folder(tmp_path):
    det = default_sequential_detector(name="shipped")
    assert isinstance(det, SequentialUADetector)
    assert det.name == "shipped" and det.columns[0].name == "shipped_decided"
    assert det.steps_per_point * 0.02 == pytest.approx(det.model.features.point_interval_s)
    # The same files from a folder give the same weights.
    for name in (*WEIGHT_FILES, "CARD.md"):
        (tmp_path / name).write_bytes((default_weights_dir() / name).read_bytes())
    again = default_sequential_detector(str(tmp_path))
    for a, b in zip(det.model.peak.weights, again.model.peak.weights, strict=True):
        assert np.array_equal(a, b)
    with pytest.raises(FileNotFoundError, match="model.pt"):
        default_sequential_detector(str(tmp_path / "none"))
    with pytest.raises(ValueError, match="whole number"):
        default_sequential_detector(step_s=0.03)
    card = json.loads((tmp_path / "card.json").read_text())
    card["row_interval_s"] = 0.01
    (tmp_path / "card.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="trained on 0.01-s rows"):
        default_sequential_detector(str(tmp_path), step_s=0.02)


def test_shipped_detector_online_equals_offline():
    """A scripted 40-s drive (no SUMO) through the detector step by step and offline."""
    readings: list = []
    frame, over = scripted_drive(ScriptedDrive(duration_s=40.0), seed=900, readings=readings)
    det = default_sequential_detector()
    det.reset(np.random.default_rng(0))
    online = [det.step(r, None, {}).values for r in readings]
    offline = detect_trace(frame, over, det.model, steps_per_point=det.steps_per_point)
    assert list(offline.columns) == [c.name for c in det.columns]
    for key in offline.columns:
        got = np.array([row[key] for row in online], dtype=float)
        np.testing.assert_array_equal(got, offline[key].to_numpy(dtype=float), err_msg=key)
    # The residual stage is used and the scores are not constant.
    assert det.model.expected is not None
    assert offline["seqdet_rise_score"].notna().any()


def _episode(fault_kind: str):
    """A 30-s SUMO episode of the default experiment's kind (oval_climb, human driver, full
    vehicle) with strong UA pedal blocks, the shipped detector online."""
    from ua_sumo.detect.config import DetectorConfig
    from ua_sumo.faults.config import FaultConfig
    from ua_sumo.sim.episode import EpisodeParams, EpisodeSeeds, run_episode
    from ua_sumo.sim.sumo_world import SumoParams
    from ua_sumo.sim.traffic import TrafficParams

    faults = FaultConfig(kind=fault_kind, block_probability=0.5, magnitude_min=0.35,
                         magnitude_max=0.5)  # fmt: skip
    out = run_episode(
        EpisodeParams(road="oval_climb", duration_s=30.0, plant="vehicle", driver="human"),
        TrafficParams(), SumoParams(), EpisodeSeeds.spawn(np.random.SeedSequence(31)),
        faults=faults, detectors=DetectorConfig(kinds=("sequential",)),
    )  # fmt: skip
    return out.trace


def test_shipped_detector_finds_strong_ua_in_a_sumo_episode():
    trace = _episode("ua_blocks")
    ua = trace["ua_active"].to_numpy(bool)
    warn = trace["seqdet_warning"].to_numpy(bool)
    assert ua.any()
    # Errors at the points the detector decides about (0.1 s), as section 2.5 counts them.
    decided = trace["seqdet_decided"].to_numpy(bool)
    pt = trace["seqdet_point_time_s"].to_numpy()[decided]
    t = trace["time_s"].to_numpy()
    ua_at = ua[np.searchsorted(t, pt - 1e-9)]
    ev = event_score(ua_at, warn[decided])
    assert ev.n_error >= 2
    assert ev.n_detected >= 0.5 * ev.n_error
    # The same episode without the fault: fewer warnings than errors found with it.
    plain = _episode("none")
    assert plain["seqdet_warning"].sum() < ev.n_detected


def test_second_path_finds_sustained_modest_ua_while_the_gas_is_held(monkeypatch):
    """Full vehicle, gas held at 0.3 for 60 s, UA blocks of GP_err 0.08-0.15 (the cascade's
    misses: modest, while the gas is pressed): the shipped networks with the second path on
    (``_with_path``) warn about most errors, online as offline; with the path flipped off those
    warnings go."""
    from dataclasses import replace

    from ua_sumo.detect import synthetic

    model = _with_path(load_default()[0])
    assert model.chain.cusum_drift_mps2 is not None
    monkeypatch.setattr(synthetic, "_pedal_program", lambda rng, n: (np.full(n, 0.3), np.zeros(n)))
    drive = ScriptedDrive(duration_s=60.0, block_probability=0.35, magnitude_min=0.08,
                          magnitude_max=0.15)  # fmt: skip
    readings: list = []
    frame, over = scripted_drive(drive, seed=1, readings=readings)
    assert np.median(frame["meas_accel_pedal"]) == pytest.approx(0.3)  # the held gas
    off_model = replace(model, chain=replace(model.chain, cusum_drift_mps2=None))
    t = frame["time_s"].to_numpy()
    counts = {}
    for label, m in (("on", model), ("off", off_model)):
        d = detect_trace(frame, over, m, steps_per_point=5)
        dec = d["seqdet_decided"].to_numpy(bool)
        at = np.searchsorted(t, d["seqdet_point_time_s"].to_numpy()[dec] - 1e-9)
        ua = frame["ua_active"].to_numpy(bool)[at]
        warn = d["seqdet_warning"].to_numpy(bool)[dec]
        counts[label] = event_score(ua, warn)
        if label == "on":
            on = d
            # Every warning inside an error came from the second path.
            assert d["seqdet_cusum_alarm"].to_numpy(bool)[dec][warn & ua].all()
    assert counts["on"].n_error >= 4
    assert counts["on"].n_detected >= counts["on"].n_error - 1
    assert counts["off"].n_detected <= counts["on"].n_detected - 3
    # Online, step by step, the same columns as offline.
    det = SequentialUADetector(model, steps_per_point=5)
    det.reset(np.random.default_rng(0))
    online = [det.step(r, None, {}).values for r in readings]
    for key in ("seqdet_warning", "seqdet_cusum", "seqdet_cusum_alarm"):
        got = np.array([row[key] for row in online], dtype=float)
        np.testing.assert_array_equal(got, on[key].to_numpy(dtype=float), err_msg=key)


def _with_path(model):
    """The shipped networks with the second path on: the shipped setting where it is on,
    else the one the card's command with ``--cusum event`` chooses on the same validation
    trials (drift 0.05 m/s^2, h 0.34145 m/s, no gas gate, the brake gate)."""
    from dataclasses import replace

    if model.chain.cusum_drift_mps2 is not None:
        return model
    return replace(model, chain=replace(model.chain, cusum_drift_mps2=0.05, cusum_h_mps=0.34145,
                                        cusum_gas_min=None))  # fmt: skip


def test_second_path_gives_no_false_alarm_while_braking_with_a_weak_brake(monkeypatch):
    """Full vehicle, brake at half its torque (eq. 2.15) all drive long, no UA: 5-8 s on the
    gas, then 3-5 s of gentle braking (BP 0.1-0.25), again. The weak brake decelerates less
    than the pedals imply, a positive residual for as long as the driver brakes: with the
    brake gate the path is silent while braking (and 0.5 s after), flipped off it alarms there
    and its false warnings come back."""
    from dataclasses import replace

    from ua_sumo.detect import synthetic
    from ua_sumo.faults.config import FaultConfig, build_fault

    def program(rng, n):
        gas, brake = np.zeros(n), np.zeros(n)
        k = 0
        while k < n:
            a, b = int(rng.uniform(5, 8) / 0.02), int(rng.uniform(3, 5) / 0.02)
            gas[k : k + a] = rng.uniform(0.3, 0.45)
            brake[k + a : k + a + b] = rng.uniform(0.1, 0.25)
            k += a + b
        return gas, brake

    weak = FaultConfig(kind="weak_brake", brake_effectiveness=0.5)
    monkeypatch.setattr(synthetic, "_pedal_program", program)
    monkeypatch.setattr(
        synthetic, "build_fault", lambda cfg, horizon_s: build_fault(weak, horizon_s)
    )
    frame, over = scripted_drive(ScriptedDrive(duration_s=60.0, ua=False), seed=4)
    assert not frame["ua_active"].any() and (frame["brake_effectiveness"] == 0.5).all()
    t = frame["time_s"].to_numpy()
    braked = np.full(len(t), -np.inf)  # time of the last step with the brake pressed
    pressed = frame["meas_brake_pedal"].to_numpy() > 0.02
    braked[pressed] = t[pressed]
    since = t - np.maximum.accumulate(braked)
    model = _with_path(load_default()[0])
    assert model.chain.cusum_brake_max == 0.02
    counts = {}
    for label, m in (
        ("gate", model),
        ("flipped", replace(model, chain=replace(model.chain, cusum_brake_max=None))),
        ("no path", replace(model, chain=replace(model.chain, cusum_drift_mps2=None))),
    ):
        d = detect_trace(frame, over, m, steps_per_point=5)
        dec = d["seqdet_decided"].to_numpy(bool)
        at = np.searchsorted(t, d["seqdet_point_time_s"].to_numpy()[dec] - 1e-9)
        braking = since[at] <= 0.5
        alarm = d["seqdet_cusum_alarm"].to_numpy(bool)[dec]
        warn = d["seqdet_warning"].to_numpy(bool)[dec]
        counts[label] = (int((alarm & braking).sum()), int((warn & braking).sum()))
        assert braking.sum() > 150  # 0.1-s points while braking: most of a third of the drive
    assert counts["gate"][0] == 0 and counts["gate"][1] <= counts["no path"][1]
    assert counts["flipped"][0] >= 50
    assert counts["flipped"][1] >= counts["no path"][1] + 5
