"""The numba settings of every compiled kernel, in one place, and the one check they share.

- :data:`JIT`: cached, no fast-math (equality with torch and numpy matters more than vectorised
  reductions; the kernels that need vector sums write them by hand, :mod:`sb3_tocla.common.simd`),
  ``error_model="numpy"`` (x / 0 is inf or NaN, as in torch), no GIL;
- :data:`JIT_FASTMATH`: the same with the fast-math flags that let the compiler reorder sums, for
  the paper's Adam kernels (:mod:`sb3_tocla.common.fast_mlp`), which agree with torch to float32
  rounding rather than bit for bit: reassociation vectorises the dot products; no ``nnan`` or
  ``ninf``, so that NaN and infinite values still reach the divergence checks (and
  ``error_model="numpy"`` has no zero-division check, which would stop the vectorisation).

numba's cache sees a change of a kernel's own file only: after changing a module that kernels of
another file call (this one, :mod:`~sb3_tocla.common.simd`, :mod:`~sb3_tocla.common.fast_recipe` for
the compiled step), clear ``__pycache__/*.nb*`` (the test suite keeps its cache apart by the
kernels' sources, ``tests/conftest.py``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["JIT", "JIT_FASTMATH", "all_finite"]

JIT = dict(cache=True, fastmath=False, error_model="numpy", nogil=True)
JIT_FASTMATH = dict(JIT, fastmath={"reassoc", "contract", "nsz"})


@numba.njit(**JIT)
def all_finite(a):  # pragma: no cover - compiled
    """Whether every element of ``a`` is finite (never under fast-math, which may fold the test away)."""
    for value in a.ravel():  # noqa: SIM110 (compiled: a plain loop)
        if not np.isfinite(value):
            return False
    return True
