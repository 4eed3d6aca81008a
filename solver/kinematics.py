"""Isoparametric 8-node hexahedron kinematics: reference gradients, F, E, Cauchy stress.

The reference element (VTK node order, corners, shape functions, the 2x2x2 Gauss rule with
weights 1) is :mod:`myomesh.hex8_reference`; its ``DN_GAUSS`` (8,8,3) q a j holds the
parametric gradients ``dN_a/dxi_j`` at the Gauss points. Reference gradients
``G_aJ = dN_a/dX_J = dN_a/dxi_j (J^-1)_jJ`` with the Jacobian ``J_ij = sum_a X_ai dN_a/dxi_j``.

Deformation gradient ``F = I + sum_a u_a (x) G_a``; Green-Lagrange strain ``E = (F^T F - I)/2``;
Cauchy stress ``sigma = F S F^T / det F``. Units: coordinates mm, stresses MPa.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from myomesh.hex8_reference import DN_GAUSS


def reference_gradients(Xe: np.ndarray, dN: np.ndarray = DN_GAUSS) -> tuple[np.ndarray, np.ndarray]:
    """Reference shape-function gradients and Jacobian determinants.

    ``Xe`` (E,8,3) element node coordinates mm; ``dN`` (Q,8,3) local gradients.
    Returns ``G`` (E,Q,8,3) 1/mm and ``det_j`` (E,Q) mm^3 per unit local volume.
    """
    jac = np.einsum("eai,qaj->eqij", Xe, dN)                               # (E,Q,3,3)
    det_j = np.linalg.det(jac)                                             # (E,Q)
    G = np.einsum("qaj,eqjJ->eqaJ", dN, np.linalg.inv(jac))                # (E,Q,8,3)
    return G, det_j


def deformation_gradient(G: np.ndarray, ue: np.ndarray) -> np.ndarray:
    """``F = I + u_a (x) G_a`` from ``G`` (E,Q,8,3) and nodal displacements ``ue`` (E,8,3)."""
    return np.eye(3) + np.einsum("eai,eqaJ->eqiJ", ue, G)                  # (E,Q,3,3)


def green_lagrange(F: np.ndarray) -> np.ndarray:
    """Green-Lagrange strain ``(F^T F - I)/2`` for ``F`` (...,3,3)."""
    return 0.5 * (np.einsum("...kI,...kJ->...IJ", F, F) - np.eye(3))     # (...,3,3)


def cauchy_stress(F: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Cauchy stress ``F S F^T / det F`` MPa from ``F`` and 2nd Piola-Kirchhoff ``S`` (...,3,3)."""
    J = np.linalg.det(F)                                                   # (...,)
    return np.einsum("...iI,...IJ,...jJ->...ij", F, S, F) / J[..., None, None]  # (...,3,3)


@njit(cache=True, fastmath=False, inline="always")
def det3(A):
    """Determinant of a 3x3 array."""
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit(cache=True, fastmath=False, inline="always")
def inv3(A, out):
    """Write the inverse of the 3x3 ``A`` into ``out``; return ``det A``."""
    d = det3(A)
    r = 1.0 / d
    out[0, 0] = (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) * r
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * r
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * r
    out[1, 0] = (A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]) * r
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * r
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * r
    out[2, 0] = (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]) * r
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * r
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * r
    return d


@njit(cache=True, fastmath=False)
def gradients_at(Xe, dN, G):
    """Reference gradients at one point: ``Xe`` (8,3), ``dN`` (8,3) -> ``G`` (8,3); return det J.

    Written with scalar locals (no temporary arrays): it runs 9 times per element and call."""
    j00 = j01 = j02 = j10 = j11 = j12 = j20 = j21 = j22 = 0.0
    for a in range(8):
        x0, x1, x2 = Xe[a, 0], Xe[a, 1], Xe[a, 2]
        d0, d1, d2 = dN[a, 0], dN[a, 1], dN[a, 2]
        j00 += x0 * d0
        j01 += x0 * d1
        j02 += x0 * d2
        j10 += x1 * d0
        j11 += x1 * d1
        j12 += x1 * d2
        j20 += x2 * d0
        j21 += x2 * d1
        j22 += x2 * d2
    c00 = j11 * j22 - j12 * j21
    c01 = j12 * j20 - j10 * j22
    c02 = j10 * j21 - j11 * j20
    det_j = j00 * c00 + j01 * c01 + j02 * c02
    r = 1.0 / det_j
    # rows of J^-1 (index j, column J): J^-1 = adj(J)^T / det
    i00, i01, i02 = c00 * r, (j02 * j21 - j01 * j22) * r, (j01 * j12 - j02 * j11) * r
    i10, i11, i12 = c01 * r, (j00 * j22 - j02 * j20) * r, (j02 * j10 - j00 * j12) * r
    i20, i21, i22 = c02 * r, (j01 * j20 - j00 * j21) * r, (j00 * j11 - j01 * j10) * r
    for a in range(8):
        d0, d1, d2 = dN[a, 0], dN[a, 1], dN[a, 2]
        G[a, 0] = d0 * i00 + d1 * i10 + d2 * i20
        G[a, 1] = d0 * i01 + d1 * i11 + d2 * i21
        G[a, 2] = d0 * i02 + d1 * i12 + d2 * i22
    return det_j


@njit(cache=True, fastmath=False, inline="always")
def deformation_at(ue, G, F):
    """``F = I + sum_a u_a (x) G_a`` at one point: ``ue`` (8,3), ``G`` (8,3) -> ``F`` (3,3)."""
    for i in range(3):
        for J in range(3):
            s = 1.0 if i == J else 0.0
            for a in range(8):
                s += ue[a, i] * G[a, J]
            F[i, J] = s
    return det3(F)
