"""How the solver's worker threads wait: they sleep when idle instead of spinning.

Two OpenMP runtimes run the solver's threads: GNU OpenMP behind numba's ``omp`` threading
layer (the ``parallel=True`` kernels of the assembly and the Hill law) and Intel OpenMP behind
MKL PARDISO. Both let an idle thread spin on its core for a while before it sleeps. A solve
enters thousands of short parallel regions (one per piece of 128 elements), and when another
process shares the cores (a second ``myomesh`` run, the workers of ``pytest -n 2``, parallel
Snakemake jobs) a spinning thread holds a core the other process needs, and every barrier
waits for a thread that is not running. Measured on this 2-core machine with the tiny elbow
deck of the tests (docs/solver.md, "Threads"): one solve alone takes 24 s; two at once took
174 s each with the runtimes' defaults and 32 s each with passive waiting, which costs a
solve alone about 10 % (27 s).

:func:`configure` (run on ``import myomesh``, before numba or MKL is loaded: both runtimes
read their settings when they load) sets, where the user has not set them:

- ``OMP_WAIT_POLICY=PASSIVE``: idle threads of both runtimes sleep at once;
- ``KMP_BLOCKTIME=0``: the same for Intel OpenMP's own setting (MKL's threads otherwise spin
  for 200 ms after each factorisation, taking the cores from the numba kernels of the next
  assembly: the elbow demo's solve ran 3x slower).

``OMP_WAIT_POLICY=ACTIVE`` in the environment gives the spinning back, for a machine that runs
one solve at a time. This module imports nothing heavy.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

SETTINGS = {"OMP_WAIT_POLICY": "PASSIVE", "KMP_BLOCKTIME": "0"}


def configure(environ: MutableMapping[str, str] = os.environ) -> dict[str, str]:
    """Set each of :data:`SETTINGS` the environment does not already set; returns those set."""
    chosen = {k: v for k, v in SETTINGS.items() if k not in environ}
    environ.update(chosen)
    return chosen
