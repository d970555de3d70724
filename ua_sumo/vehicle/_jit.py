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
