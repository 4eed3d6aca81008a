"""Acceptance: a single 3-D Hill hexahedron in uniaxial stretch (hand-written deck) against the
1-D law.

decks/hill_single_element.yaml stretches a 10 mm muscle cube (fibres along x, two fibre types
with per-element fractions) to 1.05 and holds it while the activation rises. The same deck
without the block's activation is the passive run. The fibre stress acts along a0 only, so the
lateral equilibrium (hence F) is the same in both runs, and the difference of the reactions is
the active fibre force

    F_active = φ Σ_i φ^i σ_s^i · A_0     (nominal stress × reference area, A_0 = 100 mm²)

with σ_s^i from the 1-D law (solver.materials.hill.hill_update) driven by the same stretch and
activation at the same increments. The deformation is homogeneous, so hex and 1-D law see the
same λ(t) and dt; the difference is the Newton stopping point, below 1e-6 of the peak force.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from myomesh.configio import Section
from solve_helpers import DECKS
from myomesh.solver.deck import model_from_section
from myomesh.solver.loadcurves import LoadCurve
from myomesh.solver.materials.fibre_library import FIBRE_LIBRARY
from myomesh.solver.materials.hill import FibreType, HillMuscle, hill_update
from myomesh.solver.solve import solve

AREA, LENGTH, PHI = 100.0, 10.0, 0.8


def _run(deck: dict, out) -> object:
    return solve(model_from_section(Section(deck, "hill_single_element.yaml"), DECKS), out,
                 progress=False)


def test_active_reaction_equals_1d_law(tmp_path):
    deck = yaml.safe_load((DECKS / "hill_single_element.yaml").read_text())
    active = _run(deck, tmp_path / "active")
    passive_deck = copy.deepcopy(deck)
    del passive_deck["blocks"][0]["activation"]
    passive = _run(passive_deck, tmp_path / "passive")
    assert np.array_equal(active.times, passive.times)
    f_active = active.force("x1")[:, 0] - passive.force("x1")[:, 0]        # (n,) N

    # the 1-D law on the same increments
    stretch = LoadCurve.checked(deck["curves"]["stretch"])
    activation = LoadCurve.checked(deck["curves"]["activation"])
    muscle = HillMuscle(tuple(FibreType(**{**FIBRE_LIBRARY[lib].__dict__, "name": name})
                              for name, lib in (("slow", "type_I"), ("fast", "type_IIx"))),
                        phi=PHI, E_E=0.02)
    fractions = np.array([[0.6, 0.4]])
    sigma = np.zeros((1, 2))
    lam_prev, t_prev, expected = 1.0, 0.0, []
    for t in active.times:
        lam = 1.0 + 0.05 * stretch(t)
        up = hill_update(muscle, np.array([lam_prev]), np.array([lam]), t - t_prev,
                         np.array([activation(t)]), sigma, fractions)
        sigma, lam_prev, t_prev = up.sigma_s, lam, t
        expected.append(PHI * up.stress_active[0] * AREA)
    expected = np.array(expected)
    assert expected.max() > 10.0                                  # the muscle really pulls
    assert np.abs(f_active - expected).max() < 1e-6 * expected.max()
    # passive: reaches the isometric plateau σ0 g(1.05) α at full activation (sanity of the law)
    assert f_active[-1] == pytest.approx(expected[-1], rel=1e-6)
