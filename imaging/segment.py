"""Segmentation of bones and muscles from a :class:`Volume` into a :class:`LabelMap`.

Config (YAML/JSON through :class:`myomesh.configio.Section`; keys in docs/imaging.md)::

    landmarks: {humerus_shaft: [0, 0, 150], ...}   # optional named world points (mm)
    resample_spacing: 1.5          # optional: isotropic grid (mm) before segmenting
    roi: {min: [x, y, z], max: [x, y, z]}   # optional: crop to this world box (mm)
    bones:
      threshold_hu: 400            # bone where intensity >= threshold
      closing_mm: 0                # optional closing before hole filling
      min_volume_mm3: 1000         # drop smaller components
      labels:                      # seeds name bones and split touching ones
        - {name: humerus, seed: [0, 0, 150]}
    muscles:
      - name: biceps
        seeds: [[0, -48, 130]]     # world mm, or landmark names: [biceps_belly]
        method: window             # window | otsu | kmeans
        window_hu: [-15, 75]       # window: intensity range
        classes: 3                 # kmeans: number of intensity classes
        roi: {min: [...], max: [...]}
        smooth_mm: 0.8             # Gaussian σ before classifying
        opening_mm: 2              # cut thin bridges to neighbours
        closing_mm: 2              # then close small gaps
        role: muscle               # muscle | tendon | other

Bones: threshold → optional closing → 3-D hole filling (marrow and trabecular bone enclosed
by cortex) → connected components above ``min_volume_mm3`` → seeded watershed on the negated,
lightly smoothed intensity, so that bones that touch through a blurred joint space split along
its darkest surface; filled voxels are basin floors. Each bone is hole-filled again. Without
seeds every component becomes ``bone_<n>`` (largest first).

Without ``bones`` and ``muscles`` the arm CT preset :data:`ARM_CT_PRESET` is used: its seeds
are landmark names (those of :mod:`imaging.phantom`), so ``landmarks`` must supply them.

Muscles, in the order given (earlier labels are never overwritten): the candidate voxels are
those in the intensity class of the seeds inside the muscle's region of interest: a fixed
window (CT), the Otsu side of the seeds (MR), or the seeds' k-means class (MR); then opening,
the connected components holding the seeds, closing, and hole filling.
"""

from __future__ import annotations

import copy

import numpy as np
from scipy import ndimage
from scipy.cluster.vq import kmeans2
from skimage.filters import threshold_otsu
from skimage.segmentation import watershed

from myomesh.imaging.regrid import crop_to_roi, resample_isotropic, roi_block
from myomesh.imaging.volume import LabelEntry, LabelMap, LabelTable, Provenance, Volume
from myomesh.configio import Section

METHODS = ("window", "otsu", "kmeans")

# Ids as in imaging.phantom.LABELS, so segmenter output and ground truth share them.
_MUSCLE_CT = {"method": "window", "window_hu": [-15, 80], "opening_mm": 2.5, "closing_mm": 2.0}
ARM_CT_PRESET = {
    "bones": {"threshold_hu": 400, "labels": [
        {"name": "humerus", "id": 1, "seed": "humerus_shaft"},
        {"name": "radius", "id": 2, "seed": "radius_shaft"},
        {"name": "ulna", "id": 3, "seed": "ulna_shaft"}]},
    "muscles": [{"name": "biceps", "id": 4, "seeds": ["biceps_belly"], **_MUSCLE_CT},
                {"name": "brachialis", "id": 6, "seeds": ["brachialis_belly"], **_MUSCLE_CT},
                {"name": "triceps", "id": 7, "seeds": ["triceps_belly"], **_MUSCLE_CT}],
}


def segment(volume: Volume, config) -> LabelMap:
    """Label map of the bones and muscles described by ``config`` (Section or dict)."""
    root = config if isinstance(config, Section) else Section(dict(config), None)
    landmarks = _read_landmarks(root)
    if not root.has("bones") and not root.has("muscles"):
        data = {key: root.raw(key) for key in root.keys()}
        root = Section({**data, **copy.deepcopy(ARM_CT_PRESET)}, root.source, root.path)
    spacing = root.number("resample_spacing", None, positive=True)
    roi = root.section("roi", None)
    bones = root.section("bones", None)
    muscles = root.list("muscles", [])
    root.done()
    if spacing is not None:
        volume = resample_isotropic(volume, spacing)
    if roi is not None:
        volume = crop_to_roi(volume, *read_box(roi, landmarks))
    labels = np.zeros(volume.shape, np.uint8)                               # (ni, nj, nk)
    entries: list[LabelEntry] = []
    if bones is not None:
        entries += segment_bones(volume, bones, labels, landmarks)
    for item in muscles:
        if not isinstance(item, Section):
            raise root.error("muscles", "each muscle is a mapping with name, seeds, ...")
        entries.append(segment_muscle(volume, item, labels, _next_id(entries), landmarks))
    if not entries:
        raise root.error(None, "nothing to segment: give a bones section or muscles")
    table = LabelTable(tuple(entries))
    prov = Provenance(volume.provenance.source_files, volume.provenance.series_instance_uid,
                      volume.provenance.study_instance_uid,
                      volume.provenance.series_description, ("myomesh segment",))
    return LabelMap(labels, volume.geometry, table, prov)


def _next_id(entries) -> int:
    return max((e.id for e in entries), default=0) + 1


def read_box(section: Section, landmarks=None) -> tuple[np.ndarray, np.ndarray]:
    """(min (3,), max (3,)) world mm of a ``{min: [..], max: [..]}`` section."""
    lo = read_point(section, "min", landmarks=landmarks)
    hi = read_point(section, "max", landmarks=landmarks)
    section.done()
    if np.any(hi <= lo):
        raise section.error(None, f"needs min < max on every axis, found min {lo.tolist()} "
                            f"max {hi.tolist()}")
    return lo, hi


def _read_landmarks(root: Section) -> dict[str, np.ndarray]:
    section = root.section("landmarks", None)
    if section is None:
        return {}
    out = {}
    for name in section.keys():
        out[name] = read_point(section, name)
    section.done()
    return out


def read_point(section: Section, key: str, value=None, landmarks=None) -> np.ndarray:
    """A world point (3,) mm from ``section[key]`` (or the given raw ``value``): [x, y, z] or
    the name of one of ``landmarks`` (name → (3,) mm)."""
    raw = section.raw(key) if value is None else value
    if isinstance(raw, str):
        points = landmarks or {}
        if raw not in points:
            raise section.error(key, f"unknown landmark {raw!r} (the config's landmarks: "
                                f"{', '.join(sorted(points)) or 'none'})")
        return np.asarray(points[raw], dtype=np.float64)
    if (not isinstance(raw, list) or len(raw) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw)):
        raise section.error(key, f"expected a point [x, y, z] in mm, found {raw!r}")
    return np.asarray(raw, dtype=np.float64)


def erode(mask: np.ndarray, radius_mm: float, spacing) -> np.ndarray:
    """Erosion by a Euclidean ball of ``radius_mm`` (anisotropic ``spacing`` (3,) mm), through
    the exact distance transform: O(n) whatever the radius. Outside the array is background."""
    pad = _pad_width(radius_mm, spacing)
    padded = np.pad(mask, [(p, p) for p in pad])
    inner = ndimage.distance_transform_edt(padded, sampling=spacing) > radius_mm
    return inner[tuple(slice(p, p + n) for p, n in zip(pad, mask.shape))]


def dilate(mask: np.ndarray, radius_mm: float, spacing) -> np.ndarray:
    """Dilation by a Euclidean ball of ``radius_mm`` (see :func:`erode`)."""
    return ndimage.distance_transform_edt(~mask, sampling=spacing) <= radius_mm


def opening(mask: np.ndarray, radius_mm: float, spacing) -> np.ndarray:
    return dilate(erode(mask, radius_mm, spacing), radius_mm, spacing)


def closing(mask: np.ndarray, radius_mm: float, spacing) -> np.ndarray:
    """Closing; the array is padded so that shapes at its border close as in free space."""
    pad = _pad_width(radius_mm, spacing)
    grown = dilate(np.pad(mask, [(p, p) for p in pad]), radius_mm, spacing)
    shrunk = ~dilate(~grown, radius_mm, spacing)
    return shrunk[tuple(slice(p, p + n) for p, n in zip(pad, mask.shape))]


def _pad_width(radius_mm: float, spacing) -> tuple[int, int, int]:
    return tuple(int(np.ceil(radius_mm / s)) + 1 for s in spacing)


def _seed_index(volume: Volume, point: np.ndarray, error) -> tuple[int, int, int]:
    ijk = np.round(volume.geometry.world_to_index(point)).astype(int)
    if np.any(ijk < 0) or np.any(ijk >= np.asarray(volume.shape)):
        raise error(f"seed {point.tolist()} mm lies outside the image")
    return tuple(int(v) for v in ijk)


# -- bones -------------------------------------------------------------------------------

def segment_bones(volume: Volume, section: Section, labels: np.ndarray,
                  landmarks=None) -> list[LabelEntry]:
    """Paint bones into ``labels`` (ni, nj, nk); returns their table entries."""
    threshold = section.number("threshold_hu")
    close_mm = section.number("closing_mm", 0.0, nonnegative=True)
    min_volume = section.number("min_volume_mm3", 1000.0, nonnegative=True)
    named = []
    for n, item in enumerate(section.list("labels", [])):
        if not isinstance(item, Section):
            raise section.error(f"labels[{n}]", "each bone is {name, seed}")
        name = item.string("name")
        seed = read_point(item, "seed", landmarks=landmarks)
        label_id = item.number("id", n + 1, integer=True, minimum=1, maximum=255)
        item.done()
        named.append((name, seed, int(label_id), item.error_at("seed")))
    section.done()
    bone = volume.array >= threshold                                       # (ni, nj, nk)
    found = ndimage.find_objects(bone.view(np.uint8))
    if not found:
        raise section.error("threshold_hu", f"no voxel at {threshold:g} and above (image range "
                            f"{volume.array.min():.0f} to {volume.array.max():.0f})")
    # Work in the bones' box (+ a margin for the closing and the outside flood of the fill).
    margin = _pad_width(close_mm, volume.geometry.spacing)
    outer = tuple(slice(max(b.start - m, 0), min(b.stop + m, n))
                  for b, m, n in zip(found[0], margin, bone.shape))
    start = np.array([b.start for b in outer])
    image, bone, labels = volume.array[outer], bone[outer], labels[outer]  # (box) views
    if close_mm > 0:
        bone = closing(bone, close_mm, volume.geometry.spacing)
    filled = ndimage.binary_fill_holes(bone)                               # (box)
    components, count = ndimage.label(filled, structure=np.ones((3, 3, 3)))
    voxel_mm3 = float(np.prod(volume.geometry.spacing))
    sizes = np.bincount(components.ravel())[1:] * voxel_mm3                # (count,) mm³
    keep = np.flatnonzero(sizes >= min_volume) + 1
    if keep.size == 0:
        raise section.error("threshold_hu", f"no bone: no component of >= {min_volume:g} mm³ "
                            f"at {threshold:g} and above (image range {image.min():.0f} to "
                            f"{image.max():.0f})")
    filled &= np.isin(components, keep)
    if not named:
        order = keep[np.argsort(-sizes[keep - 1])]
        entries = []
        for n, c in enumerate(order[:255], start=1):
            labels[(components == c) & (labels == 0)] = n
            entries.append(LabelEntry(n, f"bone_{n}", "bone"))
        return entries
    seeds = {}                                                             # component → seeds
    for name, seed, label_id, error in named:
        ijk = np.asarray(_seed_index(volume, seed, error)) - start
        ijk = tuple(int(c) for c in ijk)
        if min(ijk) < 0 or any(c >= n for c, n in zip(ijk, filled.shape)) or not filled[ijk]:
            ijk_global = _seed_index(volume, seed, error)
            raise error(f"seed for {name!r} at {seed.tolist()} mm is not in bone "
                        f"(intensity there {volume.array[ijk_global]:.0f}, threshold "
                        f"{threshold:g})")
        if any(ijk == other for group in seeds.values() for other, _ in group):
            raise error(f"seed for {name!r} is the voxel of another bone's seed")
        seeds.setdefault(int(components[ijk]), []).append((ijk, label_id))
    boxes = ndimage.find_objects(components)
    for component, group in seeds.items():
        box = boxes[component - 1]
        inside = components[box] == component                              # (box)
        if len(group) == 1:
            split = inside.astype(np.int32) * group[0][1]
        else:                                  # touching bones: watershed between their seeds
            split = _split_touching(image[box], bone[box], inside, group, box)
        target = labels[box]
        for _, label_id in group:
            mask = ndimage.binary_fill_holes(split == label_id) & (target == 0)
            target[mask] = label_id
    return [LabelEntry(label_id, name, "bone") for name, _, label_id, _ in named]


def _split_touching(image, bone, inside, group, box) -> np.ndarray:
    """Seeded watershed (box) ids on the negated smoothed intensity; hole-filled voxels are
    basin floors, so the split runs through the darkest surface between the seeds."""
    markers = np.zeros(image.shape, np.int32)                              # (box)
    for ijk, label_id in group:
        markers[tuple(c - b.start for c, b in zip(ijk, box))] = label_id
    smooth = ndimage.gaussian_filter(image.astype(np.float32), 0.7)        # (box) intensity
    elevation = np.where(bone, -smooth, smooth.min() - smooth.max() - 1.0)
    return watershed(elevation, markers, mask=inside)


# -- muscles -----------------------------------------------------------------------------

def segment_muscle(volume: Volume, item: Section, labels: np.ndarray,
                   default_id: int, landmarks=None) -> LabelEntry:
    """Grow one muscle from its seeds into the free voxels of ``labels``; returns its entry."""
    name = item.string("name")
    label_id = int(item.number("id", default_id, integer=True, minimum=1, maximum=255))
    role = item.string("role", "muscle", choices=("muscle", "tendon", "other"))
    seeds = item.list("seeds")
    if not seeds:
        raise item.error("seeds", "give at least one seed point [x, y, z] mm")
    points = [read_point(item, "seeds", value=s, landmarks=landmarks) for s in seeds]
    method = item.string("method", "window", choices=METHODS)
    window = item.list("window_hu") if method == "window" else None
    classes = int(item.number("classes", 3, integer=True, minimum=2, maximum=8)) \
        if method == "kmeans" else None
    roi = item.section("roi", None)
    smooth = item.number("smooth_mm", 0.0, nonnegative=True)
    open_mm = item.number("opening_mm", 0.0, nonnegative=True)
    close_mm = item.number("closing_mm", 0.0, nonnegative=True)
    fill = item.boolean("fill_holes", True)
    error = item.error_at("seeds")
    if window is not None and (len(window) != 2 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in window)
            or window[0] >= window[1]):
        raise item.error("window_hu", f"expected [low, high] with low < high, found {window!r}")
    block = tuple(slice(0, n) for n in volume.shape)
    if roi is not None:
        block = roi_block(volume.geometry, volume.shape, *read_box(roi, landmarks))
    item.done()
    if np.any(labels == label_id):
        raise item.error("id", f"label id {label_id} is already used")
    spacing = volume.geometry.spacing
    image = volume.array[block].astype(np.float32)                         # (block)
    if smooth > 0:
        image = ndimage.gaussian_filter(image, smooth / np.asarray(spacing))
    free = labels[block] == 0                                              # (block)
    offset = np.array([b.start for b in block])
    seeds_ijk = []
    for p in points:
        ijk = np.asarray(_seed_index(volume, p, error)) - offset
        if np.any(ijk < 0) or np.any(ijk >= np.asarray(image.shape)):
            raise error(f"seed {p.tolist()} mm of {name!r} lies outside its roi")
        seeds_ijk.append(tuple(int(v) for v in ijk))
    candidate = _intensity_class(image, free, method, window, classes, seeds_ijk,
                                 item.error_at("method")) & free
    # The seeded components (before any opening) bound everything below: work in their box.
    region, found = _seeded_components(candidate, seeds_ijk)
    if found is not None:
        margin = _pad_width(open_mm + close_mm, spacing)
        box = tuple(slice(max(b.start - m, 0), min(b.stop + m, n))
                    for b, m, n in zip(found, margin, region.shape))
        local = region[box]
        local_seeds = [tuple(c - b.start for c, b in zip(seed, box)) for seed in seeds_ijk]
        if open_mm > 0:
            local, _ = _seeded_components(opening(local, open_mm, spacing), local_seeds)
        if close_mm > 0 and local.any():
            local = closing(local, close_mm, spacing)
        if fill:
            local = ndimage.binary_fill_holes(local)
        region = np.zeros_like(region)
        region[box] = local
    missing = [n for n, seed in enumerate(seeds_ijk) if not region[seed]]
    if missing:
        raise error(f"seed {points[missing[0]].tolist()} mm of {name!r} is not in the {method} "
                    f"class (intensity there {image[seeds_ijk[missing[0]]]:.0f}"
                    + (f", window {window}" if window else "") + "; or removed by the opening)")
    target = labels[block]
    target[region & free] = label_id
    return LabelEntry(label_id, name, role)


def _seeded_components(mask: np.ndarray, seeds) -> tuple[np.ndarray, tuple | None]:
    """The union of the connected components of ``mask`` holding a seed, and its index box."""
    components, _ = ndimage.label(mask)
    chosen = sorted({int(components[s]) for s in seeds} - {0})
    region = np.isin(components, chosen)
    boxes = [b for n, b in enumerate(ndimage.find_objects(components), start=1) if n in chosen]
    if not boxes:
        return region, None
    return region, tuple(slice(min(b[a].start for b in boxes), max(b[a].stop for b in boxes))
                         for a in range(3))


def _intensity_class(image: np.ndarray, free: np.ndarray, method: str, window, classes,
                     seeds, error) -> np.ndarray:
    """Boolean (block) mask of the voxels sharing the seeds' intensity class; ``error`` makes
    the config error (message -> exception)."""
    if method == "window":
        return (image >= window[0]) & (image <= window[1])
    values = image[free]
    if values.size < 2:
        raise error("no free voxels left in the region of interest")
    seed_values = np.array([image[s] for s in seeds])
    if method == "otsu":
        t = threshold_otsu(values)
        above = seed_values >= t
        if above.any() and not above.all():
            raise error(f"seeds fall on both sides of the Otsu threshold {t:.1f}; give seeds "
                        "inside one tissue")
        return image >= t if above[0] else image < t
    sample = values[:: max(1, values.size // 200_000)].astype(np.float64)
    start = np.quantile(sample, (np.arange(classes) + 0.5) / classes)
    centres, _ = kmeans2(sample, start, minit="matrix", iter=30)
    centres = np.sort(centres)
    edges = (centres[1:] + centres[:-1]) / 2                               # (classes-1,)
    seed_class = np.digitize(seed_values, edges)
    if np.unique(seed_class).size != 1:
        raise error(f"seeds fall in different k-means classes (centres "
                    f"{np.round(centres, 1).tolist()}); give seeds inside one tissue")
    return np.digitize(image, edges) == seed_class[0]
