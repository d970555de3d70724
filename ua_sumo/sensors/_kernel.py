"""The bus sensors' per-tick arithmetic as one compiled kernel (``SensorSuite.step``).

One call per tick replaces some twenty small numpy and list operations: the range check of the
11 true values (NaN where out of range), the 50 Hz measurements (clean truth plus this tick's
noise term) and the oversampled samples, start + frac (now - start) + noise, start being the
last tick's clean truth (the current one on the first tick, after a time step back, or where
the last one was invalid). Each value is the same IEEE expression, in the same order, as the
Python and numpy operations it replaces, so the readings are identical bit for bit
(``tests/sensors/test_sensor_batched_noise.py`` checks them against a per-tick reference).

The kernel keeps its constants, its state and its outputs in one array (``work``), laid out by
the offsets below; the standard normals of a batch of ticks come in a second (``z``, of shape
(ticks, oversample_factor, bus channels): one block per tick, drawn by numpy), and the
oversampled samples of the same ticks go to a third (``out``, (ticks, oversampled channels,
oversample_factor)), one block per tick.
"""

from __future__ import annotations

import math

from ua_sumo.vehicle._jit import njit

N_CHANNELS = 11
"""The channels of section 2.3.4 (``channels.CHANNEL_NAMES``)."""
N_BUS = 8
"""The leading channels, sampled from the car's bus (the rest come from the GPS)."""
W_LO = 0
"""Lowest reportable value of each channel."""
W_HI = W_LO + N_CHANNELS
"""Highest reportable value of each channel."""
W_PREV = W_HI + N_CHANNELS
"""The last tick's clean bus truth (state)."""
W_CLEAN = W_PREV + N_BUS
"""Output: this tick's clean truth, NaN where out of range (11)."""
W_MEAS = W_CLEAN + N_CHANNELS
"""Output: this tick's 50 Hz bus measurements (8), right after the clean truth."""
W_STD = W_MEAS + N_BUS
"""The bus channels' noise standard deviations (8)."""
W_FRAC = W_STD + N_BUS
"""The oversampling fractions (k + 1) / N, k = 0..N-1; then the oversampled channels' bus
indices (as floats)."""


def work_size(n_oversampled: int, oversample_factor: int) -> int:
    """Length of the kernel's ``work`` array."""
    return W_FRAC + oversample_factor + n_oversampled


@njit
def bus_step(truth, accel, brake, use_command, has_prev, j, z, work, out):
    """One tick (module docstring). ``truth``: the 11 true values; with ``use_command`` the
    pedal channels (0 and 2) read ``accel`` and ``brake`` instead; ``has_prev``: the last
    tick's truth is the start of the interpolation; ``j``: this tick's block of ``z`` and of
    ``out``. Writes the oversampled samples into ``out[j]`` (rows: channels, oldest first;
    ``out`` holds a batch of ticks like ``z``, each tick's block the reading's array, as
    numba's boxing of a returned array costs more than the kernel) and
    the clean truth and the measurements into ``work``; returns what the caller reads of
    them, the 8 measurements and the clean GPS truth (vx, vy, vz), as one tuple of floats
    (cheaper than reading them back from ``work``)."""
    for i in range(N_CHANNELS):
        v = truth[i]
        if use_command:
            if i == 0:
                v = accel
            elif i == 2:
                v = brake
        work[W_CLEAN + i] = v if work[W_LO + i] <= v <= work[W_HI + i] else math.nan
    n_os_ch, n_os = out.shape[1], out.shape[2]
    for i in range(N_BUS):
        work[W_MEAS + i] = work[W_CLEAN + i] + z[j, n_os - 1, i] * work[W_STD + i]
    osi = W_FRAC + n_os
    for c in range(n_os_ch):
        i = int(work[osi + c])
        now = work[W_CLEAN + i]
        start = now
        if has_prev:
            before = work[W_PREV + i]
            if math.isfinite(before):
                start = before
        span = now - start
        sd = work[W_STD + i]
        for m in range(n_os):
            out[j, c, m] = start + work[W_FRAC + m] * span + z[j, m, i] * sd
    for i in range(N_BUS):
        work[W_PREV + i] = work[W_CLEAN + i]
    m = W_MEAS
    c = W_CLEAN + N_BUS
    return (work[m], work[m + 1], work[m + 2], work[m + 3], work[m + 4], work[m + 5],
            work[m + 6], work[m + 7], work[c], work[c + 1], work[c + 2])  # fmt: skip


__all__ = ["N_BUS", "N_CHANNELS", "W_CLEAN", "W_MEAS", "bus_step", "work_size"]
