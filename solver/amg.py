"""A reusable smoothed-aggregation AMG preconditioner for CG on the reduced tangent system.

pyamg's smoothed aggregation (SA) setup, not the CG iterations, is most of an AMG solve of
hex8 elasticity (issue 3, measured in ``benchmarks/bench_solver.py``). Within one load
increment the tangent keeps its sparsity and changes little between Newton iterations, and a
preconditioner built for an earlier tangent is still symmetric positive definite, so it is
still a valid CG preconditioner for the current one (CG then needs a few more iterations).
:class:`ReusableAMG` therefore builds the hierarchy once and reuses it until

- the matrix has a different shape or number of stored entries (another pattern);
- CG with the stale hierarchy does not converge: it rebuilds for this matrix and solves again;
- CG with the stale hierarchy needed more than ``max_extra_iterations`` iterations beyond the
  last fresh solve: that solution is kept and the next solve rebuilds. The default, 8, is
  about one setup's worth of CG iterations on the 1e5-element benchmark (setup 4.3 s CPU,
  one iteration 0.6 s).

The SA options (``SA_OPTIONS``) were chosen by measurement on the 1e5-element block of the
benchmark (311k dofs, ``docs/solver.md``): the matrix is passed to pyamg as BSR with 3x3 node
blocks (our pattern is node-blocked, so the conversion is exact); ``improve_candidates=None``
skips the Gauss-Seidel relaxation of the 6 rigid-body modes (they are exact near-null
vectors already), one Jacobi sweep smooths the prolongator, and the V-cycle relaxes with one
forward Gauss-Seidel sweep before and one backward sweep after the coarse correction (a
symmetric preconditioner, as CG needs, at half the cost of pyamg's default symmetric sweeps).
The coarsest level (about 1,300 dofs at 1e5 elements) is factorised by dense Cholesky when
the hierarchy is built (the SVD pseudo-inverse, pyamg's default, took 2.2 s there on the first
V-cycle; it remains the fallback for a coarsest level that is not positive definite). The
finest level relaxes on the CSR matrix (see :func:`build_hierarchy`); :func:`node_blocked` copies a
node-blocked CSR matrix into BSR in one pass. Measured (1 core, loaded machine, CPU s): CSR with
pyamg's default options 10.7 s setup + 7.9 s CG (15 iterations); BSR + the options here 4.9 s
setup + 4.6 s CG (17 iterations), ``docs/solver.md``. Units follow ``K``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit

from myomesh.errors import SolverError
from myomesh.seeded import global_seed

SA_OPTIONS = {"symmetry": "symmetric", "strength": ("symmetric", {"theta": 0.0}),
              "max_coarse": 500, "improve_candidates": None,
              "smooth": ("jacobi", {"omega": 4.0 / 3.0, "degree": 1}),
              "presmoother": ("gauss_seidel", {"sweep": "forward"}),
              "postsmoother": ("gauss_seidel", {"sweep": "backward"}),
              "coarse_solver": "cholesky"}


@njit(cache=True, fastmath=False)
def _node_blocks(indptr, indices, data, b_indptr, b_indices, b_data):
    """Copy a CSR matrix whose rows ``3a, 3a+1, 3a+2`` share one column list made of whole
    node triples ``3b, 3b+1, 3b+2`` into BSR arrays with 3x3 blocks; False (arrays partly
    written) if the matrix is not of that form."""
    n_blk = 0
    b_indptr[0] = 0
    for a in range(len(b_indptr) - 1):
        r0 = indptr[3 * a]
        length = indptr[3 * a + 1] - r0
        if length % 3 != 0:
            return False
        for i in range(1, 3):
            if indptr[3 * a + i + 1] - indptr[3 * a + i] != length:
                return False
        for j in range(length // 3):
            col = indices[r0 + 3 * j]
            if col % 3 != 0:
                return False
            for i in range(3):
                start = indptr[3 * a + i] + 3 * j
                for k in range(3):
                    if indices[start + k] != col + k:
                        return False
                    b_data[n_blk, i, k] = data[start + k]
            b_indices[n_blk] = col // 3
            n_blk += 1
        b_indptr[a + 1] = n_blk
    return True


def node_blocked(K: sp.spmatrix) -> sp.spmatrix:
    """``K`` (f,f) as BSR with 3x3 node blocks. A CSR matrix already made of whole node
    blocks (the assembled pattern with whole nodes constrained) is copied by one pass of
    :func:`_node_blocks`; any other matrix goes through SciPy's conversion (which stores the
    missing block entries as zeros), or stays CSR when ``f`` is not a multiple of 3."""
    if K.shape[0] % 3 != 0 or K.shape[1] % 3 != 0:
        return sp.csr_matrix(K)
    if sp.issparse(K) and K.format == "csr" and K.nnz % 9 == 0:
        n_blk = K.nnz // 9
        b_indptr = np.empty(K.shape[0] // 3 + 1, dtype=K.indices.dtype)   # (f/3+1,)
        b_indices = np.empty(n_blk, dtype=K.indices.dtype)                 # (nb,)
        b_data = np.empty((n_blk, 3, 3), dtype=K.dtype)                    # (nb,3,3)
        if _node_blocks(K.indptr, K.indices, K.data, b_indptr, b_indices, b_data):
            return sp.bsr_matrix((b_data, b_indices, b_indptr), shape=K.shape, copy=False)
    return sp.bsr_matrix(K, blocksize=(3, 3))


def build_hierarchy(K: sp.spmatrix, B: np.ndarray | None):
    """pyamg SA hierarchy of ``K`` (f,f) with near-null space ``B`` (f,k) or None, set up on
    the node-blocked (BSR) matrix. The finest level then relaxes with point Gauss-Seidel on the
    CSR ``K``: pyamg's BSR block sweep cost 0.067 s at 311k dofs, five BSR products; with point
    sweeps CG needed the same 17 iterations, each about 10 % cheaper. The coarsest level is
    factorised here (dense Cholesky; the SVD pseudo-inverse if that level is not positive
    definite)."""
    import pyamg
    import scipy.linalg
    from pyamg.relaxation.smoothing import change_smoothers

    K = sp.csr_matrix(K)
    with global_seed():          # pyamg draws its spectral-radius start vector at random
        ml = pyamg.smoothed_aggregation_solver(node_blocked(K), B=B, **SA_OPTIONS)
    ml.levels[0].A = K
    change_smoothers(ml, SA_OPTIONS["presmoother"], SA_OPTIONS["postsmoother"])
    coarse = ml.levels[-1].A
    try:
        ml.coarse_solver(coarse, np.zeros(coarse.shape[0]))
    except scipy.linalg.LinAlgError:
        ml.coarse_solver = pyamg.coarse_grid_solver("pinv")
    return ml


class ReusableAMG:
    """CG + SA-AMG whose hierarchy survives across solves with the same sparsity pattern.

    ``B`` (f,k) is the near-null space (e.g. :func:`solver.linalg.rigid_body_modes`) of the
    rows of every matrix this instance will see. ``builds`` counts hierarchy setups and
    ``last_iterations`` is the CG iteration count of the last solve.
    """

    def __init__(self, B: np.ndarray | None = None, *, max_extra_iterations: int = 8):
        self.B = B
        self.max_extra_iterations = int(max_extra_iterations)
        self.builds = 0
        self.last_iterations = 0
        self._ml = None
        self._pattern: tuple | None = None
        self._fresh_iterations = 0

    def reset(self) -> None:
        """Drop the hierarchy (the next solve rebuilds it)."""
        self._ml = None
        self._pattern = None

    def solve(self, K: sp.spmatrix, rhs: np.ndarray, *, rtol: float = 1e-10,
              maxiter: int = 400) -> np.ndarray:
        """``x`` (f,) with ``|rhs - K x| <= rtol |rhs|``; raises SolverError if CG fails even
        with a hierarchy built for ``K``."""
        K = sp.csr_matrix(K)
        rhs = np.asarray(rhs, dtype=np.float64)                            # (f,)
        pattern = (K.shape, K.nnz)
        fresh = self._ml is None or pattern != self._pattern
        if fresh:
            self._rebuild(K, pattern)
        x, its, ok = self._cg(K, rhs, rtol, maxiter)
        if not ok and not fresh:
            self._rebuild(K, pattern)
            fresh = True
            x, its, ok = self._cg(K, rhs, rtol, maxiter)
        if fresh:
            self._fresh_iterations = its
        elif its > self._fresh_iterations + self.max_extra_iterations:
            self.reset()
        self.last_iterations = its
        if not ok:
            norm_b = max(np.linalg.norm(rhs), 1e-300)
            raise SolverError(f"AMG-preconditioned CG did not converge: relative residual "
                              f"{np.linalg.norm(rhs - K @ x) / norm_b:.3g} after {its} "
                              "iterations (indefinite tangent? try solver method 'direct')")
        return x

    def _rebuild(self, K: sp.spmatrix, pattern: tuple) -> None:
        self._ml = build_hierarchy(K, self.B)
        self._pattern = pattern
        self.builds += 1

    def _cg(self, K: sp.spmatrix, rhs: np.ndarray, rtol: float,
            maxiter: int) -> tuple[np.ndarray, int, bool]:
        from pyamg.krylov import cg

        residuals: list[float] = []
        x, _ = cg(K, rhs, tol=rtol, maxiter=maxiter, M=self._ml.aspreconditioner(),
                  residuals=residuals)
        norm_b = max(np.linalg.norm(rhs), np.finfo(float).tiny)
        final = np.linalg.norm(rhs - K @ x)
        ok = bool(np.isfinite(final) and final <= 10 * rtol * norm_b)
        return x, len(residuals) - 1, ok
