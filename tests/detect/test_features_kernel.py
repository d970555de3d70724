"""The online feature step runs in one compiled kernel (``_features_kernel.push_point``): its
vectors must be those of the offline ``feature_matrix`` bit for bit with the shipped
detector's settings (lagged pedals, RPM, dense GR taps, 3-point tap spacing), through invalid
points, speeds under the gear-ratio floor, a negative zero at the first point and a reset; and
the compiled entry must write what its Python body writes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ua_sumo.detect import _features_kernel as fk
from ua_sumo.detect import features as ft
from ua_sumo.detect.features import FeatureParams, OnlineFeatures, PointSeries, feature_matrix

SHIPPED = FeatureParams(
    point_interval_s=0.1, engine_lag_s=0.16, brake_lag_s=0.1, gear_ratio_taps=2,
    tap_spacing_points=3, lagged_pedal_taps=3, rpm_taps=1, dense_gear_ratio_taps=6,
)  # fmt: skip
"""The settings of the shipped detector's features (``train.params_for_interval(0.1)``)."""


def _series(n: int, seed: int) -> PointSeries:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    gp = np.clip(0.3 + 0.3 * np.sin(t) + 0.05 * rng.standard_normal(n), 0, 1)
    gp[0] = -0.0  # the lag filter's first value is the pedal itself: x + g (x - x)
    bp = np.clip(0.3 * np.cos(0.7 * t), 0, 1)
    speed = 10 + 3 * rng.random(n)
    speed[[7, 8, 40]] = [0.5, 0.0, 0.99]  # under the gear-ratio floor of 1 m/s
    rpm = 1500 + 500 * rng.random(n)
    accel = rng.standard_normal(n)
    grade = 0.02 * rng.standard_normal(n)
    accel[25] = math.nan  # an invalid point: NaN in its and its successors' taps
    rpm[50] = math.nan
    speed[70] = math.nan  # GR = RPM / max(V, floor) is NaN too (Python's max keeps V)
    bp[60] = math.nan
    return PointSeries(t, gp, bp, rpm, speed, accel, grade, np.zeros(n, bool), np.zeros(n))


def _online(on: OnlineFeatures, s: PointSeries) -> tuple[np.ndarray, list, list]:
    rows, mas, grs = [], [], []
    for i in range(len(s)):
        rows.append(on.push(s.gp[i], s.bp[i], s.engine_rpm[i], s.speed_mps[i],
                            s.long_accel_mps2[i], s.grade_rad[i]))  # fmt: skip
        mas.append(on.last_ma)
        grs.append(on.last_gear_ratio)
    return np.array(rows), mas, grs


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit, NaN equal to NaN, the sign of zero included."""
    nan = np.isnan(a)
    return (
        a.shape == b.shape
        and np.array_equal(nan, np.isnan(b))
        and np.array_equal(a[~nan], b[~nan])
        and np.array_equal(np.signbit(a[~nan]), np.signbit(b[~nan]))
    )


@pytest.mark.parametrize("params", [SHIPPED, FeatureParams(point_interval_s=1.0)])
def test_online_vectors_equal_the_matrix_bit_for_bit(params):
    s = _series(90, 4)
    off = feature_matrix(s, params)
    on = OnlineFeatures(params)
    rows, mas, grs = _online(on, s)
    assert _same(rows, off)
    names = params.names
    assert np.array_equal(np.array(mas), s.ma, equal_nan=True)
    assert np.array_equal(np.array(grs), off[:, names.index("gr_lag0")], equal_nan=True)
    # After a reset the same series gives the same vectors (no history carried over).
    on.reset()
    with pytest.raises(IndexError):
        _ = on.last_ma
    again, _, _ = _online(on, s)
    assert _same(again, off)
    # Each push returns a new array (the chain keeps them): the first is still the first.
    first = on.push(0.1, 0.0, 2000.0, 10.0, 0.0, 0.0)
    kept = first.copy()
    on.push(0.2, 0.1, 2100.0, 11.0, 0.5, 0.01)
    assert _same(first, kept)


def test_the_entry_writes_what_the_python_body_writes():
    """The compiled entry against the kernel's own Python body on a long run of points
    (where numba is installed; without it both are the Python body)."""
    on = OnlineFeatures(SHIPPED)
    s = _series(80, 9)
    keep = on._keep
    hist_c = np.full((fk.N_SOURCES, keep), math.nan)
    hist_p = hist_c.copy()
    body = getattr(fk.push_point, "py_func", fk.push_point)
    entry = ft._push_kernel()
    g0, g1 = on._gains
    for i in range(len(s)):
        args = (float(s.gp[i]), float(s.bp[i]), float(s.speed_mps[i]), float(s.ma[i]), 2.5 * i,
                float(s.engine_rpm[i]), g0, g1, min(i + 1, keep))  # fmt: skip
        out_c, out_p = np.empty(on._width), np.empty(on._width)
        entry(*args, hist_c, on._table, on._fracs, out_c)
        body(*args, hist_p, on._table, on._fracs, out_p)
        assert _same(out_c, out_p)
        assert _same(hist_c, hist_p)
