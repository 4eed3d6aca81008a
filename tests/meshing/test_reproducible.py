"""Identical inputs give identical meshes, bit for bit (myomesh/seeded.py): pyamg's setup
draws a random start vector for its spectral-radius estimate, so without the fixed seed the
Laplace fibres of two identical runs differed by ~4e-14 (and every downstream cache key with
them). The seed is local: NumPy's global random state is as it was before."""

from __future__ import annotations

import contextlib

import numpy as np

from myomesh.imaging.phantom import make_arm_phantom
from myomesh.meshing import fibers
from myomesh.meshing.pipeline import mesh_from_labels

CONFIG = {"element_size_mm": 6.0, "bones": ["humerus", "radius", "ulna"], "picture": False,
          "muscles": {"biceps": {"fibres": {"ends_fallback": "principal_end"}}}}


def test_two_identical_meshings_are_bit_identical_and_leave_the_global_rng_alone(monkeypatch):
    labels = make_arm_phantom(spacing_mm=2.0).labels
    np.random.seed(123)
    expected_next = np.random.rand()
    np.random.seed(123)
    a = mesh_from_labels(labels, CONFIG)
    assert np.random.rand() == expected_next              # the caller's stream untouched
    b = mesh_from_labels(labels, CONFIG)
    assert np.array_equal(a.mesh.hex_data["fibre"], b.mesh.hex_data["fibre"])
    assert a.report["muscles"]["biceps"]["laplace_residual"] == \
        b.report["muscles"]["biceps"]["laplace_residual"]
    # the check can fail: without the seed the two fibre fields differ
    monkeypatch.setattr(fibers, "global_seed", contextlib.nullcontext)
    c = mesh_from_labels(labels, CONFIG)
    d = mesh_from_labels(labels, CONFIG)
    assert not np.array_equal(c.mesh.hex_data["fibre"], d.mesh.hex_data["fibre"])
