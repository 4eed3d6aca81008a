"""Helpers shared by the imaging tests (imported by name; fixtures live in conftest.py)."""

from __future__ import annotations

import numpy as np

from myomesh.imaging.volume import Geometry, Volume


def rotation(ax: float, ay: float, az: float) -> np.ndarray:
    """(3, 3) rotation R_z(az) R_y(ay) R_x(ax), angles in radians."""
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def small_volume(shape=(12, 10, 8), direction=None, modality="CT", seed=1) -> Volume:
    """A (ni, nj, nk) float volume with distinct values, anisotropic spacing, odd origin."""
    rng = np.random.default_rng(seed)
    array = (rng.normal(0, 300, shape) + 40).astype(np.float32)
    geometry = Geometry((0.7, 0.9, 2.5), (-31.5, 12.25, 104.0),
                        tuple(np.eye(3).ravel() if direction is None else direction.ravel()))
    return Volume(array, geometry, modality)


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    """Non-zero exit, exactly one stderr line 'myomesh: error: ...' holding every fragment."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code != 0
    assert len(lines) == 1, err
    assert lines[0].startswith("myomesh: error: "), lines[0]
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
