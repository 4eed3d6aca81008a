"""Linear solves of the reduced (free-dof) tangent system ``K x = rhs``.

Methods, chosen by ``method``:

- ``"direct"``: Intel MKL PARDISO (:class:`Pardiso`, on MKL's runtime library ``mkl_rt``, the
  ``mkl`` wheel, a dependency on x86-64) in its symmetric positive-definite mode
  (matrix type 2: sparse Cholesky, METIS nested-dissection ordering); where the tangent is not
  positive definite (PARDISO stops on a non-positive pivot: an indefinite tangent, e.g. the
  Hill law's descending limb) or the Cholesky solution fails the checks below, PARDISO in its
  symmetric indefinite mode (matrix type -2: ``L D L^T`` with Bunch-Kaufman 1x1 and 2x2
  pivots); where MKL is not installed, or that too is refused, SciPy's SuperLU (``splu``) in
  symmetric mode with the minimum-degree ordering of ``A^T + A`` (``MMD_AT_PLUS_A``), whose
  pivots give the singular-dof diagnosis.
- ``"amg"``: conjugate gradients preconditioned by pyamg smoothed aggregation whose near-null
  space ``B`` is the 6 rigid-body modes (3 translations, 3 rotations about the centroid) of the
  free dofs, built from ``coords`` (n,3) and ``free_dofs`` (the global dof id ``3 node + c`` of
  every row of ``K``). Needs a symmetric positive-definite ``K`` (our elements give symmetric
  tangents; the constraints must remove the rigid-body motions).
- ``"auto"``: ``direct`` up to ``AUTO_DIRECT_MAX_DOFS`` unknowns (``SUPERLU_MAX_DOFS`` when
  PARDISO is not installed), ``amg`` above; if AMG does not converge (an indefinite or very
  ill-conditioned tangent, e.g. stiff link springs) ``auto`` falls back to ``direct`` for that
  solve, with one line in the log; given a :class:`StepLinearChoice` (``solver.solve`` makes
  one per step), it also solves the rest of the step directly (same class). The thresholds
  were measured with ``benchmarks/bench_solver.py`` and ``benchmarks/bench_peers.py`` on
  this 2-core machine (``docs/solver.md``): PARDISO factors the 27,783-dof block in 0.5 s
  where AMG-CG takes 4.8 s and SuperLU 5.9 s; SuperLU's fill makes it slower than AMG beyond
  ~10k dofs and its memory explodes (issue 3: 487 s and 10.5 GB, then a crash, at 302k dofs;
  AMG 14 s, 1.2 GB).

The direct path takes the matrix as its upper triangle (``upper=True``: the CSR rows hold the
columns ``j >= i`` only), which is all a symmetric factorisation reads: the driver gathers it
straight from the assembled tangent (``solver/assembly.py``), so no full reduced copy exists
while PARDISO factors. The products the checks need come from the triangle ``U``:
``K x = U x + U^T x - diag(U) x`` and the row sums ``sum_j |K_ij| = sum_j |U_ij| + sum_j |U_ji|
- |U_ii|``.

PARDISO (phases of the MKL reference): the symbolic analysis (phase 11: METIS ordering and the
factor's structure) is done once per sparsity pattern and kept in the handle of its matrix type
(one per type and process); each solve is then the numerical factorisation (22) and the
substitution (33), after which the factor's memory is released (phase 0) so that it does not
add to the assembly's. The matrix is passed zero-based (``iparm[34] = 1``) with the int32
arrays of the CSR matrix itself.

A direct solve is checked so that a singular or inaccurate solve is an error, never a
solution:

- **PARDISO** is accepted when its solution is finite, its normwise backward error (below) is
  at most ``BACKWARD_ERROR_MAX`` and its amplification ``|K|_inf |x|_inf / |b|_inf`` (a lower
  bound of the condition number) is at most ``1 / PIVOT_RATIO_MIN``: Cholesky of a singular
  positive semi-definite matrix does not stop, it returns a solution ~10^15 times the
  right-hand side with a tiny backward error. The indefinite mode does not stop on a tiny
  pivot either: it replaces a pivot below ``10^-iparm[9] |K|`` by that size (a *perturbed*
  pivot, counted in ``iparm[13]``) and goes on; ``iparm[9] = 13`` puts that threshold at
  ``PIVOT_RATIO_MIN / 10`` of the matrix's norm (the arm's correct pivots, 1e-1 N/mm soft
  tissue beside 1e8 N/mm links, are ~1e-9 of it), and a factorisation with a perturbed pivot
  or a zero eigenvalue in its inertia (``iparm[21]`` positive and ``iparm[22]`` negative
  pivots summing to less than ``f``) is refused as singular. Anything refused goes on to the
  next solver.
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

import ctypes
import ctypes.util
import functools
import glob
import hashlib
import os
import sys

import numpy as np
import scipy.sparse as sp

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


class PardisoError(Exception):
    """PARDISO returned a non-zero error code (-4: a non-positive pivot, the matrix is not
    positive definite; -2: out of memory; see the MKL reference), or its indefinite
    factorisation found the matrix singular (module docstring)."""


SPD, INDEFINITE = 2, -2     # PARDISO's matrix types: real symmetric positive definite, indefinite


class Pardiso:
    """MKL PARDISO on the upper triangle ``U`` (f,f) CSR with int32 indices, one handle ``pt``
    (module docstring). ``lib``: MKL's runtime library (``ctypes.CDLL``); ``mtype``: ``SPD``
    (Cholesky) or ``INDEFINITE`` (``L D L^T``, Bunch-Kaufman pivoting)."""

    def __init__(self, lib: ctypes.CDLL, mtype: int = SPD):
        self._pardiso = lib.pardiso
        int_p = ctypes.POINTER(ctypes.c_int32)
        self._pardiso.argtypes = [ctypes.c_void_p, int_p, int_p, int_p, int_p, int_p,
                                  ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                  ctypes.c_void_p, int_p, ctypes.c_void_p, int_p,
                                  ctypes.c_void_p, ctypes.c_void_p, int_p]
        self._pardiso.restype = None
        self.mtype = mtype
        self.pt = np.zeros(64, dtype=np.int64)            # PARDISO's internal handle
        self.iparm = np.zeros(64, dtype=np.int32)         # iparm[k] is the reference's iparm[k]
        self.iparm[0] = 1       # the values below, not PARDISO's defaults
        self.iparm[1] = 2       # METIS nested-dissection ordering
        self.iparm[23] = 1      # two-level parallel factorisation (measured: docs/solver.md)
        self.iparm[34] = 1      # zero-based ia, ja
        self.iparm[36] = -80    # variable-size blocks of rows whose patterns agree to 80 %
        if mtype == INDEFINITE:
            self.iparm[9] = 13  # perturb pivots below 1e-13 |K| (module docstring)
            self.iparm[20] = 1  # Bunch-Kaufman 1x1 and 2x2 pivots
        self._pattern: str | None = None          # digest of the analysed (indptr, indices)

    def _call(self, phase: int, n: int = 0, a: np.ndarray | None = None,
              ia: np.ndarray | None = None, ja: np.ndarray | None = None,
              b: np.ndarray | None = None, x: np.ndarray | None = None) -> None:
        """One PARDISO call (``a``, ``ia``, ``ja``: the zero-based CSR arrays, int32)."""
        empty = np.zeros(1)
        one, error = ctypes.c_int32(1), ctypes.c_int32(0)
        self._pardiso(self.pt.ctypes.data, ctypes.byref(one), ctypes.byref(one),
                      ctypes.byref(ctypes.c_int32(self.mtype)),
                      ctypes.byref(ctypes.c_int32(phase)),
                      ctypes.byref(ctypes.c_int32(n)), *(empty.ctypes.data if v is None else
                                                         v.ctypes.data for v in (a, ia, ja)),
                      None, ctypes.byref(one), self.iparm.ctypes.data,
                      ctypes.byref(ctypes.c_int32(0)),
                      *(empty.ctypes.data if v is None else v.ctypes.data for v in (b, x)),
                      ctypes.byref(error))
        if error.value != 0:
            raise PardisoError(f"PARDISO phase {phase}: error {error.value}")

    def solve(self, U: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray:
        """``x`` (f,) with ``K x = rhs`` (f,), ``K`` given by its upper triangle ``U`` (CSR,
        every diagonal entry stored); raises :class:`PardisoError`."""
        if U.nnz >= 2**31 - 1:
            raise PardisoError("more than 2^31 stored entries (32-bit PARDISO)")
        if not U.has_sorted_indices:
            U = U.sorted_indices()
        n = U.shape[0]
        a = np.ascontiguousarray(U.data, dtype=np.float64)                 # (nnz,)
        ia = np.ascontiguousarray(U.indptr, dtype=np.int32)                # (f+1,)
        ja = np.ascontiguousarray(U.indices, dtype=np.int32)               # (nnz,)
        # PARDISO reads out of bounds (and crashes) unless every row starts at its diagonal
        if n == 0 or not (np.all(np.diff(ia) > 0) and ia[-1] == len(ja)
                          and np.array_equal(ja[ia[:-1]], np.arange(n, dtype=np.int32))):
            raise PardisoError("not a sorted upper triangle with its whole diagonal stored")
        digest = hashlib.blake2b(digest_size=16)
        digest.update(ia)
        digest.update(ja)
        pattern = digest.hexdigest()
        _trim_heap()
        if pattern != self._pattern:
            self.release()
            self._call(11, n, a, ia, ja)
            self._pattern = pattern
        b = np.ascontiguousarray(rhs, dtype=np.float64)                    # (f,)
        x = np.zeros_like(b)                                               # (f,)
        try:
            self._call(22, n, a, ia, ja)
            if self.mtype == INDEFINITE:
                perturbed, inertia = int(self.iparm[13]), int(self.iparm[21] + self.iparm[22])
                if perturbed or inertia < n:
                    raise PardisoError(f"singular: {perturbed} perturbed pivots, "
                                       f"{n - inertia} zero eigenvalues")
            self._call(33, n, a, ia, ja, b, x)
        finally:
            self._call(0)                   # the factor's memory; the analysis is kept
            _trim_heap()
        return x

    def release(self) -> None:
        """Free all of PARDISO's memory (the analysis too)."""
        if self._pattern is not None:
            self._pattern = None
            self._call(-1)


@functools.cache
def _libc_trim():
    """glibc's ``malloc_trim``, or None on another C library."""
    try:
        return ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError, TypeError):
        return None


def _trim_heap() -> None:
    """Return the C heap's free pages to the system (glibc keeps what the factorisation's
    threads freed; without it each later factorisation starts that much higher)."""
    trim = _libc_trim()
    if trim is not None:
        trim(0)


def _mkl_runtime() -> str | None:
    """Path of MKL's ``mkl_rt``: the ``mkl`` wheel puts it in the environment's ``lib``
    folder (``<prefix>/lib``, two levels above its ``site-packages``; ``Library\\bin`` on
    Windows), else the linker's search path; None when there is none."""
    folders = {os.path.join(sys.prefix, "lib"), os.path.join(sys.prefix, "Library", "bin")}
    folders |= {os.path.normpath(os.path.join(p, "..", "..")) for p in sys.path
                if p.endswith("site-packages")}
    for folder in sorted(folders):
        found = sorted(glob.glob(os.path.join(folder, "libmkl_rt.so*"))
                       + glob.glob(os.path.join(folder, "mkl_rt*.dll")), key=len)
        if found:
            return found[0]
    return ctypes.util.find_library("mkl_rt")


@functools.cache
def _pardiso_solver(mtype: int = SPD) -> Pardiso | None:
    """The process's PARDISO handle of matrix type ``mtype``, or None when MKL cannot be
    loaded here."""
    path = _mkl_runtime()
    if path is None:
        return None
    try:
        return Pardiso(ctypes.CDLL(path), mtype)
    except (OSError, AttributeError):
        return None


def pardiso_available() -> bool:
    """Whether MKL PARDISO can be loaded here."""
    return _pardiso_solver() is not None


def upper_triangle(K: sp.spmatrix) -> sp.csr_matrix:
    """The upper triangle (diagonal included) of ``K`` as sorted CSR."""
    U = sp.triu(K, format="csr")
    U.sort_indices()
    return U


def full_matrix(U: sp.csr_matrix) -> sp.csr_matrix:
    """The symmetric matrix ``U + U^T - diag(U)`` of its upper triangle ``U``."""
    return (U + sp.triu(U, k=1, format="csr").T).tocsr()


def _matvec(U: sp.csr_matrix, x: np.ndarray) -> np.ndarray:
    """``K x`` (f,) from the upper triangle ``U`` of the symmetric ``K``."""
    return U @ x + U.T @ x - U.diagonal() * x


def _row_norm(U: sp.csr_matrix) -> float:
    """``|K|_inf`` (the largest row sum of |K_ij|) from the upper triangle ``U``."""
    a = np.abs(U.data)                                                     # (nnz,)
    rows = np.add.reduceat(a, U.indptr[:-1]) if len(a) else np.zeros(U.shape[0])
    rows = np.where(np.diff(U.indptr) > 0, rows, 0.0)                      # (f,) empty rows
    cols = np.bincount(U.indices, weights=a, minlength=U.shape[0])         # (f,)
    return float((rows + cols - np.abs(U.diagonal())).max()) if U.shape[0] else 0.0


def uses_direct(method: str, n: int) -> bool:
    """Whether :func:`solve_linear` solves an ``n``-unknown system with ``method`` directly
    (its first attempt; an AMG breakdown also ends there)."""
    limit = AUTO_DIRECT_MAX_DOFS if pardiso_available() else SUPERLU_MAX_DOFS
    return method == "direct" or (method == "auto" and n <= limit)


def solve_direct(K: sp.spmatrix, rhs: np.ndarray, *, upper: bool = False) -> np.ndarray:
    """PARDISO Cholesky, else PARDISO ``L D L^T``, else SuperLU (module docstring). ``upper``:
    ``K`` holds only the upper triangle of the symmetric matrix."""
    rhs = np.asarray(rhs, dtype=np.float64)
    U = sp.csr_matrix(K) if upper else upper_triangle(K)
    if pardiso_available():
        for mtype in (SPD, INDEFINITE):
            x = _pardiso(U, rhs, mtype)
            if x is not None:
                return x
    return _superlu(full_matrix(U) if upper else sp.csr_matrix(K), rhs)


def _backward_error(norm: float, r: np.ndarray, x: np.ndarray, rhs: np.ndarray) -> float:
    """``|r|_inf / (|K|_inf |x|_inf + |b|_inf)`` with ``norm`` = ``|K|_inf``."""
    scale = norm * np.abs(x).max() + np.abs(rhs).max()
    return float(np.abs(r).max() / max(scale, np.finfo(float).tiny))


def _pardiso(U: sp.csr_matrix, rhs: np.ndarray, mtype: int = SPD) -> np.ndarray | None:
    """PARDISO's solution (matrix type ``mtype``) of the system with upper triangle ``U``, or
    None when PARDISO refuses the matrix (not positive definite for ``SPD``, singular for
    ``INDEFINITE``) or its solution fails the checks of the module docstring."""
    try:
        x = _pardiso_solver(mtype).solve(U, rhs)
    except PardisoError:
        return None
    if not np.all(np.isfinite(x)):
        return None
    norm = _row_norm(U)
    size = np.abs(rhs).max()
    amplification = norm * np.abs(x).max() / max(size, np.finfo(float).tiny)
    if size > 0 and amplification > 1.0 / PIVOT_RATIO_MIN:
        return None
    if _backward_error(norm, _matvec(U, x) - rhs, x, rhs) > BACKWARD_ERROR_MAX:
        return None
    return x


def _superlu(K: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray:
    """SuperLU solve (symmetric mode, MMD on A^T + A) with the singular-pivot check."""
    import scipy.sparse.linalg as spla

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
    backward = _backward_error(abs(K).sum(axis=1).max(), K @ x - rhs, x, rhs)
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


class StepLinearChoice:
    """Whether the rest of a step's linear solves go direct: set by the first AMG breakdown.

    A breakdown comes from the tangent (indefinite, or the stiff links' conditioning), which a
    step's Newton iterations and increments inherit from each other: at 4 mm hexes the arm's
    CG failed on every iteration and each was redone directly, paying for a failed CG first
    (docs/validation.md). So one breakdown sends the step's remaining solves to ``direct``.
    The scope is the step, not the run: a new step brings new constraints or loads (and a new
    free-dof set for AMG), on which CG is tried again.
    """

    def __init__(self) -> None:
        self.direct = False


def solve_linear(K: sp.spmatrix, rhs: np.ndarray, *, method: str = "auto",
                 coords: np.ndarray | None = None, free_dofs: np.ndarray | None = None,
                 rtol: float = 1e-10, amg=None, log=None, upper: bool = False,
                 choice: StepLinearChoice | None = None) -> np.ndarray:
    """Solve the reduced system ``K x = rhs`` (see the module docstring for the methods).

    ``K`` (f,f) sparse, ``rhs`` (f,); ``coords`` (n,3) mm node coordinates and ``free_dofs``
    (f,) global dof ids of the rows (default: all 3n dofs in order) give AMG its rigid-body
    modes; without ``coords`` AMG falls back to pyamg's constant near-null vector (slow for
    elasticity). ``amg``: a :class:`solver.amg.ReusableAMG` built for these rows (its own
    ``B``), reused across calls; ``coords``/``free_dofs`` are then not needed. An AMG solve
    that breaks down (``amg`` or ``auto``) is redone by ``direct``, and ``log(line)`` (when
    given) gets one line saying so. ``upper``: ``K`` holds only the upper triangle of the
    symmetric matrix (what the direct solver reads; AMG is given the full matrix built from
    it). ``choice``: the step's :class:`StepLinearChoice`; after a breakdown it is set and
    every later call with it solves directly without trying AMG (the one log line says so).
    Returns ``x`` (f,).
    """
    n = K.shape[0]
    if K.shape != (n, n) or np.shape(rhs) != (n,):
        raise SolverError(f"solve_linear: K is {K.shape} but rhs is {np.shape(rhs)}")
    if method not in ("auto", "direct", "amg"):
        raise SolverError(f"unknown linear solver method {method!r} (auto, direct, amg)")
    if uses_direct(method, n) or (choice is not None and choice.direct):
        return solve_direct(K, rhs, upper=upper)
    if upper:
        K = full_matrix(K)
    B = None
    if amg is None and coords is not None:
        dofs = np.arange(n) if free_dofs is None else np.asarray(free_dofs)
        B = rigid_body_modes(np.asarray(coords, dtype=np.float64), dofs)
    try:
        return solve_amg(K, rhs, B, rtol=rtol, amg=amg)
    except SolverError as exc:
        rest = ""
        if choice is not None:
            choice.direct = True
            rest = ", and so is the rest of this step"
        if log is not None:
            log(f"linear solve: {exc.message}; solved directly instead{rest}")
        return solve_direct(K, rhs)
