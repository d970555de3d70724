"""The SUMO data sets of section 2.3 and 2.5.2: split units, 3-s UA runs, card, identical files."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ua_sumo.drivers.population import draw_humans
from ua_sumo.experiment import ExperimentConfig, episode_for, main, resolve_config

pytestmark = pytest.mark.sumo

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
STEP_S = 0.02


def _traces(out: Path) -> list[pd.DataFrame]:
    files = sorted((out / "episodes").glob("ep[0-9][0-9][0-9][0-9].parquet"))
    return [pd.read_parquet(p) for p in files]


def _ua_runs(flags: np.ndarray) -> list[tuple[int, int]]:
    padded = np.concatenate([[0], flags.astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2], edges[1::2] - edges[::2], strict=True))


SMALL = (
    "--episodes",
    "4",
    "--set",
    "experiment.trials_per_driver=2",
    "--duration",
    "9",
    "--set",
    "faults.start_s=1.0",
    "--set",
    "faults.block_probability=0.5",
    "--set",
    "traffic.density_veh_per_km_lane=4",
    "--no-progress",
)


@pytest.fixture(scope="module")
def small_simulator(tmp_path_factory):
    """The simulator config scaled down: 4 trials by 2 drivers, 9-s episodes."""
    out = tmp_path_factory.mktemp("sim") / "a"
    config = str(EXPERIMENTS / "simulator.toml")
    assert main([config, *SMALL, "--workers", "2", "--out", str(out)]) == 0
    return out


def test_scaled_simulator_set_keeps_trial_driver_and_road(small_simulator):
    traces = _traces(small_simulator)
    assert len(traces) == 4 and all(len(t) == round(9 / STEP_S) for t in traces)
    for i, t in enumerate(traces):
        assert (t["trial_id"] == i).all() and (t["driver_id"] == i // 2).all()
        assert (t["road"] == ["oval_climb", "twisty_rolling", "flat_hill"][i % 3]).all()
    card = json.loads((small_simulator / "datacard.json").read_text())
    assert card["trials"] == 4 and card["drivers"] == 2 and card["time_points"] == 4 * 450
    assert card["sampling_interval_s"] == STEP_S
    assert card["roads"] == {"flat_hill": 1, "oval_climb": 2, "twisty_rolling": 1}
    assert card["split_units"] == ["trial_id", "driver_id", "road"]
    events = sum(t.loc[t["ua_active"], "fault_event_id"].nunique() for t in traces)
    assert events > 0 and card["ua_events"] == events
    assert card["files"] == {"traces": 4, "oversampled": 4}
    # The oversampled channels beside each trace: one row per step, 10 samples per channel.
    over = pd.read_parquet(small_simulator / "episodes" / "ep0002.oversampled.parquet")
    assert len(over) == 450 and "long_accel_mps2_os9" in over
    np.testing.assert_array_equal(over["time_s"], traces[2]["time_s"])


def test_ua_runs_last_whole_3s_blocks_and_fault_free_pedals_pass(small_simulator):
    n_runs = 0
    for t in _traces(small_simulator):
        ua = t["ua_active"].to_numpy()
        for start, length in _ua_runs(ua):
            if start + length == len(t) and t["collision"].iloc[-1]:
                continue  # an episode cut short by a contact ends its last run early
            assert length % 150 == 0, (start, length)
            onset = t["time_s"].iloc[start] - STEP_S  # the step's start time
            assert (onset - 1.0) / 3.0 == pytest.approx(round((onset - 1.0) / 3.0), abs=1e-6)
            n_runs += 1
        free = ~ua
        np.testing.assert_array_equal(t.loc[free, "accel_pedal"], t.loc[free, "accel_pedal_cmd"])
        on = t[ua]
        np.testing.assert_allclose(
            on["accel_pedal"], np.minimum(on["accel_pedal_cmd"] + on["ua_gp_error"], 1.0), atol=0
        )
    assert n_runs >= 2


def test_same_seed_gives_identical_files(small_simulator, tmp_path):
    again = tmp_path / "b"
    assert (
        main([str(EXPERIMENTS / "simulator.toml"), *SMALL, "--workers", "1", "--out", str(again)])
        == 0
    )
    names = sorted(p.name for p in (small_simulator / "episodes").glob("*.parquet"))
    assert names == sorted(p.name for p in (again / "episodes").glob("*.parquet"))
    for name in names:
        a = (small_simulator / "episodes" / name).read_bytes()
        assert a == (again / "episodes" / name).read_bytes(), name


def test_frequent_style_maps_drivers_to_frequent_population_members():
    cfg = resolve_config(EXPERIMENTS / "normal_frequent.toml")
    humans = draw_humans(cfg.episode.driver_population_seed, 80)
    picked = [episode_for(cfg, i)[0].driver_index for i in range(cfg.experiment.episodes)]
    assert all(humans[k].style.value == "frequent" for k in picked)
    per_driver = [picked[i] for i in range(0, cfg.experiment.episodes, 3)]
    assert len(set(per_driver)) == 8 and picked == sorted(picked)
    assert cfg.faults.kind == "none"


@pytest.mark.parametrize("name", ["no_pedal", "brake_pressed", "gas_increasing"])
def test_condition_configs_name_their_fault(name):
    cfg = resolve_config(EXPERIMENTS / f"condition_{name}.toml")
    assert cfg.faults.kind == name and cfg.faults.square_amplitude == 0.5
    assert cfg.experiment.trials_per_driver == 3 and cfg.episode.keep_oversampled


def test_mapping_errors_are_named(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[experiment]\nroads = ["ring"]\n')
    assert main(["run", str(bad)]) == 2
    assert "unknown road 'ring' in experiment.roads" in capsys.readouterr().err
    bad.write_text('[experiment]\ndriver_style = "frequent"\n')
    assert main(["run", str(bad)]) == 2
    assert "driver_style needs experiment.trials_per_driver" in capsys.readouterr().err
    # Without trials_per_driver an episode is what [episode] says, with no split columns.
    assert episode_for(ExperimentConfig(), 3) == (ExperimentConfig().episode, {})


@pytest.mark.slow
def test_full_simulator_set_has_120_trials_by_20_drivers(tmp_path):
    out = tmp_path / "full"
    assert main([str(EXPERIMENTS / "simulator.toml"), "--no-progress", "--out", str(out)]) == 0
    card = json.loads((out / "datacard.json").read_text())
    assert card["trials"] == 120 and card["drivers"] == 20
    assert card["roads"] == {"flat_hill": 40, "oval_climb": 40, "twisty_rolling": 40}
    traces = _traces(out)
    assert all(t["driver_id"].nunique() == 1 for t in traces)
    assert pd.Series([t["driver_id"].iloc[0] for t in traces]).value_counts().eq(6).all()
    assert card["ua_events"] > 120
