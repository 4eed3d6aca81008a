"""Reproducible calls into libraries that draw from NumPy's global random state.

pyamg's smoothed-aggregation setup estimates the spectral radius of D⁻¹A (for the Jacobi
prolongation smoother) from a random start vector drawn with ``np.random.rand``, so two
identical runs built slightly different hierarchies: the Laplace fibre field of a muscle
differed by ~1e-14 between runs and every cache key downstream of the mesh changed.
:func:`global_seed` fixes that state for the duration of a call and restores it afterwards, so
the caller's own use of NumPy's global generator is untouched.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

SEED = 0


@contextmanager
def global_seed(seed: int = SEED) -> Iterator[None]:
    """Seed NumPy's global (legacy) random state inside the block; restore it after."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)
