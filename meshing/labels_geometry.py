"""Analytic shapes rasterised into :class:`imaging.volume.LabelMap` objects.

Tests and benchmarks need label maps whose true volume is known in closed form. A shape is an
*indicator*: a function from world points (..., 3) LPS mm to a boolean array (...). A voxel
belongs to a shape when its centre does. Labels are painted in the order given, so a later
shape overwrites an earlier one where they overlap.

Closed-form volumes (mm^3): sphere 4/3 pi r^3; ellipsoid 4/3 pi a b c; cylinder pi r^2 L.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from myomesh.imaging.volume import Geometry, LabelEntry, LabelMap, LabelTable

Indicator = Callable[[np.ndarray], np.ndarray]


def ellipsoid(centre_mm: Sequence[float], semi_axes_mm: Sequence[float],
              rotation: np.ndarray | None = None) -> Indicator:
    """Indicator of the solid ellipsoid with ``semi_axes_mm`` (3,) along the columns of
    ``rotation`` (3, 3) (identity if None), centred at ``centre_mm`` (3,)."""
    c = np.asarray(centre_mm, dtype=np.float64)
    r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    a = np.asarray(semi_axes_mm, dtype=np.float64)

    def inside(x: np.ndarray) -> np.ndarray:
        local = (x - c) @ r  # (..., 3) coordinates along the ellipsoid axes
        return np.sum((local / a) ** 2, axis=-1) <= 1.0

    return inside


def sphere(centre_mm: Sequence[float], radius_mm: float) -> Indicator:
    """Indicator of the solid sphere of ``radius_mm`` around ``centre_mm`` (3,)."""
    return ellipsoid(centre_mm, (radius_mm,) * 3)


def cylinder(centre_mm: Sequence[float], axis: Sequence[float], radius_mm: float,
             length_mm: float) -> Indicator:
    """Indicator of the solid circular cylinder of ``radius_mm`` and ``length_mm`` whose axis
    (3,) passes through ``centre_mm`` (3,), the middle of the cylinder."""
    c = np.asarray(centre_mm, dtype=np.float64)
    u = np.asarray(axis, dtype=np.float64)
    u = u / np.linalg.norm(u)

    def inside(x: np.ndarray) -> np.ndarray:
        d = x - c  # (..., 3)
        along = d @ u  # (...,)
        radial2 = np.sum(d * d, axis=-1) - along ** 2  # (...,)
        return (np.abs(along) <= 0.5 * length_mm) & (radial2 <= radius_mm ** 2)

    return inside


def paint_labels(shape: Sequence[int], geometry: Geometry,
                 shapes: Sequence[tuple[str, str, Indicator]]) -> LabelMap:
    """Rasterise ``shapes`` — (name, role, indicator) triples, ids 1, 2, ... in order — on the
    voxel centres of a grid of ``shape`` (ni, nj, nk) placed by ``geometry``."""
    ni, nj, nk = (int(n) for n in shape)
    array = np.zeros((ni, nj, nk), dtype=np.int16)
    ijk = np.stack(np.meshgrid(np.arange(ni), np.arange(nj), np.arange(nk), indexing="ij"),
                   axis=-1)  # (ni, nj, nk, 3) voxel-centre indices
    xyz = geometry.index_to_world(ijk)  # (ni, nj, nk, 3) world mm
    entries = []
    for label_id, (name, role, indicator) in enumerate(shapes, start=1):
        array[indicator(xyz)] = label_id
        entries.append(LabelEntry(label_id, name, role))
    return LabelMap(array, geometry, LabelTable(tuple(entries)))


def grid_around(extent_mm: Sequence[float], spacing_mm: float,
                direction: np.ndarray | None = None,
                origin_mm: Sequence[float] = (0.0, 0.0, 0.0)) -> tuple[tuple[int, int, int],
                                                                       Geometry]:
    """A grid of cubic voxels of ``spacing_mm`` covering a box of ``extent_mm`` (3,) whose
    centre is ``origin_mm`` (3,) in world mm, with index axes along ``direction`` (3, 3).

    Returns (shape, geometry); the box centre is the world point ``origin_mm``.
    """
    d = np.eye(3) if direction is None else np.asarray(direction, dtype=np.float64)
    shape = tuple(int(np.ceil(e / spacing_mm)) for e in extent_mm)
    half = 0.5 * (np.asarray(shape) - 1) * spacing_mm  # (3,) index-space half extent in mm
    origin = np.asarray(origin_mm, dtype=np.float64) - d @ half
    return shape, Geometry((spacing_mm,) * 3, tuple(origin), tuple(d.ravel()))
