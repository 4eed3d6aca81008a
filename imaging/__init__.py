"""Image ingest, segmentation and the synthetic arm phantom (LPS mm).

The public API (docs/imaging.md)::

    from myomesh.imaging import read_volume, segment, write_labelmap
    volume = read_volume("ct/")                # Volume: DICOM folder, NIfTI, NRRD, MetaImage
    labels = segment(volume, config)           # LabelMap; config: the segment mapping
    write_labelmap(labels, "labels.nii.gz")    # + its label table sidecar

- :func:`read_volume`, :func:`write_volume`, :func:`read_labelmap`, :func:`write_labelmap`,
  :func:`read_label_table`, :func:`write_dicom_series` (:mod:`imaging.io`): files.
- :class:`Volume`, :class:`LabelMap`, :class:`Geometry` (:mod:`imaging.volume`): the image
  types, in world LPS mm.
- :func:`segment` (:mod:`imaging.segment`): bones and muscles into a label map.
- :func:`make_arm_phantom` (:mod:`imaging.phantom`): the synthetic arm CT with its labels and
  landmarks.

Each name loads its module on first use, so ``import myomesh.imaging`` loads no image library.
"""

from myomesh.lazy import lazy_package

__all__ = lazy_package(__name__, {
    "read_volume": "myomesh.imaging.io",
    "write_volume": "myomesh.imaging.io",
    "read_labelmap": "myomesh.imaging.io",
    "write_labelmap": "myomesh.imaging.io",
    "read_label_table": "myomesh.imaging.io",
    "write_dicom_series": "myomesh.imaging.io",
    "Volume": "myomesh.imaging.volume",
    "LabelMap": "myomesh.imaging.volume",
    "Geometry": "myomesh.imaging.volume",
    "segment": "myomesh.imaging.segment",
    "make_arm_phantom": "myomesh.imaging.phantom",
})
