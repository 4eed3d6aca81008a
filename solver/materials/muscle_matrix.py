"""The 3-D muscle's connective matrix: shear and volume only, free in fibre stretch.

The paper's connective tissue (eq. 9-10, 14) is a linear element of modulus E_E along the fibres,
which :func:`solver.materials.hill.total_fibre_stress` carries for both the 1-D truss and the
3-D solid. What a 3-D continuum adds is stiffness against the deformations a fibre stress does
not see: shear, and change of volume. This module gives exactly that, as a nearly
incompressible, transversely isotropic strain energy per reference volume (MPa)::

    W = mu/2 [ (I1b - I4b - 2 I4b^(-1/2)) + (I5b / I4b - I4b) ] + K/2 (ln J)^2

with ``C = F^T F``, ``J = det F``, the fibre direction ``a0`` (unit, reference), and the
isochoric invariants ``I1b = J^(-2/3) tr C``, ``I4b = J^(-2/3) a0.C.a0``,
``I5b = J^(-4/3) a0.C^2.a0``. Both brackets are >= 0 and vanish together exactly when the
isochoric deformation is a stretch along ``a0`` with equal lateral contraction:

- ``I1b - I4b`` is the trace of the transverse block T of ``Cb`` (in a basis a0, t1, t2), and
  ``tr T >= 2 sqrt(det T) >= 2 I4b^(-1/2)`` (AM-GM, then Fischer's inequality ``1 = det Cb <=
  I4b det T``), with equality only for equal lateral stretches and no shear along a0: the term
  resists every isochoric deformation but the free fibre stretch (Blemker et al. 2005's B1
  plays this role);
- ``I5b / I4b - I4b = (|C a0|^2 - (a0.C.a0)^2) / a0.C.a0 >= 0`` (Cauchy-Schwarz), zero when
  ``a0`` is a principal direction: it adds stiffness against shear *along* the fibres
  (Blemker's B2).

At small strain the shear modulus is ``mu`` across the fibres and ``2 mu`` along them (both
brackets see a shear along a0), and the bulk modulus is ``K``; the matrix adds no
stiffness to a uniform fibre stretch, so a shortening muscle does not push back through its
matrix (an isotropic neo-Hookean matrix of the passive tensile modulus did, and carried most of
the active force in compression). In the rewritten form used below
(``j = I3^(-1/3)``, ``I3 = det C``)::

    W = mu/2 j g - mu h + K/8 (ln I3)^2,    g = I1 - 2 I4 + I5 / I4,    h = I3^(1/6) I4^(-1/2)

    S = 2 dW/dC,   D = 4 d2W/dC dC     (second Piola-Kirchhoff stress and dS/dE, MPa)

with ``Ci = C^-1``, ``A = a0 (x) a0``, ``b = C a0`` and the derivatives (``dX = dX/dC``)::

    dI5 = a0 (x) b + b (x) a0,      dg = I - 2 A + dI5 / I4 - (I5 / I4^2) A,
    dj = -(j/3) Ci,                 dh = h m,   m = Ci/6 - A / (2 I4),
    dW = mu/2 (j dg + g dj) - mu dh + K/4 ln(I3) Ci

    d2I5_IJKL = 1/2 (d_JK a_I a_L + d_IL a_J a_K + d_IK a_J a_L + d_JL a_I a_K)
    d2g = d2I5 / I4 - (dI5 (x) A + A (x) dI5) / I4^2 + 2 I5 / I4^3 A (x) A
    d2j = j/9 Ci (x) Ci + j/3 X,     d2h = h (m (x) m - X/6 + A (x) A / (2 I4^2))
    d2W = mu/2 (j d2g + dg (x) dj + dj (x) dg + g d2j) - mu d2h + K/4 (Ci (x) Ci - ln(I3) X)

where ``X_IJKL = 1/2 (Ci_IK Ci_JL + Ci_IL Ci_JK)`` is ``-d C^-1 / dC``. The kernels
(:func:`_matrix_stress`, :func:`_matrix_tangent`, compiled with numba) evaluate these entry by
entry, point by point.

A nominal fibre stress ``P(lam_f)`` (MPa per reference area, ``lam_f = sqrt(a0.C.a0)``) along
``a0`` adds (:func:`add_fibre_stress`; the solids ``hill_muscle`` and ``tendon_solid`` use it)::

    S += (P / lam_f) a0 (x) a0,   D += (dP/dlam_f / lam_f^2 - P / lam_f^3) a0 (x) a0 (x) a0 (x) a0
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from myomesh.errors import SolverError
from myomesh.solver.kinematics import inv3


_BLOCK = 256  # points per scratch-buffer set inside the kernels


@njit(cache=True, fastmath=False, inline="always")
def _first_derivatives(F, a0, mu, bulk, C, Ci, A, b, dg, dj, m, dW):
    """One point: ``C``, ``Ci = C^-1``, ``A = a0 (x) a0``, ``dg``, ``dj``, ``m`` and ``dW = dW/dC``
    (3,3) each and ``b = C a0`` (3,), written in place, from ``F`` (3,3) and ``a0`` (3,) (module
    docstring). Returns the scalars (I4, I5, j, g, h, ln I3) the second derivatives need."""
    for I in range(3):
        for J in range(3):
            c = 0.0
            for i in range(3):
                c += F[i, I] * F[i, J]
            C[I, J] = c
    I3 = inv3(C, Ci)
    I1 = C[0, 0] + C[1, 1] + C[2, 2]
    for I in range(3):
        b[I] = C[I, 0] * a0[0] + C[I, 1] * a0[1] + C[I, 2] * a0[2]
    I4 = a0[0] * b[0] + a0[1] * b[1] + a0[2] * b[2]
    I5 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2]
    j = I3 ** (-1.0 / 3.0)
    g = I1 - 2.0 * I4 + I5 / I4
    h = I3 ** (1.0 / 6.0) / np.sqrt(I4)
    ln_i3 = np.log(I3)
    for I in range(3):
        for J in range(3):
            A[I, J] = a0[I] * a0[J]
            dI5 = a0[I] * b[J] + b[I] * a0[J]
            dg[I, J] = (1.0 if I == J else 0.0) - 2.0 * A[I, J] + dI5 / I4 \
                - I5 / I4 ** 2 * A[I, J]
            dj[I, J] = -j / 3.0 * Ci[I, J]
            m[I, J] = Ci[I, J] / 6.0 - A[I, J] / (2.0 * I4)
            dW[I, J] = 0.5 * mu * (j * dg[I, J] + g * dj[I, J]) - mu * h * m[I, J] \
                + bulk * ln_i3 / 4.0 * Ci[I, J]
    return I4, I5, j, g, h, ln_i3


@njit(cache=True, fastmath=False, parallel=True)
def _matrix_stress(F, a0, mu, bulk, S):
    """``S`` (P,3,3) = 2 dW/dC from ``F`` (P,3,3), ``a0`` (P,3), written in place."""
    n = F.shape[0]
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        C, Ci, A, b = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
        dg, dj, m, dW = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        for p in range(blk * _BLOCK, min(n, (blk + 1) * _BLOCK)):
            _first_derivatives(F[p], a0[p], mu, bulk, C, Ci, A, b, dg, dj, m, dW)
            for I in range(3):
                for J in range(3):
                    S[p, I, J] = 2.0 * dW[I, J]


@njit(cache=True, fastmath=False, parallel=True)
def _matrix_tangent(F, a0, mu, bulk, S, D):
    """``S`` (P,3,3) = 2 dW/dC and ``D`` (P,3,3,3,3) = 4 d2W/dC dC from ``F`` (P,3,3), ``a0``
    (P,3), written in place; the second derivatives of the module docstring, entry by entry."""
    n = F.shape[0]
    for blk in prange((n + _BLOCK - 1) // _BLOCK):
        C, Ci, A, b = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
        dg, dj, m, dW = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        for p in range(blk * _BLOCK, min(n, (blk + 1) * _BLOCK)):
            a = a0[p]
            I4, I5, j, g, h, ln_i3 = _first_derivatives(F[p], a, mu, bulk, C, Ci, A, b, dg, dj,
                                                        m, dW)
            for I in range(3):
                for J in range(3):
                    S[p, I, J] = 2.0 * dW[I, J]
                    dI5_IJ = a[I] * b[J] + b[I] * a[J]
                    for K in range(3):
                        for L in range(3):
                            dI5_KL = a[K] * b[L] + b[K] * a[L]
                            # d2I5 = 1/2 (d_JK a_I a_L + d_IL a_J a_K + d_IK a_J a_L
                            #             + d_JL a_I a_K)
                            d2I5 = 0.5 * ((J == K) * a[I] * a[L] + (I == L) * a[J] * a[K]
                                          + (I == K) * a[J] * a[L] + (J == L) * a[I] * a[K])
                            AA = A[I, J] * A[K, L]
                            sym_ci = 0.5 * (Ci[I, K] * Ci[J, L] + Ci[I, L] * Ci[J, K])
                            cc = Ci[I, J] * Ci[K, L]
                            d2g = d2I5 / I4 - (dI5_IJ * A[K, L] + A[I, J] * dI5_KL) / I4 ** 2 \
                                + 2.0 * I5 / I4 ** 3 * AA
                            d2j = j / 9.0 * cc + j / 3.0 * sym_ci
                            d2h = h * (m[I, J] * m[K, L] - sym_ci / 6.0 + AA / (2.0 * I4 ** 2))
                            d2W = 0.5 * mu * (j * d2g + dg[I, J] * dj[K, L] + dj[I, J] * dg[K, L]
                                              + g * d2j) \
                                - mu * d2h + bulk / 4.0 * (cc - ln_i3 * sym_ci)
                            D[p, I, J, K, L] = 4.0 * d2W


def matrix_response(F: np.ndarray, a0: np.ndarray, mu: float, bulk: float,
                    tangent: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """``S`` (P,3,3) and ``D`` (P,3,3,3,3) MPa of the matrix energy ``W`` (module docstring);
    ``D`` is None with ``tangent=False``.

    ``F`` (P,3,3) deformation gradients (det F > 0), ``a0`` (P,3) unit reference fibre
    directions, ``mu`` shear modulus (MPa), ``bulk`` bulk modulus K (MPa).
    """
    F = np.ascontiguousarray(F, dtype=np.float64)                          # (P,3,3)
    a0 = np.ascontiguousarray(a0, dtype=np.float64)                        # (P,3)
    S = np.empty((F.shape[0], 3, 3))                                       # (P,3,3)
    if not tangent:
        _matrix_stress(F, a0, float(mu), float(bulk), S)
        return S, None
    D = np.empty((F.shape[0], 3, 3, 3, 3))                                 # (P,3,3,3,3)
    _matrix_tangent(F, a0, float(mu), float(bulk), S, D)
    return S, D


def reference_fibre(material: str, ctx) -> np.ndarray:
    """The per-point reference fibre directions ``ctx.fibre`` (P,3) a fibre-reinforced solid
    needs, or a SolverError naming the material."""
    if ctx.fibre is None:
        raise SolverError(f"material {material!r} needs a fibre direction per element "
                          "(mesh cell data 'fibre')")
    return ctx.fibre


def fibre_stretch(F: np.ndarray, a0: np.ndarray) -> np.ndarray:
    """``lam_f = sqrt(a0.C.a0) = |F a0|`` (P,) for ``F`` (P,3,3), ``a0`` (P,3)."""
    return np.linalg.norm(np.einsum("piJ,pJ->pi", F, a0), axis=1)          # (P,)


@njit(cache=True, fastmath=False, parallel=True)
def _add_fibre_terms(S, D, a0, s_ff, d_ff):
    """``S += s_ff a0 (x) a0`` and, if ``D`` has a row per point, ``D += d_ff a0 (x) a0 (x) a0
    (x) a0``, in place: ``S`` (P,3,3), ``D`` (P,3,3,3,3) or (0,3,3,3,3), ``a0`` (P,3), ``s_ff``
    and ``d_ff`` (P,)."""
    with_d = D.shape[0] == S.shape[0]
    for p in prange(S.shape[0]):
        a = a0[p]
        for I in range(3):
            for J in range(3):
                aa = a[I] * a[J]
                S[p, I, J] += s_ff[p] * aa
                if with_d:
                    for K in range(3):
                        for L in range(3):
                            D[p, I, J, K, L] += d_ff[p] * aa * a[K] * a[L]


_NO_TANGENT = np.empty((0, 3, 3, 3, 3))


def add_fibre_stress(S: np.ndarray, D: np.ndarray | None, a0: np.ndarray, lam_f: np.ndarray,
                     P: np.ndarray, dP: np.ndarray | None = None) -> None:
    """Add the nominal fibre stress ``P`` (P,) MPa at fibre stretch ``lam_f`` (P,) along ``a0``
    (P,3) to ``S`` (P,3,3), and with its slope ``dP`` (P,) MPa to ``D`` (P,3,3,3,3), in place
    (module docstring). ``D`` None: the stress only."""
    a0 = np.ascontiguousarray(a0, dtype=np.float64)                        # (P,3)
    s_ff = np.ascontiguousarray(P / lam_f, dtype=np.float64)               # (P,)
    if D is None:
        _add_fibre_terms(S, _NO_TANGENT, a0, s_ff, s_ff)
        return
    d_ff = np.ascontiguousarray(dP / lam_f**2 - P / lam_f**3, dtype=np.float64)  # (P,)
    _add_fibre_terms(S, D, a0, s_ff, d_ff)
