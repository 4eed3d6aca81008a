"""Where a muscle attaches: contact patches with tendons and bones, and node-group selectors.

A muscle's origin and insertion are groups of its boundary nodes. They are found

- automatically, as *contact patches*: muscle boundary nodes lying within ``tol_mm`` of a node
  of a partner label's hexes (a tendon or a bone). Conforming interfaces share the node
  (distance 0); separate interfaces have a coincident twin (distance 0), so the default
  tolerance is 1 % of the median muscle edge length. Contact nodes are grouped into connected
  patches along the edges of the muscle's boundary faces;
- or from a selector: all contact nodes with a named label, a named node set, or the boundary
  nodes within a radius (mm) of a world point (e.g. an image landmark).

Automatic choice (:func:`choose_ends`): the largest patch and, among patches with at least
10 % of its nodes, less the nodes they share with it (a patch with another partner next to
it, e.g. where two bones meet, keeps only its own nodes, and >= 3 of them), the one whose
centroid is farthest from it. The origin is
the one of the two whose centroid is more superior (larger world z, LPS +S); name them in the
config when that convention does not fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from myomesh.meshing.hexfaces import boundary_faces, face_edges, node_components
from myomesh.errors import MeshingError
from myomesh.mesh import Mesh


@dataclass(frozen=True)
class Patch:
    """A connected group of muscle boundary nodes touching ``partner``."""

    partner: str
    nodes: np.ndarray          # (p,) global node ids, sorted
    centroid: np.ndarray       # (3,) mm


def boundary_nodes(mesh: Mesh, hex_ids: np.ndarray) -> np.ndarray:
    """Sorted ids of the nodes on the boundary of the hex subset ``hex_ids``."""
    faces, _ = boundary_faces(mesh.hexes[hex_ids])
    return np.unique(faces)


def median_edge_mm(mesh: Mesh, hex_ids: np.ndarray) -> float:
    """Median length (mm) of the x-, y- and z-ward edges 0-1, 0-3, 0-4 of the hexes."""
    h = mesh.hexes[hex_ids]
    p = mesh.nodes
    edges = np.concatenate([p[h[:, 1]] - p[h[:, 0]], p[h[:, 3]] - p[h[:, 0]],
                            p[h[:, 4]] - p[h[:, 0]]])               # (3e, 3)
    return float(np.median(np.linalg.norm(edges, axis=1)))


def contact_patches(mesh: Mesh, muscle_hexes: np.ndarray, partners: dict[str, np.ndarray],
                    tol_mm: float | None = None) -> list[Patch]:
    """Contact patches of the muscle hexes with each partner's hexes (name -> hex ids).

    Patches come back largest first.
    """
    faces, _ = boundary_faces(mesh.hexes[muscle_hexes])
    surface = np.unique(faces)
    if tol_mm is None:
        tol_mm = 0.01 * median_edge_mm(mesh, muscle_hexes)
    tree = cKDTree(mesh.nodes[surface])
    patches: list[Patch] = []
    for name, hex_ids in partners.items():
        if len(hex_ids) == 0:
            continue
        partner_nodes = np.unique(mesh.hexes[hex_ids])
        near = tree.query_ball_point(mesh.nodes[partner_nodes], r=tol_mm)
        hits = np.unique(np.concatenate([np.asarray(h, dtype=np.int64) for h in near]))
        if hits.size == 0:
            continue
        touching = np.zeros(mesh.n_nodes, dtype=bool)
        touching[surface[hits]] = True
        edges = face_edges(faces)
        edges = edges[touching[edges[:, 0]] & touching[edges[:, 1]]]
        component = node_components(mesh.n_nodes, edges)
        ids = np.flatnonzero(touching)
        for c in np.unique(component[ids]):
            group = ids[component[ids] == c]
            patches.append(Patch(name, group, mesh.nodes[group].mean(axis=0)))
    patches.sort(key=lambda p: -len(p.nodes))
    return patches


def _large(patches: list[Patch]) -> list[Patch]:
    """Patches with at least 10 % of the largest one's nodes (and >= 3 nodes)."""
    floor = max(3, int(np.ceil(0.1 * len(patches[0].nodes)))) if patches else 3
    return [p for p in patches if len(p.nodes) >= floor]


def choose_ends(patches: list[Patch], muscle: str,
                points: np.ndarray) -> tuple[Patch, Patch]:
    """Origin and insertion among ``patches`` by the automatic rule of the module docstring;
    ``points`` (n, 3) mm: the mesh's nodes."""
    if not patches:
        raise MeshingError(f"muscle {muscle!r} touches no tendon or bone, so its origin and "
                           "insertion cannot be detected; give fibres.origin and "
                           "fibres.insertion in the config, or use method principal_axis")
    first = patches[0]
    others = []
    for p in _large(patches)[1:]:
        own = p.nodes[~np.isin(p.nodes, first.nodes)]
        if len(own) >= 3:
            others.append(Patch(p.partner, own, points[own].mean(axis=0)))
    if not others:
        raise MeshingError(f"muscle {muscle!r} has one contact region only (with "
                           f"{first.partner!r}, {len(first.nodes)} nodes), so its origin and "
                           "insertion cannot both be detected; give fibres.origin and "
                           "fibres.insertion in the config, or use method principal_axis")
    second = max(others, key=lambda p: np.linalg.norm(p.centroid - first.centroid))
    return (first, second) if first.centroid[2] >= second.centroid[2] else (second, first)


def farthest_patch(patches: list[Patch], given: np.ndarray, centre: np.ndarray,
                   muscle: str, which: str) -> Patch:
    """The other end when one is given (nodes ``given``, centroid ``centre`` (3,)): among the
    large patches (>= 10 % of the largest) not touching ``given``, the farthest from it."""
    others = [p for p in _large(patches) if not np.isin(p.nodes, given).any()]
    if not others:
        raise MeshingError(f"muscle {muscle!r}: no contact region left for the {which}; give "
                           f"fibres.{which} in the config")
    return max(others, key=lambda p: np.linalg.norm(p.centroid - centre))


def nodes_near_point(mesh: Mesh, candidates: np.ndarray, point: np.ndarray,
                     radius_mm: float) -> np.ndarray:
    """The ``candidates`` node ids within ``radius_mm`` of ``point`` (3,) mm, sorted."""
    d = np.linalg.norm(mesh.nodes[candidates] - np.asarray(point, dtype=np.float64), axis=1)
    return np.sort(candidates[d <= radius_mm])
