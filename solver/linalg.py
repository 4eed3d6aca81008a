"""Linear solves of the reduced (free-dof) tangent system ``K x = rhs``.

Methods, chosen by ``method``:

- ``"direct"``: Intel MKL PARDISO (through ``pypardiso``, installed on x86-64) in its
  symmetric positive-definite mode (sparse Cholesky, METIS ordering); where it is not
  installed, or the tangent is not positive definite (PARDISO stops on a non-positive pivot:
  an indefinite tangent, e.g. the Hill law's descending limb), or its solution fails the
  checks below, SciPy's SuperLU (``splu``) in symmetric mode with the minimum-degree ordering
  of ``A^T + A`` (``MMD_AT_PLUS_A``), whose pivots give the singular-dof diagnosis.
- ``"amg"``: conjugate gradients preconditioned by pyamg smoothed aggregation whose near-null
  space ``B`` is the 6 rigid-body modes (3 translations, 3 rotations about the centroid) of the
  free dofs, built from ``coords`` (n,3) and ``free_dofs`` (the global dof id ``3 node + c`` of
  every row of ``K``). Needs a symmetric positive-definite ``K`` (our elements give symmetric
  tangents; the constraints must remove the rigid-body motions).
- ``"auto"``: ``direct`` up to ``AUTO_DIRECT_MAX_DOFS`` unknowns (``SUPERLU_MAX_DOFS`` when
  PARDISO is not installed), ``amg`` above; if AMG does not converge (an indefinite or very
  ill-conditioned tangent, e.g. stiff link springs) ``auto`` falls back to ``direct`` for that
  solve, with one line in the log. The thresholds were measured with
  ``benchmarks/bench_solver.py`` and ``benchmarks/bench_peers.py`` on this 2-core machine
  (``docs/solver.md``): PARDISO factors the 27,783-dof block in 0.5 s where AMG-CG takes
  4.8 s and SuperLU 5.9 s; SuperLU's fill makes it slower than AMG beyond ~10k dofs and its
  memory explodes (issue 3: 487 s and 10.5 GB, then a crash, at 302k dofs; AMG 14 s, 1.2 GB).

A direct solve is checked so that a singular or inaccurate solve is an error, never a
solution:

- **PARDISO** is accepted when its solution is finite, its normwise backward error (below) is
  at most ``BACKWARD_ERROR_MAX`` and its amplification ``|K|_inf |x|_inf / |b|_inf`` (a lower
  bound of the condition number) is at most ``1 / PIVOT_RATIO_MIN``: Cholesky of a singular
  positive semi-definite matrix does not stop, it returns a solution ~10^15 times the
  right-hand side with a tiny backward error. Anything else goes to SuperLU.
- **SuperLU singular**: a pivot ``|U_ii|`` below ``PIVOT_RATIO_MIN`` (1e-12) times the
  diagonal entry ``|K_pp|`` it eliminates (symmetric mode pivots on the diagonal, so row and
  column permutations agree) means elimination cancelled that dof's stiffness to rounding: an
  unconstrained motion. The ratio is per dof, so a model mixing 1e8 N/mm links with 1e-1 N/mm
  soft tissue (a diagonal ratio ~1e11 in the arm) passes while a rigid-body mode does not.
- **inaccurate**: the normwise backward error ``|r|_inf / (|K|_inf |x|_inf + |b|_inf)`` above
  ``BACKWARD_ERROR_MAX`` (1e-10; these factorisations give ~1e-16 on our tangents).
  The relative residual ``|r| / |b|`` is no test of the solve: it scales with the
  condition number (the arm's correct solves reached 1.8e-8). AMG stops at a relative residual
  ``rtol`` (default 1e-10, far below Newton's tolerances); if it has not converged after
  ``maxiter`` iterations a :class:`~myomesh.errors.SolverError` says so.
"""

from __future__ import annotations

import functools
import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from myomesh.errors import SolverError

AUTO_DIRECT_MAX_DOFS = 250_000   # PARDISO
SUPERLU_MAX_DOFS = 10_000        # without PARDISO
PIVOT_RATIO_MIN = 1e-12     # |U_ii| / |K_pp| below which the tangent is called singular
BACKWARD_ERROR_MAX = 1e-10  # normwise backward error above which a direct solve is inaccurate


def rigid_body_modes(coords: np.ndarray, free_dofs: np.ndarray) -> np.ndarray:
    """The 6 rigid-body modes (f,6) on the dofs ``free_dofs`` (f,) of nodes at ``coords`` (n,3).

    Columns: translations x, y, z, then rotations about x, y, z through the centroid (centring
    keeps the columns well scaled)."""
    free_dofs = np.asarray(free_dofs, dtype=np.int64)                      # (f,)
    node, comp = np.divmod(free_dofs, 3)                                   # (f,), (f,)
    x = coords[node] - coords[node].mean(axis=0)                           # (f,3)
    B = np.zeros((len(free_dofs), 6))                                      # (f,6)
    B[np.arange(len(free_dofs)), comp] = 1.0
    # rotation about axis r: omega_r x X, component c
    B[:, 3] = np.select([comp == 1, comp == 2], [-x[:, 2], x[:, 1]], 0.0)  # about x: (0,-z,y)
    B[:, 4] = np.select([comp == 0, comp == 2], [x[:, 2], -x[:, 0]], 0.0)  # about y: (z,0,-x)
    B[:, 5] = np.select([comp == 0, comp == 1], [-x[:, 1], x[:, 0]], 0.0)  # about z: (-y,x,0)
    return B


@functools.cache
def _pardiso_solver():
    """One PARDISO handle for the process (finding MKL's library costs ~0.4 s), or None when
    ``pypardiso`` cannot be loaded here."""
    # MKL's OpenMP threads spin for 200 ms after each factorisation by default, taking the
    # cores from the numba kernels of the next assembly (the elbow demo's solve ran 3x slower);
    # with a block time of 0 they sleep at once. Read when MKL loads, so set before importing.
    os.environ.setdefault("KMP_BLOCKTIME", "0")
    try:
        import pypardiso
        return pypardiso.PyPardisoSolver(mtype=2)        # real symmetric positive definite
    except (ImportError, OSError):
        return None


def pardiso_available() -> bool:
    """Whether MKL PARDISO (``pypardiso``) can be loaded here."""
    return _pardiso_solver() is not None


def solve_direct(K: sp.spmatrix, rhs: np.ndarray) -> np.ndarray:
    """PARDISO Cholesky, else SuperLU (module docstring)."""
    rhs = np.asarray(rhs, dtype=np.float64)
    K = sp.csr_matrix(K)
    if pardiso_available():
        x = _pardiso(K, rhs)
        if x is not None:
            return x
    return _superlu(K, rhs)


def _backward_error(K: sp.csr_matrix, x: np.ndarray, rhs: np.ndarray) -> float:
    scale = abs(K).sum(axis=1).max() * np.abs(x).max() + np.abs(rhs).max()
    return float(np.abs(K @ x - rhs).max() / max(scale, np.finfo(float).tiny))


def _pardiso(K: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray | None:
    """PARDISO's Cholesky solution, or None when it is not positive definite or its solution
    fails the checks of the module docstring."""
    from pypardiso.pardiso_wrapper import PyPardisoError

    solver = _pardiso_solver()
    upper = sp.triu(K, format="csr")
    upper.sort_indices()
    try:
        x = solver.solve(upper, rhs)
    except (PyPardisoError, ValueError):
        return None
    finally:
        solver.free_memory(everything=True)
    if not np.all(np.isfinite(x)):
        return None
    size = np.abs(rhs).max()
    amplification = abs(K).sum(axis=1).max() * np.abs(x).max() / max(size, np.finfo(float).tiny)
    if size > 0 and amplification > 1.0 / PIVOT_RATIO_MIN:
        return None
    if _backward_error(K, x, rhs) > BACKWARD_ERROR_MAX:
        return None
    return x


def _superlu(K: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray:
    """SuperLU solve (symmetric mode, MMD on A^T + A) with the singular-pivot check."""
    try:
        lu = spla.splu(sp.csc_matrix(K), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError as exc:
        raise SolverError(f"the tangent matrix is singular ({exc}); are rigid-body motions "
                          "constrained?") from None
    diag = np.abs(K.diagonal())[lu.perm_c]                                 # (f,) K_pp in pivot order
    ratio = np.abs(lu.U.diagonal()) / np.maximum(diag, np.finfo(float).tiny)   # (f,)
    if ratio.min() < PIVOT_RATIO_MIN:
        dof = int(lu.perm_c[np.argmin(ratio)])
        raise SolverError(f"the tangent matrix is singular: elimination leaves row {dof} with "
                          f"{ratio.min():.2g} of its diagonal stiffness; are rigid-body "
                          "motions constrained?")
    x = lu.solve(rhs)
    if not np.all(np.isfinite(x)):
        raise SolverError("the direct solve gave a non-finite solution (singular tangent?)")
    backward = _backward_error(K, x, rhs)
    if backward > BACKWARD_ERROR_MAX:
        raise SolverError(f"the direct solve is inaccurate (backward error {backward:.2g}); "
                          "the tangent matrix is nearly singular")
    return x


def solve_amg(K: sp.spmatrix, rhs: np.ndarray, B: np.ndarray | None, *, rtol: float = 1e-10,
              maxiter: int = 400, amg=None) -> np.ndarray:
    """CG preconditioned by smoothed aggregation with near-null space ``B`` (f,k).

    ``amg`` is a :class:`solver.amg.ReusableAMG` whose hierarchy is reused when the pattern
    is unchanged (the Newton iterations of one step); without it a fresh one is built.
    """
    from myomesh.solver.amg import ReusableAMG

    amg = ReusableAMG(B) if amg is None else amg
    return amg.solve(K, rhs, rtol=rtol, maxiter=maxiter)


def solve_linear(K: sp.spmatrix, rhs: np.ndarray, *, method: str = "auto",
                 coords: np.ndarray | None = None, free_dofs: np.ndarray | None = None,
                 rtol: float = 1e-10, amg=None, log=None) -> np.ndarray:
    """Solve the reduced system ``K x = rhs`` (see the module docstring for the methods).

    ``K`` (f,f) sparse, ``rhs`` (f,); ``coords`` (n,3) mm node coordinates and ``free_dofs``
    (f,) global dof ids of the rows (default: all 3n dofs in order) give AMG its rigid-body
    modes; without ``coords`` AMG falls back to pyamg's constant near-null vector (slow for
    elasticity). ``amg``: a :class:`solver.amg.ReusableAMG` built for these rows (its own
    ``B``), reused across calls; ``coords``/``free_dofs`` are then not needed. An AMG solve
    that breaks down (``amg`` or ``auto``) is redone by ``direct``, and ``log(line)`` (when
    given) gets one line saying so. Returns ``x`` (f,).
    """
    n = K.shape[0]
    if K.shape != (n, n) or np.shape(rhs) != (n,):
        raise SolverError(f"solve_linear: K is {K.shape} but rhs is {np.shape(rhs)}")
    if method not in ("auto", "direct", "amg"):
        raise SolverError(f"unknown linear solver method {method!r} (auto, direct, amg)")
    limit = AUTO_DIRECT_MAX_DOFS if pardiso_available() else SUPERLU_MAX_DOFS
    if method == "direct" or (method == "auto" and n <= limit):
        return solve_direct(K, rhs)
    B = None
    if amg is None and coords is not None:
        dofs = np.arange(n) if free_dofs is None else np.asarray(free_dofs)
        B = rigid_body_modes(np.asarray(coords, dtype=np.float64), dofs)
    try:
        return solve_amg(K, rhs, B, rtol=rtol, amg=amg)
    except SolverError as exc:
        if log is not None:
            log(f"linear solve: {exc.message}; solved directly instead")
        return solve_direct(K, rhs)
