"""The compiled forward pass of the detector's networks against the numpy pass."""

import numpy as np
import pytest

from ua_sumo.detect._mlp_kernel import _forward, mlp_residual, pack
from ua_sumo.detect.default import default_weights_dir
from ua_sumo.detect.sequential import Mlp
from ua_sumo.vehicle._jit import HAVE_NUMBA


def _random_mlp(rng: np.random.Generator, widths: list[int]) -> Mlp:
    pairs = zip(widths[:-1], widths[1:], strict=True)
    ws = tuple(rng.normal(0.0, 1.5 / np.sqrt(a), (b, a)) for a, b in pairs)
    bs = tuple(rng.normal(0.0, 0.5, b) for b in widths[1:])
    n = widths[0]
    return Mlp(ws, bs, rng.normal(0.0, 3.0, n), rng.uniform(0.2, 5.0, n), 0.5)


def _shipped_networks() -> dict[str, Mlp]:
    from ua_sumo.detect.train import load_model

    model = load_model(default_weights_dir() / "model.pt")
    return {k: getattr(model, k) for k in ("rise", "peak", "shift", "expected")}


def test_compiled_pass_equals_the_numpy_pass_on_random_networks():
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        widths = [int(rng.integers(1, 40))] + [int(rng.integers(1, 40)) for _ in
                                               range(int(rng.integers(0, 4)))] + [1]  # fmt: skip
        mlp = _random_mlp(rng, widths)
        for x in rng.normal(0.0, 4.0, (5, widths[0])):
            got, ref = mlp.logit(x), mlp.logit_numpy(x)
            assert isinstance(got, float)
            worst = max(worst, abs(got - ref) / max(1.0, abs(ref)))
            if HAVE_NUMBA:  # the kernel's own body in Python, the same operations: to the bit
                assert got == _forward.py_func(x, mlp._params, mlp._layout)
            assert mlp.prob(x) == pytest.approx(1.0 / (1.0 + np.exp(-ref)), rel=1e-12, abs=1e-300)
    # Rounding only (BLAS and numpy's tanh order and round differently), not a wrong layout.
    assert worst < 1e-12


def test_compiled_pass_of_the_shipped_networks():
    # The shipped networks on inputs at their training scale: within a few 1e-15 of numpy.
    rng = np.random.default_rng(3)
    for name, mlp in _shipped_networks().items():
        xs = mlp.mean + mlp.scale * rng.normal(0.0, 1.0, (500, len(mlp.mean)))
        got = np.array([mlp.logit(x) for x in xs])
        ref = np.array([mlp.logit_numpy(x) for x in xs])
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13, err_msg=name)


def test_exact_arithmetic_gives_numpy_bit_for_bit():
    # Small integers in and out of one linear layer: every sum is exact, whatever its order,
    # so the compiled pass must give numpy's value to the bit (a wrong transposition or
    # offset in the packing would not).
    rng = np.random.default_rng(11)
    for _ in range(50):
        n_in, n_out = int(rng.integers(1, 30)), int(rng.integers(1, 5))
        w = rng.integers(-8, 9, (n_out, n_in)).astype(float)
        w[0] = rng.integers(-8, 9, n_in)
        mlp = Mlp((w,), (rng.integers(-8, 9, n_out).astype(float),), np.zeros(n_in),
                  np.ones(n_in), 0.5)  # fmt: skip
        x = rng.integers(-100, 101, n_in).astype(float)
        assert mlp.logit(x) == mlp.logit_numpy(x) == float(w[0] @ x + mlp.biases[0][0])


def test_packing_and_input_checks():
    rng = np.random.default_rng(0)
    mlp = _random_mlp(rng, [6, 4, 1])
    with pytest.raises(ValueError, match="input's length"):
        mlp.logit(np.zeros(5))
    with pytest.raises(ValueError, match="reads 3 inputs"):
        pack(((np.zeros((4, 6)), np.zeros(4), True), (np.zeros((1, 3)), np.zeros(1), False)))
    with pytest.raises(ValueError, match="do not fit"):
        pack(((np.zeros((4, 6)), np.zeros(3), True),))
    with pytest.raises(ValueError, match="at least one layer"):
        pack(())
    params, layout = pack(mlp._layers)
    assert layout.tolist() == [[4, 6, 1], [1, 4, 0]]
    assert params.size == 6 * 4 + 4 + 4 + 1
    # Non-finite inputs propagate, as in numpy.
    x = np.zeros(6)
    x[2] = np.nan
    assert np.isnan(mlp.logit(x))


def test_residual_kernel_gathers_its_inputs_and_knows_when_it_is_unknown():
    rng = np.random.default_rng(5)
    mlp = _random_mlp(rng, [7, 9, 5, 1])
    idx = np.array([0, 2, 3, 5, 8, 9, 11])
    x = rng.normal(0.0, 2.0, 12)
    r = mlp_residual(x, idx, 0.7, mlp._params, mlp._layout)
    assert r == 0.7 - mlp.logit(x[idx])  # the same pass on the gathered vector, to the bit
    assert abs(r - (0.7 - mlp.logit_numpy(x[idx]))) < 1e-13
    assert np.isnan(mlp_residual(x, idx, np.inf, mlp._params, mlp._layout))
    y = x.copy()
    y[1] = np.nan  # not read: no effect
    assert mlp_residual(y, idx, 0.7, mlp._params, mlp._layout) == r
    y[8] = -np.inf
    assert np.isnan(mlp_residual(y, idx, 0.7, mlp._params, mlp._layout))
    with pytest.raises(ValueError, match="outside"):
        mlp_residual(x[:10], idx, 0.7, mlp._params, mlp._layout)
    with pytest.raises(ValueError, match="index's length"):
        mlp_residual(x, idx[:-1], 0.7, mlp._params, mlp._layout)
