"""Hex8 element: shape functions, volume, patch tests (linear and finite strain), exact tangent."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import dblquad

from elements_helpers import (UNIT_CUBE, distorted_hex, distorted_patch, fd_tangent, grid_mesh,
                              newton_solve)
from myomesh.errors import SolverError
from myomesh.hex8_reference import (DN_GAUSS, GAUSS_POINTS, GAUSS_WEIGHTS, XI, shape_functions,
                                    shape_gradients)
from myomesh.solver.assembly import Assembler
from myomesh.solver.elements.hex8 import Hex8Block
from myomesh.solver.kinematics import reference_gradients
from myomesh.solver.materials.registry import make_material


def material(name="neo_hookean", **values):
    values = values or {"E": 10.0, "nu": 0.3}
    return make_material(name, values, ValueError)


def test_nodality_partition_of_unity_and_gradient_sum():
    # N_a(xi_b) = delta_ab exactly; sum_a N_a = 1 and sum_a dN_a = 0 to rounding anywhere.
    assert np.allclose(shape_functions(XI), np.eye(8), atol=1e-15)
    xi = np.random.default_rng(0).uniform(-1, 1, size=(50, 3))
    assert np.allclose(shape_functions(xi).sum(axis=1), 1.0, atol=1e-14)
    assert np.allclose(shape_gradients(xi).sum(axis=1), 0.0, atol=1e-14)
    # gradients against central differences of N (h = 1e-6: error ~ h^2 + eps/h ~ 1e-10)
    h = 1e-6
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd = (shape_functions(xi + step) - shape_functions(xi - step)) / (2 * h)
        assert np.allclose(shape_gradients(xi)[:, :, j], fd, atol=1e-9)


def _bilinear_face_flux(corners: np.ndarray) -> float:
    """int x . (x_u x x_v) du dv over a bilinear face with corners in cyclic order (4,3)."""
    c0, c1, c2, c3 = corners

    def x(u, v):
        return (1 - u) * (1 - v) * c0 + u * (1 - v) * c1 + u * v * c2 + (1 - u) * v * c3

    def integrand(v, u):
        xu = (1 - v) * (c1 - c0) + v * (c2 - c3)
        xv = (1 - u) * (c3 - c0) + u * (c2 - c1)
        return float(x(u, v) @ np.cross(xu, xv))

    return dblquad(integrand, 0, 1, 0, 1, epsabs=1e-13, epsrel=1e-13)[0]


def test_volume_of_distorted_element_matches_divergence_theorem():
    # Independent oracle: V = 1/3 of the outward flux of x through the six bilinear faces,
    # integrated adaptively by scipy. 2x2x2 Gauss integrates det J (tri-quadratic) exactly.
    Xe = distorted_hex(seed=3, amount=0.2)
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    exact = sum(_bilinear_face_flux(Xe[list(f)]) for f in faces) / 3.0
    _, det_j = reference_gradients(Xe[None])
    assert np.sum(GAUSS_WEIGHTS * det_j[0]) == pytest.approx(exact, rel=1e-12)


def test_grid_volume_and_gauss_rule():
    X, cells = grid_mesh(3, 2, 4, size=(3.0, 2.0, 8.0))
    _, det_j = reference_gradients(X[cells])
    assert np.sum(det_j * GAUSS_WEIGHTS) == pytest.approx(48.0, rel=1e-13)
    # the rule is exact for x^3 per direction: int_{-1}^{1} xi^2 = 2/3
    assert np.sum(GAUSS_WEIGHTS * GAUSS_POINTS[:, 0] ** 2) == pytest.approx(8 * 2 / 3 / 2 * 1)


def _patch_solution(formulation: str, F: np.ndarray, mat) -> tuple[np.ndarray, np.ndarray]:
    X, cells, interior = distorted_patch()
    block = Hex8Block(X, cells, mat, formulation=formulation)
    u_exact = X @ (F - np.eye(3)).T                                        # (n,3)
    u0 = u_exact.copy()
    u0[interior] = 0.0
    free = (3 * interior[:, None] + np.arange(3)).ravel()
    u, _, _ = newton_solve([block], len(X), u0, free)
    return u[interior], u_exact[interior]


@pytest.mark.parametrize("formulation", ["standard", "fbar"])
def test_linear_patch_test_on_distorted_mesh(formulation):
    # Linear elasticity (the tangent at u = 0) with a linear displacement on the boundary must
    # reproduce the linear field at the moved interior nodes, to rounding (1e-10 relative).
    X, cells, interior = distorted_patch()
    block = Hex8Block(X, cells, material("st_venant_kirchhoff", E=5.0, nu=0.3),
                      formulation=formulation)
    K, _, _, _ = Assembler(len(X), [block]).assemble(np.zeros_like(X), [{}], 1.0, [0.0])
    K = K.toarray()
    grad = np.array([[1.0, 0.3, -0.2], [0.1, -0.5, 0.4], [0.2, 0.6, 0.7]])
    u_exact = (X @ grad.T + np.array([0.1, -0.2, 0.3])).ravel()            # (3n,)
    free = (3 * interior[:, None] + np.arange(3)).ravel()
    fixed = np.setdiff1d(np.arange(3 * len(X)), free)
    u_free = np.linalg.solve(K[np.ix_(free, free)], -K[np.ix_(free, fixed)] @ u_exact[fixed])
    assert np.abs(u_free - u_exact[free]).max() < 1e-10 * np.abs(u_exact).max()


@pytest.mark.parametrize("formulation", ["standard", "fbar"])
@pytest.mark.parametrize("name", ["neo_hookean", "st_venant_kirchhoff"])
def test_finite_strain_patch_test_on_distorted_mesh(formulation, name):
    # Homogeneous finite deformation (30 % stretch, shear 0.2, J = 1.26) is an exact solution;
    # the interior nodes must land on it to the Newton tolerance (1e-11 N -> ~1e-12 mm).
    F = np.array([[1.3, 0.2, 0.0], [0.0, 0.9, 0.1], [0.05, 0.0, 1.1]])
    got, want = _patch_solution(formulation, F, material(name, E=5.0, nu=0.3))
    assert np.abs(got - want).max() < 1e-10


@pytest.mark.parametrize("formulation", ["standard", "fbar"])
@pytest.mark.parametrize("name", ["neo_hookean", "st_venant_kirchhoff"])
@pytest.mark.parametrize("state", range(3))
def test_element_tangent_matches_central_differences(formulation, name, state):
    # Analytic ke vs central FD of fe over all 24 dofs; h = 1e-6 gives truncation ~ 1e-12 and
    # rounding ~ eps |f| / h ~ 1e-10 relative, so 1e-7 of max |K| is a safe bound.
    rng = np.random.default_rng(10 + state)
    Xe = distorted_hex(seed=state)
    block = Hex8Block(Xe, np.arange(8)[None], material(name, E=3.0, nu=0.42),
                      formulation=formulation)
    u = 0.12 * rng.standard_normal((8, 3))
    ev = block.evaluate(u, {}, 0.1, 0.0)
    assert ev.det_f_min[0] > 0
    K_fd = fd_tangent(block, u, {}, 0.1, 0.0)
    scale = np.abs(ev.ke[0]).max()
    assert np.abs(ev.ke[0] - K_fd).max() < 1e-7 * scale
    assert np.allclose(ev.ke[0], ev.ke[0].T, atol=1e-12 * scale)   # symmetric by construction


@pytest.mark.parametrize("formulation", ["standard", "fbar"])
@pytest.mark.parametrize("name", ["neo_hookean", "st_venant_kirchhoff"])
def test_point_law_in_the_kernel_equals_the_material_array_path(formulation, name):
    # Built-in elastic laws give S and A = F D F + I S in closed form inside the element
    # kernel; the same law through Material.evaluate's (S, D) arrays (point_law = 0) must give
    # the same ke and fe: two exact forms of one tangent, equal to rounding (~1e-15 of max |K|
    # measured; 1e-12 leaves room). An inverted element is NaN on both paths.
    mat = material(name, E=3.0, nu=0.42)
    arrays = type("ArrayPath", (type(mat),), {"point_law": 0})(**mat.values)
    X, cells = grid_mesh(3, 2, 2, size=(3.0, 2.0, 2.0))
    rng = np.random.default_rng(7)
    X = X + rng.uniform(-0.15, 0.15, X.shape)
    u = 0.1 * rng.standard_normal(X.shape)
    ev, ref = (Hex8Block(X, cells, m, formulation=formulation).evaluate(u, {}, 0.1, 0.0)
               for m in (mat, arrays))
    scale = np.abs(ref.ke).max()
    assert np.abs(ev.ke - ref.ke).max() < 1e-12 * scale
    assert np.abs(ev.fe - ref.fe).max() < 1e-12 * np.abs(ref.fe).max()
    np.testing.assert_array_equal(ev.det_f_min, ref.det_f_min)
    if name == "neo_hookean":
        u_inv = np.zeros((8, 3))
        u_inv[4:, 2] = -1.5                                                # top face below bottom
        for m in (mat, arrays):
            bad = Hex8Block(UNIT_CUBE, np.arange(8)[None], m, formulation=formulation)
            assert np.isnan(bad.evaluate(u_inv, {}, 0.1, 0.0).ke).all()


def _neo_hookean_energy(F: np.ndarray, lam: float, mu: float) -> np.ndarray:
    J = np.linalg.det(F)
    I1 = np.einsum("...iJ,...iJ->...", F, F)
    return mu / 2 * (I1 - 3) - mu * np.log(J) + lam / 2 * np.log(J) ** 2


@pytest.mark.parametrize("formulation", ["standard", "fbar"])
def test_internal_force_is_the_gradient_of_the_fbar_energy(formulation):
    # f = d/du sum_q w_q det J_q Psi(Fbar_q), Fbar = (Jbar/J)^(1/3) F with the element's mean
    # dilatation Jbar = v/V, built here from F (independently of the kernels): checks the
    # residual itself, not only its consistency with K. FD error ~1e-10 relative.
    Xe = distorted_hex(seed=5)
    mat = material("neo_hookean", E=4.0, nu=0.45)
    block = Hex8Block(Xe, np.arange(8)[None], mat, formulation=formulation)
    G, det_j = reference_gradients(Xe[None])                               # (1,8,8,3), (1,8)
    w = GAUSS_WEIGHTS * det_j[0]                                           # (8,)

    def energy(u):
        F = np.eye(3) + np.einsum("ai,qaJ->qiJ", u, G[0])                  # (8,3,3)
        if formulation == "fbar":
            J = np.linalg.det(F)                                           # (8,)
            J_bar = np.sum(w * J) / np.sum(w)                              # current / ref volume
            F = (J_bar / J)[:, None, None] ** (1 / 3) * F
        return np.sum(w * _neo_hookean_energy(F, mat.lam, mat.mu))

    u = 0.1 * np.random.default_rng(6).standard_normal((8, 3))
    fe = block.evaluate(u, {}, 0.1, 0.0).fe[0]
    h = 1e-6
    grad = np.empty(24)
    for d in range(24):
        step = np.zeros(24)
        step[d] = h
        grad[d] = (energy(u + step.reshape(8, 3)) - energy(u - step.reshape(8, 3))) / (2 * h)
    assert np.abs(fe - grad).max() < 1e-7 * np.abs(fe).max()


def test_rigid_rotation_gives_no_force_and_fbar_equals_standard_for_homogeneous_f():
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])     # 90 deg about z
    Xe = distorted_hex(seed=2)
    for form in ("standard", "fbar"):
        block = Hex8Block(Xe, np.arange(8)[None], material(), formulation=form)
        fe = block.evaluate(Xe @ R.T - Xe, {}, 0.1, 0.0).fe[0]
        assert np.abs(fe).max() < 1e-13
    F = np.diag([1.2, 0.9, 1.05])
    outs = [Hex8Block(Xe, np.arange(8)[None], material(), formulation=f).evaluate(
        Xe @ F.T - Xe, {}, 0.1, 0.0).fe[0] for f in ("standard", "fbar")]
    assert np.allclose(outs[0], outs[1], atol=1e-13)


def test_fbar_removes_volumetric_locking_in_bending():
    # A nearly incompressible (nu = 0.4999) cantilever of 16 x 2 x 2 elements under a small tip
    # shear. Measured ratios to Timoshenko beam theory: standard hex8 locks (0.16 here, 0.30 at
    # 32 x 4 x 4), F-bar gives 0.94 (0.96 at 32 x 4 x 4, converging). Bounds: F-bar within 10 %,
    # standard below 25 % of the beam value.
    X, cells = grid_mesh(16, 2, 2, size=(8.0, 1.0, 1.0))
    E, nu, load = 1.0, 0.4999, 1e-6
    clamp = np.where(X[:, 0] < 1e-12)[0]
    tip = np.where(X[:, 0] > 8 - 1e-12)[0]
    free_nodes = np.setdiff1d(np.arange(len(X)), clamp)
    free = (3 * free_nodes[:, None] + np.arange(3)).ravel()
    f_ext = np.zeros(3 * len(X))
    f_ext[3 * tip + 2] = load / len(tip)
    I, A, L, Gm = 1.0 / 12, 1.0, 8.0, E / (2 * (1 + nu))
    beam = load * L**3 / (3 * E * I) + load * L / (5 / 6 * Gm * A)
    tips = {}
    for form in ("standard", "fbar"):
        block = Hex8Block(X, cells, material(E=E, nu=nu), formulation=form)
        u, _, _ = newton_solve([block], len(X), np.zeros_like(X), free, f_ext=f_ext, tol=1e-11)
        tips[form] = u[tip, 2].mean()
    assert tips["fbar"] == pytest.approx(beam, rel=0.10)
    assert tips["standard"] < 0.25 * beam


def test_inverted_element_is_reported():
    Xe = UNIT_CUBE.copy()
    block = Hex8Block(Xe, np.arange(8)[None], material())
    u = np.zeros((8, 3))
    u[4:, 2] = -1.5                                                        # top face below bottom
    ev = block.evaluate(u, {}, 0.1, 0.0)
    assert ev.det_f_min[0] < 0
    with pytest.raises(SolverError, match="inverted or has a wrong node order"):
        Hex8Block(Xe, np.array([[0, 3, 2, 1, 4, 7, 6, 5]]), material())


def test_outputs_cauchy_of_homogeneous_stretch():
    # Cauchy stress of a homogeneous F equals F S F^T / J of the closed-form neo-Hookean S.
    mat = material(E=6.0, nu=0.3)
    F = np.diag([1.25, 0.95, 1.1])
    block = Hex8Block(UNIT_CUBE, np.arange(8)[None], mat)
    sigma = block.outputs(UNIT_CUBE @ F.T - UNIT_CUBE, {})["cauchy"][0]
    J = np.linalg.det(F)
    C_inv = np.linalg.inv(F.T @ F)
    S = mat.mu * (np.eye(3) - C_inv) + mat.lam * np.log(J) * C_inv
    assert np.allclose(sigma, F @ S @ F.T / J, atol=1e-13)
    assert DN_GAUSS.shape == (8, 8, 3)
