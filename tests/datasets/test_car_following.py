"""The car-following set of section 2.2 / 2.5.1: counts, data card, reproducibility, labels."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ua_sumo.datasets.car_following import CarFollowingParams, lead_segment, run_car
from ua_sumo.drivers.lead_traces import epa_cycle
from ua_sumo.experiment import main
from ua_sumo.faults.config import FaultConfig
from ua_sumo.sensors.suite import SensorParams

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"


def _run(config: str, out: Path, *extra: str) -> None:
    assert main([str(EXPERIMENTS / config), "--no-progress", "--out", str(out), *extra]) == 0


def _episode_files(out: Path) -> list[Path]:
    return sorted((out / "episodes").glob("*.parquet"))


def _rngs(seed: int) -> list[np.random.Generator]:
    return [np.random.default_rng(seed + k) for k in range(3)]


@pytest.fixture(scope="module")
def small_independent(tmp_path_factory):
    """The independent-errors config, scaled down: 3 cars x 40 points, more UA blocks."""
    out = tmp_path_factory.mktemp("cf") / "a"
    args = (
        "--episodes",
        "3",
        "--workers",
        "2",
        "--set",
        "car_following.points=40",
        "--set",
        "faults.block_probability=0.2",
    )
    _run("car_following_independent.toml", out, *args)
    return out, args


def test_scaled_set_has_its_counts_and_the_card_agrees(small_independent):
    out, _ = small_independent
    frames = [pd.read_parquet(p) for p in _episode_files(out) if "oversampled" not in p.name]
    assert len(frames) == 3 and all(len(f) == 40 for f in frames)
    card = json.loads((out / "datacard.json").read_text())
    assert card["trials"] == 3 and card["time_points"] == 120 and card["drivers"] == 3
    assert card["sampling_interval_s"] == 1.0
    assert card["lead_sources"] == {"hwfet": 1, "udds": 1, "synthetic": 1}
    events = sum(f.loc[f["ua_active"], "fault_event_id"].nunique() for f in frames)
    assert events > 0 and card["ua_events"] == events
    assert card["ua_points"] == sum(int(f["ua_active"].sum()) for f in frames)
    assert card["split_units"] == ["trial_id", "driver_id"]
    md = (out / "DATACARD.md").read_text()
    assert (
        f"| UA events | {events} |" in md and "| `meas_long_accel_mps2` | float64 | m/s^2 |" in md
    )
    # 1-s points at 50 Hz: 50 oversampled samples per point and channel, the last the point's.
    os_frame = pd.read_parquet(out / "episodes" / "ep0000.oversampled.parquet")
    assert len(os_frame) == 40 and "long_accel_mps2_os49" in os_frame
    np.testing.assert_array_equal(
        os_frame["long_accel_mps2_os49"].to_numpy(), frames[0]["meas_long_accel_mps2"].to_numpy()
    )


def test_same_seed_gives_identical_files(small_independent, tmp_path):
    out, args = small_independent
    again = tmp_path / "b"
    _run("car_following_independent.toml", again, *args[:2], "--workers", "1", *args[4:])
    first, second = _episode_files(out), _episode_files(again)
    assert [p.name for p in first] == [p.name for p in second] and len(first) == 6
    for a, b in zip(first, second, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
    assert (out / "datacard.json").read_bytes() == (again / "datacard.json").read_bytes()


def test_labels_are_consistent_with_the_pedals(small_independent):
    out, _ = small_independent
    for path in _episode_files(out):
        if "oversampled" in path.name:
            continue
        f = pd.read_parquet(path)
        free = ~f["ua_active"]
        np.testing.assert_array_equal(f.loc[free, "accel_pedal"], f.loc[free, "accel_pedal_cmd"])
        assert (f.loc[free, "fault_event_id"] == -1).all()
        # 1-s blocks on the 1-s grid: a UA point carries the error over its whole interval.
        ua = f[f["ua_active"]]
        assert (ua["ua_active_fraction"] == 1.0).all()
        expected = np.minimum(ua["accel_pedal_cmd"] + ua["ua_gp_error"], 1.0)
        np.testing.assert_allclose(ua["accel_pedal"], expected, rtol=0, atol=1e-12)
        assert (ua["time_s"] > 5.0).all()  # faults.start_s


def test_combined_fault_loses_the_brake_and_the_driver_hesitates(tmp_path):
    out = tmp_path / "c"
    # Four cars: a 1.5-s hesitation spans two 1-s points only in some of them (and the gentler
    # normal driving of issue 9 presses the brake hard enough to set the fault off less often).
    _run(
        "car_following_combined.toml",
        out,
        "--episodes",
        "4",
        "--workers",
        "1",
        "--set",
        "car_following.points=90",
        "--set",
        "faults.combined_trigger_probability=1.0",
        "--set",
        'car_following.lead_traces=["udds"]',
    )
    f = pd.concat(pd.read_parquet(p) for p in _episode_files(out) if "oversampled" not in p.name)
    ua = f[f["ua_active"]]
    assert len(ua) > 0 and set(ua["fault_kind"]) == {"combined"}
    lost = f["brake_effectiveness"] == 0.0
    assert lost.any() and (f.loc[lost, "brake_torque_nm"] == 0.0).all()
    # Fig. 2.8: one second into the hesitation the driver's foot is off both pedals (released
    # with the 0.15-s pedal lag: exp(-1 / 0.15) of the pedal remains).
    phase = f["combined_phase"]
    hesitating = (phase == "hesitation") & (phase.shift() == "hesitation")
    assert hesitating.any()
    assert (f.loc[hesitating, "brake_pedal_cmd"] < 2e-3).all()
    assert (f.loc[hesitating, "accel_pedal_cmd"] < 2e-3).all()


def test_epa_window_replays_the_cycle():
    rng = np.random.default_rng(3)
    seg = lead_segment("hwfet", 330.0, rng)
    cycle = epa_cycle("hwfet")
    assert 0 <= seg.offset_s <= cycle.duration_s - 330 and seg.offset_s == int(seg.offset_s)
    t = np.arange(0.0, 331.0)
    np.testing.assert_allclose(seg.speed_mps(t), cycle.speed_mps[int(seg.offset_s) :][:331])
    # Position is the integral of the speed (trapezoidal on the 1 Hz samples).
    v = seg.speed_mps(t)
    np.testing.assert_allclose(seg.position_m(t)[-1], np.trapezoid(v, t), rtol=1e-12)
    with pytest.raises(ValueError, match="unknown lead source 'i880'"):
        lead_segment("i880", 330.0, rng)
    with pytest.raises(ValueError, match="shorter than 900 s"):
        lead_segment("hwfet", 900.0, rng)


def test_automatic_driver_follows_the_lead_and_ua_accelerates_the_car():
    p = CarFollowingParams(points=120, lead_traces=("hwfet",))
    base = run_car(p, FaultConfig(), SensorParams(), 0, *_rngs(7))
    f = base.points
    assert base.collisions == 0 and f["gap_m"].min() > 5.0
    # Speed tracking on the freeway cycle: within 1 m/s of the lead on average.
    assert (f["speed_mps"] - f["lead_speed_mps"]).abs().mean() < 1.0
    # Safe distance (rule a, one car length per 10 mph) is kept to within a few metres.
    safe = 4.5 * f["speed_mps"] / 4.4704
    assert (f["gap_m"] > 0.7 * safe).all()
    ua = FaultConfig(
        kind="ua_blocks",
        block_s=1.0,
        block_probability=0.1,
        start_s=20.0,
        magnitude_min=0.4,
        magnitude_max=0.5,
    )
    faulty = run_car(p, ua, SensorParams(), 0, *_rngs(7)).points
    on = faulty["ua_active"].to_numpy()
    assert on.sum() >= 3
    # Same seeds: identical until the first error; more acceleration during it.
    first = int(np.flatnonzero(on)[0])
    np.testing.assert_array_equal(faulty["speed_mps"][:first], f["speed_mps"][:first])
    # The first error meets the same state in both runs (later ones do not: the runs diverge):
    # 0.4-0.5 of extra pedal for 1 s at 20 m/s: the car gains speed over the block (measured:
    # +0.37 m/s, and +0.32 m/s^2 at the point, which comes just after the driver released the
    # brake that it now uses to stay on its reference, with the engine still spooling up).
    assert faulty["speed_mps"][first] - f["speed_mps"][first] > 0.25
    assert faulty["accel_mps2"][first] - f["accel_mps2"][first] > 0.2


def test_bad_car_following_config_is_named(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[experiment]\nkind = "car_following"\n[car_following]\nlead_traces = ["i880"]\n'
    )
    assert main(["run", str(bad)]) == 2
    assert "unknown lead trace 'i880'" in capsys.readouterr().err
    bad.write_text("[car_following]\nsample_interval_s = 0.03\n")
    assert main(["run", str(bad)]) == 2
    assert "not a whole number" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize(
    "config", ["car_following_independent.toml", "car_following_combined.toml"]
)
def test_full_car_following_sets_have_90_cars_of_330_points(tmp_path, config):
    out = tmp_path / "full"
    _run(config, out)
    card = json.loads((out / "datacard.json").read_text())
    assert card["trials"] == 90 and card["time_points"] == 90 * 330
    assert card["time_points_per_trial"] == {"min": 330, "max": 330}
    assert card["lead_sources"] == {"hwfet": 30, "synthetic": 30, "udds": 30}
    # About Table 2.4/2.5's rate of 2.5 / 1.8 errors per car.
    assert 1.0 < card["ua_events"] / 90 < 4.0
