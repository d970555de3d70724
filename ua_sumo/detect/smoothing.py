"""The smoothing unit of section 2.4.1 (Fig. 2.12): oversampling with exponential weights.

The noisy channels are sampled ``N`` times per section (one section per time point of the
detector). The text: "Exponential weights are assigned to noisy signals and the average value of
each section is calculated and stored. This process actually combines a forward moving average
filter with a backward moving average filter. The lead and lag introduced by two filters cancel
each other out. [...] the system can only decide if UA occurs after the backward filtering of the
current section is finished."

Reading used here (the literal one: "the average value of each section"). A section is the
N oversampled samples x_0 .. x_{N-1} of one time point's interval, x_{N-1} at the point's instant
t_k (that is how ``SensorSuite`` and the car-following set store them). The forward exponential
average runs from the section's start to its end (weights r^(N-1-j), a lag behind the end), the
backward one from its end back to its start (weights r^j, the same lead ahead of the start), with
r = exp(-h / T), h the sample spacing and T = ``decay_sections`` section lengths. The stored value
is their mean: a kernel symmetric about the section's centre, so the lag of one and the lead of
the other cancel. The value is that of the section's centre, t_k - (N-1) h / 2, exactly on a ramp
(for any T) and with a step centred on its true time; channels smoothed this way keep their
relative timing whatever the signal's shape, which is what the text asks for ("the mismatch
between different data channels after filtering"). The price is the one the text names: the
backward pass can start only when the section is complete, so the value is known at its end,
(N - 1) h / 2 after the instant it describes. The causal ``OnlineSmoother`` returns each
section's value when the section is complete and gives bit-identical values to
``smooth_sections`` (both call ``smooth_row``).

For comparison, ``ema`` is the plain causal exponential moving average and
``matched_ema_alpha`` the EMA coefficient with the same white-noise variance reduction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class SmoothingParams:
    """The exponential weights of the smoothing unit."""

    decay_sections: float = 1.0
    """Decay time T of the exponential weights in section lengths (r^N = exp(-1 / T)) [-]."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.decay_sections) and self.decay_sections > 0):
            raise ValueError(f"decay_sections must be > 0, got {self.decay_sections}")

    def kernel(self, samples_per_section: int) -> np.ndarray:
        """The section's weights: 0.5 (forward + backward), each side normalised [-]."""
        if samples_per_section < 1:
            raise ValueError("a section needs >= 1 sample")
        n = samples_per_section
        side = np.exp(-np.arange(n) / (n * self.decay_sections))  # r^j, j from the near end
        side /= side.sum()
        return 0.5 * (side[::-1] + side)


def smooth_row(row: np.ndarray, kernel: np.ndarray) -> float:
    """Kernel average of one section. NaN samples (invalid readings) are left out and the
    weights of the rest renormalised; NaN when every sample is NaN. The offline and the online
    path both call this, so they do the same arithmetic bit for bit."""
    # ndarray.dot: np.dot's C routine (the same sum, bit for bit) without its Python dispatch.
    value = float(kernel.dot(row))
    if math.isfinite(value):  # a NaN or inf sample would have made the sum so
        return value
    ok = np.isfinite(row)
    total = float(kernel[ok].sum())
    return float(np.dot(kernel[ok], row[ok])) / total if total > 0 else math.nan


def smooth_sections(sections: np.ndarray, params: SmoothingParams | None = None) -> np.ndarray:
    """Smoothed value of every section, shape (points, N) -> (points,)."""
    p = params or SmoothingParams()
    x = np.ascontiguousarray(sections, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"sections must have shape (points, samples), got {x.shape}")
    kernel = p.kernel(x.shape[1])
    return np.array([smooth_row(r, kernel) for r in x])


class OnlineSmoother:
    """Causal form: push a complete section, get its value (known at the section's end)."""

    def __init__(self, samples_per_section: int, params: SmoothingParams | None = None) -> None:
        p = params or SmoothingParams()
        self.kernel = p.kernel(samples_per_section)
        self.samples_per_section = samples_per_section

    def push(self, section: np.ndarray) -> float:
        sec = np.ascontiguousarray(section, dtype=float)
        if sec.shape != (self.samples_per_section,):
            raise ValueError(f"expected {self.samples_per_section} samples, got {sec.shape}")
        return smooth_row(sec, self.kernel)

    def push_rows(self, block: np.ndarray, *rows: int) -> tuple[float, ...]:
        """``push`` of the given rows of a (channels, samples) block: the same values, with
        one check of the block for all of them."""
        if block.dtype != np.float64 or not block.flags.c_contiguous:
            block = np.ascontiguousarray(block, dtype=float)
        if block.ndim != 2 or block.shape[1] != self.samples_per_section:
            raise ValueError(
                f"expected {self.samples_per_section} samples per row, got shape {block.shape}"
            )
        kernel = self.kernel
        return tuple([smooth_row(block[i], kernel) for i in rows])


# ----------------------------------------------------------------------- the plain EMA baseline


def ema(samples: np.ndarray, alpha: float) -> np.ndarray:
    """Causal exponential moving average y_i = y_{i-1} + alpha (x_i - y_{i-1}), y_0 = x_0."""
    x = np.asarray(samples, dtype=float)
    y = np.empty_like(x)
    acc = x[0]
    for i, v in enumerate(x):
        acc += alpha * (v - acc)
        y[i] = acc
    return y


def noise_variance_ratio(kernel: np.ndarray) -> float:
    """Output over input variance of white noise through a normalised kernel [-]."""
    k = kernel / kernel.sum()
    return float(np.sum(k * k))


def matched_ema_alpha(variance_ratio: float) -> float:
    """EMA coefficient whose white-noise variance ratio alpha / (2 - alpha) is the given one."""
    if not 0 < variance_ratio <= 1:
        raise ValueError("variance ratio must be in (0, 1]")
    return 2.0 * variance_ratio / (1.0 + variance_ratio)


def ema_ramp_lag_samples(alpha: float) -> float:
    """Steady lag of an EMA behind a ramp, (1 - alpha) / alpha samples (geometric mean delay)."""
    return (1.0 - alpha) / alpha


def sections_to_stream(sections: np.ndarray) -> np.ndarray:
    """Flatten (points, N) sections into one sample stream in time order."""
    return np.asarray(sections, dtype=float).reshape(-1)
