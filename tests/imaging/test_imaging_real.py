"""Real MR data (tests/data/real, from mskt 0.1.22, MIT): a multi-echo knee DICOM series and
two label maps (thigh muscles in NIfTI with a sidecar table, an oblique knee NRRD).

The knee series holds two echoes (TE 6.312 and 12.624 ms) at each of its 10 slice positions,
in one series: without an echo choice it must be refused, with one it must read to one echo's
stack. Geometry is checked against the headers read here with pydicom and against
SimpleITK's own series reader; intensities against T2 decay.
"""

from __future__ import annotations

import gzip
import re
import shutil
from pathlib import Path

import numpy as np
import pydicom
import pytest
import SimpleITK as sitk
from imaging_helpers import assert_one_line_error, small_volume

from myomesh.errors import ImagingError
from myomesh.imaging.dicom import write_dicom_series
from myomesh.imaging.echoes import parse_echo_choice
from myomesh.imaging.io import read_labelmap, read_volume

DATA = Path(__file__).resolve().parents[1] / "data" / "real"
KNEE_DICOM = DATA / "knee_mese_t2_dicom"
KNEE_LABELS = DATA / "knee_bones_cartilage_labels.nrrd"
THIGH_LABELS = DATA / "thigh_muscles_labels.nii.gz"
ECHO_TIMES_MS = (6.312, 12.624)
POSITIONS = 10


def _headers_of_echo(te_ms: float) -> list[pydicom.Dataset]:
    """The knee slices of one echo, read here with pydicom (independent of myomesh)."""
    out = []
    for path in sorted(KNEE_DICOM.iterdir()):
        ds = pydicom.dcmread(path, stop_before_pixels=True)
        if abs(float(ds.EchoTime) - te_ms) < 1e-3:
            out.append(ds)
    return out


# -- the multi-echo series ---------------------------------------------------------------

def test_multi_echo_series_without_a_choice_is_refused_listing_both_echoes():
    with pytest.raises(ImagingError) as err:
        read_volume(KNEE_DICOM)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(str(KNEE_DICOM))
    assert f"holds 2 echoes at each of its {POSITIONS} slice positions" in text
    assert f"echo 1: TE 6.312 ms ({POSITIONS} images)" in text
    assert f"echo 2: TE 12.624 ms ({POSITIONS} images)" in text
    assert "--echo" in text


def test_ingest_command_refuses_the_mixed_series_and_reads_a_chosen_echo(cli, tmp_path):
    code, _, err = cli("ingest", KNEE_DICOM, "--out", tmp_path / "v.nii.gz")
    assert_one_line_error(code, err, str(KNEE_DICOM), "2 echoes", "TE 12.624 ms", "--echo")
    assert not (tmp_path / "v.nii.gz").exists()
    code, out, _ = cli("ingest", KNEE_DICOM, "--out", tmp_path / "v.nii.gz", "--echo", "12.6ms")
    assert code == 0
    assert "note        echo 2 of 2: TE 12.624 ms" in out
    assert read_volume(tmp_path / "v.nii.gz").shape == (256, 256, POSITIONS)


@pytest.mark.parametrize("index", [1, 2])
def test_each_echo_reads_to_the_geometry_of_its_headers(index):
    volume = read_volume(KNEE_DICOM, echo=index)
    g = volume.geometry
    headers = _headers_of_echo(ECHO_TIMES_MS[index - 1])
    iop = np.asarray(headers[0].ImageOrientationPatient, float)
    row, col = iop[:3], iop[3:]
    normal = np.cross(row, col)
    positions = np.array([np.asarray(h.ImagePositionPatient, float) for h in headers])
    along = np.sort(positions @ normal)                                     # (10,) mm
    assert volume.shape == (256, 256, POSITIONS)
    np.testing.assert_allclose(g.spacing, (0.625, 0.625, 4.0), atol=1e-3)
    np.testing.assert_allclose(np.diff(along), 4.0, atol=1e-3)            # SpacingBetweenSlices
    np.testing.assert_allclose(g.direction_matrix, np.stack([row, col, normal], axis=1),
                               atol=1e-4)
    np.testing.assert_allclose(g.origin, positions[np.argmin(positions @ normal)], atol=1e-4)
    assert g.orientation_code == "PIR"   # sagittal: rows posterior, columns inferior, k right
    assert volume.modality == "MR"
    assert volume.provenance.notes == (f"echo {index} of 2: TE {ECHO_TIMES_MS[index - 1]:g} ms",)


@pytest.mark.parametrize("index", [1, 2])
def test_each_echo_equals_simpleitk_reading_that_echo_alone(index):
    # GDCM sorts the series by position; keeping one echo's files gives SimpleITK's own
    # reading of that echo, voxel for voxel, with its geometry.
    files = [f for f in sitk.ImageSeriesReader.GetGDCMSeriesFileNames(str(KNEE_DICOM))
             if abs(float(pydicom.dcmread(f, stop_before_pixels=True).EchoTime)
                    - ECHO_TIMES_MS[index - 1]) < 1e-3]
    reader = sitk.ImageSeriesReader()
    reader.SetFileNames(files)
    reader.SetOutputPixelType(sitk.sitkFloat32)
    image = reader.Execute()
    volume = read_volume(KNEE_DICOM, echo=f"{ECHO_TIMES_MS[index - 1]}ms")
    np.testing.assert_array_equal(volume.array, sitk.GetArrayFromImage(image).transpose(2, 1, 0))
    np.testing.assert_allclose(volume.geometry.origin, image.GetOrigin(), atol=1e-4)
    np.testing.assert_allclose(volume.geometry.spacing, image.GetSpacing(), atol=1e-4)
    np.testing.assert_allclose(volume.geometry.direction, image.GetDirection(), atol=1e-4)


def test_echo_two_is_darker_than_echo_one_by_t2_decay():
    first, second = (read_volume(KNEE_DICOM, echo=n) for n in (1, 2))
    assert first.geometry == second.geometry
    assert not np.array_equal(first.array, second.array)
    tissue = first.array > 200                      # the background is noise near 0
    ratio = second.array[tissue].mean() / first.array[tissue].mean()
    # S(TE) ~ exp(-TE / T2): at a 6.3 ms echo spacing and T2 of 30-100 ms the second echo is
    # darker; the first echo of a spin-echo train is also short of its full height
    # (stimulated echoes), so the measured drop is smaller than exp(-6.3 / T2) predicts.
    assert 0.85 < ratio < 0.99
    assert second.array.mean() < first.array.mean()


def test_echo_choice_by_time_matches_within_tolerance_and_by_index():
    by_index = read_volume(KNEE_DICOM, echo=2)
    np.testing.assert_array_equal(read_volume(KNEE_DICOM, echo="12.6ms").array, by_index.array)
    np.testing.assert_array_equal(read_volume(KNEE_DICOM, echo="2").array, by_index.array)
    with pytest.raises(ImagingError, match=r"TE 12.5 ms matches no echo .*echo 1: TE 6.312"):
        read_volume(KNEE_DICOM, echo="12.5ms")
    with pytest.raises(ImagingError, match="echo 3 matches no echo"):
        read_volume(KNEE_DICOM, echo=3)


@pytest.mark.parametrize("bad", [6.3, "6.3", 0, "0", "-1", "first", True, "6.3 s"])
def test_an_echo_choice_is_an_index_or_a_time_with_its_unit(bad):
    with pytest.raises(ImagingError, match=r"^f: echo must be a 1-based echo index"):
        parse_echo_choice(bad, "f")


@pytest.mark.parametrize("good, parsed", [(1, 1), ("2", 2), ("6.3ms", 6.3),
                                          ("12.624 ms", 12.624), (".5MS", 0.5)])
def test_echo_choice_syntax(good, parsed):
    assert parse_echo_choice(good, "f") == parsed


def test_echo_choice_on_an_image_file_is_refused(tmp_path):
    with pytest.raises(ImagingError, match="an echo choice applies to DICOM folders only"):
        read_volume(THIGH_LABELS, echo=1)


def test_echoes_are_numbered_by_echo_time_not_by_file_order(tmp_path):
    # Two echoes written as separate series, then merged into one series: the longer echo's
    # files come first by name, the index still counts from the shortest TE.
    long_te = small_volume(modality="MR", seed=3)
    short_te = small_volume(modality="MR", seed=4)
    folder = tmp_path / "merged"
    folder.mkdir()
    uid = None
    for name, volume, te in (("a", long_te, "30"), ("b", short_te, "10")):
        for path in write_dicom_series(volume, tmp_path / name):
            ds = pydicom.dcmread(path)
            uid = uid or ds.SeriesInstanceUID
            ds.SeriesInstanceUID, ds.EchoTime = uid, te
            ds.save_as(folder / f"{name}_{path.name}")
        shutil.rmtree(tmp_path / name)
    np.testing.assert_allclose(read_volume(folder, echo=1).array, short_te.array, atol=0.02)
    np.testing.assert_allclose(read_volume(folder, echo="30ms").array, long_te.array, atol=0.02)
    with pytest.raises(ImagingError, match="echo 1: TE 10 ms .* echo 2: TE 30 ms"):
        read_volume(folder)


def test_a_single_echo_series_reads_with_or_without_its_echo_named(dicom_series):
    volume, folder, _ = dicom_series(modality="MR")            # written with EchoTime 0
    np.testing.assert_allclose(read_volume(folder, echo=1).array, volume.array, atol=0.02)
    assert read_volume(folder).provenance.notes == ()
    with pytest.raises(ImagingError, match="echo 2 matches no echo .* echo 1: TE 0 ms"):
        read_volume(folder, echo=2)


# -- the label maps ----------------------------------------------------------------------

def _nrrd_header(path: Path) -> dict[str, str]:
    """The NRRD header fields, parsed here as text (independent of ITK)."""
    with open(path, "rb") as fh:
        head = fh.read(4096).split(b"\n\n", 1)[0].decode("ascii")
    return dict(line.split(": ", 1) for line in head.splitlines()[1:] if ": " in line)


def _vectors(text: str) -> np.ndarray:
    return np.array([[float(v) for v in group.split(",")]
                     for group in re.findall(r"\(([^)]*)\)", text)])


def _vector_text(vector) -> str:
    return "(" + ",".join(repr(float(v)) for v in vector) + ")"


def test_oblique_knee_nrrd_keeps_origin_spacing_and_direction_of_its_header():
    header = _nrrd_header(KNEE_LABELS)
    assert header["space"] == "left-posterior-superior"
    axes = _vectors(header["space directions"])       # (3, 3): row a = world step of index a
    origin = _vectors(header["space origin"])[0]      # (3,) mm
    labels = read_labelmap(KNEE_LABELS)
    g = labels.geometry
    assert labels.shape == tuple(int(n) for n in header["sizes"].split())
    np.testing.assert_allclose(g.spacing, np.linalg.norm(axes, axis=1), rtol=1e-7)
    np.testing.assert_allclose(g.origin, origin, atol=1e-6)
    # direction column a is index axis a's unit vector: the transpose of the header rows
    np.testing.assert_allclose(g.direction_matrix, (axes / np.linalg.norm(axes, axis=1)[:, None]).T,
                               atol=1e-7)
    assert not np.allclose(g.direction_matrix, g.direction_matrix.T, atol=1e-2)  # oblique
    assert sorted(e.id for e in labels.table.entries) == list(range(1, 11))


def test_a_ras_nrrd_header_reads_to_the_same_lps_world(tmp_path):
    # The same voxels with the header written in RAS (x and y negated): a reader that skipped
    # the RAS -> LPS flip would place them mirrored through the z axis.
    raw = KNEE_LABELS.read_bytes()
    head, body = raw.split(b"\n\n", 1)
    fields = _nrrd_header(KNEE_LABELS)
    flip = np.array([-1.0, -1.0, 1.0])
    axes = _vectors(fields["space directions"]) * flip
    origin = _vectors(fields["space origin"])[0] * flip
    text = head.decode("ascii")
    text = text.replace("space: left-posterior-superior", "space: right-anterior-superior")
    text = text.replace(fields["space directions"], " ".join(_vector_text(a) for a in axes))
    text = text.replace(fields["space origin"], _vector_text(origin))
    (tmp_path / "ras.nrrd").write_bytes(text.encode("ascii") + b"\n\n" + body)
    lps, ras = read_labelmap(KNEE_LABELS), read_labelmap(tmp_path / "ras.nrrd")
    np.testing.assert_allclose(ras.geometry.origin, lps.geometry.origin, atol=1e-6)
    np.testing.assert_allclose(ras.geometry.direction, lps.geometry.direction, atol=1e-9)
    np.testing.assert_array_equal(ras.array, lps.array)


def test_thigh_labels_read_with_their_sidecar_table():
    labels = read_labelmap(THIGH_LABELS)
    entries = labels.table.entries
    assert len(entries) == 20 and {e.role for e in entries} == {"muscle"}
    ids = sorted(e.id for e in entries)
    assert ids == [i for i in range(1, 23) if i not in (5, 16)]
    assert labels.table.by_id(1).name == "right_muscle_01"
    assert labels.table.by_id(12).name == "left_muscle_01"
    assert labels.table.by_id(22).name == "left_muscle_11"
    present = set(np.unique(labels.array).tolist()) - {0}
    assert present == set(ids)
    np.testing.assert_allclose(labels.geometry.spacing, (1.5, 1.5, 6.0))
    # LPS: +x is the patient's left, so the left leg's labels lie at x > 0
    for e in entries:
        x = labels.geometry.index_to_world(np.argwhere(labels.array == e.id).mean(axis=0))[0]
        assert (x > 0) == e.name.startswith("left_"), e.name


def test_thigh_nifti_header_is_read_as_ras_converted_to_lps():
    # NIfTI stores RAS: the file's sform is +1.5 mm along i (towards the patient's right in
    # RAS, i.e. -x in LPS), origin (-240, -240, -249) mm RAS = (240, 240, -249) mm LPS.
    with gzip.open(THIGH_LABELS, "rb") as fh:
        header = fh.read(348)
    srow = np.frombuffer(header[280:328], dtype="<f4").reshape(3, 4).astype(float)
    g = read_labelmap(THIGH_LABELS).geometry
    lps = np.diag([-1.0, -1.0, 1.0])
    np.testing.assert_allclose(g.origin, lps @ srow[:, 3])
    np.testing.assert_allclose(g.direction_matrix * np.asarray(g.spacing), lps @ srow[:, :3])
