"""The online feature step's per-point arithmetic as one compiled kernel
(``features.OnlineFeatures.push``).

One call per point replaces the Python step's appends, trims and list building (some 60 small
operations for the shipped detector's 28 features): the new point goes into a fixed history of
the last ``keep`` points (one row per source, newest last, shifted by one column per point), the
first-order lags of the two pedals are advanced, and the vector is read from the history. Each
value is the same IEEE expression, in the same order, as the Python it replaces (a delayed pedal
near + f (far - near); a lag y + gain (x - y), y the last lagged value or x itself at the first
point; V^2 = V V), so the vectors are identical bit for bit to the offline ``feature_matrix``
(``tests/detect/test_features.py``). The modified acceleration (its sine) and the gear ratio
(Python's ``max``) are computed by the caller and stored as given.

History rows: 0 GP_d, 1 BP_d, 2 V^2, 3 MA, 4 GR, 5 lagged GP_d, 6 lagged BP_d, 7 RPM.
"""

from __future__ import annotations

import math

import numpy as np

from ua_sumo.vehicle._jit import njit

N_SOURCES = 8
"""History rows (module docstring)."""


@njit
def push_point(gp, bp, speed, ma, gr, rpm, gain_gp, gain_bp, n, hist, table, fracs, out):
    """Add one point to ``hist`` (shape (``N_SOURCES``, keep)) and write its vector to ``out``.

    ``n``: the points stored after this one (at most keep); ``table``: one row per output value,
    (history row, points back, 1 for a delayed pedal tap else 0); ``fracs``: each output's
    interpolation fraction (pedal taps; 0 elsewhere). A pedal tap k points back with fraction f
    is near + f (far - near) of the points k and k + 1 back when both are stored, the oldest
    point where only point k is and f is 0, else NaN; any other tap is the value j points back,
    NaN when not stored."""
    keep = hist.shape[1]
    last = keep - 1
    for r in range(N_SOURCES):
        for c in range(last):
            hist[r, c] = hist[r, c + 1]
    hist[0, last] = gp
    hist[1, last] = bp
    hist[2, last] = speed * speed
    hist[3, last] = ma
    hist[4, last] = gr
    y = hist[5, last - 1] if n > 1 else gp
    hist[5, last] = y + gain_gp * (gp - y)
    y = hist[6, last - 1] if n > 1 else bp
    hist[6, last] = y + gain_bp * (bp - y)
    hist[7, last] = rpm
    for i in range(table.shape[0]):
        r = table[i, 0]
        k = table[i, 1]
        if table[i, 2]:
            if n > k + 1:
                near = hist[r, last - k]
                out[i] = near + fracs[i] * (hist[r, last - k - 1] - near)
            elif n == k + 1 and fracs[i] == 0.0:
                out[i] = hist[r, keep - n]
            else:
                out[i] = math.nan
        elif n > k:
            out[i] = hist[r, last - k]
        else:
            out[i] = math.nan


def example_args() -> tuple:
    """Arguments of the types ``OnlineFeatures.push`` gives the kernel (its one signature)."""
    table = np.zeros((2, 3), dtype=np.int64)
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 1, np.zeros((N_SOURCES, 3)), table,
            np.zeros(2), np.empty(2))  # fmt: skip


def warm() -> None:
    """Call the kernel with the argument types the online features give it:
    ``ua_sumo.kernels.warm_all`` compiles it here."""
    push_point(*example_args())


__all__ = ["N_SOURCES", "example_args", "push_point", "warm"]
