"""Implicit solids for the synthetic phantom: tapered elliptic tubes and their unions/differences.

A :class:`Tube` is a polyline of control points (n, 3) world mm with elliptic cross-section
semi-axes (n, 2) mm interpolated linearly along each segment. Its signed distance (negative
inside) is the first-order estimate ``f / |grad f|`` of the normalised elliptic radius
``f = rho - 1``, exact on circular sections and within a few per cent of the true distance near
the surface of elliptic ones, which is all the phantom needs (shell thicknesses of 2-4 mm).

A :class:`Solid` is the union of tubes minus the union of cutting tubes. Distances are evaluated
only inside each segment's bounding box (padded by ``pad`` mm), so large grids stay cheap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from myomesh.imaging.volume import Geometry


@dataclass(frozen=True)
class Tube:
    """Polyline ``points`` (n, 3) mm with semi-axes ``radii`` (n, 2) mm.

    ``flat`` says which end caps are planar, as one bool for both or (first, last); the other
    caps are rounded.
    The first semi-axis lies along world x projected off the segment axis (world y when the
    segment runs along x); the second completes a right-handed frame.
    """

    points: np.ndarray
    radii: np.ndarray
    flat: bool | tuple[bool, bool] = False

    def __post_init__(self) -> None:
        flat = (self.flat, self.flat) if isinstance(self.flat, bool) else tuple(self.flat)
        object.__setattr__(self, "flat", flat)
        object.__setattr__(self, "points", np.asarray(self.points, dtype=np.float64))
        object.__setattr__(self, "radii", np.broadcast_to(
            np.asarray(self.radii, dtype=np.float64).reshape(-1, 2) if np.ndim(self.radii) > 1
            else np.repeat(np.asarray(self.radii, dtype=np.float64).reshape(-1, 1), 2, axis=1),
            (len(self.points), 2)).copy())

    def segments(self):
        """Yield (a (3,), b (3,), ra (2,), rb (2,), flat_a, flat_b) per segment.

        Only the polyline's two end caps can be flat; inner joints are rounded so that the
        union of segments has no seams.
        """
        last = len(self.points) - 2
        for s in range(last + 1):
            yield (self.points[s], self.points[s + 1], self.radii[s], self.radii[s + 1],
                   self.flat[0] and s == 0, self.flat[1] and s == last)

    def transformed(self, rotation: np.ndarray, centre: np.ndarray) -> Tube:
        """The tube rotated by ``rotation`` (3, 3) about ``centre`` (3,)."""
        return Tube((self.points - centre) @ rotation.T + centre, self.radii, self.flat)


def segment_sdf(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: np.ndarray, rb: np.ndarray,
                flat_a: bool, flat_b: bool) -> np.ndarray:
    """Approximate signed distance (N,) mm of points ``p`` (N, 3) to one tapered elliptic segment.

    An end marked flat is cut by the plane through it normal to the axis; otherwise it is
    rounded by a half-ellipsoid whose axial semi-axis is the smaller cross-section semi-axis.
    """
    axis = b - a                                                     # (3,)
    length = float(np.linalg.norm(axis))
    d = axis / length                                                # (3,)
    ref = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ d) * d
    e1 /= np.linalg.norm(e1)                                         # (3,)
    e2 = np.cross(d, e1)                                             # (3,)
    rel = p - a                                                      # (N, 3)
    s = rel @ d                                                      # (N,) mm along the axis
    t = np.clip(s / length, 0.0, 1.0)                                # (N,)
    r = ra[None, :] + t[:, None] * (rb - ra)[None, :]                # (N, 2)
    u = rel @ e1                                                     # (N,)
    v = rel @ e2                                                     # (N,)
    w = s - t * length                                               # (N,) past an end
    w = np.where((w < 0) & flat_a, 0.0, np.where((w > 0) & flat_b, 0.0, w))
    rw = r.min(axis=1)                                               # (N,)
    rho = np.sqrt((u / r[:, 0]) ** 2 + (v / r[:, 1]) ** 2 + (w / rw) ** 2)   # (N,)
    grad = np.sqrt((u / r[:, 0] ** 2) ** 2 + (v / r[:, 1] ** 2) ** 2 + (w / rw ** 2) ** 2)
    sd = np.where(grad > 1e-12, (rho - 1.0) * rho / np.maximum(grad, 1e-12), -rw)   # (N,)
    if flat_a:
        sd = np.maximum(sd, -s)
    if flat_b:
        sd = np.maximum(sd, s - length)
    return sd


def _segment_box(a, b, ra, rb, flat_a, flat_b, pad: float) -> tuple[np.ndarray, np.ndarray]:
    reach = max(ra.max(), rb.max()) + pad
    return np.minimum(a, b) - reach, np.maximum(a, b) + reach


@dataclass(frozen=True)
class Solid:
    """Union of ``tubes`` minus the union of ``cuts``; evaluated on a grid block by block."""

    tubes: tuple[Tube, ...]
    cuts: tuple[Tube, ...] = field(default=())

    def transformed(self, rotation: np.ndarray, centre: np.ndarray) -> Solid:
        return Solid(tuple(t.transformed(rotation, centre) for t in self.tubes),
                     tuple(t.transformed(rotation, centre) for t in self.cuts))

    def bounds(self, pad: float) -> tuple[np.ndarray, np.ndarray]:
        boxes = [_segment_box(*seg, pad) for tube in self.tubes for seg in tube.segments()]
        return (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))

    def sdf_on_grid(self, geometry: Geometry, shape: tuple[int, int, int], pad: float
                    ) -> tuple[tuple[slice, slice, slice], np.ndarray] | None:
        """Signed distance (block shape) mm on the grid block holding the solid, or None.

        Only voxels within ``pad`` mm of the surface (or inside) get exact values; farther
        voxels hold +inf. Returns (block slices, float32 distances).
        """
        block = _grid_block(geometry, shape, *self.bounds(pad))
        if block is None:
            return None
        sd = np.full(tuple(s.stop - s.start for s in block), np.inf, dtype=np.float32)
        for tube in self.tubes:
            for seg in tube.segments():
                _min_into(sd, block, geometry, shape, seg, pad, np.minimum)
        for tube in self.cuts:
            for seg in tube.segments():
                _min_into(sd, block, geometry, shape, seg, pad, _subtract)
        return block, sd


def _subtract(current: np.ndarray, cut_sd: np.ndarray) -> np.ndarray:
    return np.maximum(current, -cut_sd)


def _grid_block(geometry: Geometry, shape, lo: np.ndarray, hi: np.ndarray):
    """Index slices covering the world box [lo, hi] (3,) mm, clipped to the grid, or None."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])                          # (8, 3)
    ijk = geometry.world_to_index(corners)                                 # (8, 3)
    start = np.maximum(np.floor(ijk.min(axis=0)).astype(int), 0)
    stop = np.minimum(np.ceil(ijk.max(axis=0)).astype(int) + 1, np.asarray(shape))
    if np.any(stop <= start):
        return None
    return tuple(slice(int(a), int(b)) for a, b in zip(start, stop))


def _min_into(sd: np.ndarray, block, geometry: Geometry, shape, seg, pad: float,
              combine) -> None:
    """Combine one segment's distance into ``sd`` over the part of ``block`` it can reach.

    Works in slabs along k of at most ``_SLAB_POINTS`` voxels to bound temporary memory.
    """
    sub = _grid_block(geometry, shape, *_segment_box(*seg, pad))
    if sub is None:
        return
    sub = tuple(slice(max(s.start, b.start), min(s.stop, b.stop)) for s, b in zip(sub, block))
    if any(s.stop <= s.start for s in sub):
        return
    plane = (sub[0].stop - sub[0].start) * (sub[1].stop - sub[1].start)
    step = max(1, _SLAB_POINTS // plane)
    for k0 in range(sub[2].start, sub[2].stop, step):
        slab = (sub[0], sub[1], slice(k0, min(k0 + step, sub[2].stop)))
        local = tuple(slice(s.start - b.start, s.stop - b.start) for s, b in zip(slab, block))
        xyz = block_world(geometry, slab)                                  # (bi, bj, bk, 3) mm
        seg_sd = segment_sdf(xyz.reshape(-1, 3), *seg).reshape(xyz.shape[:3]).astype(np.float32)
        sd[local] = combine(sd[local], seg_sd)


_SLAB_POINTS = 2_000_000


def block_world(geometry: Geometry, block: tuple[slice, slice, slice]) -> np.ndarray:
    """World coordinates (bi, bj, bk, 3) mm of the voxel centres of an index ``block``."""
    a = geometry.affine
    axes = [np.arange(sl.start, sl.stop, dtype=np.float64)[:, None] * a[None, :3, c]
            for c, sl in enumerate(block)]                                 # each (bc, 3)
    return (a[:3, 3] + axes[0][:, None, None, :] + axes[1][None, :, None, :]
            + axes[2][None, None, :, :])
