"""The imaging commands end to end, and one test per kind of bad input (one-line errors)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pydicom
import pytest
import yaml
from imaging_helpers import assert_one_line_error, small_volume
from pydicom.data import get_testdata_file

from myomesh.imaging.io import read_labelmap, read_volume, write_labelmap
from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable

NIBABEL_DATA = Path(__import__("nibabel").__file__).parent / "tests" / "data"


@pytest.fixture(scope="module")
def phantom_dir(tmp_path_factory):
    """``myomesh phantom`` output at 2.5 mm (small and quick)."""
    from myomesh.pipelines.cli import main
    out = tmp_path_factory.mktemp("ph") / "phantom"
    assert main(["phantom", "--out", str(out), "--spacing", "2.5", "--quiet"]) == 0
    return out


def test_phantom_command_writes_every_output(phantom_dir):
    names = {p.name for p in phantom_dir.iterdir()}
    assert {"ct_dicom", "ct.nii.gz", "labels.nii.gz", "labels.labels.yaml", "labels.seg.nrrd",
            "landmarks.json", "segment.yaml", "phantom.json"} <= names
    ct = read_volume(phantom_dir / "ct_dicom")
    nifti = read_volume(phantom_dir / "ct.nii.gz")
    assert ct.modality == nifti.modality == "CT"
    np.testing.assert_allclose(ct.array, nifti.array, atol=0.03)     # DICOM quantum / 2
    truth = read_labelmap(phantom_dir / "labels.nii.gz", reference=ct)
    slicer = read_labelmap(phantom_dir / "labels.seg.nrrd", reference=ct)
    np.testing.assert_array_equal(truth.array, slicer.array)
    assert truth.table == slicer.table and truth.table.by_name("radius").role == "bone"
    landmarks = json.loads((phantom_dir / "landmarks.json").read_text())
    assert {"elbow_axis_medial", "elbow_axis_lateral", "humeral_head", "biceps_origin",
            "biceps_insertion", "hand", "forearm_distal_axis"} <= set(landmarks)


def test_phantom_refuses_a_foreign_folder(tmp_path, cli):
    (tmp_path / "notes.txt").write_text("mine")
    assert_one_line_error(*cli("phantom", "--out", tmp_path)[::2], "not a phantom folder")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_ingest_prints_summary_and_writes(phantom_dir, tmp_path, cli):
    code, out, err = cli("ingest", phantom_dir / "ct_dicom", "--out", tmp_path / "v.nii.gz",
                         "--labels", phantom_dir / "labels.nii.gz")
    assert code == 0, err
    assert "orientation LPS" in out and "modality    CT" in out and "series" in out
    assert "biceps" in out and "spacing     2.5 x 2.5 x 2.5 mm" in out
    assert read_volume(tmp_path / "v.nii.gz").shape == read_volume(phantom_dir / "ct.nii.gz").shape


def test_segment_command_scores_against_truth(phantom_dir, tmp_path, cli):
    config = yaml.safe_load((phantom_dir / "segment.yaml").read_text())
    (tmp_path / "seg.yaml").write_text(yaml.safe_dump(config))
    code, out, err = cli("segment", phantom_dir / "ct.nii.gz", "--config", tmp_path / "seg.yaml",
                         "--out", tmp_path / "seg.nii.gz", "--truth",
                         phantom_dir / "labels.nii.gz", "--quiet")
    assert code == 0, err
    dice = {line.split()[1]: float(line.split()[-1]) for line in out.splitlines() if "Dice" in line}
    assert min(dice[b] for b in ("humerus", "radius", "ulna")) >= 0.95
    assert dice["biceps"] >= 0.90
    assert (tmp_path / "seg.labels.yaml").is_file()


# -- bad input, one kind per test ------------------------------------------------------------

def test_empty_folder(tmp_path, cli):
    (tmp_path / "empty").mkdir()
    code, _, err = cli("ingest", tmp_path / "empty", "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(tmp_path / "empty"), "empty folder")
    assert not (tmp_path / "v.nii.gz").exists()


def test_folder_of_non_image_files(tmp_path, cli):
    folder = tmp_path / "docs"
    folder.mkdir()
    (folder / "readme.txt").write_text("not an image")
    (folder / "table.csv").write_text("a,b\n1,2\n")
    shutil.copy(get_testdata_file("rtstruct.dcm"), folder / "structures.dcm")  # DICOM, no pixels
    code, _, err = cli("ingest", folder, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder), "no DICOM image series among 3 files")


def test_two_series_and_no_choice(dicom_series, tmp_path, cli):
    dicom_series(name="study/a", description="arm", seed=1)
    dicom_series(name="study/b", description="scout", seed=2, shape=(12, 10, 5))
    code, _, err = cli("ingest", tmp_path / "study", "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(tmp_path / "study"), "2 DICOM series found",
                          "'arm' (8 files)", "'scout' (5 files)")


def test_truncated_slice(dicom_series, tmp_path, cli):
    _, folder, paths = dicom_series()
    data = paths[3].read_bytes()
    paths[3].write_bytes(data[: len(data) - 57])
    code, _, err = cli("ingest", folder, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(paths[3]), "truncated slice")


def test_real_truncated_file(tmp_path, cli):
    """pydicom's MR_truncated.dcm, placed beside a good copy of MR_small."""
    folder = tmp_path / "mr"
    folder.mkdir()
    shutil.copy(get_testdata_file("MR_truncated.dcm"), folder / "a.dcm")
    code, _, err = cli("ingest", folder / "a.dcm", "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder / "a.dcm"), "truncated slice")


def test_missing_slice(dicom_series, tmp_path, cli):
    _, folder, paths = dicom_series(shape=(12, 10, 9))
    paths[4].unlink()
    code, _, err = cli("ingest", folder, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder), "missing slices", "(1 missing)", "--resample")


def test_missing_slice_read_when_resampling_is_asked(dicom_series):
    volume, folder, paths = dicom_series(shape=(12, 10, 9))
    paths[4].unlink()
    back = read_volume(folder, resample_spacing=2.5)
    assert back.shape[2] == 9 and any("missing slices" in n for n in back.provenance.notes)
    # Interpolated slice 4 is the mean of its neighbours (linear in z); in-plane 2.5 mm grid.
    assert back.geometry.spacing == (2.5, 2.5, 2.5)


def test_mixed_spacing(dicom_series, tmp_path, cli):
    _, folder, paths = dicom_series()
    for k, path in enumerate(paths):
        ds = pydicom.dcmread(path)
        normal_offset = [0.0, 1.0, 2.2, 3.0, 4.5, 5.0, 6.1, 7.0][k] * 2.5
        ds.ImagePositionPatient = [ds.ImagePositionPatient[0], ds.ImagePositionPatient[1],
                                   104.0 + normal_offset]
        ds.save_as(path)
    code, _, err = cli("ingest", folder, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder), "mixed slice spacing")


def test_single_2d_slice(tmp_path, cli):
    """pydicom's CT_small.dcm: one real CT slice, alone in a folder and given directly."""
    folder = tmp_path / "one"
    folder.mkdir()
    shutil.copy(get_testdata_file("CT_small.dcm"), folder / "CT_small.dcm")
    for source in (folder, folder / "CT_small.dcm"):
        code, _, err = cli("ingest", source, "--out", tmp_path / "v.nii.gz")
        assert_one_line_error(code, err, str(source), "a single 2-D slice")


def test_4d_nifti(tmp_path, cli):
    """nibabel's example4d.nii.gz (a real 4-D fMRI example)."""
    source = NIBABEL_DATA / "example4d.nii.gz"
    code, _, err = cli("ingest", source, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(source), "4-D image of size 128x96x24x2")


def test_label_map_geometry_differs_from_image(tmp_path, cli):
    volume = small_volume()
    (tmp_path / "img").mkdir()
    from myomesh.imaging.io import write_volume
    write_volume(volume, tmp_path / "img" / "ct.nii.gz")
    g = volume.geometry
    shifted = Geometry(g.spacing, tuple(np.asarray(g.origin) + [0.35, 0, 0]), g.direction)
    labels = LabelMap(np.ones(volume.shape, np.uint8), shifted,
                      LabelTable((LabelEntry(1, "biceps", "muscle"),)))
    write_labelmap(labels, tmp_path / "labels.nii.gz")
    code, _, err = cli("ingest", tmp_path / "img" / "ct.nii.gz", "--out", tmp_path / "v.nii.gz",
                       "--labels", tmp_path / "labels.nii.gz")
    assert_one_line_error(code, err, str(tmp_path / "labels.nii.gz"),
                          "label map geometry differs from its image")
    assert not (tmp_path / "v.nii.gz").exists()


def test_gantry_tilt(dicom_series, tmp_path, cli):
    _, folder, paths = dicom_series()
    for k, path in enumerate(paths):             # shear: y drifts 0.5 mm per 2.5 mm slice
        ds = pydicom.dcmread(path)
        ds.ImagePositionPatient = [ds.ImagePositionPatient[0],
                                   float(ds.ImagePositionPatient[1]) + 0.5 * k,
                                   ds.ImagePositionPatient[2]]
        ds.save_as(path)
    code, _, err = cli("ingest", folder, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder), "gantry tilt", "11.31°")


def test_non_orthogonal_stack(dicom_series, tmp_path, cli):
    _, folder, paths = dicom_series()
    for path in paths:
        ds = pydicom.dcmread(path)
        ds.ImageOrientationPatient = [1, 0, 0, 0.1, 0.99498744, 0]
        ds.save_as(path)
    code, _, err = cli("ingest", folder, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder), "non-orthogonal stack")


def test_unknown_series_choice(dicom_series, tmp_path, cli):
    _, folder, _ = dicom_series(description="arm")
    code, _, err = cli("ingest", folder, "--series", "1.2.3.4", "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(folder), "no series matches '1.2.3.4'", "'arm'")


def test_bad_output_suffix_refused_before_reading(tmp_path, cli):
    code, _, err = cli("ingest", tmp_path / "nothing", "--out", tmp_path / "v.png")
    assert_one_line_error(code, err, "v.png", "cannot write .png")


def test_segment_config_errors_name_the_key(phantom_dir, tmp_path, cli):
    (tmp_path / "seg.yaml").write_text(yaml.safe_dump(
        {"bones": {"threshold_hu": 400, "labels": [{"name": "humerus", "seed": [0, 0, 0],
                                                    "colour": "red"}]}}))
    code, _, err = cli("segment", phantom_dir / "ct.nii.gz", "--config", tmp_path / "seg.yaml",
                       "--out", tmp_path / "s.nii.gz")
    assert_one_line_error(code, err, "seg.yaml: bones.labels[0].colour", "unknown key")
    (tmp_path / "seg.yaml").write_text(yaml.safe_dump(
        {"muscles": [{"name": "biceps", "seeds": [[0, -48, 130]], "window_hu": [80, 20]}]}))
    code, _, err = cli("segment", phantom_dir / "ct.nii.gz", "--config", tmp_path / "seg.yaml",
                       "--out", tmp_path / "s.nii.gz")
    assert_one_line_error(code, err, "seg.yaml: muscles[0].window_hu", "low < high")


def test_phantom_out_of_range_angle(tmp_path, cli):
    code, _, err = cli("phantom", "--out", tmp_path / "p", "--angle", "200")
    assert_one_line_error(code, err, "elbow angle must be within 0-150 degrees", "200")
    assert not (tmp_path / "p").exists()
