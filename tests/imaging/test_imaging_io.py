"""NIfTI/NRRD/MetaImage volumes and label maps: round trips, real files, table sources, checks."""

from __future__ import annotations

from pathlib import Path

import nibabel
import numpy as np
import pytest
import SimpleITK as sitk
from imaging_helpers import rotation, small_volume

from myomesh.imaging.io import read_label_table, read_labelmap, read_volume, write_labelmap, write_volume
from myomesh.imaging.labels import sidecar_path
from myomesh.imaging.regrid import to_sitk
from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable
from myomesh.errors import ConfigError, ImagingError

NIBABEL_DATA = Path(nibabel.__file__).parent / "tests" / "data"
TABLE = LabelTable((LabelEntry(1, "humerus", "bone"), LabelEntry(4, "biceps", "muscle"),
                    LabelEntry(5, "biceps_tendon", "tendon")))


def _labels(volume) -> LabelMap:
    array = np.zeros(volume.shape, np.uint8)
    array[2:6, 3:7, 1:4] = 1
    array[7:10, 1:4, 4:7] = 4
    array[0, 0, 0] = 5
    return LabelMap(array, volume.geometry, TABLE)


@pytest.mark.parametrize("suffix", [".nii.gz", ".nii", ".nrrd", ".mha"])
def test_volume_round_trip_with_rotated_direction(suffix, tmp_path):
    volume = small_volume(direction=rotation(0.5, -0.2, 1.1))
    write_volume(volume, tmp_path / f"v{suffix}")
    back = read_volume(tmp_path / f"v{suffix}")
    np.testing.assert_array_equal(back.array, volume.array)          # float32 stored as is
    np.testing.assert_allclose(back.geometry.origin, volume.geometry.origin, atol=1e-4)
    # NIfTI keeps the direction in a float32 quaternion/sform: ~1e-7 relative.
    np.testing.assert_allclose(back.geometry.direction, volume.geometry.direction, atol=1e-6)
    assert back.modality == "CT"


def test_nifti_from_nibabel_matches_nibabel_in_lps():
    """nibabel's anatomical.nii: same voxels; the affine is nibabel's RAS one flipped to LPS."""
    path = NIBABEL_DATA / "anatomical.nii"
    image = nibabel.load(path)
    volume = read_volume(path)
    np.testing.assert_allclose(volume.array, np.asarray(image.dataobj, dtype=np.float32),
                               rtol=1e-6)
    ras_to_lps = np.diag([-1.0, -1.0, 1.0, 1.0])
    np.testing.assert_allclose(volume.geometry.affine, ras_to_lps @ image.affine, atol=1e-4)
    # Both name the direction each index axis points to.
    assert volume.geometry.orientation_code == "".join(nibabel.aff2axcodes(image.affine))


def test_orientation_codes():
    assert Geometry((1, 1, 1)).orientation_code == "LPS"
    assert Geometry((1, 1, 1), direction=np.diag([-1, -1, 1])).orientation_code == "RAS"
    assert Geometry((1, 1, 1), direction=np.array([[0, 0, 1], [1, 0, 0], [0, -1, 0]])
                    ).orientation_code == "PIL"


@pytest.mark.parametrize("suffix", [".nii.gz", ".nrrd", ".seg.nrrd", ".mha"])
def test_labelmap_round_trip_keeps_table(suffix, tmp_path):
    volume = small_volume(direction=rotation(0.1, 0.2, 0.3))
    labels = _labels(volume)
    written = write_labelmap(labels, tmp_path / f"l{suffix}")
    assert (sidecar_path(tmp_path / f"l{suffix}") in written) == (suffix != ".seg.nrrd")
    back = read_labelmap(tmp_path / f"l{suffix}", reference=volume)
    np.testing.assert_array_equal(back.array, labels.array)
    assert back.table == TABLE


def test_slicer_multi_layer_segmentation(tmp_path):
    """A two-layer Slicer .seg.nrrd (overlapping segments need layers) merges when disjoint,
    and is refused when the segments really overlap; roles come from Slicer terminology."""
    layer0 = np.zeros((6, 5, 4), np.uint8)
    layer1 = np.zeros((6, 5, 4), np.uint8)
    layer0[:3] = 1
    layer1[4:] = 1
    unit = Geometry((1, 1, 1))
    image = sitk.Compose([to_sitk(layer0, unit), to_sitk(layer1, unit)])
    terms = ("Segmentation category and type - 3D Slicer General Anatomy list~SCT^123037004^"
             "Anatomical Structure~SCT^{code}^{word}~^^~Anatomic codes~^^~^^|")
    for n, (name, word) in enumerate((("femur", "Bone"), ("vastus", "Skeletal muscle"))):
        image.SetMetaData(f"Segment{n}_Name", name)
        image.SetMetaData(f"Segment{n}_LabelValue", "1")
        image.SetMetaData(f"Segment{n}_Layer", str(n))
        image.SetMetaData(f"Segment{n}_Tags", "TerminologyEntry:" + terms.format(code=1, word=word))
    sitk.WriteImage(image, str(tmp_path / "two.seg.nrrd"), True)
    merged = read_labelmap(tmp_path / "two.seg.nrrd")
    assert [(e.id, e.name, e.role) for e in merged.table.entries] == [
        (1, "femur", "bone"), (2, "vastus", "muscle")]
    np.testing.assert_array_equal(merged.mask("vastus"), layer1 == 1)
    layer1[2] = 1                                              # now row 2 is in both
    image2 = sitk.Compose([to_sitk(layer0, unit), to_sitk(layer1, unit)])
    for key in image.GetMetaDataKeys():
        if key.startswith("Segment"):
            image2.SetMetaData(key, image.GetMetaData(key))
    sitk.WriteImage(image2, str(tmp_path / "overlap.seg.nrrd"), True)
    with pytest.raises(ImagingError, match="overlap in 20 voxels"):
        read_labelmap(tmp_path / "overlap.seg.nrrd")


def _write_without_table(tmp_path) -> Path:
    """The test label image as a bare NIfTI (no sidecar table)."""
    volume = small_volume()
    sitk.WriteImage(to_sitk(_labels(volume).array, volume.geometry), str(tmp_path / "seg.nii.gz"))
    return tmp_path / "seg.nii.gz"


def test_itksnap_label_file_names_the_labels(tmp_path):
    _write_without_table(tmp_path)
    (tmp_path / "labels.txt").write_text(
        "################################################\n"
        "# ITK-SnAP Label Description File\n"
        "# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL\n"
        '    0     0    0    0        0  0  0    "Clear Label"\n'
        '    1   255    0    0        1  1  1    "Humerus"\n'
        '    4     0  255    0        1  1  1    "Biceps brachii"\n'
        '    5     0    0  255      0.5  1  1    "Distal tendon"\n')
    back = read_labelmap(tmp_path / "seg.nii.gz", table=tmp_path / "labels.txt")
    assert [e.name for e in back.table.entries] == ["Humerus", "Biceps brachii", "Distal tendon"]
    assert back.mask("Biceps brachii").sum() == 27


def test_yaml_table_and_its_errors(tmp_path):
    (tmp_path / "t.yaml").write_text("labels:\n  - {id: 1, name: humerus, role: bone}\n"
                                     "  - {id: 4, name: biceps, role: muscle}\n"
                                     "  - {id: 5, name: biceps_tendon, role: tendon}\n")
    assert read_label_table(tmp_path / "t.yaml") == TABLE
    (tmp_path / "bad.yaml").write_text("labels:\n  - {id: 1, name: a, role: ligament}\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: labels\[0\].role: must be one of"):
        read_label_table(tmp_path / "bad.yaml")
    (tmp_path / "dup.yaml").write_text("labels:\n  - {id: 1, name: a}\n  - {id: 1, name: b}\n")
    with pytest.raises(ConfigError, match="dup.yaml: labels: label table repeats an id"):
        read_label_table(tmp_path / "dup.yaml")


def test_ids_missing_from_the_table_are_refused(tmp_path):
    _write_without_table(tmp_path)
    short = LabelTable((LabelEntry(1, "humerus", "bone"),))
    with pytest.raises(ImagingError, match="label ids 4, 5 in the image are not in the label"):
        read_labelmap(tmp_path / "seg.nii.gz", table=short)
    auto = read_labelmap(tmp_path / "seg.nii.gz")                 # no table anywhere
    assert [e.name for e in auto.table.entries] == ["label_1", "label_4", "label_5"]


def test_non_integer_label_image_is_refused(tmp_path):
    volume = small_volume()
    write_volume(volume, tmp_path / "ct.nii.gz")
    with pytest.raises(ImagingError, match="non-integer values"):
        read_labelmap(tmp_path / "ct.nii.gz")


def test_slicer_style_cropped_labels_are_padded_into_the_image_grid(tmp_path):
    volume = small_volume(direction=rotation(0.3, 0.0, 0.0))
    labels = _labels(volume)
    start = np.array([2, 1, 1])
    cropped_origin = volume.geometry.index_to_world(start)
    crop = LabelMap(labels.array[2:10, 1:7, 1:7].copy(),
                    Geometry(volume.geometry.spacing, tuple(cropped_origin),
                             volume.geometry.direction), TABLE)
    write_labelmap(crop, tmp_path / "crop.seg.nrrd")
    back = read_labelmap(tmp_path / "crop.seg.nrrd", reference=volume)
    expected = np.zeros_like(labels.array)
    expected[2:10, 1:7, 1:7] = labels.array[2:10, 1:7, 1:7]
    np.testing.assert_array_equal(back.array, expected)
    assert back.geometry == volume.geometry


def test_unsupported_formats_are_refused(tmp_path):
    (tmp_path / "v.png").write_bytes(b"\x89PNG....")
    with pytest.raises(ImagingError, match="unsupported file type .png"):
        read_volume(tmp_path / "v.png")
    with pytest.raises(ImagingError, match="cannot write .mhd"):
        write_volume(small_volume(), tmp_path / "v.mhd")
    (tmp_path / "broken.nii.gz").write_bytes(b"not gzip at all")
    with pytest.raises(ImagingError, match="broken.nii.gz: cannot read image"):
        read_volume(tmp_path / "broken.nii.gz")


def test_write_is_atomic_on_failure(tmp_path, monkeypatch):
    """A failing writer leaves neither the final name nor a temporary file behind."""
    def boom(*args, **kwargs):
        raise RuntimeError("disk full")
    monkeypatch.setattr(sitk, "WriteImage", boom)
    with pytest.raises(RuntimeError):
        write_volume(small_volume(), tmp_path / "v.nii.gz")
    assert list(tmp_path.iterdir()) == []
