"""DICOM series: write → read round trips, slice order, tags, multi-frame, real files."""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import numpy as np
import pydicom
import pytest
from imaging_helpers import rotation, small_volume
from pydicom.data import get_testdata_file
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.sequence import Sequence
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

from myomesh.imaging.dicom import SOP_CLASS, stored_rescale, write_dicom_series
from myomesh.imaging.io import read_volume
from myomesh.imaging.volume import Geometry, Volume
from myomesh.errors import MyomeshError

# Stored values are int16 with slope (max - min) / 65000: the round trip is exact to slope/2,
# plus GDCM's float32 rescale arithmetic (~1e-4 HU at 1000 HU); 1e-3 HU covers it.
PYDICOM_DATA = Path(pydicom.__file__).parent / "data" / "test_files"


def _quantum(volume: Volume) -> float:
    return stored_rescale(volume.array)[0] / 2 + 1e-3


def test_round_trip_non_identity_direction(dicom_series):
    direction = rotation(0.3, -0.45, 0.8)
    volume, folder, _ = dicom_series(direction=direction)
    back = read_volume(folder)
    assert back.shape == volume.shape
    np.testing.assert_allclose(back.array, volume.array, atol=_quantum(volume))
    # IPP/IOP are written with 6 and 8 decimals: positions to 1e-5 mm, cosines to 1e-7.
    np.testing.assert_allclose(back.geometry.spacing, volume.geometry.spacing, atol=1e-5)
    np.testing.assert_allclose(back.geometry.origin, volume.geometry.origin, atol=1e-5)
    np.testing.assert_allclose(back.geometry.direction_matrix, direction, atol=1e-7)
    assert back.modality == "CT"
    assert len(back.provenance.source_files) == volume.shape[2]
    assert back.provenance.series_instance_uid


def test_phantom_round_trip_through_dicom(phantom, tmp_path):
    direction = rotation(0.0, 0.0, np.deg2rad(30))
    vol = Volume(phantom.volume.array, Geometry(phantom.volume.geometry.spacing,
                                                (5.0, -7.0, 11.0), tuple(direction.ravel())), "CT")
    write_dicom_series(vol, tmp_path / "ct")
    back = read_volume(tmp_path / "ct")
    np.testing.assert_allclose(back.array, vol.array, atol=_quantum(vol))
    np.testing.assert_allclose(back.geometry.direction_matrix, direction, atol=1e-7)
    np.testing.assert_allclose(back.geometry.origin, vol.geometry.origin, atol=1e-5)


def test_shuffled_and_renamed_slices_load_in_order(dicom_series, tmp_path):
    volume, folder, paths = dicom_series(direction=rotation(0.2, 0.1, -0.3))
    mixed = tmp_path / "mixed" / "deeper"
    mixed.mkdir(parents=True)
    names = [f"{random.Random(7).random():.6f}_{n}" for n in range(len(paths))]
    order = list(range(len(paths)))
    random.Random(3).shuffle(order)
    for dst_index, src_index in enumerate(order):      # name order unrelated to slice order
        shutil.copy(paths[src_index], mixed / f"z{names[dst_index]}-{dst_index:03d}")
    back = read_volume(tmp_path / "mixed")
    np.testing.assert_allclose(back.array, volume.array, atol=_quantum(volume))
    np.testing.assert_allclose(back.geometry.origin, volume.geometry.origin, atol=1e-5)


def test_left_handed_grid_written_as_right_handed_equivalent(dicom_series):
    left = rotation(0.1, 0.2, 0.3) @ np.diag([1.0, 1.0, -1.0])
    volume, folder, _ = dicom_series(direction=left)
    back = read_volume(folder)
    assert np.linalg.det(back.geometry.direction_matrix) > 0
    np.testing.assert_allclose(back.array, volume.array[:, :, ::-1], atol=_quantum(volume))
    # Every voxel keeps its world position: compare the world points of index (0, 0, 0) etc.
    ijk = np.array([[0, 0, 0], [3, 2, 1], [11, 9, 7]])
    np.testing.assert_allclose(back.geometry.index_to_world(ijk * [1, 1, -1] + [0, 0, 7]),
                               volume.geometry.index_to_world(ijk), atol=1e-5)


def test_written_tags_are_ct_with_geometry(dicom_series):
    volume, _, paths = dicom_series()
    sops = set()
    for k, path in enumerate(paths):
        ds = pydicom.dcmread(path)
        assert ds.SOPClassUID == SOP_CLASS["CT"] == ds.file_meta.MediaStorageSOPClassUID
        assert [float(v) for v in ds.PixelSpacing] == pytest.approx([0.9, 0.7])
        assert ds.Modality == "CT" and ds.RescaleType == "HU"
        assert [float(v) for v in ds.ImagePositionPatient] == pytest.approx(
            volume.geometry.index_to_world([0, 0, k]), abs=1e-5)
        hu = ds.pixel_array * float(ds.RescaleSlope) + float(ds.RescaleIntercept)
        np.testing.assert_allclose(hu.T, volume.array[:, :, k], atol=_quantum(volume))
        assert ds.FrameOfReferenceUID and ds.StudyInstanceUID and ds.SeriesInstanceUID
        sops.add(ds.SOPInstanceUID)
    assert len(sops) == len(paths)


def test_integer_volume_is_stored_with_unit_slope(tmp_path):
    volume = small_volume()
    volume.array = np.round(volume.array)
    paths = write_dicom_series(volume, tmp_path / "s")
    ds = pydicom.dcmread(paths[0])
    assert float(ds.RescaleSlope) == 1.0 and float(ds.RescaleIntercept) == 0.0
    np.testing.assert_array_equal(read_volume(tmp_path / "s").array, volume.array)


def test_series_chosen_by_uid_or_description(dicom_series, tmp_path):
    a, _, pa = dicom_series(name="both/a", description="arm CT", seed=1)
    b, _, pb = dicom_series(name="both/b", description="scout", seed=2)
    uid_b = pydicom.dcmread(pb[0]).SeriesInstanceUID
    np.testing.assert_allclose(read_volume(tmp_path / "both", series=uid_b).array, b.array,
                               atol=_quantum(b))
    np.testing.assert_allclose(read_volume(tmp_path / "both", series="arm").array, a.array,
                               atol=_quantum(a))


def test_per_slice_rescale_gives_hu(dicom_series):
    volume, folder, paths = dicom_series()
    expected = np.zeros(volume.shape)
    for k, path in enumerate(paths):            # rewrite each slice with its own slope/intercept
        ds = pydicom.dcmread(path)
        hu = ds.pixel_array * float(ds.RescaleSlope) + float(ds.RescaleIntercept)
        slope, intercept = 0.25 * (k + 1), -1024.0 + 10 * k
        ds.RescaleSlope, ds.RescaleIntercept = slope, intercept
        stored = np.round((hu - intercept) / slope)
        ds.PixelData = stored.astype("<i2").tobytes()
        ds.save_as(path)
        expected[:, :, k] = (stored * slope + intercept).T
    back = read_volume(folder)
    np.testing.assert_allclose(back.array, expected, atol=1e-3)    # float32 arithmetic only


def _enhanced_multiframe(volume: Volume, path: Path, frame_order) -> None:
    """An Enhanced CT Image Storage file, frames stored in ``frame_order``."""
    g = volume.geometry
    d = g.direction_matrix
    slope, intercept = stored_rescale(volume.array)
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.2.1"
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality, ds.SeriesInstanceUID, ds.StudyInstanceUID = "CT", generate_uid(), generate_uid()
    ds.Rows, ds.Columns = volume.shape[1], volume.shape[0]
    ds.NumberOfFrames = volume.shape[2]
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    shared = Dataset()
    measures = Dataset()
    measures.PixelSpacing = [g.spacing[1], g.spacing[0]]
    measures.SliceThickness = g.spacing[2]
    orient = Dataset()
    orient.ImageOrientationPatient = list(np.r_[d[:, 0], d[:, 1]])
    transform = Dataset()
    transform.RescaleSlope, transform.RescaleIntercept = f"{slope:.10g}", f"{intercept:.10g}"
    shared.PixelMeasuresSequence = Sequence([measures])
    shared.PlaneOrientationSequence = Sequence([orient])
    shared.PixelValueTransformationSequence = Sequence([transform])
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    frames = []
    for k in frame_order:
        group, position = Dataset(), Dataset()
        position.ImagePositionPatient = [f"{v:.6f}" for v in g.index_to_world([0, 0, k])]
        group.PlanePositionSequence = Sequence([position])
        frames.append(group)
    ds.PerFrameFunctionalGroupsSequence = Sequence(frames)
    stored = np.round((volume.array[:, :, frame_order].transpose(2, 1, 0) - intercept) / slope)
    ds.PixelData = stored.astype("<i2").tobytes()
    ds.save_as(path, enforce_file_format=True)


def test_enhanced_multiframe_file_and_folder(tmp_path):
    volume = small_volume(direction=rotation(0.4, 0.0, -0.2))
    order = [3, 0, 7, 1, 5, 2, 6, 4]
    (tmp_path / "mf").mkdir()
    _enhanced_multiframe(volume, tmp_path / "mf" / "enhanced.dcm", order)
    for source in (tmp_path / "mf" / "enhanced.dcm", tmp_path / "mf"):
        back = read_volume(source)
        np.testing.assert_allclose(back.array, volume.array, atol=_quantum(volume))
        np.testing.assert_allclose(back.geometry.origin, volume.geometry.origin, atol=1e-5)
        np.testing.assert_allclose(back.geometry.spacing, volume.geometry.spacing, atol=1e-5)


def test_real_rtdose_multiframe_grid():
    """pydicom's rtdose.dcm: a 15-frame grid placed by GridFrameOffsetVector."""
    path = get_testdata_file("rtdose.dcm")
    ds = pydicom.dcmread(path)
    vol = read_volume(path)
    assert vol.shape == (ds.Columns, ds.Rows, ds.NumberOfFrames)
    offsets = np.asarray(ds.GridFrameOffsetVector, float)
    assert vol.geometry.spacing[2] == pytest.approx(np.diff(offsets).mean(), rel=1e-6)
    expected = ds.pixel_array * float(ds.DoseGridScaling)           # (frames, rows, cols)
    np.testing.assert_allclose(vol.array, expected.transpose(2, 1, 0), rtol=1e-6)
    np.testing.assert_allclose(vol.geometry.origin, [float(v) for v in ds.ImagePositionPatient])


def test_real_dicom_series_matches_pydicom():
    """A small real CT series shipped with pydicom: same voxels and positions as pydicom."""
    folder = PYDICOM_DATA / "dicomdirtests" / "98892001" / "CT5N"
    datasets = [pydicom.dcmread(folder / n) for n in os.listdir(folder)]
    iop = np.asarray(datasets[0].ImageOrientationPatient, float)
    normal = np.cross(iop[:3], iop[3:])
    datasets.sort(key=lambda d: np.asarray(d.ImagePositionPatient, float) @ normal)
    vol = read_volume(folder)
    expected = np.stack([d.pixel_array * float(d.get("RescaleSlope", 1))
                         + float(d.get("RescaleIntercept", 0)) for d in datasets], axis=2)
    np.testing.assert_allclose(vol.array, expected.transpose(1, 0, 2), atol=1e-3)
    np.testing.assert_allclose(vol.geometry.origin,
                               np.asarray(datasets[0].ImagePositionPatient, float), atol=1e-4)
    assert vol.modality == datasets[0].Modality
    assert vol.provenance.series_instance_uid == datasets[0].SeriesInstanceUID


@pytest.mark.parametrize("series_dir, problem", [
    ("98892003/MR700", "slices have different orientations"),   # a radial localizer set
    ("98892001/CT2N", "slices have different orientations"),    # axial + coronal scouts
    ("77654033/CT2", "missing slices"),                         # 4 sparse slices
    ("98892003", "7 DICOM series found"),                      # a study folder
])
def test_real_series_refused_with_the_reason(series_dir, problem):
    folder = PYDICOM_DATA / "dicomdirtests" / series_dir
    with pytest.raises(MyomeshError) as info:
        read_volume(folder)
    assert problem in str(info.value) and str(folder) in str(info.value)
