"""A muscle-tendon unit of trusses in series (hand-written deck): equilibrium, the tendon law,
and the 1-D Hill law replayed on the solved muscle stretch of the converged increments.

The first attempt of the fast pull is made to fail after it has evaluated (and changed) the Hill
trial state; the retry must start from the committed state again. If the failed attempt's
history leaked, the replay would disagree by the size of that history change (~10 %)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from myomesh.configio import Section
from solve_helpers import DECKS
from myomesh.solver.deck import model_from_section
from myomesh.solver.loadcurves import LoadCurve
from myomesh.solver.materials.fibre_library import FIBRE_LIBRARY
from myomesh.solver.materials.hill import FibreType, HillMuscle, hill_update, total_fibre_stress
from myomesh.solver import newton
from myomesh.solver.solve import solve

AREA, TENDON_L, MUSCLE_L, E_TENDON = 10.0, 20.0, 100.0, 20.0


def test_muscle_tendon_unit(tmp_path, monkeypatch):
    real = newton.newton_increment
    calls = []

    def first_pull_attempt_fails(*args, **kwargs):
        inc = real(*args, **kwargs)
        calls.append(inc)
        if args[-2] == pytest.approx(0.2) and len(calls) > 1 and inc.converged \
                and not any(not c.converged for c in calls):
            return dataclasses.replace(inc, converged=False, reason="forced failure")
        return inc

    monkeypatch.setattr(newton, "newton_increment", first_pull_attempt_fails)
    deck = yaml.safe_load((DECKS / "muscle_tendon_truss.yaml").read_text())
    result = solve(model_from_section(Section(deck, "muscle_tendon_truss.yaml"), DECKS),
                   tmp_path / "out", progress=False)
    assert [a["reason"] for a in result.attempts].count("forced failure") == 1
    assert result.attempts[[a["reason"] for a in result.attempts].index("forced failure")
                           + 1]["dt"] == pytest.approx(0.1)       # cut back and retried
    tendon = result.axial_force("tendon")[:, 0]                 # (n,) N
    muscle = result.axial_force("muscle")[:, 0]
    # series equilibrium: one force (Newton residual ~1e-6 of it)
    assert np.abs(tendon - muscle).max() < 1e-6 * np.abs(muscle).max()
    assert muscle.max() > 1.0                                    # active force, N
    # reactions: the origin holds minus the tendon force
    assert result.force("origin")[:, 0] == pytest.approx(-tendon, rel=1e-6, abs=1e-9)
    # tendon law from the junction displacement history: P = E (λ - 1)
    u1 = _junction_x(result, tmp_path)
    assert tendon == pytest.approx(E_TENDON * AREA * u1 / TENDON_L, rel=1e-6, abs=1e-9)
    # the 1-D Hill law replayed on the muscle stretch of the converged increments
    pull = LoadCurve.checked(deck["curves"]["pull"])
    activation = LoadCurve.checked(deck["curves"]["activation"])
    muscle_law = HillMuscle(tuple(FibreType(**{**FIBRE_LIBRARY[lib].__dict__, "name": lib})
                                  for lib in ("type_I", "type_IIa")), phi=0.8, E_E=0.02)
    sigma, lam_prev, t_prev, replay = np.zeros((1, 2)), 1.0, 0.0, []
    for t, u in zip(result.times, u1):
        lam = (MUSCLE_L + 2.0 * pull(t) - u) / MUSCLE_L
        up = hill_update(muscle_law, np.array([lam_prev]), np.array([lam]), t - t_prev,
                         np.array([activation(t)]), sigma, np.array([[0.5, 0.5]]))
        total, _ = total_fibre_stress(muscle_law, np.array([lam]), up.stress_active)
        replay.append(total[0] * AREA)
        sigma, lam_prev, t_prev = up.sigma_s, lam, t
    assert muscle == pytest.approx(np.array(replay), rel=1e-6, abs=1e-6 * muscle.max())


def _junction_x(result, out) -> np.ndarray:
    """x displacement (n,) of the junction node at every increment, from the elements CSV."""
    import csv
    rows = [r for r in csv.DictReader((out / "out" / "elements.csv").open())
            if r["block"] == "tendon"]
    return np.array([(float(r["stretch"]) - 1.0) * TENDON_L for r in rows])
