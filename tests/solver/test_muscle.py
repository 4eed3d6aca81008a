"""3-D Hill muscle solid: exact element tangent with and without activation, the fibre-stress
convention, prestretch, trial-state purity and fibre-type fractions from the mesh."""

from __future__ import annotations

import numpy as np
import pytest

from elements_helpers import (UNIT_CUBE, assert_material_tangent_fd, distorted_hex, fd_tangent,
                             newton_solve)
from myomesh.errors import ConfigError, SolverError
from myomesh.solver.elements.hex8 import Hex8Block
from myomesh.solver.materials.base import PointContext
from myomesh.solver.materials.hill import hill_update
from myomesh.solver.materials.muscle_matrix import matrix_response
from myomesh.solver.materials.registry import make_material

FIBRE_TYPES = [{"name": "slow", "library": "type_I", "fraction": 0.6},
               {"name": "fast", "library": "type_IIx", "fraction": 0.4}]


# Uniaxial stretch of the unit cube along x with free lateral faces: x fixed on both x faces
# (the right one is driven), y and z held at one node each against rigid motion.
UNIAXIAL_RIGHT = [1, 2, 5, 6]
UNIAXIAL_FREE = np.array(sorted(set(range(24)) - ({3 * n for n in (0, 3, 4, 7, 1, 2, 5, 6)}
                                                   | {1, 2, 3 * 3 + 2, 3 * 4 + 1})))

def muscle(**extra):
    values = {"phi": 0.8, "E_E": 0.02, "shear_modulus": 0.007, "bulk_modulus": 0.07,
              "fibre_types": FIBRE_TYPES} | extra
    return make_material("hill_muscle", values, lambda m: ConfigError(m, where="materials.m"))


def committed_state(block, u, dt, activation, steps=3):
    """State after a few converged-looking steps along u * s (s = 1/steps .. 1)."""
    state = block.initial_state()
    for s in np.linspace(0, 1, steps + 1)[1:]:
        state = block.evaluate(s * u, state, dt, activation).state
    return state


@pytest.mark.parametrize("formulation", ["standard", "fbar"])
@pytest.mark.parametrize("activation", [0.0, 1.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_muscle_element_tangent_matches_central_differences(formulation, activation, seed):
    # From a committed state with non-zero series stress, the step to u + du: analytic ke vs
    # central FD of fe over all 24 dofs. The inner Hill Newton stops at ~1e-13 relative, which
    # FD with h = 1e-6 amplifies to ~1e-7 of |K|; bound 1e-5.
    rng = np.random.default_rng(seed)
    Xe = distorted_hex(seed=seed, amount=0.1)
    fibre = rng.standard_normal(3)
    block = Hex8Block(Xe, np.arange(8)[None], muscle(), fibre=fibre[None],
                      formulation=formulation)
    u_prev = 0.03 * rng.standard_normal((8, 3))
    dt = 0.01
    state = committed_state(block, u_prev, dt, activation)
    if activation:
        assert state["sigma_s"].max() > 1e-3                               # really active
    u = u_prev + 0.01 * rng.standard_normal((8, 3))
    ev = block.evaluate(u, state, dt, activation)
    K_fd = fd_tangent(block, u, state, dt, activation)
    scale = np.abs(ev.ke[0]).max()
    assert np.abs(ev.ke[0] - K_fd).max() < 1e-5 * scale
    assert np.allclose(ev.ke[0], ev.ke[0].T, atol=1e-12 * scale)


def test_material_tangent_matches_finite_differences_with_activation():
    # dS/dE at the material level along random symmetric strain directions (FD on F = sqrt(C)).
    mat = muscle(prestretch=1.05)
    rng = np.random.default_rng(3)
    n = 4
    a0 = rng.standard_normal((n, 3))
    a0 /= np.linalg.norm(a0, axis=1)[:, None]
    state = {"sigma_s": np.full((n, 2), 0.05), "lam_p": np.full(n, 1.04)}
    ctx = PointContext(0.01, np.full(n, 0.7), fibre=a0)
    C = np.eye(3) + 0.1 * (lambda A: A + np.swapaxes(A, 1, 2))(rng.standard_normal((n, 3, 3)))
    assert_material_tangent_fd(mat, C, state, ctx)


@pytest.mark.parametrize("r", [1.0, 0.35])
def test_fibre_stress_convention_uniaxial_along_fibre(r):
    # F = diag(l, t, t) with a0 = e1: S = S_m + (r P / l) e1 (x) e1 with P the 1-D law
    # (1 - phi) E_E (l - 1) + phi pre P_f (connective tissue stress-free in the imaged posture;
    # the Hill stress per optimal cross-section, pre times the reference one),
    # P_f = sum_i phi^i sigma_s^i from hill_update at lam_p = prestretch * l (independent call
    # of the 1-D law), r the fibre fraction and S_m the matrix alone.
    pre = 1.1
    mat = muscle(prestretch=pre, fibre_fraction=r)
    l, t = 1.07, 0.96
    F = np.diag([l, t, t])[None]
    a0 = np.array([[1.0, 0.0, 0.0]])
    state = mat.initial_state(1, 2)
    ctx = PointContext(0.02, np.array([1.0]), fibre=a0)
    S, _, new = mat.evaluate(F, state, ctx)
    up = hill_update(mat.muscle, np.array([pre]), np.array([pre * l]), 0.02, np.array([1.0]),
                     np.zeros((1, 2)), np.array([[0.6, 0.4]]))
    S_m = matrix_response(F, a0, mat.mu, mat.bulk)[0]                      # (1,3,3)
    law = (1 - 0.8) * 0.02 * (l - 1) + 0.8 * pre * up.stress_active[0]
    assert np.allclose(new["lam_p"], pre * l) and np.allclose(new["sigma_s"], up.sigma_s)
    assert l * (S[0, 0, 0] - S_m[0, 0, 0]) == pytest.approx(r * law, rel=1e-12)
    assert np.allclose(S[0, 1:, 1:], S_m[0, 1:, 1:], atol=1e-15)
    # results see the same stress from the converged state
    assert np.allclose(mat.stress(F, new, ctx), S, atol=1e-14)
    assert mat.point_outputs(F, new, ctx)["active_stress"][0] == pytest.approx(
        r * 0.8 * pre * up.stress_active[0], rel=1e-12)


def test_evaluate_returns_trial_state_and_leaves_committed_state_alone():
    block = Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(), fibre=[[0, 0, 1.0]])
    state = block.initial_state()
    before = {k: v.copy() for k, v in state.items()}
    u = np.zeros((8, 3))
    u[4:, 2] = 0.05
    ev = block.evaluate(u, state, 0.01, 1.0)
    for k in state:
        assert np.array_equal(state[k], before[k])
    assert ev.state["sigma_s"].max() > 0 and np.allclose(ev.state["lam_p"], 1.05)


def test_isometric_tetanus_single_element_reaches_sigma0_times_phi():
    # One element held at its reference length along the fibre, lateral faces free, full
    # activation for 0.3 s (dt = 10 ms, ~100 series-element time constants): the active
    # reaction per reference area reaches
    # phi * sum phi^i sigma0^i g(1) = 0.8 * (0.6 * 0.25 + 0.4 * 0.31) MPa (type_I, type_IIx);
    # the Hill law's own isometric steady state.
    block = Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(), fibre=[[1.0, 0, 0]])
    free = UNIAXIAL_FREE
    state = [block.initial_state()]
    u = np.zeros((8, 3))
    for _ in range(30):
        u, state, _ = newton_solve([block], 8, u, free, states=state, dt=0.01,
                                   activations=[1.0])
    f = block.evaluate(u, state[0], 0.01, 1.0).fe[0].reshape(8, 3)
    passive = Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(), fibre=[[1.0, 0, 0]])
    f_passive = passive.evaluate(u, passive.initial_state(), 0.01, 0.0).fe[0].reshape(8, 3)
    active = (f - f_passive)[UNIAXIAL_RIGHT, 0].sum()
    assert active == pytest.approx(0.8 * (0.6 * 0.25 + 0.4 * 0.31), rel=1e-3)


@pytest.mark.parametrize("pre", [0.85, 1.28])
def test_prestretched_element_at_optimal_length_pulls_phi_sigma0_times_its_optimal_area(pre):
    # A unit cube imaged at fibre stretch `pre` (its fibre's optimal length is 1 / pre mm) and
    # held at that optimal length along the fibre (stretch 1 / pre, lateral faces free), full
    # activation for 0.3 s: the fibres sit on Gordon's plateau (g = 1) and the active force is
    # phi sum phi^i sigma0^i times the cross-section at optimal length, V / L_opt = pre mm^2
    # (the PCSA), not times the imaged 1 mm^2. Tolerance as the test above (the series element
    # 100 time constants in).
    block = Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(prestretch=pre), fibre=[[1.0, 0, 0]])
    state = [block.initial_state()]
    u = np.zeros((8, 3))
    u[UNIAXIAL_RIGHT, 0] = 1.0 / pre - 1.0
    for _ in range(30):
        u, state, _ = newton_solve([block], 8, u, UNIAXIAL_FREE, states=state, dt=0.01,
                                   activations=[1.0])
    f = block.evaluate(u, state[0], 0.01, 1.0).fe[0].reshape(8, 3)
    f_passive = block.evaluate(u, block.initial_state(), 0.01, 0.0).fe[0].reshape(8, 3)
    active = (f - f_passive)[UNIAXIAL_RIGHT, 0].sum()
    assert active == pytest.approx(0.8 * (0.6 * 0.25 + 0.4 * 0.31) * pre, rel=1e-3)


@pytest.mark.parametrize("stretch", [0.9, 1.03, 1.1])
def test_passive_fibre_tension_uniaxial_closed_form(stretch):
    """Zero activation, one element stretched along its fibre with the lateral faces free:
    the reaction per reference area is the 1-D law (1 - phi) E_E (l - 1) plus the passive
    tension, 0 in compression and beyond it Thelen's curve at the sarcomere stretch pre * l less
    its value at pre, per optimal cross-section (pre times the reference one):
    pre s (exp(k (pre l - 1) / e0) - exp(k (pre - 1) / e0)) / (exp(k) - 1).
    The matrix holds nothing at this state (J = 1, equal lateral contraction); Newton to
    1e-11 N."""
    s, k, e0, pre = 0.24, 4.0, 0.6, 1.2
    block = Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(passive_stress=s, prestretch=pre),
                      fibre=[[1.0, 0, 0]])
    free = UNIAXIAL_FREE
    u = np.zeros((8, 3))
    u[UNIAXIAL_RIGHT, 0] = stretch - 1.0
    u, _, _ = newton_solve([block], 8, u, free, dt=0.01, activations=[0.0])
    fe = block.evaluate(u, block.initial_state(), 0.01, 0.0).fe[0].reshape(8, 3)
    force = fe[UNIAXIAL_RIGHT, 0].sum()
    tension = 0.0 if stretch <= 1 else pre * s * (np.exp(k * (pre * stretch - 1) / e0)
                                                  - np.exp(k * (pre - 1) / e0)) / (np.exp(k) - 1)
    assert force == pytest.approx((1 - 0.8) * 0.02 * (stretch - 1) + tension, rel=1e-9,
                                  abs=1e-12)


@pytest.mark.parametrize("formulation", ["fbar", "standard"])
def test_passive_fibre_tension_element_tangent_matches_central_differences(formulation):
    # The element stretched ~8 % along its fibre (all of it in fibre tension), prestretch 1.2,
    # with activation and a
    # fibre fraction.
    rng = np.random.default_rng(7)
    Xe = distorted_hex(seed=4, amount=0.1)
    block = Hex8Block(Xe, np.arange(8)[None],
                      muscle(passive_stress=0.24, prestretch=1.2, fibre_fraction=0.6),
                      fibre=[[1.0, 0.2, 0.1]], formulation=formulation)
    u = 0.01 * rng.standard_normal((8, 3))
    u[:, 0] += 0.08 * Xe[:, 0] + 0.02
    state = block.initial_state()
    ev = block.evaluate(u, state, 0.01, 0.5)
    K_fd = fd_tangent(block, u, state, 0.01, 0.5)
    assert np.abs(ev.ke[0] - K_fd).max() < 1e-5 * np.abs(ev.ke[0]).max()


def test_mesh_fractions_are_reordered_by_type_name_and_checked():
    fr = np.array([[0.25, 0.75]])                                          # mesh order: fast, slow
    block = Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(), fibre=[[1.0, 0, 0]],
                      fractions=fr, fibre_types=("fast", "slow"))
    assert np.allclose(block.fractions, [[0.75, 0.25]])
    with pytest.raises(SolverError, match="fibre type 'slow' has no fractions"):
        Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle(), fibre=[[1.0, 0, 0]],
                  fractions=fr, fibre_types=("fast", "other"))
    with pytest.raises(SolverError, match="needs a fibre direction"):
        Hex8Block(UNIT_CUBE, np.arange(8)[None], muscle())


@pytest.mark.parametrize("values,message", [
    ({"phi": 1.5}, "phi (1): must be <= 1.0"),
    ({"E_E": 0.0}, "E_E (MPa): must be > 0"),
    ({"prestretch": -1.0}, "prestretch (1): must be > 0"),
    ({"fibre_fraction": 1.5}, "fibre_fraction (1): must be <= 1"),
    ({"volume_stabilisation": -0.1}, "volume_stabilisation (MPa): must be >= 0"),
    ({"fascicle_length_mm": 0.0}, "fascicle_length_mm (mm): must be > 0"),
    ({"gordon_at": "fibre"}, "gordon_at: expected one of step_start, step_end, fascicle"),
    ({"fibre_types": [{"name": "a", "library": "type_I", "fraction": 0.5}]}, "sum to 1"),
    ({"fibre_types": [{"name": "a", "library": "nope", "fraction": 1.0}]}, "library"),
    ({"fibre_types": [{"name": "a", "library": "type_I", "fraction": 1.0, "sigma0": -1}]},
     "sigma0"),
])
def test_bad_muscle_parameters_are_reported(values, message):
    with pytest.raises(ConfigError) as info:
        muscle(**values)
    assert message in str(info.value)
