"""``gordon_at: fascicle``: the stretch smoothed along the fibres (solver/fascicle_stretch.py)
and Gordon's curve at it (solver/materials/hill.py), against closed forms, a convergence
rate, finite differences and the localisation it removes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from myomesh.configio import Section
from myomesh.errors import ConfigError
from myomesh.solver.deck import model_from_section
from myomesh.solver.elements.hex8 import Hex8Block
from myomesh.solver.fascicle_stretch import FascicleStretch
from myomesh.solver.materials.hill import DEFAULT_GORDON, hill_update
from myomesh.solver.materials.registry import make_material
from myomesh.solver.results import read_frames
from myomesh.solver.solve import solve
from solve_helpers import TIGHT, box_mesh

FIBRE_TYPES = [{"name": "slow", "library": "type_I", "fraction": 0.5},
               {"name": "fast", "library": "type_IIa", "fraction": 0.5}]
HILL = {"phi": 0.9, "E_E": 0.05, "fibre_types": FIBRE_TYPES, "shear_modulus": 0.01,
        "bulk_modulus": 0.1, "volume_stabilisation": 0.1}


def _smoother(n: tuple[int, int, int], size: tuple[float, float, float], ell: float,
              fibre=(1.0, 0.0, 0.0)) -> tuple[FascicleStretch, np.ndarray]:
    """The smoothing over a box of hexes with one fibre direction, and the hex centroids."""
    mesh = box_mesh(n, size)
    material = make_material("hill_muscle", HILL | {"gordon_at": "fascicle",
                                                    "fascicle_length_mm": ell}, ConfigError)
    block = Hex8Block(mesh.nodes, mesh.hexes, material,
                      fibre=np.tile(fibre, (mesh.n_hexes, 1)))
    return FascicleStretch([0], [block]), mesh.nodes[mesh.hexes].mean(axis=1)


def test_smoothing_keeps_a_uniform_stretch():
    # K 1 = 0 (the gradient of a constant), so (M + K) 1 = M 1: a uniform field is its own
    # smoothing, to rounding, whatever the fibre direction.
    smoother, _ = _smoother((3, 2, 4), (9.0, 6.0, 12.0), 25.0, fibre=(0.6, 0.0, 0.8))
    assert np.allclose(smoother.smooth(np.full(24, 1.3)), 1.3, rtol=0, atol=1e-13)


def _linear_error(n: int, length: float = 100.0, ell: float = 20.0) -> float:
    """Largest error, over the hexes of an n-hex bar along its fibres, of the smoothing of
    lam = x/L against the closed form of lam_g - ell^2 lam_g'' = lam, lam_g' = 0 at both ends:
    lam_g = (x - ell sinh((x - L/2)/ell) / cosh(L/(2 ell))) / L, taken at the centroid."""
    smoother, c = _smoother((n, 1, 1), (length, 5.0, 5.0), ell)
    x = c[:, 0]
    exact = (x - ell * np.sinh((x - length / 2) / ell) / np.cosh(length / (2 * ell))) / length
    return float(np.abs(smoother.smooth(x / length) - exact).max())


def test_smoothing_along_a_bar_converges_to_the_1d_closed_form_at_second_order():
    # Q1 with a lumped mass and hex values read at the nodes' mean: second order in h.
    errors = [_linear_error(n) for n in (10, 20, 40)]
    assert errors[-1] < 2e-3
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(rates > 1.8), (errors, rates)


def test_no_smoothing_across_the_fibres_beyond_one_element():
    # Fibres along x, a field that varies only across them (in y): a.grad N_a is blind to
    # it, so only the projection to the shared nodes mixes a hex with its neighbours across.
    smoother, c = _smoother((6, 4, 1), (60.0, 40.0, 10.0), 1000.0)
    field = 1.0 + 0.1 * (c[:, 1] > 20.0)                                   # (24,) two halves
    smooth = smoother.smooth(field)
    far = np.abs(c[:, 1] - 20.0) > 10.0                                    # not next to y = 20
    assert np.allclose(smooth[far], field[far], atol=1e-12)


MUSCLE = make_material("hill_muscle", HILL | {
    "fibre_types": [{"name": "slow", "library": "type_I", "fraction": 1.0}],
    "gordon_at": "fascicle"}, ConfigError).muscle


def _update(lam, lam_g, muscle=MUSCLE, lam_prev=None):
    lam = np.atleast_1d(np.asarray(lam, dtype=np.float64))
    prev = lam if lam_prev is None else np.atleast_1d(lam_prev)
    sigma = np.full((lam.size, 1), 0.2)                                    # a loaded state
    return hill_update(muscle, prev, lam, 0.01, 1.0, sigma, np.ones((lam.size, 1)),
                       lam_gordon=np.broadcast_to(lam_g, lam.shape))


def _steady(muscle, lam: float) -> float:
    """The series stress of a step at rest (lam = lam_prev) from the loaded state of
    :func:`_update`, with Gordon's curve at the start of the step, at stretch ``lam``."""
    return float(hill_update(muscle, np.array([lam]), np.array([lam]), 0.01, 1.0,
                             np.full((1, 1), 0.2), np.ones((1, 1))).stress_active[0])


def test_fascicle_gordon_is_the_own_ascending_limb_times_the_fascicles_descending_limb():
    # At rest (lam = lam_prev) the update depends on g alone; compare it with step_start's at
    # a stretch of the same g: g = g_asc(lam) g_desc(lam_g) on Gordon's curve (max 1).
    step_start = replace(MUSCLE, gordon_at="step_start")
    stretch, tension = DEFAULT_GORDON.stretch, DEFAULT_GORDON.tension
    ascending = lambda g: float(np.interp(g, tension[:3], stretch[:3]))   # noqa: E731
    cases = [(1.35, 1.00, 1.00),                  # long point, fascicle on the plateau
             (1.00, 1.35, 1.35),                  # the fascicle long: its descending limb
             (0.70, 1.00, 0.70),                  # short point: its own ascending limb
             (0.70, 0.65, 0.70),                  # the fascicle shorter: still its own limb
             (0.70, 1.35, ascending(DEFAULT_GORDON(np.array([0.70]))[0]
                                    * DEFAULT_GORDON(np.array([1.35]))[0]))]
    for lam, lam_g, same_as in cases:
        got = float(_update(lam, lam_g).stress_active[0])
        assert got == pytest.approx(_steady(step_start, same_as), rel=1e-12), (lam, lam_g)


@pytest.mark.parametrize("lam, lam_g", [(0.72, 1.0), (0.9, 1.2), (1.3, 1.0)])
def test_fascicle_gordon_tangent_matches_central_differences(lam, lam_g):
    # On the ascending limb (0.72, 0.9) the tangent carries its dg/dlam times the fascicle's
    # descending factor (g(1.2) = 0.81 in the case at 0.9), on the plateau none: the step_end term
    # of the module docstring. h = 1e-7 on a kinked curve away from its breakpoints; the Hill
    # solve stops at ~1e-13 relative.
    prev, h = lam - 0.004, 1e-7
    up = _update(lam, lam_g, lam_prev=prev)
    plus = _update(lam + h, lam_g, lam_prev=prev).stress_active
    minus = _update(lam - h, lam_g, lam_prev=prev).stress_active
    assert up.dstress_active_dlam == pytest.approx((plus - minus) / (2 * h), rel=1e-5)


def test_only_the_3d_muscle_takes_the_fascicle_stretch():
    with pytest.raises(ConfigError, match="expected one of step_start, step_end, found"):
        make_material("hill_truss", {"phi": 0.9, "E_E": 0.05, "fibre_types": FIBRE_TYPES,
                                     "gordon_at": "fascicle"}, ConfigError)


def _hold(tmp_path: Path, gordon_at: str, n: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The sarcomere stretch (n,) at 2.5 s and at 3 s of an n-hex bar along its fibres,
    prestretched onto the descending limb (lam0 = 1.3), both ends held, activated over 0.2 s
    and held; its middle hex has 3 % fewer fibres (``fibre_fraction`` 0.97)."""
    mesh = box_mesh((n, 1, 1), (4.0 * n, 4.0, 4.0))
    material = {"type": "hill_muscle", **HILL, "prestretch": 1.3, "passive_stress": 0.255,
                "gordon_at": gordon_at}
    deck = {"version": 1,
            "mesh": {"nodes": mesh.nodes.tolist(), "hexes": mesh.hexes.tolist(),
                     "fibre": [[1.0, 0.0, 0.0]] * n,
                     "node_sets": {k: v.tolist() for k, v in mesh.node_sets.items()},
                     "hex_sets": {"m": [i for i in range(n) if i != n // 2], "w": [n // 2]}},
            "curves": {"act": [[0, 0], [0.2, 1], [10, 1]]},
            "materials": {"m": material, "w": material | {"fibre_fraction": 0.97}},
            "blocks": [{"name": b, "hex_set": b, "material": b, "activation": "act",
                        "formulation": "fbar"} for b in ("m", "w")],
            "bcs": [{"type": "fixed", "node_set": "x0", "dofs": "x"},
                    {"type": "fixed", "node_set": "x1", "dofs": "x"},
                    {"type": "fixed", "node_set": "y0", "dofs": "y"},
                    {"type": "fixed", "node_set": "z0", "dofs": "z"}],
            "steps": [{"name": "hold", "t_end": 3.0, "dt": 0.05, "output_every": 10,
                       "solver": dict(TIGHT)}]}
    out = tmp_path / gordon_at
    solve(model_from_section(Section(deck, "deck.yaml"), out), out / "run", progress=False)
    frames = read_frames(out / "run")
    assert [f.time for f in frames[-2:]] == pytest.approx([2.5, 3.0])
    return tuple(1.3 * f.hex_data["fibre_stretch"] for f in frames[-2:])


def test_a_bar_on_the_descending_limb_splits_at_its_weak_hex_unless_the_fascicle_shares_g(
        tmp_path):
    # With each point on its own curve the weak hex, further down the descending limb, loses
    # force and lengthens, its neighbours follow and the ends shorten: a split that grows as
    # fast as the force-velocity relation lets the CEs move (measured: the weak hex at 1.39 at
    # 2 s, 1.48 at 3.2 s, 1.53 at 4 s, the end hex at 0.94 by then). With the fascicle's g the
    # points share one g, and the weak hex lengthens only as far as its 3 % deficit of fibre
    # stress needs on the passive and series elasticity: a steady 1.316 from 2 s on.
    local_before, local = _hold(tmp_path, "step_end")
    shared_before, shared = _hold(tmp_path, "fascicle")
    assert local.max() - local.min() > 0.2
    assert local[5] > local_before[5] + 0.02                               # still splitting
    assert shared.max() - shared.min() < 0.03
    assert np.abs(shared - shared_before).max() < 1e-3                     # at rest
    assert np.argmax(local) == np.argmax(shared) == 5
