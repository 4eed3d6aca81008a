"""Acceptance: the hand-written neo-Hookean block deck against the uniaxial closed form.

The deck (decks/neo_hookean_block.yaml, written from docs/deck.md) stretches a 10 mm cube of
2x2x2 hexes to 1.6 with rollers on three symmetry planes. The deformation is homogeneous, which
trilinear hexes represent exactly, so the only error is Newton's stopping point: rtol = 1e-6 on
a residual that starts near the full load leaves a force error far below 1e-6 relative.
"""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from myomesh.pipelines.cli import main
from solve_helpers import DECKS, neo_hookean_uniaxial_force

E, NU, AREA, LENGTH, STRETCH = 3.0, 0.4, 100.0, 10.0, 1.6


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    out = tmp_path_factory.mktemp("nh") / "out"
    assert main(["solve", str(DECKS / "neo_hookean_block.yaml"), "--out", str(out),
                 "--quiet"]) == 0
    return out


def test_reaction_matches_closed_form(solved):
    rows = list(csv.DictReader((solved / "reactions.csv").open()))
    assert [float(r["time"]) for r in rows] == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0])
    for r in rows:
        stretch = 1 + (STRETCH - 1) * float(r["time"])
        expected = neo_hookean_uniaxial_force(E, NU, stretch, AREA)
        assert float(r["right:Fx"]) == pytest.approx(expected, rel=1e-7)
        # the pulled face's reaction and the roller face's balance (no net force)
        assert float(r["left:Fx"]) == pytest.approx(-expected, rel=1e-7)


def test_frames_hold_stress_and_lateral_contraction(solved):
    last = meshio.read(solved / "frames" / "frame_0005.vtu")
    u = last.point_data["displacement"]
    X = last.points
    right = np.isclose(X[:, 0], LENGTH)
    top = np.isclose(X[:, 2], LENGTH)
    assert np.allclose(u[right, 0], LENGTH * (STRETCH - 1), atol=1e-12)
    t = 1 + u[top, 2].mean() / LENGTH                    # lateral stretch from the mesh
    force = neo_hookean_uniaxial_force(E, NU, STRETCH, AREA)
    sigma = last.cell_data["cauchy"][0].reshape(-1, 3, 3)   # (8, 3, 3) per hex
    assert np.allclose(sigma[:, 0, 0], force / (AREA * t * t), rtol=1e-6)
    assert np.abs(sigma[:, 1:, 1:]).max() < 1e-6 * sigma[0, 0, 0]   # free lateral faces


def test_collection_manifest_and_log(solved):
    manifest = json.loads((solved / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["error"] is None
    assert manifest["increments"] == 5 and manifest["cutbacks"] == 0
    for name in manifest["files"]:
        assert (solved / name).is_file(), name
    pvd = ET.parse(solved / "results.pvd").getroot()
    steps = [(float(d.get("timestep")), d.get("file")) for d in pvd.iter("DataSet")]
    assert steps[0] == (0.0, "frames/frame_0000.vtu") and steps[-1][0] == 1.0
    assert len(steps) == 6
    log = (solved / "convergence.log").read_text().splitlines()
    assert len(log) == 5 and all("converged" in line for line in log)
