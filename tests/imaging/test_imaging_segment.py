"""Segmentation: phantom Dice, the split of touching bones, MR classes, regridding helpers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import ndimage

from myomesh.imaging.phantom import make_arm_phantom
from myomesh.imaging.regrid import crop_to_roi, resample_isotropic
from myomesh.imaging.segment import closing, opening, segment
from myomesh.imaging.volume import Geometry, Volume
from myomesh.errors import ConfigError


def dice(a: np.ndarray, b: np.ndarray) -> float:
    return 2.0 * np.sum(a & b) / (a.sum() + b.sum())


def _landmark_config(phantom) -> dict:
    return {"landmarks": {k: v.tolist() for k, v in phantom.landmarks.items()}}


@pytest.mark.parametrize("angle", [0.0, 90.0])
def test_phantom_segmentation_matches_ground_truth(angle, phantom):
    """Acceptance: Dice >= 0.95 for the bones and >= 0.90 for the biceps (arm CT preset)."""
    ph = phantom if angle == 0 else make_arm_phantom(spacing_mm=2.0, elbow_angle_deg=angle)
    labels = segment(ph.volume, _landmark_config(ph))
    for bone in ("humerus", "radius", "ulna"):
        assert dice(labels.mask(bone), ph.labels.mask(bone)) >= 0.95, bone
    assert dice(labels.mask("biceps"), ph.labels.mask("biceps")) >= 0.90
    if angle == 0:      # flexed, the brachialis touches the forearm flexors and leaks into them
        assert dice(labels.mask("brachialis"), ph.labels.mask("brachialis")) >= 0.90
    assert labels.table.by_name("biceps").id == ph.labels.table.by_name("biceps").id
    assert labels.table.by_name("humerus").role == "bone"


def _two_touching_bones():
    """Two 10-voxel spheres with a 1-voxel gap, blurred so that the gap exceeds the threshold."""
    grid = np.indices((60, 34, 34)).transpose(1, 2, 3, 0).astype(float)   # (60, 34, 34, 3)
    a = np.linalg.norm(grid - [17, 17, 17], axis=-1) <= 10               # i in 7..27
    b = np.linalg.norm(grid - [39, 17, 17], axis=-1) <= 10               # i in 29..49
    hu = ndimage.gaussian_filter(np.where(a | b, 1200.0, 40.0), 1.5)   # gap: 429 HU
    geometry = Geometry((1.0, 1.0, 1.0), (-30.0, 0.0, 0.0))
    return Volume(hu.astype(np.float32), geometry, "CT"), a, b


def test_touching_bones_are_split_by_their_seeds():
    volume, a, b = _two_touching_bones()
    threshold = 400.0
    assert ndimage.label(volume.array >= threshold)[1] == 1     # one blob before the split
    config = {"bones": {"threshold_hu": threshold, "min_volume_mm3": 10, "labels": [
        {"name": "left", "seed": [-13.0, 17.0, 17.0]},
        {"name": "right", "seed": [9.0, 17.0, 17.0]}]}}
    labels = segment(volume, config)
    left, right = labels.mask("left"), labels.mask("right")
    # The split runs through the gap column i = 28, the darkest voxels between the spheres.
    assert np.argwhere(left)[:, 0].max() <= 28 <= np.argwhere(right)[:, 0].min()
    # Each label holds its whole sphere (the blur widens both by the same rim).
    assert np.all(left[a]) and np.all(right[b])
    assert abs(int(left.sum()) - int(right.sum())) <= 0.02 * left.sum()


def test_bones_without_seeds_are_numbered_by_size(phantom):
    labels = segment(phantom.volume, {"bones": {"threshold_hu": 400}})
    assert [e.name for e in labels.table.entries] == ["bone_1", "bone_2", "bone_3"]
    assert dice(labels.mask("bone_1"), phantom.labels.mask("humerus")) >= 0.95
    assert dice(labels.mask("bone_2"), phantom.labels.mask("radius")) >= 0.95


def _mr_like(seed=0):
    """Background 100, sphere A 300, sphere B 600 (arbitrary MR units), noise 15."""
    grid = np.indices((40, 40, 30)).transpose(1, 2, 3, 0).astype(float)
    a = np.linalg.norm(grid - [12, 20, 15], axis=-1) <= 8
    b = np.linalg.norm(grid - [29, 20, 15], axis=-1) <= 7
    image = np.where(a, 300.0, np.where(b, 600.0, 100.0))
    image += np.random.default_rng(seed).normal(0, 15, image.shape)
    return Volume(image.astype(np.float32), Geometry((1.0, 1.0, 1.0)), "MR"), a, b


@pytest.mark.parametrize("method, extra", [("kmeans", {"classes": 3}), ("otsu", {})])
def test_mr_classes_grow_the_seeded_tissue(method, extra):
    volume, a, b = _mr_like()
    seed = [12.0, 20.0, 15.0] if method == "kmeans" else [29.0, 20.0, 15.0]
    truth = a if method == "kmeans" else b
    labels = segment(volume, {"muscles": [{"name": "m", "seeds": [seed], "method": method,
                                            "opening_mm": 1.0, **extra}]})
    # Otsu splits background+A from B: the seed in B gets B; k-means (3 classes) separates A.
    assert dice(labels.mask("m"), truth) >= 0.95


def test_seed_outside_the_class_is_a_clear_error(phantom):
    config = {**_landmark_config(phantom),
              "muscles": [{"name": "biceps", "seeds": ["humerus_shaft"], "window_hu": [-15, 80]}]}
    with pytest.raises(ConfigError, match=r"muscles\[0\]\.seeds: seed .* not in the window"):
        segment(phantom.volume, config)
    with pytest.raises(ConfigError, match="unknown landmark 'elbow'"):
        segment(phantom.volume, {"muscles": [{"name": "x", "seeds": ["elbow"],
                                              "window_hu": [0, 1]}]})


def test_resample_and_roi_keep_world_positions(phantom):
    L = phantom.landmarks
    config = {**_landmark_config(phantom), "resample_spacing": 3.0,
              "roi": {"min": [-60, -80, 60], "max": [60, 60, 200]},
              "muscles": [{"name": "biceps", "seeds": ["biceps_belly"], "window_hu": [-15, 80],
                           "opening_mm": 3.0}]}
    labels = segment(phantom.volume, config)
    assert labels.geometry.spacing == (3.0, 3.0, 3.0)
    corner = labels.geometry.index_to_world([0, 0, 0])
    assert np.all(corner >= [-60, -80, 60]) and corner[2] < 63
    ijk = np.round(labels.geometry.world_to_index(L["biceps_belly"])).astype(int)
    assert labels.array[tuple(ijk)] == labels.table.by_name("biceps").id


def test_resample_isotropic_is_exact_for_a_linear_field():
    """Linear interpolation reproduces a linear function of world position (to float32)."""
    g = Geometry((0.8, 1.3, 2.5), (3.0, -4.0, 10.0),
                 tuple(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float).ravel()))
    ijk = np.indices((10, 8, 6)).transpose(1, 2, 3, 0)
    world = g.index_to_world(ijk)
    coefficients = np.array([0.5, -1.25, 2.0])
    out = resample_isotropic(Volume((world @ coefficients).astype(np.float32), g), 1.0)
    expected = out.geometry.index_to_world(np.indices(out.shape).transpose(1, 2, 3, 0))
    np.testing.assert_allclose(out.array, expected @ coefficients, atol=1e-3)


def test_crop_to_roi_keeps_voxels_in_place(phantom):
    cropped = crop_to_roi(phantom.volume, [-20, -60, 100], [20, 0, 160])
    start = np.round(phantom.volume.geometry.world_to_index(cropped.geometry.origin)).astype(int)
    sub = phantom.volume.array[tuple(slice(s, s + n) for s, n in zip(start, cropped.shape))]
    np.testing.assert_array_equal(cropped.array, sub)
    assert np.all(np.asarray(cropped.geometry.origin) >= [-20, -60, 100])


def _ball(radius_mm, spacing):
    r = np.floor(radius_mm / np.asarray(spacing)).astype(int)
    grids = np.meshgrid(*(np.arange(-n, n + 1) * s for n, s in zip(r, spacing)), indexing="ij")
    return sum(g ** 2 for g in grids) <= radius_mm ** 2 + 1e-9


@pytest.mark.parametrize("radius, spacing", [(2.0, (1.0, 1.0, 2.0)), (2.5, (0.5, 0.7, 1.5))])
def test_distance_transform_morphology_equals_ball_morphology(radius, spacing):
    """Opening/closing through the EDT equal scipy's with the explicit Euclidean ball."""
    mask = ndimage.gaussian_filter(np.random.default_rng(4).random((40, 36, 24)), 2.0) > 0.5
    element = _ball(radius, spacing)
    pad = [(n, n) for n in np.array(element.shape) // 2]
    reference = ndimage.binary_opening(np.pad(mask, pad), element)
    np.testing.assert_array_equal(opening(mask, radius, spacing),
                                  reference[tuple(slice(p, -p) for p, _ in pad)])
    reference = ndimage.binary_closing(np.pad(mask, pad), element)
    np.testing.assert_array_equal(closing(mask, radius, spacing),
                                  reference[tuple(slice(p, -p) for p, _ in pad)])


def test_phantom_segment_yaml_is_the_preset_with_landmarks(tmp_path):
    from myomesh.pipelines.cli import main
    assert main(["phantom", "--out", str(tmp_path / "p"), "--spacing", "4", "--quiet"]) == 0
    import yaml
    cfg = yaml.safe_load((tmp_path / "p" / "segment.yaml").read_text())
    assert set(cfg) == {"landmarks", "bones", "muscles"}
    assert cfg["landmarks"] == json.loads((tmp_path / "p" / "landmarks.json").read_text())
