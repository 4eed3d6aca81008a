"""Isotropic hyperelastic solids: compressible neo-Hookean and St Venant-Kirchhoff.

Compressible neo-Hookean (the form FEBio's ``neo-Hookean`` and Bonet & Wood use), with the
volumetric term ``lambda/2 (ln J)^2``::

    Psi = mu/2 (I1 - 3) - mu ln J + lambda/2 (ln J)^2
    S   = mu (I - C^-1) + lambda ln J C^-1
    D   = lambda C^-1 (x) C^-1 + 2 (mu - lambda ln J) II_{C^-1},
          II_{C^-1, IJKL} = (C^-1_IK C^-1_JL + C^-1_IL C^-1_JK) / 2

St Venant-Kirchhoff (the paper's connective-tissue ``C^E`` of eq. 9 taken to large strain)::

    S = lambda tr(E) I + 2 mu E,      D = lambda I (x) I + 2 mu II

Both are given either by Young's modulus and Poisson's ratio (``E``, ``nu``) or by shear and
bulk moduli (``mu``, ``kappa``), with ``mu = E / (2 (1 + nu))``,
``lambda = E nu / ((1 + nu)(1 - 2 nu)) = kappa - 2 mu / 3``. At small strain both reduce to
linear isotropic elasticity with these moduli. Units: MPa.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, prange

from myomesh.solver.kinematics import det3, inv3
from myomesh.solver.materials.base import ErrorFactory, Material, Param, PointContext

ELASTIC_PARAMS = (
    Param("E", "MPa", "Young's modulus (give E and nu, or mu and kappa)", positive=True,
          optional=True),
    Param("nu", "1", "Poisson's ratio, -1 < nu < 0.5", minimum=-0.999999, maximum=0.4999999,
          optional=True),
    Param("mu", "MPa", "shear modulus", positive=True, optional=True),
    Param("kappa", "MPa", "bulk modulus", positive=True, optional=True),
)


def lame_parameters(values: dict[str, Any]) -> tuple[float, float]:
    """(lambda, mu) MPa from validated ``E, nu`` or ``mu, kappa``."""
    if values.get("E") is not None:
        E, nu = values["E"], values["nu"]
        return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))
    return values["kappa"] - 2.0 * values["mu"] / 3.0, values["mu"]


def check_moduli(values: dict[str, Any], error: ErrorFactory) -> None:
    """Exactly one complete pair (E, nu) or (mu, kappa) must be given."""
    young = [values.get("E") is not None, values.get("nu") is not None]
    bulk = [values.get("mu") is not None, values.get("kappa") is not None]
    if any(young) and any(bulk):
        raise error("give either E and nu, or mu and kappa, not both")
    if not (all(young) or all(bulk)):
        raise error("give both E (MPa) and nu, or both mu (MPa) and kappa (MPa)")


POINT_BLOCK = 256                         # points per buffer set inside the kernels
NEO_HOOKEAN = 1                           # point-law codes (``IsotropicElastic.point_law``)
ST_VENANT_KIRCHHOFF = 2


@njit(cache=True, fastmath=False, inline="always")
def neo_hookean_stress(F, lam, mu, S, C, Ci):
    """Neo-Hookean S (3,3) at one point F (3,3), with ``C`` and ``Ci = C^-1`` (3,3) written;
    returns ``c2 = mu - lam ln J``, or NaN (and S NaN) where det F <= 0."""
    for I in range(3):
        for J in range(3):
            C[I, J] = F[0, I] * F[0, J] + F[1, I] * F[1, J] + F[2, I] * F[2, J]
    detC = inv3(C, Ci)
    if not (det3(F) > 0.0 and detC > 0.0):
        S[:] = np.nan
        return np.nan
    c2 = mu - lam * 0.5 * np.log(detC)
    for I in range(3):
        for J in range(3):
            S[I, J] = (mu if I == J else 0.0) - c2 * Ci[I, J]
    return c2


@njit(cache=True, fastmath=False, inline="always")
def svk_stress(F, lam, mu, S):
    """St Venant-Kirchhoff S (3,3) at one point F (3,3)."""
    for I in range(3):
        for J in range(3):
            E = 0.5 * (F[0, I] * F[0, J] + F[1, I] * F[1, J] + F[2, I] * F[2, J]
                       - (1.0 if I == J else 0.0))
            S[I, J] = 2.0 * mu * E
    trE = 0.5 * (S[0, 0] + S[1, 1] + S[2, 2]) / mu
    for I in range(3):
        S[I, I] += lam * trE


@njit(cache=True, fastmath=False, parallel=True)
def neo_hookean_points(F, lam, mu, S, D):
    """Neo-Hookean S (P,3,3) and D (P,3,3,3,3) for F (P,3,3); NaN where det F <= 0."""
    n_p = F.shape[0]
    for blk in prange((n_p + POINT_BLOCK - 1) // POINT_BLOCK):
        C = np.empty((3, 3))                                               # (3,3) I J
        Ci = np.empty((3, 3))                                              # (3,3) I J
        for p in range(blk * POINT_BLOCK, min(n_p, (blk + 1) * POINT_BLOCK)):
            c2 = neo_hookean_stress(F[p], lam, mu, S[p], C, Ci)
            if np.isnan(c2):
                D[p] = np.nan
                continue
            for I in range(3):
                for J in range(3):
                    lc = lam * Ci[I, J]
                    for K in range(3):
                        for L in range(3):
                            D[p, I, J, K, L] = lc * Ci[K, L] + c2 * (Ci[I, K] * Ci[J, L] + Ci[I, L] * Ci[J, K])
    return S, D


@njit(cache=True, fastmath=False, parallel=True)
def svk_points(F, lam, mu, S, D):
    """St Venant-Kirchhoff S (P,3,3) and D (P,3,3,3,3) for F (P,3,3)."""
    D0 = np.empty((3, 3, 3, 3))                                            # (3,3,3,3) I J K L
    for I in range(3):
        for J in range(3):
            for K in range(3):
                for L in range(3):
                    D0[I, J, K, L] = (lam * (I == J) * (K == L)
                                      + mu * ((I == K) * (J == L) + (I == L) * (J == K)))
    for p in prange(F.shape[0]):
        svk_stress(F[p], lam, mu, S[p])
        D[p] = D0
    return S, D


@njit(cache=True, fastmath=False)
def elastic_point_tangent(law, lam, mu, F, S, A, C, Ci):
    """S (3,3) MPa and the first elasticity tensor ``A`` (9,9) iJ kL ``= F_iI D_IJKL F_kK +
    delta_ik S_JL`` MPa of point law ``law`` at F (3,3), in closed form (``C``, ``Ci`` (3,3)
    scratch). With ``H = F C^-1 = F^-T`` the push-forward of the D's above is::

        neo-Hookean:  A = lam H_iJ H_kL + c2 (delta_ik C^-1_JL + H_iL H_kJ) + delta_ik S_JL
        SVK:          A = lam F_iJ F_kL + mu (F_iL F_kJ + (F F^T)_ik delta_JL) + delta_ik S_JL

    (``F Ci F^T = I`` removes one neo-Hookean term). Hex8 kernels call this per Gauss point,
    so that D is neither built nor stored for these laws; NaN where det F <= 0."""
    if law == NEO_HOOKEAN:
        c2 = neo_hookean_stress(F, lam, mu, S, C, Ci)
        for i in range(3):
            for J in range(3):
                C[i, J] = F[i, 0] * Ci[0, J] + F[i, 1] * Ci[1, J] + F[i, 2] * Ci[2, J]   # H
        for J in range(3):
            for L in range(3):
                Ci[J, L] = c2 * Ci[J, L] + S[J, L]
        _isotropic_push_forward(C, lam, c2, C, 0.0, Ci, A)
    else:
        svk_stress(F, lam, mu, S)
        for i in range(3):
            for k in range(3):
                C[i, k] = F[i, 0] * F[k, 0] + F[i, 1] * F[k, 1] + F[i, 2] * F[k, 2]   # F F^T
        _isotropic_push_forward(F, lam, mu, C, mu, S, A)


@njit(cache=True, fastmath=False, inline="always")
def _isotropic_push_forward(X, lam, c, Y, y, Z, A):
    """``A_iJkL = lam X_iJ X_kL + c X_iL X_kJ + y delta_JL Y_ik + delta_ik Z_JL`` (9,9), the
    form both laws' first elasticity tensors take; X, Y, Z (3,3)."""
    for r in range(9):
        i, J = r // 3, r % 3
        for col in range(r, 9):
            k, L = col // 3, col % 3
            v = lam * X[i, J] * X[k, L] + c * X[i, L] * X[k, J]
            if J == L:
                v += y * Y[i, k]
            if i == k:
                v += Z[J, L]
            A[r, col] = v
            A[col, r] = v


class IsotropicElastic(Material):
    """Shared parameter handling of the two isotropic laws; ``_points`` is the array kernel.
    Both are stateless, so they also offer their point law to the hex8 kernel:
    ``point_law`` (code of :func:`elastic_point_tangent`) and ``point_params = (lam, mu)``."""

    kind = "solid"
    params = ELASTIC_PARAMS

    def __init__(self, **values: Any):
        super().__init__(**values)
        self.lam, self.mu = lame_parameters(values)

    check = classmethod(lambda cls, values, error: check_moduli(values, error))

    def evaluate(self, F: np.ndarray, state: dict, ctx: PointContext):
        """S (P,3,3) MPa, D (P,3,3,3,3) MPa, unchanged (empty) state, for F (P,3,3)."""
        F = np.ascontiguousarray(F, dtype=np.float64)                      # (P,3,3)
        S = np.empty_like(F)                                               # (P,3,3)
        D = np.empty((len(F), 3, 3, 3, 3))                                 # (P,3,3,3,3)
        type(self)._points(F, self.lam, self.mu, S, D)
        return S, D, {}

    @property
    def point_params(self) -> tuple[float, float]:
        """(lambda, mu) MPa, the parameters of :func:`elastic_point_tangent`."""
        return self.lam, self.mu


class NeoHookean(IsotropicElastic):
    """Compressible neo-Hookean, ``Psi = mu/2 (I1-3) - mu ln J + lambda/2 (ln J)^2``."""

    name = "neo_hookean"
    _points = staticmethod(neo_hookean_points)
    point_law = NEO_HOOKEAN


class StVenantKirchhoff(IsotropicElastic):
    """St Venant-Kirchhoff, ``S = lambda tr(E) I + 2 mu E`` (the paper's C^E)."""

    name = "st_venant_kirchhoff"
    _points = staticmethod(svk_points)
    point_law = ST_VENANT_KIRCHHOFF
