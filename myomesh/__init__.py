"""myomesh core: the pieces every stage shares.

- :mod:`myomesh.errors`   exception types the CLI turns into one readable line.
- :mod:`myomesh.atomic`   write-to-temporary-then-rename, and output-folder confinement.
- :mod:`myomesh.configio` safe YAML/JSON loading and key validation with deck paths.
- :mod:`myomesh.meshfile` the myomesh VTU convention (named node/element sets, fibres).
- :mod:`myomesh.hex8_reference` the trilinear hex's reference element (corners, Gauss rule).
- :mod:`myomesh.landmarks` named world points (LPS mm) from mappings and 3D Slicer files.
- :mod:`myomesh.lazy`     the stage packages' public names, each loaded on first use.
- :mod:`myomesh.threads`  idle solver threads sleep instead of spinning (OpenMP settings).

The stage packages (``imaging``, ``meshing``, ``solver``, ``pipelines``) import from here; this
package imports from none of them.
"""

__version__ = "0.1.0"

from myomesh.numba_cache import configure as _configure_numba_cache
from myomesh.threads import configure as _configure_threads

_configure_numba_cache()   # before any stage imports numba (myomesh/numba_cache.py)
_configure_threads()       # before numba or MKL loads its OpenMP runtime (myomesh/threads.py)
