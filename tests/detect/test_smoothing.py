"""The smoothing unit (2.4.1): lag and noise against a plain EMA of the same noise reduction."""

import math

import numpy as np
import pytest

from ua_sumo.detect.smoothing import (
    OnlineSmoother,
    SmoothingParams,
    ema,
    ema_ramp_lag_samples,
    matched_ema_alpha,
    noise_variance_ratio,
    smooth_row,
    smooth_sections,
)

N = 50  # samples per section (a 1-s point of the car-following set)


@pytest.mark.parametrize("decay", [0.3, 1.0, 5.0])
def test_the_kernel_is_symmetric_and_a_ramp_has_no_lag(decay):
    p = SmoothingParams(decay_sections=decay)
    k = p.kernel(N)
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(k, k[::-1], rtol=0, atol=1e-15)
    # A ramp: each section's value is the ramp at the section's centre, exactly.
    t = np.arange(20 * N, dtype=float)
    x = 0.3 * t - 7.0
    val = smooth_sections(x.reshape(-1, N), p)
    centre = t.reshape(-1, N).mean(axis=1)
    np.testing.assert_allclose(val, 0.3 * centre - 7.0, rtol=0, atol=1e-9)


def test_a_forward_only_average_would_lag_on_the_ramp():
    # The check above fails for the one-sided half of the kernel: the cancellation is real.
    p = SmoothingParams(decay_sections=1.0)
    k = p.kernel(N)
    side = np.exp(-np.arange(N) / N)[::-1]
    side /= side.sum()
    t = np.arange(N, dtype=float)
    lag_forward = t.mean() - float(side @ t)
    lag_symmetric = t.mean() - float(k @ t)
    assert lag_forward == pytest.approx(-4.10, abs=0.01)  # the value of a later time
    assert abs(lag_symmetric) < 1e-9


def test_noise_reduction_and_lag_against_the_matched_ema():
    rng = np.random.default_rng(3)
    p = SmoothingParams(decay_sections=1.0)
    k = p.kernel(N)
    v = noise_variance_ratio(k)
    noise = rng.standard_normal(4000 * N)
    sm = smooth_sections(noise.reshape(-1, N), p)
    # White-noise std ratio of the section unit: sqrt(sum k^2) = 0.14151 for N = 50, within
    # 0.1 % of the plain mean's 1 / sqrt(N) (forward + backward weights add up nearly flat).
    assert math.sqrt(v) == pytest.approx(0.14151, abs=1e-5)
    assert math.sqrt(v) == pytest.approx(1 / math.sqrt(N), rel=1e-3)
    assert np.std(sm) == pytest.approx(math.sqrt(v), rel=0.03)
    alpha = matched_ema_alpha(v)
    e = ema(noise, alpha)[1000:]
    assert np.std(e) == pytest.approx(math.sqrt(v), rel=0.03)
    # The EMA of the same noise reduction lags a ramp by (1 - a) / a = 24.47 samples, about the
    # latency of the section unit, whose value (that of its centre) is known (N - 1) / 2 = 24.5
    # samples after that centre. Equal latency; the difference is the shape (next test).
    t = np.arange(6000, dtype=float)
    lag = t[3000:] - ema(t, alpha)[3000:]
    assert ema_ramp_lag_samples(alpha) == pytest.approx(24.47, abs=0.01)
    np.testing.assert_allclose(lag, ema_ramp_lag_samples(alpha), rtol=1e-6)


def test_a_step_is_centred_by_the_section_unit_and_smeared_by_the_ema():
    p = SmoothingParams(decay_sections=1.0)
    k = p.kernel(N)
    # A unit step at the section's middle (between samples 24 and 25) gives exactly 1/2.
    step = (np.arange(N) >= N // 2).astype(float)
    assert float(k @ step) == pytest.approx(0.5, abs=1e-12)
    # The matched EMA reaches 1/2 ln 2 / -ln(1 - a) = 17.3 samples after a step but lags a ramp
    # by 24.5: its delay depends on the signal's shape by 7 samples (the channel mismatch of
    # 2.4.1), the section unit's does not.
    alpha = matched_ema_alpha(noise_variance_ratio(k))
    y = ema(np.r_[np.zeros(100), np.ones(200)], alpha)
    cross = np.argmax(y >= 0.5) - 100
    expect = math.log(2) / -math.log(1 - alpha)
    assert expect == pytest.approx(17.30, abs=0.01)
    assert abs(cross - expect) <= 1.0
    assert ema_ramp_lag_samples(alpha) - expect == pytest.approx(7.2, abs=0.1)


def test_online_values_are_identical_to_offline_also_with_invalid_samples():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((40, 10))
    x[5, 3] = np.nan
    x[9, :] = np.nan
    x = np.asfortranarray(x)  # a column-major block, as pandas may hand it over
    off = smooth_sections(x)
    on = OnlineSmoother(10)
    values = np.array([on.push(row) for row in x])
    np.testing.assert_array_equal(np.isnan(off), np.isnan(values))
    assert np.array_equal(off[np.isfinite(off)], values[np.isfinite(values)])
    assert math.isnan(off[9]) and math.isfinite(off[5])
    # The invalid sample is left out and the other weights renormalised.
    k = SmoothingParams().kernel(10)
    ok = np.isfinite(x[5])
    assert off[5] == pytest.approx(float(k[ok] @ x[5, ok]) / k[ok].sum(), rel=1e-12)


def test_rows_of_a_block_give_the_values_of_push():
    # The online detector smooths two rows of each point's (channels, samples) block at once.
    rng = np.random.default_rng(2)
    on = OnlineSmoother(50)
    for _ in range(20):
        block = rng.standard_normal((3, 50))
        block[1, rng.integers(50)] = np.nan
        for b in (block, np.asfortranarray(block), block.astype(np.float32)):
            got = on.push_rows(b, 0, 2, 1)
            ref = [on.push(np.asarray(b[i], dtype=float)) for i in (0, 2, 1)]
            assert np.array_equal(got, ref, equal_nan=True)
            assert all(isinstance(v, float) for v in got)
    with pytest.raises(ValueError, match="50 samples per row"):
        on.push_rows(rng.standard_normal((3, 40)), 0)
    with pytest.raises(ValueError, match="50 samples per row"):
        on.push_rows(rng.standard_normal(50), 0)
    # smooth_row's sum is numpy's dot of the kernel and the row, bit for bit.
    rows = rng.standard_normal((500, 50)) * rng.uniform(0.01, 40.0, (500, 1))
    assert all(smooth_row(r, on.kernel) == float(np.dot(on.kernel, r)) for r in rows)
