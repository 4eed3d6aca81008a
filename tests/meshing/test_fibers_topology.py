"""Face topology and hex8 gradients behind the fibre solver: counts on a voxel box, outward
face normals, exact volumes, and gradients that reproduce linear fields."""

import numpy as np
from partb_meshes import voxel_mesh

from myomesh.meshing.hexbasis import centroid_gradients, gauss_gradients
from myomesh.meshing.hexfaces import boundary_faces, face_neighbour_pairs, hex_volumes, quad_areas


def _box(a=2, b=3, c=4):
    return voxel_mesh(np.ones((a, b, c), int), {1: "box"}, spacing=(1.0, 2.0, 0.5))


def test_boundary_faces_and_neighbours_of_a_box():
    a, b, c = 2, 3, 4
    mesh = _box(a, b, c)
    faces, owner = boundary_faces(mesh.hexes)
    assert len(faces) == 2 * (a * b + b * c + c * a)
    pairs = face_neighbour_pairs(mesh.hexes)
    assert len(pairs) == (a - 1) * b * c + a * (b - 1) * c + a * b * (c - 1)
    # boundary area = the box surface, 2 (xy + yz + zx) with sides 2, 6, 2 mm
    assert quad_areas(mesh.nodes, faces).sum() == 2 * (2 * 6 + 6 * 2 + 2 * 2)
    # outward: the face normal points away from its hex's centroid
    p = mesh.nodes[faces]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 3] - p[:, 0])
    out = p.mean(axis=1) - mesh.nodes[mesh.hexes[owner]].mean(axis=1)
    assert (np.einsum("fi,fi->f", normal, out) > 0).all()


def test_volumes_and_gradients_of_distorted_hexes():
    mesh = _box()
    rng = np.random.default_rng(0)
    mesh.nodes += rng.uniform(-0.1, 0.1, mesh.nodes.shape)
    x = mesh.nodes[mesh.hexes]
    # the volumes of an affinely mapped box are det(A) times the box volume, exactly
    a = np.array([[1.0, 0.3, 0.0], [0.1, 0.9, 0.2], [0.0, -0.2, 1.1]])
    box = _box()
    vol = hex_volumes(box.nodes @ a.T, box.hexes).sum()
    assert abs(vol - np.linalg.det(a) * 2 * 6 * 2) < 1e-12 * vol
    # gradients reproduce a linear field exactly at Gauss points and centroids
    g = np.array([0.3, -1.2, 2.0])
    u = mesh.nodes @ g
    dn_dx, det_j = gauss_gradients(x)
    np.testing.assert_allclose(np.einsum("eqai,ea->eqi", dn_dx, u[mesh.hexes]),
                               np.broadcast_to(g, (mesh.n_hexes, 8, 3)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("eai,ea->ei", centroid_gradients(x), u[mesh.hexes]),
                               np.broadcast_to(g, (mesh.n_hexes, 3)), atol=1e-12)
    assert (det_j > 0).all()
