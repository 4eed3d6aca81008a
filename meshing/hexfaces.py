"""Face topology of hexahedral meshes: boundary faces, face neighbours, quad areas.

Faces use the VTK hexahedron node order of :mod:`myomesh.mesh`; each face's four nodes are
listed counter-clockwise seen from outside the hex, so its normal points outward:
bottom (0,3,2,1) -zeta, top (4,5,6,7) +zeta, (0,1,5,4) -eta, (1,2,6,5) +xi, (2,3,7,6) +eta,
(3,0,4,7) -xi.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from myomesh.meshing.hexbasis import gauss_gradients

HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
                      [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]], dtype=np.int64)


def _faces_and_keys(hexes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All faces (6m, 4), their owning hex (6m,), how many hexes use each (6m,), and the
    index of each face among the unique faces (6m,).

    A face is keyed by its smallest node id and the node diagonally opposite it on the face
    (one int64): in a valid hex mesh a face diagonal belongs to one face only.
    """
    hexes = np.asarray(hexes, dtype=np.int64).reshape(-1, 8)
    faces = hexes[:, HEX_FACES].reshape(-1, 4)                     # (6m, 4) node ids
    owner = np.repeat(np.arange(len(hexes)), 6)                    # (6m,)
    first = np.argmin(faces, axis=1)                               # (6m,) slot of min id
    rows = np.arange(len(faces))
    n = int(faces.max()) + 1
    keys = faces[rows, first] * n + faces[rows, (first + 2) % 4]   # (6m,) int64
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return faces, owner, counts[inverse], inverse


def boundary_faces(hexes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Faces used by exactly one hex of ``hexes`` (m, 8).

    Returns ``(faces (f, 4) node ids, outward order; owners (f,) row index into hexes)``.
    """
    if len(hexes) == 0:
        return np.zeros((0, 4), np.int64), np.zeros(0, np.int64)
    faces, owner, count, _ = _faces_and_keys(hexes)
    once = count == 1                                              # (6m,)
    return faces[once], owner[once]


def face_neighbour_pairs(hexes: np.ndarray) -> np.ndarray:
    """Pairs of rows of ``hexes`` (m, 8) that share a face, shape (p, 2), first < second."""
    if len(hexes) == 0:
        return np.zeros((0, 2), np.int64)
    _, owner, count, inverse = _faces_and_keys(hexes)
    shared = np.flatnonzero(count == 2)                            # (2p,) face slots
    order = shared[np.argsort(inverse[shared], kind="stable")]     # partners adjacent
    pairs = owner[order].reshape(-1, 2)                            # (p, 2)
    return np.sort(pairs, axis=1)


def quad_areas(nodes: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Areas (f,) mm^2 of quads (f, 4): half the norm of the diagonals' cross product.

    Exact for planar quads (voxel faces); for warped quads it is the area of the projection on
    the mean plane.
    """
    p = np.asarray(nodes)[np.asarray(quads)]                       # (f, 4, 3)
    d1 = p[:, 2] - p[:, 0]                                         # (f, 3)
    d2 = p[:, 3] - p[:, 1]                                         # (f, 3)
    return 0.5 * np.linalg.norm(np.cross(d1, d2), axis=1)


def hex_volumes(nodes: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Volumes (m,) mm^3 of trilinear hexes, by 2x2x2 Gauss quadrature of det J (exact)."""
    _, det_j = gauss_gradients(np.asarray(nodes)[np.asarray(hexes)])
    return det_j.sum(axis=1)                                       # (m,) weights are 1


def hex_centroids(nodes: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Centroids (m, 3) mm: the image of the parametric centre (mean of the 8 nodes)."""
    return np.asarray(nodes)[np.asarray(hexes)].mean(axis=1)


def node_components(n_nodes: int, edges: np.ndarray) -> np.ndarray:
    """Connected-component label (n_nodes,) of the graph with ``edges`` (k, 2)."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                          shape=(n_nodes, n_nodes))
    return connected_components(graph, directed=False)[1]


def face_edges(quads: np.ndarray) -> np.ndarray:
    """The four edges (4f, 2) of quads (f, 4)."""
    quads = np.asarray(quads, dtype=np.int64)
    return np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]], quads[:, [2, 3]],
                           quads[:, [3, 0]]])
