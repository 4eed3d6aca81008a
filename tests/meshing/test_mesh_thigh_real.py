"""Acceptance: ``myomesh mesh`` on a real segmentation of 20 thigh muscles, both legs, no bones
(tests/data/real, from mskt 0.1.22, MIT; 320 x 320 x 83 voxels of 1.5 x 1.5 x 6 mm; its label
table is the sidecar thigh_muscles_labels.labels.yaml).

At 12 mm (8 x 8 x 2 voxels per cell) every muscle's hex volume stays within the mixed-cell
bound of docs/meshing.md. Thin muscles lose more than the QA rule's 5 % at that size: cells
shared by two or three touching muscles often give none of them the majority. The 5 % rule
is checked where it holds, at 3 x 3 x 6 mm (2 x 2 x 1 voxels per cell).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from myomesh.imaging.labels import read_labelmap
from myomesh.meshfile import read_mesh
from myomesh.meshing.hexmesh import hexmesh_from_labels
from myomesh.meshing.quality import VOLUME_TOLERANCE, build_quality_report
from myomesh.pipelines.cli import main

THIGH = Path(__file__).resolve().parents[1] / "data" / "real" / "thigh_muscles_labels.nii.gz"
ELEMENT_MM = 12.0
BLOCK = (8, 8, 2)  # voxels per 12 mm cell along i, j, k


def _hex_volumes(mesh) -> np.ndarray:
    """(m,) mm^3 of unsmoothed voxel hexes: the triple product of the edges at node 0."""
    x = mesh.nodes[mesh.hexes]
    e1, e3, e4 = (x[:, a] - x[:, 0] for a in (1, 3, 4))
    return np.einsum("ei,ei->e", e1, np.cross(e3, e4))


@pytest.fixture(scope="module")
def thigh(tmp_path_factory):
    """(labels, mesh read back from mesh.vtu, mesh_report.json) of ``myomesh mesh`` at 12 mm:
    every muscle with Laplace fibres and automatic ends. With no bone or tendon to touch,
    automatic ends find nothing, so each muscle takes the principal-axis fallback."""
    labels = read_labelmap(THIGH)
    folder = tmp_path_factory.mktemp("thigh")
    muscles = {e.name: {"fibres": {"method": "laplace", "fallback": "principal_axis"}}
               for e in labels.table.with_role("muscle")}
    config = folder / "mesh.yaml"
    config.write_text(yaml.safe_dump({"element_size_mm": ELEMENT_MM, "muscles": muscles,
                                      "picture": False}))
    assert main(["mesh", str(THIGH), "--config", str(config), "--out", str(folder / "out")]) == 0
    report = json.loads((folder / "out" / "mesh_report.json").read_text())
    return labels, read_mesh(folder / "out" / "mesh.vtu"), report


def test_all_twenty_thigh_muscles_mesh_within_the_mixed_cell_bound(thigh):
    labels, mesh, report = thigh
    names = [e.name for e in labels.table.entries]
    assert len(names) == 20 and set(report["muscles"]) == set(names)
    assert report["min_scaled_jacobian"] > 0.999
    volume = _hex_volumes(mesh)
    cell = ELEMENT_MM ** 3
    voxel = float(np.prod(labels.geometry.spacing))
    # cells cover the image and past it (83 voxels along k make 41.5 cells): pad with
    # background to whole cells, as the cell fractions count the outside
    whole = -(-np.asarray(labels.shape) // BLOCK) * BLOCK                # (3,) voxels
    padded = np.zeros(tuple(whole), labels.array.dtype)
    padded[tuple(slice(0, n) for n in labels.shape)] = labels.array
    blocks = tuple(int(x) for pair in zip(np.asarray(padded.shape) // BLOCK, BLOCK) for x in pair)
    for e in labels.table.entries:
        counts = (padded == e.id).reshape(blocks).sum(axis=(1, 3, 5))     # voxels per cell
        mixed = np.count_nonzero((counts > 0) & (counts < np.prod(BLOCK)))
        v_vox = np.count_nonzero(labels.array == e.id) * voxel
        v_mesh = volume[mesh.hex_sets[e.name]].sum()
        assert abs(v_mesh - v_vox) <= 0.5 * mixed * cell, e.name


def test_thigh_muscles_without_bones_take_the_principal_axis_fallback(thigh):
    _, mesh, report = thigh
    for name, entry in report["muscles"].items():
        assert entry["fibre_method"] == "principal_axis (fallback)", name
        assert entry["contacts"] == [], name
        fibres = mesh.hex_data["fibre"][mesh.hex_sets[name]]
        np.testing.assert_allclose(np.linalg.norm(fibres, axis=1), 1.0, atol=1e-9)
    assert len(report["warnings"]) == 20
    assert all("touches no tendon or bone" in w for w in report["warnings"])


def test_thigh_muscle_volumes_pass_the_qa_rule_at_two_voxels_per_cell():
    labels = read_labelmap(THIGH)
    mesh = hexmesh_from_labels(labels, element_size_mm=(3.0, 3.0, 6.0))
    report = build_quality_report(mesh, labels)
    assert len(report.volumes) == 20
    worst = max(abs(v["relative_error"]) for v in report.volumes.values())
    assert worst <= VOLUME_TOLERANCE
    assert {r.name: r.passed for r in report.rules}["volume_match"]
