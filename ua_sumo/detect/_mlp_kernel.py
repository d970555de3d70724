"""The compiled forward pass of the sequential detector's networks (``sequential.Mlp``).

Online the chain runs one forward pass per network and point on vectors of 16-32 values; in
numpy each of its half-dozen array calls costs a few microseconds whatever the size, so the pass
is one numba kernel here. Every network, whatever its layer widths, is packed into the same two
arrays (``pack``), so one compiled signature serves them all (``ua_sumo.kernels.warm_all``
compiles it before an episode starts).

The arithmetic: each unit's sum w_i . h is taken in input order from 0.0, then its bias is
added, then tanh (``math.tanh``, the C library's) on a hidden layer. numpy's matrix-vector
product (BLAS) and its vectorised tanh order and round differently, so the two differ in the
last bits (a few 1e-15 on the shipped networks; tests/detect/test_mlp_kernel.py); the kernel
equals its own Python body (``_forward.py_func``) bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from ua_sumo.vehicle._jit import njit


def pack(layers: tuple[tuple[np.ndarray, np.ndarray, bool], ...]) -> tuple[np.ndarray, np.ndarray]:
    """(weights (out, in), biases (out,), tanh after?) per layer -> (params, layout).

    ``params`` holds, layer after layer, the weights transposed (input-major: the kernel's inner
    loop then runs over contiguous outputs) and then the biases; ``layout`` has one row
    (outputs, inputs, tanh after 0/1) per layer."""
    if not layers:
        raise ValueError("a network needs at least one layer")
    parts: list[np.ndarray] = []
    rows: list[tuple[int, int, int]] = []
    n_in = None
    for w, b, squash in layers:
        w = np.asarray(w, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        if w.ndim != 2 or b.shape != (w.shape[0],):
            raise ValueError(f"layer shapes {w.shape} and {b.shape} do not fit")
        if n_in is not None and w.shape[1] != n_in:
            raise ValueError(f"a layer reads {w.shape[1]} inputs, the one before gives {n_in}")
        parts += [w.T.ravel(), b]
        rows.append((w.shape[0], w.shape[1], int(bool(squash))))
        n_in = w.shape[0]
    # Writeable arrays (numba types read-only ones apart, and a pickled copy comes back
    # writeable): one signature wherever the network was made.
    params = np.ascontiguousarray(np.concatenate(parts))
    layout = np.ascontiguousarray(np.array(rows, dtype=np.int64))
    return params, layout


@njit
def mlp_logit(x, params, layout):  # pragma: no cover - compiled
    """First output of the packed network at the 1-D input ``x`` (before any output
    function)."""
    if x.shape[0] != layout[0, 1]:
        raise ValueError("the input's length is not the network's input width")
    return _forward(x, params, layout)


@njit
def mlp_residual(x, idx, target, params, layout):  # pragma: no cover - compiled
    """``target`` minus the first output of the packed network at the inputs ``x[idx]``; NaN
    when ``target`` or any of those inputs is not finite (the residual is then unknown)."""
    n = idx.shape[0]
    if n != layout[0, 1]:
        raise ValueError("the index's length is not the network's input width")
    if not math.isfinite(target):
        return math.nan
    h = np.empty(n)
    for i in range(n):
        c = idx[i]
        if c < 0 or c >= x.shape[0]:
            raise ValueError("an input index is outside the vector")
        v = x[c]
        if not math.isfinite(v):
            return math.nan
        h[i] = v
    return target - _forward(h, params, layout)


@njit
def _forward(h, params, layout):  # pragma: no cover - compiled
    """The pass itself on the first layer's inputs ``h``."""
    a = h
    off = 0
    for k in range(layout.shape[0]):
        n_out = layout[k, 0]
        n_in = layout[k, 1]
        w = params[off : off + n_in * n_out]
        b = params[off + n_in * n_out : off + n_in * n_out + n_out]
        # Input-major: for each input j add w_ij a_j to every output i. Each output's sum still
        # runs over j in order from 0.0 (independent sums, so the loop over i is vectorised
        # without reordering any of them); the views and a fresh output let the compiler see
        # that nothing aliases (about 2.5 times faster than offsets into one array).
        g = np.zeros(n_out)
        for j in range(n_in):
            aj = a[j]
            wj = w[j * n_out : (j + 1) * n_out]
            for i in range(n_out):
                g[i] += wj[i] * aj
        if layout[k, 2]:
            for i in range(n_out):
                g[i] = math.tanh(g[i] + b[i])
        else:
            for i in range(n_out):
                g[i] = g[i] + b[i]
        off += n_in * n_out + n_out
        a = g
    return a[0]


def warm() -> None:
    """Call both kernels with the argument types the detector gives them (``pack``'s arrays,
    a float vector, an int64 index): ``ua_sumo.kernels.warm_all`` compiles them here."""
    params, layout = pack(((np.ones((2, 3)), np.zeros(2), True), (np.ones((1, 2)), np.zeros(1),
                                                                   False)))  # fmt: skip
    mlp_logit(np.zeros(3), params, layout)
    mlp_residual(np.zeros(4), np.arange(3, dtype=np.int64), 0.5, params, layout)


__all__ = ["mlp_logit", "mlp_residual", "pack", "warm"]
