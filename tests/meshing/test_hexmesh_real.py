"""Acceptance: label maps that no one here wrote mesh into valid hexes.

Two real segmentations ship inside installed packages (files on disk, nothing downloaded):
pyvista's ``examples/frog_tissues.vti`` (a frog MRI segmentation, 25 tissues, 1 x 1 x 1.5 mm)
and ``examples/channels.vti`` (a facies segmentation, 4 classes, 1 mm). Cropped to keep the
test under a few seconds.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import pyvista as pv

from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.meshing.hexmesh import hexmesh_from_labels
from myomesh.meshing.quality import min_scaled_jacobian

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
