"""Acceptance: label maps that no one here wrote mesh into valid hexes.

Two real segmentations ship inside installed packages (files on disk, nothing downloaded):
pyvista's ``examples/frog_tissues.vti`` (a frog MRI segmentation, 25 tissues, 1 x 1 x 1.5 mm)
and ``examples/channels.vti`` (a facies segmentation, 4 classes, 1 mm). Cropped to keep the
test under a few seconds.

The knee segmentation of ``tests/data/real`` (mskt, MIT; 384 x 384 x 160 voxels of
0.365 x 0.365 x 0.7 mm on an oblique grid) checks the world placement: its largest bone is
meshed and compared with the label's voxels placed by SimpleITK, not by myomesh.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
import SimpleITK as sitk

from myomesh.imaging.labels import read_labelmap
from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.meshing.hexmesh import hexmesh_from_labels
from myomesh.meshing.quality import min_scaled_jacobian
from myomesh.meshing.surface import surfaces_from_labels

EXAMPLES = os.path.join(os.path.dirname(pv.__file__), "examples")
CASES = {
    "frog": ("frog_tissues.vti", (slice(180, 300), slice(180, 300), slice(56, 84))),
    "channels": ("channels.vti", (slice(0, 80), slice(0, 80), slice(0, 40))),
}


def shipped_labels(case: str) -> LabelMap:
    name, crop = CASES[case]
    image = pv.read(os.path.join(EXAMPLES, name))
    if image.point_data.keys():  # values on points: one per voxel
        dims, values = image.dimensions, image.point_data[image.point_data.keys()[0]]
    else:  # values on cells
        dims = tuple(n - 1 for n in image.dimensions)
        values = image.cell_data[image.cell_data.keys()[0]]
    array = np.asarray(values).reshape(dims[::-1]).transpose(2, 1, 0)[crop]  # [i, j, k]
    ids = [int(i) for i in np.unique(array) if i > 0]
    table = LabelTable(tuple(LabelEntry(i, f"{case}{i}") for i in ids))
    return LabelMap(array.astype(np.int16), Geometry(image.spacing, image.origin), table)


@pytest.mark.parametrize("case", sorted(CASES))
def test_shipped_segmentation_meshes_at_native_resolution_with_the_voxel_volume(case):
    labels = shipped_labels(case)
    spacing = labels.geometry.spacing
    mesh = hexmesh_from_labels(labels, element_size_mm=spacing)
    assert min_scaled_jacobian(mesh.nodes, mesh.hexes).min() > 0.999  # every Jacobian > 0
    x = mesh.nodes[mesh.hexes]  # (m, 8, 3); unsmoothed voxel hexes are parallelepipeds, so
    # the volume is the triple product of the three edges at node 0 (VTK order: 1, 3, 4)
    e1, e3, e4 = (x[:, a] - x[:, 0] for a in (1, 3, 4))
    volume = np.einsum("ei,ei->e", e1, np.cross(e3, e4))  # (m,) mm^3
    voxel = float(np.prod(spacing))
    for e in labels.table.entries:
        expected = np.count_nonzero(labels.array == e.id) * voxel
        got = volume[mesh.hex_sets[e.name]].sum()
        assert got == pytest.approx(expected, rel=1e-12), e.name


@pytest.mark.parametrize("case", sorted(CASES))
def test_shipped_segmentation_coarse_volume_within_the_mixed_cell_bound(case):
    # At two voxels per cell edge the majority rule errs only in mixed cells (those holding
    # the label and something else), by at most half a cell each: |V_mesh - V_voxels| <=
    # 0.5 * N_mixed * h^3. N_mixed is counted here independently by block sums.
    labels = shipped_labels(case)
    h = 2 * np.asarray(labels.geometry.spacing)
    mesh = hexmesh_from_labels(labels, element_size_mm=h)
    assert min_scaled_jacobian(mesh.nodes, mesh.hexes).min() > 0
    ni, nj, nk = (n // 2 for n in labels.shape)  # the crops have even sizes
    cell = float(np.prod(h))
    for e in labels.table.entries:
        inside = labels.array == e.id
        counts = inside.reshape(ni, 2, nj, 2, nk, 2).sum(axis=(1, 3, 5))  # (cells) 0..8
        mixed = np.count_nonzero((counts > 0) & (counts < 8))
        v_vox = inside.sum() * cell / 8
        v_mesh = len(mesh.hex_sets.get(e.name, [])) * cell
        assert abs(v_mesh - v_vox) <= 0.5 * mixed * cell + 1e-9, e.name


# -- the oblique knee label map ----------------------------------------------------------

KNEE = Path(__file__).resolve().parents[1] / "data" / "real" / "knee_bones_cartilage_labels.nrrd"
KNEE_BLOCK = np.array([8, 8, 4])  # voxels per cell edge: h = (2.92, 2.92, 2.8) mm


@pytest.fixture(scope="module")
def knee_bone():
    """(label map, largest label's entry, its voxel index (n, 3) [i, j, k], SimpleITK image)."""
    labels = read_labelmap(KNEE)
    image = sitk.ReadImage(str(KNEE))
    counts = np.bincount(labels.array.ravel())
    counts[0] = 0
    entry = labels.table.by_id(int(counts.argmax()))                      # the femur
    ijk = np.argwhere(sitk.GetArrayFromImage(image) == entry.id)[:, ::-1]  # (n, 3) [i, j, k]
    return labels, entry, ijk, image


def _voxel_cloud(ijk: np.ndarray, image: sitk.Image) -> tuple[np.ndarray, np.ndarray]:
    """World centroid (3,) mm and covariance (3, 3) mm^2 of the voxels, placed by SimpleITK:
    the centroid through TransformContinuousIndexToPhysicalPoint, the covariance from ITK's
    direction, origin and spacing (each voxel's own box adds D diag(s^2 / 12) D^T)."""
    centroid = np.array(image.TransformContinuousIndexToPhysicalPoint(ijk.mean(axis=0).tolist()))
    d = np.asarray(image.GetDirection()).reshape(3, 3)
    s = np.asarray(image.GetSpacing())
    world = np.asarray(image.GetOrigin()) + (ijk * s) @ d.T                # (n, 3) mm
    cov = np.cov(world.T, bias=True) + d @ np.diag(s ** 2 / 12) @ d.T
    return centroid, cov


def _hex_moments(mesh, hexes) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume (mm^3), centroid (3,) mm and covariance (3, 3) mm^2 of unsmoothed voxel hexes.

    Each hex is a parallelepiped with edges e1, e3, e4 at node 0 (VTK order): volume
    e1 . (e3 x e4), centroid the mean of its corners, own covariance (e1 e1' + e3 e3' +
    e4 e4') / 12.
    """
    x = mesh.nodes[mesh.hexes[hexes]]                                      # (m, 8, 3)
    e = np.stack([x[:, a] - x[:, 0] for a in (1, 3, 4)], axis=1)           # (m, 3, 3)
    vol = np.einsum("ei,ei->e", e[:, 0], np.cross(e[:, 1], e[:, 2]))       # (m,) mm^3
    total = vol.sum()
    centre = x.mean(axis=1)                                                # (m, 3)
    centroid = vol @ centre / total
    r = centre - centroid
    own = np.einsum("eai,eaj->eij", e, e) / 12                             # (m, 3, 3)
    cov = np.einsum("e,eij->ij", vol, np.einsum("ei,ej->eij", r, r) + own) / total
    return float(total), centroid, cov


def _axis_angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (3,) degrees between the principal axes of covariances a and b (by rank)."""
    _, va = np.linalg.eigh(a)
    _, vb = np.linalg.eigh(b)
    return np.degrees(np.arccos(np.clip(np.abs(np.sum(va * vb, axis=0)), 0.0, 1.0)))


def test_oblique_knee_bone_hexes_sit_where_simpleitk_puts_the_voxels(knee_bone):
    labels, entry, ijk, image = knee_bone
    assert not np.allclose(labels.geometry.direction_matrix, np.eye(3), atol=0.05)  # oblique
    h = KNEE_BLOCK * np.asarray(labels.geometry.spacing)
    mesh = hexmesh_from_labels(labels, element_size_mm=h, names=[entry.name])
    assert min_scaled_jacobian(mesh.nodes, mesh.hexes).min() > 0.999
    volume, centroid, cov = _hex_moments(mesh, mesh.hex_sets[entry.name])

    # (a) volume within the mixed-cell bound (docs/meshing.md): at most half a cell per cell
    # holding the bone and something else, counted here by block sums of the voxels
    inside = labels.array == entry.id
    blocks = tuple(int(x) for pair in zip(np.asarray(labels.shape) // KNEE_BLOCK, KNEE_BLOCK)
                   for x in pair)
    counts = inside.reshape(blocks).sum(axis=(1, 3, 5))
    mixed = np.count_nonzero((counts > 0) & (counts < KNEE_BLOCK.prod()))
    cell = float(np.prod(h))
    voxels = len(ijk) * float(np.prod(labels.geometry.spacing))
    assert abs(volume - voxels) <= 0.5 * mixed * cell
    assert volume == pytest.approx(voxels, rel=0.05)                      # QA volume_match

    # (b) centroid, (c) principal axes against the voxel cloud placed by SimpleITK
    ref_centroid, ref_cov = _voxel_cloud(ijk, image)
    assert np.linalg.norm(centroid - ref_centroid) < 0.1 * h.min()
    variances = np.linalg.eigvalsh(ref_cov)                                # ascending, mm^2
    assert np.all(np.diff(variances) > 0.1 * variances[1:])  # distinct axes: angles mean
    assert np.all(_axis_angles_deg(cov, ref_cov) < 3.0)      # something


def test_oblique_knee_bone_surface_sits_where_simpleitk_puts_the_voxels(knee_bone):
    labels, entry, ijk, image = knee_bone
    surface = surfaces_from_labels(labels, [entry.name])[entry.name]
    v = surface.vertices[surface.faces]                                    # (f, 3, 3) mm
    six_vol = np.einsum("fi,fi->f", v[:, 0], np.cross(v[:, 1], v[:, 2]))   # (f,) signed
    centroid = (six_vol[:, None] * v.sum(axis=1)).sum(axis=0) / (4 * six_vol.sum())
    ref_centroid, _ = _voxel_cloud(ijk, image)
    voxels = len(ijk) * float(np.prod(labels.geometry.spacing))
    assert surface.volume_mm3 == pytest.approx(voxels, rel=0.01)
    assert np.linalg.norm(centroid - ref_centroid) < min(labels.geometry.spacing)
