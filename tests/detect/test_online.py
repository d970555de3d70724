"""The online detector in the loop's slot against its offline twin (same decisions)."""

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from ua_sumo.components import Detection
from ua_sumo.detect.online import SequentialUADetector, detect_trace
from ua_sumo.detect.synthetic import scripted_drive
from ua_sumo.trace import COLUMN_NAMES


@pytest.fixture(scope="module")
def held_out(drive_spec):
    """Drive 4 (not trained on) with its sensor readings, step by step."""
    readings = []
    frame, over = scripted_drive(drive_spec, seed=4, readings=readings)
    return frame, over, readings


def _run_online(det, readings, cut=None):
    det.reset(np.random.default_rng(0))
    rows = []
    for i, r in enumerate(readings):
        context = {"engine_cut": bool(cut[i])} if cut is not None else {}
        d = det.step(r, None, context)
        assert isinstance(d, Detection)
        assert d.warning == bool(d.values[f"{det.name}_warning"])
        rows.append(d.values)
    return pd.DataFrame(rows)


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind == "f" or y.dtype.kind == "f":
            x, y = x.astype(float), y.astype(float)
            assert np.array_equal(np.isnan(x), np.isnan(y)), c
            assert np.array_equal(x[~np.isnan(x)], y[~np.isnan(y)]), c
        else:
            assert np.array_equal(x, y), c


def test_detector_slot_interface(trained, steps_per_point):
    det = SequentialUADetector(trained.model, name="seqdet", steps_per_point=steps_per_point)
    assert det.name == "seqdet"
    names = [c.name for c in det.columns]
    assert names[:4] == ["seqdet_decided", "seqdet_warning", "seqdet_score", "seqdet_point_time_s"]
    assert names[4:] == [
        "seqdet_rise_score", "seqdet_shift_score", "seqdet_rise_threshold",
        "seqdet_peak_threshold", "seqdet_shift_threshold", "seqdet_cusum", "seqdet_cusum_alarm",
    ]  # fmt: skip
    assert all(n.startswith("seqdet_") for n in names)
    assert not set(names) & set(COLUMN_NAMES)


def test_online_decisions_equal_the_offline_ones(trained, held_out, steps_per_point):
    frame, over, readings = held_out
    det = SequentialUADetector(trained.model, steps_per_point=steps_per_point)
    online = _run_online(det, readings)
    offline = detect_trace(frame, over, trained.model, steps_per_point=steps_per_point)
    _same(online, offline)
    # A point is decided every steps_per_point steps, from the second point on, one point late.
    decided = np.nonzero(online["seqdet_decided"].to_numpy())[0]
    assert decided[0] == 2 * steps_per_point - 1
    assert np.all(np.diff(decided) == steps_per_point)
    t = frame["time_s"].to_numpy()
    np.testing.assert_allclose(
        online["seqdet_point_time_s"].to_numpy()[decided], t[decided] - 0.02 * steps_per_point
    )
    # The drive has UA blocks and the detector finds something of it (not a constant).
    assert 0 < online["seqdet_score"].max() <= 1.0
    # Same readings again after a reset: the same output.
    _same(_run_online(det, readings), online)


def test_engine_cut_zeroes_the_gas_pedal_online_and_offline(trained, held_out, steps_per_point):
    frame, over, readings = held_out
    cut = np.zeros(len(frame), dtype=bool)
    cut[len(frame) // 3 :] = True
    det = SequentialUADetector(trained.model, steps_per_point=steps_per_point)
    online = _run_online(det, readings, cut)
    offline = detect_trace(frame.assign(engine_cut=cut), over, trained.model,
                           steps_per_point=steps_per_point)  # fmt: skip
    _same(online, offline)
    plain = detect_trace(frame, over, trained.model, steps_per_point=steps_per_point)
    # Before the cut nothing changes; after it the scores differ where the chain looked.
    first = len(frame) // 3
    _same(online.iloc[:first], plain.iloc[:first])
    assert (
        not np.array_equal(
            online["seqdet_score"].to_numpy()[first:], plain["seqdet_score"].to_numpy()[first:]
        )
        or not (frame["meas_accel_pedal"].to_numpy()[first:] > 0).any()
    )


def test_nothing_is_decided_between_points(trained, held_out, steps_per_point):
    _, _, readings = held_out
    det = SequentialUADetector(trained.model, steps_per_point=steps_per_point)
    det.reset(np.random.default_rng(0))
    d = det.step(readings[0], None, {})
    assert d.warning is False and math.isnan(d.score) and d.values["seqdet_decided"] is False


def test_online_equals_offline_with_the_hold_off_and_the_hold_acts(
    trained, held_out, steps_per_point
):
    frame, over, readings = held_out
    plain = detect_trace(frame, over, trained.model, steps_per_point=steps_per_point)
    n_plain = int(plain["seqdet_warning"].sum())
    assert n_plain >= 2  # the stage below has something to act on
    model = replace(trained.model, chain=replace(trained.model.chain, hold_s=60.0))
    det = SequentialUADetector(model, steps_per_point=steps_per_point)
    online = _run_online(det, readings)
    _same(online, detect_trace(frame, over, model, steps_per_point=steps_per_point))
    warned = online["seqdet_warning"].to_numpy(bool)
    # A 60-s hold on a 60-s drive leaves the first warning only, one of the plain chain's.
    assert warned.sum() == 1 < n_plain
    assert not (warned & ~plain["seqdet_warning"].to_numpy(bool)).any()
