"""Trilinear hex8 shape-function gradients in world coordinates, vectorised over elements.

The reference element (VTK node order, parametric corners, the 2x2x2 Gauss rule) is
:mod:`myomesh.hex8_reference`; the Gauss rule is exact for the Laplace stiffness of a
parallelepiped and for det J of any trilinear hex.
"""

from __future__ import annotations

import numpy as np

from myomesh.errors import MeshingError
from myomesh.hex8_reference import GAUSS_POINTS, shape_gradients


def world_gradients(coords: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World gradients of the shape functions at parametric ``points`` (q, 3).

    ``coords`` (e, 8, 3) mm. Returns ``(dN/dx (e, q, a, i) 1/mm, det J (e, q) mm^3)``.
    Raises :class:`MeshingError` if any det J <= 0 (inverted or degenerate element).
    """
    coords = np.asarray(coords, dtype=np.float64)
    dn_dxi = shape_gradients(points)                                # (q, a, j)
    jac = coords.swapaxes(1, 2)[:, None] @ dn_dxi[None]             # (e, q, i, j) dx_i/dxi_j
    cof = np.stack([np.cross(jac[..., 1], jac[..., 2]),             # (e, q, 3 rows of adj^T)
                    np.cross(jac[..., 2], jac[..., 0]),
                    np.cross(jac[..., 0], jac[..., 1])], axis=-2)   # (e, q, j, i)
    det_j = np.einsum("eqi,eqi->eq", jac[..., 0], cof[..., 0, :])   # (e, q)
    if det_j.size and det_j.min() <= 0:
        bad = int(np.argmin(det_j.min(axis=1)))
        raise MeshingError(f"hex {bad} has a non-positive Jacobian ({det_j.min():.3g} mm^3)")
    inv_j = cof / det_j[..., None, None]                            # (e, q, j, i) dxi_j/dx_i
    dn_dx = dn_dxi[None] @ inv_j                                    # (e, q, a, i)
    return dn_dx, det_j


def gauss_gradients(coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`world_gradients` at the eight Gauss points (e, 8, 8, 3), det J (e, 8)."""
    return world_gradients(coords, GAUSS_POINTS)


def centroid_gradients(coords: np.ndarray) -> np.ndarray:
    """dN_a/dx_i (e, a, i) at the parametric centre of each hex ``coords`` (e, 8, 3)."""
    return world_gradients(coords, np.zeros((1, 3)))[0][:, 0]       # (e, a, i)
