"""Shared data of the detector tests: scripted 50 Hz drives on the full vehicle, and a model."""

import numpy as np
import pytest

from ua_sumo.detect.data import Trial, point_table
from ua_sumo.detect.features import FeatureParams
from ua_sumo.detect.sequential import SequentialParams
from ua_sumo.detect.synthetic import ScriptedDrive, scripted_drive
from ua_sumo.detect.train import TrainParams, train_sequential

STEPS_PER_POINT = 5
"""Points every 0.1 s: sections of 5 steps x 10 oversampled samples."""
DRIVE = ScriptedDrive(duration_s=60.0, block_probability=0.25)


@pytest.fixture(scope="session")
def steps_per_point():
    return STEPS_PER_POINT


@pytest.fixture(scope="session")
def drive_spec():
    return DRIVE


@pytest.fixture(scope="session")
def drives():
    """Five seeded 60-s drives with UA blocks (launches, stops, hard braking)."""
    return [Trial(i, i, *scripted_drive(DRIVE, seed=i)) for i in range(5)]


@pytest.fixture(scope="session")
def drives_dir(drives, tmp_path_factory):
    """The drives as a data-set folder of ``ua_sumo.experiment`` (episodes/epNNNN files)."""
    folder = tmp_path_factory.mktemp("scripted")
    ep = folder / "episodes"
    ep.mkdir()
    for i, tr in enumerate(drives):
        tr.frame.to_parquet(ep / f"ep{i:04d}.parquet")
        tr.oversampled.to_parquet(ep / f"ep{i:04d}.oversampled.parquet")
    return folder


@pytest.fixture(scope="session")
def feature_params():
    return FeatureParams(point_interval_s=0.02 * STEPS_PER_POINT)


@pytest.fixture(scope="session")
def table(drives, feature_params):
    return point_table(drives, feature_params, STEPS_PER_POINT)


@pytest.fixture(scope="session")
def trained(table, feature_params):
    """The sequential detector trained on drives 0-3 (seed 0)."""
    train = table.select(np.arange(4))
    return train_sequential(
        train.series, feature_params, SequentialParams(), TrainParams(epochs=150)
    )
