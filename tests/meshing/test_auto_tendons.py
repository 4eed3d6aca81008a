"""Tendons found from the label map (meshing/pipeline.py, ``auto_tendons``): a muscle end that
touches a tendon label which touches a bone gets tendon trusses through that label to the
bone; an end the muscle's own ``tendons`` hold is left alone; a tendon label that touches no
bone is a warning. And the automatic ends skip a patch that touches the largest one (a muscle
lying on two bones where they meet)."""

from __future__ import annotations

import numpy as np

from myomesh.configio import Section
from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.meshing.pipeline import mesh_from_labels

GEOMETRY = Geometry((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), tuple(np.eye(3).ravel()))


def labels(tendon_on_bone: bool = True) -> LabelMap:
    """A 4 x 4 x 12 mm muscle column (1 mm voxels, z 3-14) on a bone slab (z 0-2) with a
    2 x 2 x 4 mm tendon label on its top (z 15-18) whose far end lies on a second bone
    (z 19-21), or, with ``tendon_on_bone`` false, clear of it (z 21)."""
    a = np.zeros((8, 8, 24), dtype=np.int16)
    a[:, :, 0:3] = 2                                   # lower bone
    a[2:6, 2:6, 3:15] = 1                              # muscle
    a[3:5, 3:5, 15:19] = 3                             # tendon label
    a[:, :, 19 if tendon_on_bone else 21:22] = 4       # upper bone
    table = LabelTable((LabelEntry(1, "muscle", "muscle"), LabelEntry(2, "tibia", "bone"),
                        LabelEntry(3, "tendon", "tendon"), LabelEntry(4, "femur", "bone")))
    return LabelMap(a, GEOMETRY, table)


def config(muscle: dict) -> Section:
    return Section({"element_size_mm": 1.0, "bones": ["tibia", "femur"],
                    "tendon_labels": ["tendon"], "surfaces": {"enabled": False},
                    "picture": False, "muscles": {"muscle": muscle}}, "mesh.yaml")


def test_an_end_on_a_tendon_label_gets_a_tendon_to_the_bone_the_label_touches():
    bundle = mesh_from_labels(labels(), config({"auto_tendons": {"enabled": True,
                                                                 "modulus_mpa": 800.0}}))
    mesh, report = bundle.mesh, bundle.report
    assert set(report["tendons"]) == {"muscle_origin_tendon"}
    tendon = report["tendons"]["muscle_origin_tendon"]
    assert (tendon["end"], tendon["bone"], tendon["via"]) == ("origin", "femur", "tendon")
    assert bundle.roles["muscle_origin_tendon"] == "tendon"
    trusses = mesh.trusses[mesh.truss_sets["muscle_origin_tendon"]]
    # each truss from an origin node (the muscle top face, z 14.5, where the tendon label's
    # voxels x, y 3-4 sit) to the femur's face (z 18.5) where the tendon label touches it
    np.testing.assert_array_equal(np.sort(trusses[:, 0]), np.sort(mesh.node_sets["muscle_origin"]))
    assert len(trusses) == 9
    assert np.allclose(mesh.nodes[trusses[:, 0], 2], 14.5)
    assert np.allclose(mesh.nodes[trusses[:, 1], 2], 18.5)
    assert np.all(np.abs(mesh.nodes[trusses[:, 1], :2] - 3.5) <= 1.0 + 1e-9)
    assert np.allclose(mesh.truss_data["modulus"][mesh.truss_sets["muscle_origin_tendon"]], 800.0)
    # the tendon label's hexes are gone; the insertion on the tibia has no tendon
    assert "tendon" not in mesh.hex_sets


def test_an_end_the_config_holds_keeps_its_own_tendon():
    own = {"name": "own", "end": "origin", "bone": "femur", "via": "tendon"}
    bundle = mesh_from_labels(labels(), config({"tendons": [own],
                                                "auto_tendons": {"enabled": True}}))
    assert set(bundle.report["tendons"]) == {"own"}


def test_off_by_default_and_a_tendon_label_touching_no_bone_is_a_warning():
    assert mesh_from_labels(labels(), config({})).report["tendons"] == {}
    bundle = mesh_from_labels(labels(tendon_on_bone=False),
                              config({"auto_tendons": {"enabled": True}}))
    assert bundle.report["tendons"] == {}
    assert any("touches the tendon label 'tendon', which touches no bone" in w
               for w in bundle.report["warnings"])


def test_automatic_ends_trim_a_patch_touching_the_largest():
    """A muscle lying along one bone over its whole length (the largest patch) whose top lies
    on a second bone that meets the first: the top patch shares the corner nodes with the
    long one. The ends are the long patch and the top patch less those shared nodes (before,
    origin and insertion shared nodes and the fibres failed)."""
    a = np.zeros((10, 6, 20), dtype=np.int16)
    a[0:3, :, 0:18] = 2                                 # long bone, x < 3
    a[3:7, 1:5, 2:16] = 1                               # muscle along it, x 3..7
    a[0:7, 1:5, 16:18] = 3                              # top bone, meets the long one
    table = LabelTable((LabelEntry(1, "muscle", "muscle"), LabelEntry(2, "long", "bone"),
                        LabelEntry(3, "top", "bone")))
    bundle = mesh_from_labels(LabelMap(a, GEOMETRY, table), Section(
        {"element_size_mm": 1.0, "bones": ["long", "top"], "surfaces": {"enabled": False},
         "picture": False, "muscles": {"muscle": {}}}, "mesh.yaml"))
    mesh = bundle.mesh
    origin, insertion = (mesh.node_sets[f"muscle_{end}"] for end in ("origin", "insertion"))
    assert not np.isin(origin, insertion).any()
    assert np.allclose(mesh.nodes[origin, 2], 15.5)             # the top patch (z = 15.5)
    assert np.all(mesh.nodes[origin, 0] > 2.5 + 1e-9)           # less the shared x = 2.5 edge
    assert np.allclose(mesh.nodes[insertion, 0], 2.5)           # the long patch
