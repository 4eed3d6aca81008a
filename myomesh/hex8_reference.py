"""The trilinear 8-node hexahedron's reference element: corners, Gauss rule, shape functions.

Node order is VTK's (drawn in :mod:`myomesh.mesh`): node ``a`` sits at the parametric corner
``XI[a]`` of the cube ``[-1, 1]^3``, whose entries are the signs ``s_a``::

    N_a(xi)      = 1/8 (1 + s_a0 xi_0)(1 + s_a1 xi_1)(1 + s_a2 xi_2)
    dN_a/dxi_j   = 1/8 s_aj prod_{m != j} (1 + s_am xi_m)

Quadrature is the 2x2x2 Gauss rule: points ``XI / sqrt(3)`` (``+-1/sqrt(3)`` in each
direction, in the corners' order), weights 1. It integrates trilinear-squared integrands (the
mass matrix, det J of any trilinear hex, the Laplace stiffness of a parallelepiped) exactly.

Parametric coordinates are dimensionless; the meshing and solver modules map them to world mm.
The arrays are module-level float64 constants, so numba kernels can read them as globals.
"""

from __future__ import annotations

import numpy as np

XI = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
               [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64)  # (8, 3) a, i
GAUSS_POINTS = XI / np.sqrt(3.0)                                                   # (8, 3) q, j
GAUSS_WEIGHTS = np.ones(8)                                                         # (8,) q


def shape_functions(xi: np.ndarray) -> np.ndarray:
    """Shape functions ``N_a`` at parametric points ``xi`` (P, 3) (or one point (3,)): (P, 8)."""
    xi = np.asarray(xi, dtype=np.float64).reshape(-1, 3)                # (P, 3)
    return np.prod(1.0 + xi[:, None, :] * XI[None], axis=2) / 8.0      # (P, 8)


def shape_gradients(xi: np.ndarray) -> np.ndarray:
    """Parametric gradients ``dN_a/dxi_j`` at points ``xi`` (P, 3) (or (3,)): (P, 8, 3)."""
    xi = np.asarray(xi, dtype=np.float64).reshape(-1, 3)                # (P, 3)
    factors = 1.0 + xi[:, None, :] * XI[None]                           # (P, 8, 3)
    grads = np.empty(factors.shape)                                     # (P, 8, 3)
    for j in range(3):
        others = [m for m in range(3) if m != j]
        grads[:, :, j] = XI[None, :, j] * factors[:, :, others[0]] * factors[:, :, others[1]] \
            / 8.0
    return grads


DN_GAUSS = shape_gradients(GAUSS_POINTS)                                # (8, 8, 3) q, a, j
