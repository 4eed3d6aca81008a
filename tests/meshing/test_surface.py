"""Label surfaces: world placement, volume after smoothing, checks, repair, export."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import analytic_volumes, make_sphere_labels, rotation

from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.meshing.surface import (SurfaceMesh, check_surface, repair_surface, surfaces_from_labels,
                             write_surface)
from myomesh.errors import ConfigError, ImagingError, InputError, MeshingError


@pytest.mark.parametrize("method", ["marching_cubes", "surface_nets"])
@pytest.mark.parametrize("smoothing", ["taubin", "windowed_sinc"])
def test_smoothed_sphere_volume_within_one_percent(method, smoothing):
    # 0.25 mm voxels on a 6 mm sphere (24 voxels per radius); measured errors are 0.01-0.2 %
    labels = make_sphere_labels(spacing=0.25)
    s = surfaces_from_labels(labels, method=method, smoothing=smoothing)["ball"]
    check = check_surface(s)
    assert check.ok and check.n_components == 1
    assert check.volume_mm3 == pytest.approx(analytic_volumes(labels)["ball"], rel=0.01)
    r = np.linalg.norm(s.vertices - [0.3, -0.2, 0.1], axis=1)
    assert np.abs(r - 6.0).mean() < 0.05  # a fifth of a voxel


def test_smoothing_removes_the_staircase():
    labels = make_sphere_labels(spacing=0.5)
    raw = surfaces_from_labels(labels, method="surface_nets", smoothing=None)["ball"]
    smooth = surfaces_from_labels(labels, method="surface_nets", smoothing="taubin")["ball"]

    def err(s):
        return np.abs(np.linalg.norm(s.vertices - [0.3, -0.2, 0.1], axis=1) - 6.0).mean()

    assert err(smooth) < 0.4 * err(raw)


def test_world_coordinates_with_a_rotated_direction(ellipsoid_labels):
    # the surface lies on the analytic (rotated, displaced) ellipsoid in world mm
    s = surfaces_from_labels(ellipsoid_labels)["egg"]
    local = (s.vertices - [10.2, -4.1, 30.3]) @ rotation((0, 1, 1), 40.0)
    level = np.sqrt(np.sum((local / [7.0, 5.0, 4.0]) ** 2, axis=1))  # 1 on the surface
    assert np.abs(level - 1).mean() < 0.02 and np.abs(level - 1).max() < 0.08
    assert check_surface(s).volume_mm3 == pytest.approx(
        analytic_volumes(ellipsoid_labels)["egg"], rel=0.02)


def test_reflecting_direction_still_gives_outward_faces():
    a = np.zeros((12, 12, 12), dtype=np.int16)
    a[3:9, 3:9, 3:9] = 1
    geo = Geometry((1.0,) * 3, (0, 0, 0), tuple(np.diag([1.0, 1.0, -1.0]).ravel()))
    labels = LabelMap(a, geo, LabelTable((LabelEntry(1, "box"),)))
    s = surfaces_from_labels(labels, smoothing=None)["box"]
    assert s.volume_mm3 > 0 and check_surface(s).ok


def test_one_surface_per_label_and_decimation(cylinder_labels):
    out = surfaces_from_labels(cylinder_labels, decimate=0.5)
    assert set(out) == {"muscle", "bone"}
    full = surfaces_from_labels(cylinder_labels)
    for name, s in out.items():
        assert len(s.faces) < 0.6 * len(full[name].faces)
        c = check_surface(s)
        assert c.watertight and c.manifold
        assert c.volume_mm3 == pytest.approx(check_surface(full[name]).volume_mm3, rel=0.02)


def test_label_touching_the_border_is_closed():
    a = np.zeros((6, 6, 6), dtype=np.int16)
    a[0:4, 0:6, 2:4] = 1  # touches three image faces
    labels = LabelMap(a, Geometry((1.0,) * 3), LabelTable((LabelEntry(1, "slab"),)))
    c = check_surface(surfaces_from_labels(labels, smoothing=None)["slab"])
    assert c.ok and c.volume_mm3 > 0


def test_disconnected_components_are_counted():
    a = np.zeros((16, 8, 8), dtype=np.int16)
    a[1:6, 1:6, 1:6] = 1
    a[9:14, 1:6, 1:6] = 1
    labels = LabelMap(a, Geometry((1.0,) * 3), LabelTable((LabelEntry(1, "pair"),)))
    assert check_surface(surfaces_from_labels(labels)["pair"]).n_components == 2


def test_empty_and_absent_labels():
    a = np.zeros((6, 6, 6), dtype=np.int16)
    a[2:4, 2:4, 2:4] = 1
    labels = LabelMap(a, Geometry((1.0,) * 3),
                      LabelTable((LabelEntry(1, "m"), LabelEntry(2, "empty"))))
    assert set(surfaces_from_labels(labels)) == {"m"}
    with pytest.raises(MeshingError, match="'empty' \\(id 2\\) has no voxels"):
        surfaces_from_labels(labels, names=["empty"])
    with pytest.raises(ImagingError, match="no label named 'nope'"):
        surfaces_from_labels(labels, names=["nope"])


def test_single_voxel_surface_is_closed():
    a = np.zeros((5, 5, 5), dtype=np.int16)
    a[2, 2, 2] = 1
    labels = LabelMap(a, Geometry((0.5,) * 3), LabelTable((LabelEntry(1, "dot"),)))
    c = check_surface(surfaces_from_labels(labels, smoothing=None)["dot"])
    assert c.ok and 0 < c.volume_mm3 < 0.125  # marching cubes cuts the corners


def test_check_finds_holes_flips_duplicates_and_nonmanifold_vertices_and_repair_fixes():
    good = SurfaceMesh(trimesh.creation.icosphere(2).vertices * 5, trimesh.creation.icosphere(2)
                       .faces, 1, "ball")
    assert check_surface(good).ok
    # a hole: drop the fan of faces around vertex 0 and its neighbour's fan (a 2-ring hole)
    ring = np.unique(good.faces[(good.faces == 0).any(axis=1)])
    around = (good.faces == 0).any(axis=1) | (good.faces == ring[1]).any(axis=1)
    holed = SurfaceMesh(good.vertices, good.faces[~around], 1, "ball")
    c = check_surface(holed)
    assert not c.watertight and c.n_boundary_edges > 0
    fixed = repair_surface(holed)
    assert check_surface(fixed).ok
    flipped = good.faces.copy()
    flipped[::7] = flipped[::7, ::-1]
    assert not check_surface(SurfaceMesh(good.vertices, flipped, 1, "b")).winding_consistent
    assert check_surface(repair_surface(SurfaceMesh(good.vertices, flipped, 1, "b"))).ok
    dup = SurfaceMesh(good.vertices, np.concatenate([good.faces, good.faces[:3]]), 1, "b")
    assert not check_surface(dup).manifold
    assert check_surface(repair_surface(dup)).ok
    # two tetrahedra sharing one vertex: a non-manifold vertex
    tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    bow = SurfaceMesh(np.concatenate([v, -v[1:]]), np.concatenate(
        [tet, np.where(tet == 0, 0, tet + 3)[:, [0, 2, 1]]]), 1, "bow")
    c = check_surface(bow)
    assert c.watertight and c.n_nonmanifold_vertices == 1 and not c.manifold


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".obj"])
def test_export_reads_back(tmp_path, suffix, sphere_labels):
    s = surfaces_from_labels(sphere_labels)["ball"]
    path = write_surface(s, tmp_path / f"ball{suffix}")
    back = trimesh.load(path, process=True)
    assert len(back.faces) == len(s.faces)
    assert back.volume == pytest.approx(s.volume_mm3, rel=1e-5)  # STL stores float32
    assert not list(tmp_path.glob(".tmp-*"))


def test_bad_format_and_parameters(tmp_path, sphere_labels):
    s = surfaces_from_labels(sphere_labels)["ball"]
    with pytest.raises(InputError, match="surface format must be one of"):
        write_surface(s, tmp_path / "ball.vtk")
    assert not (tmp_path / "ball.vtk").exists()
    for kwargs, match in [({"method": "flying_edges"}, "method must be one of"),
                          ({"smoothing": "gauss"}, "smoothing must be one of"),
                          ({"iterations": -2}, "whole number"),
                          ({"decimate": 1.5}, "decimate must be a fraction")]:
        with pytest.raises(ConfigError, match=match):
            surfaces_from_labels(sphere_labels, **kwargs)
