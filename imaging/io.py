"""Reading and writing volumes and label maps (NIfTI, NRRD, MetaImage, DICOM series).

``read_volume(path)`` takes a NIfTI (``.nii``, ``.nii.gz``), NRRD (``.nrrd``), MetaImage
(``.mha``, ``.mhd``) file, a single multi-frame DICOM file, or a folder of DICOM
(:mod:`imaging.dicom`). Files are read with SimpleITK; ITK's LPS physical space is myomesh's
world, so NIfTI's RAS is converted on reading. The image must be 3-D and scalar: a 4-D series
or a colour image is refused, as is a 2-D image. The modality is recorded in the file when
myomesh writes it (NIfTI ``descrip`` = ``myomesh modality=CT``, NRRD key ``myomesh_modality``)
and is ``OT`` otherwise.

Writers go through :mod:`myomesh.atomic`: nothing half-written ever carries the final name.
Label maps and tables live in :mod:`imaging.labels` and are re-exported here.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import SimpleITK as sitk

from myomesh.imaging.dicom import read_dicom, write_dicom_series
from myomesh.imaging.imagefile import (READ_SUFFIXES, check_write_suffix, image_suffix,
                               read_image_file, write_image)
from myomesh.imaging.labels import read_label_table, read_labelmap, write_labelmap
from myomesh.imaging.regrid import from_sitk, resample_isotropic, to_sitk
from myomesh.imaging.volume import Provenance, Volume
from myomesh.errors import ImagingError

__all__ = ["read_volume", "write_volume", "read_labelmap", "write_labelmap",
           "read_label_table", "write_dicom_series", "read_image_file", "image_suffix"]

_MODALITY_NOTE = re.compile(r"myomesh modality=(\w+)")


def read_volume(path: str | os.PathLike, *, series: str | None = None,
                echo: int | str | None = None,
                resample_spacing: float | None = None) -> Volume:
    """A :class:`Volume` from an image file or a DICOM folder (see the module docstring).

    ``series`` picks a DICOM series by SeriesInstanceUID or description. ``echo`` picks one
    echo of a multi-echo DICOM series: the 1-based index in increasing EchoTime (``1``,
    ``"2"``) or the EchoTime with its unit, matched within 0.05 ms (``"12.6ms"``); a series
    with several echoes needs it (:mod:`imaging.echoes`). ``resample_spacing`` (mm) resamples
    to an isotropic grid (and lets a DICOM stack with gaps be interpolated).
    """
    path = Path(path)
    if path.is_dir() or image_suffix(path) not in READ_SUFFIXES:
        if path.is_file() and not _looks_like_dicom(path):
            raise ImagingError(f"unsupported file type {image_suffix(path) or '(none)'}: "
                               f"expected {', '.join(READ_SUFFIXES)}, a DICOM file or a "
                               "DICOM folder", where=path)
        return read_dicom(path, series=series, echo=echo, resample_spacing=resample_spacing)
    if series is not None or echo is not None:
        what = "a series" if series is not None else "an echo"
        raise ImagingError(f"{what} choice applies to DICOM folders only", where=path)
    image = read_image_file(path)
    if image.GetNumberOfComponentsPerPixel() != 1:
        raise ImagingError(f"{image.GetNumberOfComponentsPerPixel()} components per voxel: "
                           "a volume is scalar", where=path)
    array, geometry = from_sitk(image)
    volume = Volume(array.astype(np.float32, copy=False), geometry, _modality(image),
                    Provenance(source_files=(str(path),)))
    if resample_spacing is not None:
        volume = resample_isotropic(volume, float(resample_spacing))
    return volume


def _looks_like_dicom(path: Path) -> bool:
    with open(path, "rb") as fh:
        head = fh.read(132)
    return head[128:132] == b"DICM" or path.suffix.lower() in (".dcm", ".ima", "")


def _modality(image: sitk.Image) -> str:
    for key in ("myomesh_modality", "descrip", "ITK_FileNotes"):
        if image.HasMetaDataKey(key):
            value = image.GetMetaData(key)
            hit = _MODALITY_NOTE.search(value)
            if key == "myomesh_modality" and value.strip():
                return value.strip()
            if hit:
                return hit.group(1)
    return "OT"


def write_volume(volume: Volume, path: str | os.PathLike) -> Path:
    """Write ``volume`` as NIfTI/NRRD/MetaImage (by suffix), float32, modality recorded."""
    suffix = check_write_suffix(path)
    image = to_sitk(volume.array.astype(np.float32, copy=False), volume.geometry)
    if suffix == ".nrrd":
        image.SetMetaData("myomesh_modality", volume.modality)
    else:
        image.SetMetaData("ITK_FileNotes", f"myomesh modality={volume.modality}")
    return write_image(image, path)
