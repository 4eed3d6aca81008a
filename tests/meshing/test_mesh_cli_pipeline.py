"""meshing.pipeline.mesh_from_labels on a small bone-muscle-tendon-bone label map: automatic
ends, tendons, tendon-label removal with renumbering, the line-of-action model, fraction rules
from the config (including a fraction image file), and the picture fallback."""

import numpy as np
import pytest
import SimpleITK as sitk
import yaml

from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.meshing import fibre_picture
from myomesh.meshing.hexfaces import hex_centroids, hex_volumes
from myomesh.meshing.pipeline import mesh_from_labels, write_bundle
from myomesh.configio import Section
from myomesh.errors import ConfigError

TABLE = LabelTable((LabelEntry(1, "muscle", "muscle"), LabelEntry(2, "tendon", "tendon"),
                    LabelEntry(3, "base", "bone"), LabelEntry(4, "top", "bone")))


def _labels() -> LabelMap:
    """z: base bone 0-2, muscle cylinder 3-12 (on the base), tendon disc 13-14, top bone 15-17."""
    n = 12
    c = np.arange(n) + 0.5 - n / 2
    x, y = np.meshgrid(c, c, indexing="ij")
    r = np.hypot(x, y)
    a = np.zeros((n, n, 18), np.uint8)
    a[..., 0:3] = 3
    a[..., 3:13][r <= 4.0] = 1
    a[..., 13:15][r <= 2.0] = 2
    a[..., 15:18] = 4
    return LabelMap(a, Geometry(spacing=(1.0, 1.0, 1.0), origin=(-5.5, -5.5, 0.5)), TABLE)


BASE = {"element_size_mm": 1.0, "bones": ["base", "top"], "tendon_labels": ["tendon"],
        "picture": False}


def test_solid_muscle_with_tendons_and_renumbered_sets():
    cfg = {**BASE, "fibre_types": ["I", "II"], "muscles": {"muscle": {
        "fractions": {"rule": "proximal_distal", "at_origin": [0.3, 0.7],
                      "at_insertion": [0.6, 0.4]},
        "tendons": [{"name": "t_top", "end": "origin", "bone": "top", "via": "tendon"},
                    {"name": "t_base", "end": "insertion", "bone": "base"}]}}}
    b = mesh_from_labels(_labels(), cfg)
    mesh = b.mesh
    mesh.validate()
    lab = _labels()
    assert mesh.n_hexes == int((lab.array == 1).sum() + (lab.array >= 3).sum())
    assert "tendon" not in mesh.hex_sets and "tendon" not in b.roles
    # auto ends: the tendon contact is superior, so it is the origin
    entry = b.report["muscles"]["muscle"]
    assert entry["origin"]["centroid_mm"][2] > entry["insertion"]["centroid_mm"][2]
    muscle = mesh.hex_sets["muscle"]
    fibre = mesh.hex_data["fibre"][muscle]
    np.testing.assert_allclose(np.linalg.norm(fibre, axis=1), 1, atol=1e-12)
    assert (fibre[:, 2] < 0).all()          # from the origin (top) towards the insertion
    # origin/insertion node sets survive the renumbering and sit on the muscle's ends
    z = mesh.nodes[:, 2]
    assert np.allclose(z[mesh.node_sets["muscle_origin"]], 13.0)
    assert np.allclose(z[mesh.node_sets["muscle_insertion"]], 3.0)
    # proximal-distal fractions: linear between the end centroids (t from origin, z=13, to 3)
    c = hex_centroids(mesh.nodes, mesh.hexes[muscle])
    t = np.clip((13.0 - c[:, 2]) / 10.0, 0, 1)
    np.testing.assert_allclose(mesh.hex_data["fractions"][muscle, 0], 0.3 + 0.3 * t, atol=1e-12)
    assert (mesh.hex_data["fractions"][mesh.hex_sets["base"]] == 0).all()
    # tendons: truss ends on the muscle and on the named bones, areas sum to the end areas
    for name, bone in (("t_top", "top"), ("t_base", "base")):
        ids = mesh.truss_sets[name]
        ends = mesh.trusses[ids]
        assert np.isin(ends[:, 0], np.unique(mesh.hexes[muscle])).all()
        assert np.isin(ends[:, 1], np.unique(mesh.hexes[mesh.hex_sets[bone]])).all()
        length = np.linalg.norm(mesh.nodes[ends[:, 1]] - mesh.nodes[ends[:, 0]], axis=1)
        assert (length > 0).all()
        assert mesh.truss_data["area"][ids].sum() == pytest.approx(
            b.report["tendons"][name]["muscle_end_area_mm2"], rel=1e-12)
    assert b.report["tendons"]["t_top"]["length_min_mm"] == pytest.approx(2.0)  # tendon length


def test_line_of_action_model_replaces_the_hexes():
    cfg = {**BASE, "muscles": {"muscle": {"model": "line", "line": {
        "segments": 3, "origin_bone": "top", "insertion_bone": "base"}}}}
    lab = _labels()
    b = mesh_from_labels(lab, cfg)
    mesh = b.mesh
    assert "muscle" not in mesh.hex_sets and b.roles["muscle_hill"] == "muscle_line"
    ids = mesh.truss_sets["muscle_hill"]
    assert len(ids) == 3 and mesh.n_trusses == 3
    length = np.linalg.norm(mesh.nodes[mesh.trusses[ids, 1]] - mesh.nodes[mesh.trusses[ids, 0]],
                            axis=1).sum()
    volume = float((lab.array == 1).sum())            # 1 mm voxels, 1 mm hexes
    assert mesh.truss_data["area"][ids[0]] * length == pytest.approx(volume, rel=1e-12)
    assert (mesh.truss_data["modulus"][ids] == 0).all()


def test_fraction_image_named_in_the_config(tmp_path):
    lab = _labels()
    field = np.broadcast_to(np.linspace(0.2, 0.8, 18), lab.shape).astype(np.float32)
    img = sitk.GetImageFromArray(np.ascontiguousarray(field.transpose(2, 1, 0)))
    img.SetOrigin(lab.geometry.origin)
    sitk.WriteImage(img, str(tmp_path / "typeI.nrrd"))
    cfg = {**BASE, "fibre_types": ["I", "II"], "muscles": {"muscle": {
        "fractions": {"rule": "image", "images": {"I": "typeI.nrrd"}}}}}
    (tmp_path / "mesh.yaml").write_text(yaml.safe_dump(cfg))
    b = mesh_from_labels(lab, Section.load(tmp_path / "mesh.yaml"))
    muscle = b.mesh.hex_sets["muscle"]
    c = hex_centroids(b.mesh.nodes, b.mesh.hexes[muscle])
    k = lab.geometry.world_to_index(c)[:, 2]          # linear in k: exact (trilinear)
    np.testing.assert_allclose(b.mesh.hex_data["fractions"][muscle, 0], 0.2 + 0.6 * k / 17,
                               atol=1e-6)             # float32 image: 1e-6
    cfg["muscles"]["muscle"]["fractions"]["images"] = {"I": "missing.nrrd"}
    (tmp_path / "mesh.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match="mesh.yaml: muscles.muscle.fractions.images.I: "
                                          "fraction image .*missing.nrrd not found"):
        mesh_from_labels(lab, Section.load(tmp_path / "mesh.yaml"))


def test_picture_falls_back_to_matplotlib(tmp_path, monkeypatch):
    b = mesh_from_labels(_labels(), {**BASE, "picture": True, "muscles": {"muscle": {}}})

    def no_opengl(*_):
        raise RuntimeError("no OpenGL")

    monkeypatch.setattr(fibre_picture, "_render_pyvista", no_opengl)
    files = write_bundle(b, tmp_path)
    png = tmp_path / "fibres.png"
    assert png in [p.resolve() for p in files] or png in files
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert hex_volumes(b.mesh.nodes, b.mesh.hexes).sum() == pytest.approx(
        float((_labels().array != 2).sum() - (_labels().array == 0).sum()))


def test_unknown_landmark_and_bad_point_name_the_key():
    cfg = {**BASE, "muscles": {"muscle": {"fibres": {
        "origin": {"landmark": "nowhere", "radius_mm": 3}}}}}
    with pytest.raises(ConfigError, match=r"muscles.muscle.fibres.origin.landmark: unknown "
                                          r"landmark 'nowhere'; landmarks: a"):
        mesh_from_labels(_labels(), cfg, landmarks={"a": np.zeros(3)})
    cfg["muscles"]["muscle"]["fibres"]["origin"] = {"point": [0, 0], "radius_mm": 3}
    with pytest.raises(ConfigError, match=r"fibres.origin.point: expected \[x, y, z\] in mm"):
        mesh_from_labels(_labels(), cfg)


@pytest.mark.parametrize("value", [0, -0.2, 1.5])
def test_min_fraction_outside_0_1_names_the_key(value):
    """hexmesh_from_labels needs min_fraction in (0, 1]; the config says so, with the file and
    key path, before any meshing starts."""
    with pytest.raises(ConfigError) as err:
        mesh_from_labels(_labels(), Section({**BASE, "min_fraction": value}, "mesh.yaml"))
    assert str(err.value.where) == "mesh.yaml: min_fraction"
    assert f"must be in (0, 1] (the share of an element's voxels a label needs), found " \
           f"{value:g}" in str(err.value)
