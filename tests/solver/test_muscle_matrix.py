"""The 3-D muscle's connective matrix (solver/materials/muscle_matrix.py): S is the derivative of
the stated energy, D the derivative of S, and the closed forms of its small-strain moduli and of
its free fibre stretch."""

from __future__ import annotations

import numpy as np
import pytest

from myomesh.solver.materials.muscle_matrix import matrix_response

MU, K = 0.1, 5.0


def energy(F, a0):
    """W of the module docstring, written from the isochoric invariants (independently)."""
    C = np.einsum("piI,piJ->pIJ", F, F)
    J = np.linalg.det(F)
    I1b = J ** (-2 / 3) * np.einsum("pII->p", C)
    I4b = J ** (-2 / 3) * np.einsum("pI,pIJ,pJ->p", a0, C, a0)
    I5b = J ** (-4 / 3) * np.einsum("pI,pIJ,pJK,pK->p", a0, C, C, a0)
    return MU / 2 * ((I1b - I4b - 2 / np.sqrt(I4b)) + (I5b / I4b - I4b)) + K / 2 * np.log(J) ** 2


def sqrt_c(C):
    w, V = np.linalg.eigh(C)
    return np.einsum("pij,pj,pkj->pik", V, np.sqrt(w), V)


@pytest.fixture
def states():
    rng = np.random.default_rng(0)
    F = np.eye(3) + 0.3 * rng.standard_normal((5, 3, 3))
    a0 = rng.standard_normal((5, 3))
    return F, a0 / np.linalg.norm(a0, axis=1)[:, None]


def test_stress_is_the_energy_derivative_and_tangent_the_stress_derivative(states):
    """Central differences in C (h = 1e-6; W and S are smooth, so the error is O(h^2) plus
    rounding ~1e-10 relative): S_IJ = dW/dE_IJ and D_IJKL = dS_IJ/dE_KL, to 1e-7 of their
    largest entries."""
    F, a0 = states
    C = np.einsum("piI,piJ->pIJ", F, F)
    S, D = matrix_response(F, a0, MU, K)
    h = 1e-6
    for I in range(3):
        for J in range(I, 3):
            dC = np.zeros((3, 3))
            dC[I, J] += h
            dC[J, I] += h                      # dE_IJ = dE_JI = h/2, so dW = S_IJ h
            w = (energy(sqrt_c(C + dC), a0) - energy(sqrt_c(C - dC), a0)) / (2 * h)
            assert np.abs(w - S[:, I, J]).max() < 1e-7 * np.abs(S).max()
            ds = (matrix_response(sqrt_c(C + dC), a0, MU, K)[0]
                  - matrix_response(sqrt_c(C - dC), a0, MU, K)[0]) / (2 * h)
            assert np.abs(ds - D[:, :, :, I, J]).max() < 1e-7 * np.abs(D).max()


def test_free_in_fibre_stretch_with_equal_lateral_contraction():
    """F = diag(l, l^-1/2, l^-1/2) along a0 = e1 leaves both shear brackets at zero and J = 1:
    no stress at any l, while an isotropic matrix of the same shear modulus would push back."""
    a0 = np.array([[1.0, 0.0, 0.0]])
    for lam in (0.6, 0.9, 1.3):
        F = np.diag([lam, lam ** -0.5, lam ** -0.5])[None]
        S, _ = matrix_response(F, a0, MU, K)
        assert np.abs(S).max() < 1e-14


@pytest.mark.parametrize("plane, modulus", [((0, 1), 2 * MU), ((1, 2), MU)])
def test_small_strain_shear_and_bulk_moduli(plane, modulus):
    """Small strain, a0 = e1: simple shear gamma across the fibres (plane 1-2) sees the first
    bracket alone, W = mu gamma^2 / 2, so S_12 = mu gamma; along them (plane 0-1) both
    brackets are gamma^2, W = mu gamma^2, so S_01 = 2 mu gamma. A dilatation e gives
    S = K ln J C^-1 ~ 3 K e. To O(gamma^2), O(e^2): 1e-5 relative at 1e-6 strains."""
    a0 = np.array([[1.0, 0.0, 0.0]])
    i, j = plane
    g = 1e-6
    F = np.eye(3)[None].copy()
    F[0, i, j] = g
    S, _ = matrix_response(F, a0, MU, K)
    assert S[0, i, j] == pytest.approx(modulus * g, rel=1e-5)
    e = 1e-6
    S, _ = matrix_response((1 + e) * np.eye(3)[None], a0, MU, K)
    assert np.allclose(np.diag(S[0]), K * 3 * e, rtol=1e-5)
