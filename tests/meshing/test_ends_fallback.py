"""Automatic muscle ends when contacts cannot give them (meshing/pipeline.py,
``fibres.ends_fallback``): a muscle beside a bone it does not touch gets its two ends along its
principal axis, upper = origin, each ``ends_fraction`` of its length, with a warning; without
the fallback the same config is a one-line error naming the muscle."""

from __future__ import annotations

import numpy as np
import pytest

from myomesh.configio import Section
from myomesh.errors import MeshingError
from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.meshing.pipeline import mesh_from_labels


def labels() -> LabelMap:
    """A 4 x 4 x 20 mm muscle column (1 mm voxels) and a bone column 3 mm beside it."""
    a = np.zeros((12, 6, 22), dtype=np.int16)
    a[1:5, 1:5, 1:21] = 1
    a[8:11, 1:5, 1:21] = 2
    table = LabelTable((LabelEntry(1, "muscle", "muscle"), LabelEntry(2, "bone", "bone")))
    return LabelMap(a, Geometry((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), tuple(np.eye(3).ravel())),
                    table)


def config(fallback: str) -> Section:
    return Section({"element_size_mm": 1.0, "bones": ["bone"], "surfaces": {"enabled": False},
                    "muscles": {"muscle": {"fibres": {"ends_fallback": fallback,
                                                      "ends_fraction": 0.1}}}}, "mesh.yaml")


def test_principal_ends_when_the_muscle_touches_no_bone():
    bundle = mesh_from_labels(labels(), config("principal_end"))
    mesh = bundle.mesh
    z = mesh.nodes[:, 2]
    origin, insertion = (mesh.node_sets[f"muscle_{end}"] for end in ("origin", "insertion"))
    # the muscle (voxel centres z 1..20 mm, so its hexes span 0.5..20.5 mm): its surface nodes
    # within 10 % of its 20 mm length of each end
    assert z[origin].min() >= 18.5 - 1e-9 and z[origin].max() == pytest.approx(20.5)
    assert z[insertion].max() <= 2.5 + 1e-9 and z[insertion].min() == pytest.approx(0.5)
    ids = mesh.hex_sets["muscle"]
    middle = ids[np.abs(mesh.nodes[mesh.hexes[ids]].mean(axis=1)[:, 2] - 10.5) < 5.0]
    # from the origin (top) to the insertion, axial away from the ends' corners
    assert np.allclose(mesh.hex_data["fibre"][middle], [0.0, 0.0, -1.0], atol=1e-3)
    assert any("principal axis instead" in w for w in bundle.report["warnings"])
    length = bundle.report["muscles"]["muscle"]["architecture"]["fibre_length_mm"]["mean"]
    assert 18.0 <= length <= 21.0          # between the end regions and the whole column


def test_without_the_fallback_it_is_an_error_naming_the_muscle():
    with pytest.raises(MeshingError, match="muscle 'muscle' touches no tendon or bone"):
        mesh_from_labels(labels(), config("none"))
