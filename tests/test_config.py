"""Strict TOML configs: typos and wrong types are refused with the key named."""

import pytest

from ua_sumo.config import ConfigError, from_mapping, load_toml, to_toml
from ua_sumo.experiment import ExperimentConfig, resolve_config


def test_unknown_key_is_named_with_the_valid_ones(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text("[traffic]\ndensity_veh_per_km_lan = 5\n")
    with pytest.raises(ConfigError, match=r"unknown key 'density_veh_per_km_lan' in \[traffic\]"):
        load_toml(ExperimentConfig, path)
    path.write_text("[trafic]\n")
    with pytest.raises(ConfigError, match="unknown key 'trafic' in the top level"):
        load_toml(ExperimentConfig, path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[experiment]\nepisodes = "4"\n', "experiment.episodes: expected an integer"),
        ("[experiment]\nepisodes = 2.5\n", "experiment.episodes: expected an integer"),
        ('[episode]\nduration_s = "long"\n', "episode.duration_s: expected a number"),
        ('[episode]\nplant = "tank"\n', "episode.plant: 'tank' is not one of"),
        ("[sumo]\nwarnings = 1\n", "sumo.warnings: expected true or false"),
        ("[experiment]\nepisodes = 0\n", "episodes must be >= 1"),
        ("[experiment]\nrecord = [0, 'a']\n", r"experiment.record\[1\]"),
    ],
)
def test_wrong_types_and_values_are_named(tmp_path, text, message):
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_toml(ExperimentConfig, path)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_toml(ExperimentConfig, tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[experiment\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(ExperimentConfig, tmp_path / "bad.toml")


def test_round_trip_and_overrides(tmp_path):
    cfg = from_mapping(
        ExperimentConfig,
        {"experiment": {"episodes": 7, "record": [1, 2]}, "traffic": {"truck_share": 0.25}},
    )
    path = tmp_path / "cfg.toml"
    path.write_text(to_toml(cfg))
    assert load_toml(ExperimentConfig, path) == cfg
    over = resolve_config(path, ["episode.duration_s=12.5", "episode.road=flat_hill"])
    assert over.episode.duration_s == 12.5 and over.episode.road == "flat_hill"
    assert over.experiment.episodes == 7 and over.traffic.truck_share == 0.25
    with pytest.raises(ConfigError, match="unknown key 'nope'"):
        resolve_config(path, ["episode.nope=1"])


def test_seeds_are_spawned_reproducibly():
    a = ExperimentConfig().episode_seeds()
    b = ExperimentConfig().episode_seeds()
    assert a == b and len({s.sumo for s in a}) == len(a)
    other = from_mapping(ExperimentConfig, {"experiment": {"seed": 5}}).episode_seeds()
    assert other[0] != a[0]
