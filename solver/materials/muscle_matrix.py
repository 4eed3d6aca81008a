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

with the invariant derivatives written out in :func:`matrix_response`; ``I(C^-1)`` is the
symmetric tensor ``d C^-1 / dC = -1/2 (Ci_IK Ci_JL + Ci_IL Ci_JK)`` taken with a minus sign.

A nominal fibre stress ``P(lam_f)`` (MPa per reference area, ``lam_f = sqrt(a0.C.a0)``) along
``a0`` adds (:func:`add_fibre_stress`; the solids ``hill_muscle`` and ``tendon_solid`` use it)::

    S += (P / lam_f) a0 (x) a0,   D += (dP/dlam_f / lam_f^2 - P / lam_f^3) a0 (x) a0 (x) a0 (x) a0
"""

from __future__ import annotations

import numpy as np

from myomesh.errors import SolverError


def _sym_product(X: np.ndarray) -> np.ndarray:
    """``1/2 (X_IK X_JL + X_IL X_JK)`` (P,3,3,3,3) for symmetric ``X`` (P,3,3)."""
    return 0.5 * (np.einsum("pIK,pJL->pIJKL", X, X) + np.einsum("pIL,pJK->pIJKL", X, X))


def matrix_response(F: np.ndarray, a0: np.ndarray, mu: float,
                    bulk: float) -> tuple[np.ndarray, np.ndarray]:
    """``S`` (P,3,3) and ``D`` (P,3,3,3,3) MPa of the matrix energy ``W`` (module docstring).

    ``F`` (P,3,3) deformation gradients (det F > 0), ``a0`` (P,3) unit reference fibre
    directions, ``mu`` shear modulus (MPa), ``bulk`` bulk modulus K (MPa).
    """
    C = np.einsum("piI,piJ->pIJ", F, F)                                    # (P,3,3)
    Ci = np.linalg.inv(C)                                                  # (P,3,3)
    I1 = np.einsum("pII->p", C)                                            # (P,)
    I3 = np.linalg.det(C)                                                  # (P,)
    b = np.einsum("pIJ,pJ->pI", C, a0)                                     # (P,3) C a0
    I4 = np.einsum("pI,pI->p", a0, b)                                      # (P,)
    I5 = np.einsum("pI,pI->p", b, b)                                       # (P,)
    A = np.einsum("pI,pJ->pIJ", a0, a0)                                    # (P,3,3)
    AB = np.einsum("pI,pJ->pIJ", a0, b)                                    # (P,3,3)
    dI5 = AB + AB.transpose(0, 2, 1)                                       # (P,3,3)
    eye = np.broadcast_to(np.eye(3), C.shape)                              # (P,3,3)
    sym_ci = _sym_product(Ci)                                              # (P,3,3,3,3)
    outer = lambda X, Y: np.einsum("pIJ,pKL->pIJKL", X, Y)                 # noqa: E731

    j = I3 ** (-1.0 / 3.0)                                                 # (P,)
    g = I1 - 2.0 * I4 + I5 / I4                                            # (P,)
    h = I3 ** (1.0 / 6.0) / np.sqrt(I4)                                    # (P,)
    col = lambda v: v[:, None, None]                                       # noqa: E731
    dg = eye - 2.0 * A + dI5 / col(I4) - col(I5 / I4**2) * A               # (P,3,3)
    dj = -col(j / 3.0) * Ci                                                # (P,3,3)
    m = Ci / 6.0 - A / col(2.0 * I4)                                       # (P,3,3)
    dh = col(h) * m                                                        # (P,3,3)
    ln_i3 = np.log(I3)                                                     # (P,)
    dW = 0.5 * mu * (col(j) * dg + col(g) * dj) - mu * dh + col(bulk * ln_i3 / 4.0) * Ci

    # second derivatives
    T = (np.einsum("pK,LP,pQ->pKLPQ", a0, np.eye(3), a0)
         + np.einsum("pP,QK,pL->pKLPQ", a0, np.eye(3), a0))                # (P,3,3,3,3)
    d2I5 = 0.25 * (T + T.transpose(0, 2, 1, 3, 4) + T.transpose(0, 1, 2, 4, 3)
                   + T.transpose(0, 2, 1, 4, 3))                           # (P,3,3,3,3)
    e4 = lambda v: v[:, None, None, None, None]                            # noqa: E731
    d2g = (d2I5 / e4(I4) - (outer(dI5, A) + outer(A, dI5)) / e4(I4**2)
           + e4(2.0 * I5 / I4**3) * outer(A, A))                           # (P,3,3,3,3)
    d2j = e4(j / 9.0) * outer(Ci, Ci) + e4(j / 3.0) * sym_ci               # (P,3,3,3,3)
    d2h = e4(h) * (outer(m, m) - sym_ci / 6.0 + outer(A, A) / e4(2.0 * I4**2))
    d2W = (0.5 * mu * (e4(j) * d2g + outer(dg, dj) + outer(dj, dg) + e4(g) * d2j)
           - mu * d2h
           + bulk / 4.0 * (outer(Ci, Ci) - e4(ln_i3) * sym_ci))            # (P,3,3,3,3)
    return 2.0 * dW, 4.0 * d2W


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


def add_fibre_stress(S: np.ndarray, D: np.ndarray | None, a0: np.ndarray, lam_f: np.ndarray,
                     P: np.ndarray, dP: np.ndarray | None = None) -> None:
    """Add the nominal fibre stress ``P`` (P,) MPa at fibre stretch ``lam_f`` (P,) along ``a0``
    (P,3) to ``S`` (P,3,3), and with its slope ``dP`` (P,) MPa to ``D`` (P,3,3,3,3), in place
    (module docstring). ``D`` None: the stress only."""
    aa = np.einsum("pI,pJ->pIJ", a0, a0)                                   # (P,3,3)
    S += (P / lam_f)[:, None, None] * aa
    if D is not None:
        d_ff = dP / lam_f**2 - P / lam_f**3                                # (P,)
        D += d_ff[:, None, None, None, None] * np.einsum("pIJ,pKL->pIJKL", aa, aa)
