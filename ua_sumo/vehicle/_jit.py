"""numba's ``njit`` when numba is installed, otherwise a no-op decorator (same results, slower)."""

from __future__ import annotations

try:
    from numba import njit as _njit
except ImportError:  # pragma: no cover - exercised only where numba is absent
    _njit = None


def njit(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache; plain Python without numba."""
    if _njit is None:  # pragma: no cover
        return fn
    return _njit(cache=True, nogil=True)(fn)


HAVE_NUMBA = _njit is not None


def compiled_entry(kernel, example_args: tuple):
    """The machine-code entry of ``kernel`` for the types of ``example_args``, compiled or
    loaded from numba's cache now; ``kernel`` itself without numba.

    The entry unboxes the arguments for that one signature, where the dispatcher would first
    work out their types and pick the overload (about 1-3 us a call for a dozen to 60
    arguments). It trusts the types: a caller must always pass the example's (its own arrays,
    ``float()`` on every value)."""
    if not hasattr(kernel, "compile"):  # plain Python (no numba)
        return kernel
    from numba import typeof

    return kernel.compile(tuple(typeof(a) for a in example_args))
