"""Shape fixtures for the meshing tests: small analytic label maps (LabelMap) in world mm.

``sphere_labels``: one label "ball" (muscle), radius 6 mm, 0.5 mm voxels.
``ellipsoid_labels``: one label "egg" (muscle), semi-axes 7, 5, 4 mm, rotated, 0.5 mm voxels,
with a rotated (non-identity) direction matrix.
``cylinder_labels``: "muscle" (a cylinder r=4 mm, L=16 mm along z) beside "bone" (a cylinder
r=2 mm, L=20 mm) with a 1 mm gap between them, 0.5 mm voxels.
Each fixture carries its analytic volumes as ``labels.provenance.notes`` entries
``"volume:<name>=<mm3>"`` (read them with :func:`analytic_volumes`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from myomesh.imaging.volume import Provenance
from myomesh.meshing.labels_geometry import cylinder, ellipsoid, grid_around, paint_labels, sphere


def rotation(axis, angle_deg) -> np.ndarray:
    """(3, 3) rotation about ``axis`` by ``angle_deg`` (Rodrigues)."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    a = math.radians(angle_deg)
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def analytic_volumes(labels) -> dict[str, float]:
    return {n.split("=")[0][len("volume:"):]: float(n.split("=")[1])
            for n in labels.provenance.notes if n.startswith("volume:")}


def _with_volumes(labels, volumes: dict[str, float]):
    labels.provenance = Provenance(notes=tuple(f"volume:{k}={v!r}" for k, v in volumes.items()))
    return labels


def make_sphere_labels(radius=6.0, spacing=0.5, centre=(0.3, -0.2, 0.1)):
    shape, geo = grid_around((2 * radius + 3,) * 3, spacing)
    lm = paint_labels(shape, geo, [("ball", "muscle", sphere(centre, radius))])
    return _with_volumes(lm, {"ball": 4 / 3 * math.pi * radius ** 3})


def make_ellipsoid_labels(semi_axes=(7.0, 5.0, 4.0), spacing=0.5):
    direction = rotation((1, 2, 3), 25.0)
    shape, geo = grid_around((2 * max(semi_axes) + 3,) * 3, spacing, direction=direction,
                             origin_mm=(10.0, -4.0, 30.0))
    lm = paint_labels(shape, geo, [("egg", "muscle",
                                    ellipsoid((10.2, -4.1, 30.3), semi_axes,
                                              rotation((0, 1, 1), 40.0)))])
    return _with_volumes(lm, {"egg": 4 / 3 * math.pi * float(np.prod(semi_axes))})


def make_cylinder_labels(spacing=0.5):
    shape, geo = grid_around((18.0, 10.0, 24.0), spacing)
    lm = paint_labels(shape, geo, [
        ("muscle", "muscle", cylinder((-2.5, 0, 0), (0, 0, 1), 4.0, 16.0)),
        ("bone", "bone", cylinder((4.5, 0, 0), (0, 0, 1), 2.0, 20.0)),
    ])
    return _with_volumes(lm, {"muscle": math.pi * 16 * 16, "bone": math.pi * 4 * 20})


@pytest.fixture
def sphere_labels():
    return make_sphere_labels()


@pytest.fixture
def ellipsoid_labels():
    return make_ellipsoid_labels()


@pytest.fixture
def cylinder_labels():
    return make_cylinder_labels()
