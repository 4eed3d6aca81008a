"""Fibre-type fractions: every rule's rows sum to 1, rules match their closed forms, bad
compositions and images are refused with a clear message."""

import numpy as np
import pytest
from partb_meshes import cylinder_labels, voxel_mesh

from myomesh.errors import ConfigError, MeshingError
from myomesh.imaging.volume import Geometry, Volume
from myomesh.meshing.fractions import (check_composition, depth_below_surface, depth_fractions,
                                       image_fractions, proximal_distal_fractions,
                                       uniform_fractions)
from myomesh.meshing.hexfaces import hex_centroids
from myomesh.pipelines.experiments.elbow.meshing import FRACTIONS_BY_DEPTH

ULP_TOL = 4 * np.finfo(float).eps   # a row sum of k <= 3 renormalised terms: a few ulp


def _err(message):
    return ConfigError(message, where="mesh.yaml: fractions")


def _box(n=(4, 4, 10)):
    mesh = voxel_mesh(np.ones(n, int), {1: "muscle"})
    return mesh, np.arange(mesh.n_hexes)


def test_uniform_rows_sum_to_one():
    v = check_composition([0.45, 0.55], 2, _err)
    f = uniform_fractions(7, v)
    assert f.shape == (7, 2)
    np.testing.assert_allclose(f, np.tile([0.45, 0.55], (7, 1)), rtol=1e-15)
    assert np.abs(f.sum(axis=1) - 1).max() <= ULP_TOL


@pytest.mark.parametrize("values, match", [([0.5, 0.6], "must sum to 1"),
                                           ([1.2, -0.2], r"must lie in \[0, 1\]"),
                                           ([1.0], "expected 2 fractions")])
def test_bad_compositions_are_refused(values, match):
    with pytest.raises(ConfigError, match=f"mesh.yaml: fractions: .*{match}"):
        check_composition(values, 2, _err)


def test_depth_follows_the_distance_to_the_cylinder_surface():
    radius, h = 6.0, 1.0
    labels, spacing = cylinder_labels(radius, 6, h, tendon_layers=0)
    mesh = voxel_mesh(labels, {1: "muscle"}, spacing)
    ids = mesh.hex_sets["muscle"]
    c = hex_centroids(mesh.nodes, mesh.hexes[ids])
    c[:, :2] -= c[:, :2].mean(axis=0)                # axis at x = y = 0 (symmetric voxels)
    d = depth_below_surface(mesh, ids)
    # lateral depth R - r, capped by the distance to the flat ends; the staircase surface of
    # voxels of size h lies within h of the true cylinder, so the depth agrees within h
    exact = np.minimum(radius - np.hypot(c[:, 0], c[:, 1]),
                       np.minimum(c[:, 2], 6 * h - c[:, 2]))
    assert np.abs(d - exact).max() <= h
    sup, deep = (np.array(FRACTIONS_BY_DEPTH[k]) for k in ("superficial", "deep"))
    f = depth_fractions(mesh, ids, sup, deep)
    assert np.abs(f.sum(axis=1) - 1).max() <= ULP_TOL
    # linear in normalised depth: the deepest element gets the deep value exactly, and type I
    # never decreases with depth
    np.testing.assert_allclose(f[np.argmax(d)], deep, rtol=1e-14)
    order = np.argsort(d)
    assert (np.diff(f[order, 0]) >= -1e-15).all()
    s = d / d.max()
    np.testing.assert_allclose(f[:, 0], sup[0] + (deep[0] - sup[0]) * s, rtol=1e-13)


def test_proximal_distal_gradient_is_linear_along_the_axis():
    mesh, ids = _box()
    o, i = np.array([2.0, 2.0, 0.0]), np.array([2.0, 2.0, 10.0])
    f = proximal_distal_fractions(mesh, ids, o, i, np.array([0.6, 0.4]), np.array([0.3, 0.7]))
    t = hex_centroids(mesh.nodes, mesh.hexes)[:, 2] / 10.0
    np.testing.assert_allclose(f[:, 0], 0.6 + (0.3 - 0.6) * t, rtol=1e-13)
    assert np.abs(f.sum(axis=1) - 1).max() <= ULP_TOL


def _rotated_geometry():
    t = np.radians(20.0)
    direction = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    return Geometry(spacing=(0.5, 0.7, 0.9), origin=(-3.0, -4.0, -2.0), direction=direction)


def test_fraction_image_is_sampled_at_centroids_through_the_geometry():
    # A linear field in world mm; trilinear interpolation reproduces it exactly (1e-12).
    mesh, ids = _box()
    geo = _rotated_geometry()
    ijk = np.stack(np.meshgrid(*[np.arange(n) for n in (40, 40, 30)], indexing="ij"), axis=-1)
    xyz = geo.index_to_world(ijk)
    field = 0.3 + 0.01 * xyz[..., 0] - 0.005 * xyz[..., 1] + 0.004 * xyz[..., 2]
    f = image_fractions(mesh, ids, [(Volume(field, geo), "typeI.nii.gz")])
    c = hex_centroids(mesh.nodes, mesh.hexes)
    expected = 0.3 + 0.01 * c[:, 0] - 0.005 * c[:, 1] + 0.004 * c[:, 2]
    np.testing.assert_allclose(f[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(f[:, 1], 1 - expected, atol=1e-12)
    assert np.abs(f.sum(axis=1) - 1).max() <= ULP_TOL


def test_fraction_image_not_covering_the_muscle_is_refused():
    mesh, ids = _box()
    small = Volume(np.full((3, 3, 3), 0.5), Geometry(spacing=(1, 1, 1)))
    with pytest.raises(MeshingError, match="small.nrrd: .* centroids lie outside"):
        image_fractions(mesh, ids, [(small, "small.nrrd")])


def test_fraction_image_values_must_be_fractions():
    mesh, ids = _box()
    geo = Geometry(spacing=(1, 1, 1), origin=(-1, -1, -1))
    with pytest.raises(ConfigError, match=r"pct.nii: fraction image values must lie in \[0, 1\]"):
        image_fractions(mesh, ids, [(Volume(np.full((8, 8, 14), 45.0), geo), "pct.nii")])
    half = Volume(np.full((8, 8, 14), 0.6), geo)
    with pytest.raises(ConfigError, match="b.nii: fraction images sum to more than 1"):
        image_fractions(mesh, ids, [(half, "a.nii"), (half, "b.nii")])
