"""False nearest neighbours (Kennel, Brown and Abarbanel 1992): the embedding dimension of a
time series, as section 2.4.2 uses it on the modified acceleration MA (Fig. 2.13).

Delay vectors y_i = (x_i, x_{i+T}, ..., x_{i+(d-1)T}). For each y_i take its nearest neighbour
y_j in dimension d (excluding |i - j| <= ``theiler`` samples, so that points next to each other
in time do not count as neighbours of the geometry), distance R_d. The pair is *false* when
adding the next coordinate separates it:

* criterion 1: |x_{i+dT} - x_{j+dT}| / R_d > ``r_tol`` (Kennel: about 10-15);
* criterion 2: R_{d+1} / R_A > ``a_tol`` (Kennel: 2), R_A the standard deviation of the series,
  which catches neighbours that are near only because the set is small or noisy.

The fraction of false neighbours falls to (near) zero at the dimension that unfolds the
attractor; ``embedding_dimension`` is the first d whose fraction is below ``acceptable``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True, slots=True)
class FnnResult:
    dimensions: np.ndarray
    """d = 1 .. max_dim [-]."""
    fraction: np.ndarray
    """Share of false nearest neighbours at each d [-]."""

    def embedding_dimension(self, acceptable: float) -> int:
        """The first d with a false-neighbour share below ``acceptable`` (0 if none)."""
        ok = np.nonzero(self.fraction < acceptable)[0]
        return int(self.dimensions[ok[0]]) if len(ok) else 0


def delay_embedding(x: np.ndarray, dim: int, delay: int) -> np.ndarray:
    """Rows (x_i, x_{i+T}, ..., x_{i+(d-1)T}) for i = 0 .. n - 1 - (d-1)T."""
    x = np.asarray(x, dtype=float)
    n = len(x) - (dim - 1) * delay
    if n <= 0:
        raise ValueError("series too short for this embedding")
    return np.column_stack([x[k * delay : k * delay + n] for k in range(dim)])


def false_nearest_neighbours(
    x: np.ndarray,
    max_dim: int = 6,
    delay: int = 1,
    r_tol: float = 15.0,
    a_tol: float = 2.0,
    theiler: int = 0,
) -> FnnResult:
    """False-neighbour share for d = 1 .. ``max_dim`` (NaN samples dropped first)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    r_a = float(np.std(x))
    if not r_a > 0:
        raise ValueError("constant series: no embedding")
    fractions = []
    k_query = 2 * theiler + 2
    for d in range(1, max_dim + 1):
        # Points that also have the (d+1)-th coordinate.
        n = len(x) - d * delay
        y = delay_embedding(x, d, delay)[:n]
        nxt = x[d * delay : d * delay + n]
        tree = cKDTree(y)
        dist, idx = tree.query(y, k=min(k_query, n))
        dist, idx = np.atleast_2d(dist), np.atleast_2d(idx)
        rows = np.arange(n)
        far = np.abs(idx - rows[:, None]) > theiler
        # The first neighbour outside the Theiler window (the point itself is always inside).
        first = np.argmax(far, axis=1)
        has = far[rows, first]
        j = idx[rows, first][has]
        r_d = dist[rows, first][has]
        i = rows[has]
        gap = np.abs(nxt[i] - nxt[j])
        keep = r_d > 0
        crit1 = gap[keep] / r_d[keep] > r_tol
        crit2 = np.sqrt(r_d[keep] ** 2 + gap[keep] ** 2) / r_a > a_tol
        false = crit1 | crit2
        fractions.append(float(np.mean(false)) if len(false) else np.nan)
    return FnnResult(np.arange(1, max_dim + 1), np.array(fractions))


# ------------------------------------------------------------------ systems of known dimension


def henon_x(n: int, a: float = 1.4, b: float = 0.3, burn_in: int = 1000) -> np.ndarray:
    """x of the Henon map x' = 1 - a x^2 + y, y' = b x (a 2-D attractor)."""
    x, y = 0.1, 0.0
    out = np.empty(n)
    for k in range(n + burn_in):
        x, y = 1.0 - a * x * x + y, b * x
        if k >= burn_in:
            out[k - burn_in] = x
    return out


def lorenz_x(
    n: int, dt_s: float = 0.01, sigma: float = 10.0, rho: float = 28.0, beta: float = 8.0 / 3.0
) -> np.ndarray:
    """x of the Lorenz system (RK4, after a burn-in of 20 time units): a 3-D flow."""
    s = np.array([1.0, 1.0, 1.0])

    def f(v: np.ndarray) -> np.ndarray:
        return np.array(
            [sigma * (v[1] - v[0]), v[0] * (rho - v[2]) - v[1], v[0] * v[1] - beta * v[2]]
        )

    burn = round(20.0 / dt_s)
    out = np.empty(n)
    for k in range(n + burn):
        k1 = f(s)
        k2 = f(s + 0.5 * dt_s * k1)
        k3 = f(s + 0.5 * dt_s * k2)
        k4 = f(s + dt_s * k3)
        s = s + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if k >= burn:
            out[k - burn] = s[0]
    return out
