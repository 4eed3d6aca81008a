"""Reusable SA-AMG + CG: exact solutions, hierarchy reuse across tangents, rebuilds, failure."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from elements_helpers import grid_mesh
from myomesh.errors import ConfigError, SolverError
from myomesh.solver.amg import ReusableAMG
from myomesh.solver.assembly import Assembler
from myomesh.solver.elements.hex8 import Hex8Block
from myomesh.solver.linalg import rigid_body_modes
from myomesh.solver.materials.registry import make_material


def clamped_tangents(n=(10, 9, 8)):
    """Reduced tangents at u = 0 and at a smooth finite deformation (same pattern), the
    free-dof ids and node coordinates of a block clamped at z = 0."""
    X, cells = grid_mesh(*n, size=(10.0, 9.0, 8.0))
    X = X + 0.05 * np.sin(3 * X[:, [1, 2, 0]])                            # distorted, smooth
    mat = make_material("neo_hookean", {"E": 2.0, "nu": 0.35}, lambda m: ConfigError(m))
    asm = Assembler(len(X), [Hex8Block(X, cells, mat)])
    fixed_nodes = np.where(X[:, 2] < 0.1)[0]
    fixed = (3 * fixed_nodes[:, None] + np.arange(3)).ravel()
    free = np.setdiff1d(np.arange(3 * len(X)), fixed)
    u = 0.03 * np.sin(0.5 * X[:, [2, 0, 1]]) * X[:, [2]]                    # (n,3) mm
    K0, K1 = (asm.assemble(v, [{}], 0.1, [0.0])[0] for v in (np.zeros_like(X), u))
    return [sp.csr_matrix(K[free][:, free]) for K in (K0, K1)], free, X


def test_reused_hierarchy_solves_a_later_tangent_to_the_tolerance():
    # The hierarchy of K0 preconditions CG on K1 (a deformed state, same pattern): one build,
    # and both solutions agree with SuperLU to 1e-8 relative (CG stops at 1e-10 relative
    # residual; the condition number of this clamped block is ~1e3, so 1e-7 is the bound).
    (K0, K1), free, X = clamped_tangents()
    amg = ReusableAMG(rigid_body_modes(X, free))
    rhs = np.random.default_rng(3).standard_normal(len(free))
    for K in (K0, K1):
        x = amg.solve(K, rhs, rtol=1e-10)
        exact = spla.spsolve(sp.csc_matrix(K), rhs)
        assert np.abs(x - exact).max() < 1e-7 * np.abs(exact).max()
        assert np.linalg.norm(K @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)
    assert amg.builds == 1
    assert amg.last_iterations > 0


def test_a_new_pattern_or_a_reset_rebuilds():
    (K0, _), free, X = clamped_tangents()
    amg = ReusableAMG(rigid_body_modes(X, free))
    rhs = np.ones(len(free))
    amg.solve(K0, rhs)
    amg.reset()
    amg.solve(K0, rhs)
    assert amg.builds == 2
    (K_small, _), free_s, X_s = clamped_tangents((5, 4, 4))
    amg.B = rigid_body_modes(X_s, free_s)
    x = amg.solve(K_small, np.ones(len(free_s)))
    assert amg.builds == 3
    assert np.linalg.norm(K_small @ x - 1.0) <= 1e-9 * np.sqrt(len(free_s))


def test_a_stale_hierarchy_that_fails_is_rebuilt_for_the_current_matrix():
    # The hierarchy of a matrix with a very different diagonal cannot precondition K0 within
    # 5 CG iterations; the fresh one does (it needs fewer, checked), so the solve rebuilds.
    (K0, _), free, X = clamped_tangents()
    amg = ReusableAMG(rigid_body_modes(X, free))
    rhs = np.ones(len(free))
    amg.solve(K0, rhs)
    fresh_iterations = amg.last_iterations
    amg.reset()
    amg.solve(K0 + sp.diags(np.linspace(0.0, 50.0, len(free)) * K0.diagonal()), rhs)
    x = amg.solve(K0, rhs, maxiter=fresh_iterations + 1)
    assert amg.builds == 3
    assert np.linalg.norm(K0 @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)


def test_a_slow_stale_solve_is_kept_and_the_next_solve_rebuilds():
    (K0, K1), free, X = clamped_tangents()
    # With no extra iterations allowed, the stale hierarchy of K0 (12 CG iterations fresh on
    # this block) needs more on K1 (16 measured): the solution stands, the next solve rebuilds.
    amg = ReusableAMG(rigid_body_modes(X, free), max_extra_iterations=0)
    rhs = np.ones(len(free))
    amg.solve(K0, rhs)
    fresh_iterations = amg.last_iterations
    x = amg.solve(K1, rhs)                                                 # stale, slower
    assert amg.builds == 1 and amg.last_iterations > fresh_iterations
    assert np.linalg.norm(K1 @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)
    amg.solve(K1, rhs)
    assert amg.builds == 2


def test_an_indefinite_matrix_is_a_solver_error():
    (K0, _), free, X = clamped_tangents((5, 4, 4))
    shift = 0.5 * spla.eigsh(K0, k=1, return_eigenvectors=False)[0]       # mid-spectrum
    amg = ReusableAMG(rigid_body_modes(X, free))
    with pytest.raises(SolverError, match="did not converge"):
        amg.solve(K0 - shift * sp.identity(len(free)), np.ones(len(free)), maxiter=50)


def test_node_blocks_are_copied_exactly_and_other_matrices_still_convert():
    # A clamped tangent (whole nodes removed) is copied block by block: the BSR equals the
    # CSR entry by entry (a copy, no arithmetic: exact). With one dof of a node removed the
    # rows no longer come in node triples; SciPy's conversion is then used, still exact.
    from myomesh.solver.amg import node_blocked

    (K0, _), free, X = clamped_tangents((5, 4, 4))
    Kb = node_blocked(K0)
    assert Kb.format == "bsr" and Kb.blocksize == (3, 3) and Kb.nnz == K0.nnz
    assert abs(Kb - K0).max() == 0.0
    keep = np.r_[0:4, 5:K0.shape[0] - 2]                                  # drops dof 4 and two more
    K_odd = K0[keep][:, keep]
    Kc = node_blocked(K_odd)
    assert Kc.format == "bsr" and abs(Kc - K_odd).max() == 0.0


def test_an_indefinite_coarsest_level_falls_back_to_the_pseudo_inverse():
    # Dense Cholesky of the coarsest level needs it positive definite; shifted to the middle
    # of the spectrum it is not, and the hierarchy carries the SVD pseudo-inverse instead.
    from myomesh.solver.amg import build_hierarchy

    (K0, _), free, X = clamped_tangents((5, 4, 4))
    assert "cholesky" in build_hierarchy(K0, rigid_body_modes(X, free)).coarse_solver.name()
    shift = 0.5 * spla.eigsh(K0, k=1, return_eigenvectors=False)[0]
    ml = build_hierarchy(K0 - shift * sp.identity(len(free), format="csr"),
                         rigid_body_modes(X, free))
    assert "pinv" in ml.coarse_solver.name()
