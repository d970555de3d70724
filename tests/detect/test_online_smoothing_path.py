"""The online detector's decisions and values do not depend on how the sensors' oversampled
arrays lie in memory (``OnlineSmoother.push_rows`` takes a C-ordered block as it is and copies
any other), bit for bit, through sections with invalid (NaN) samples and one with no valid
sample at all."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ua_sumo.detect.default import default_sequential_detector
from ua_sumo.detect.synthetic import ScriptedDrive, scripted_drive


@pytest.fixture(scope="module")
def readings():
    out: list = []
    scripted_drive(ScriptedDrive(duration_s=12.0, block_probability=0.5), seed=3, readings=out)
    # Invalid samples: one in a speed section, three in an acceleration one, a whole speed
    # section (every sample NaN: its smoothed value is NaN too).
    for k, (row, cols) in {40: (0, [3]), 41: (2, [0, 5, 9]), 90: (0, list(range(10)))}.items():
        over = out[k].oversampled.copy()
        over[row, cols] = math.nan
        out[k] = replace(out[k], oversampled=over)
    return out


def _strided(a: np.ndarray) -> np.ndarray:
    """The same values as a view that is not C-contiguous."""
    return np.repeat(a, 2, axis=1)[:, ::2]


def _values(det, readings) -> list[dict]:
    det.reset(np.random.default_rng(0))
    return [dict(det.step(r, None, {}).values) for r in readings]


def _same(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for key in x:
            u, v = x[key], y[key]
            assert u == v or (math.isnan(u) and math.isnan(v)), key


def test_the_two_smoothing_paths_decide_alike(readings):
    det = default_sequential_detector()
    det.steps_per_point = 1  # the block is the reading's own array: either path, as given
    fast = _values(det, readings)
    strided = [replace(r, oversampled=_strided(r.oversampled)) for r in readings]
    assert not strided[0].oversampled.flags.c_contiguous
    slow = _values(det, strided)
    _same(fast, slow)
    # The NaN samples reached the detector: the all-NaN section gives no rise score there.
    assert any(not math.isnan(v["seqdet_rise_score"]) for v in fast)
