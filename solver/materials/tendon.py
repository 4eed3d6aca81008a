"""Tendon (and ligament) truss laws: nominal stress P (MPa) as a function of stretch.

``tendon_linear``: ``P = E (lam - 1)`` in tension and compression (a linear elastic bar; also the
right law for stiff links).

``tendon_toe``: the exponential toe region of Thelen (2003, J. Biomech. Eng. 125:70-77, eq. 4)
written with the strain ``eps = lam - 1``, the toe strain ``eps_t`` and the toe curvature
``k`` (Thelen: ``k = 3``, ``eps_t = 0.609 eps_0`` with ``eps_0 = 0.033``, so ``eps_t ~ 0.02``)::

    P = 0                                                    eps <= 0   (slack: no compression)
    P = P_t (exp(k eps / eps_t) - 1) / (exp(k) - 1)          0 < eps <= eps_t
    P = P_t + E (eps - eps_t)                                eps > eps_t

with ``P_t = E eps_t (1 - exp(-k)) / k`` so that the slope is continuous at ``eps_t`` (it
equals ``E``, the modulus of the linear region). The slope at ``eps = 0+`` is
``E k / (exp(k) - 1)`` (0.157 E for k = 3). Units: E MPa, strains dimensionless.
"""

from __future__ import annotations

import numpy as np

from myomesh.solver.materials.base import Material, Param, PointContext


class TendonLinear(Material):
    """``P = E (lam - 1)``."""

    name = "tendon_linear"
    kind = "truss"
    params = (Param("E", "MPa", "Young's modulus", positive=True),)

    def evaluate(self, lam: np.ndarray, state: dict, ctx: PointContext):
        """Nominal stress (P,) MPa, dP/dlam (P,) MPa, no state."""
        lam = np.asarray(lam, dtype=np.float64)                            # (P,)
        E = self.values["E"]
        return E * (lam - 1.0), np.full(lam.shape, E), {}


class TendonToe(Material):
    """Thelen (2003) exponential toe region, linear above ``toe_strain``, slack below 0."""

    name = "tendon_toe"
    kind = "truss"
    params = (
        Param("E", "MPa", "modulus of the linear region", positive=True),
        Param("toe_strain", "1", "strain eps_t where the toe region ends", default=0.02,
              positive=True),
        Param("toe_curvature", "1", "toe curvature k", default=3.0, positive=True),
    )

    def evaluate(self, lam: np.ndarray, state: dict, ctx: PointContext):
        """Nominal stress (P,) MPa, dP/dlam (P,) MPa, no state."""
        E, eps_t, k = (self.values[n] for n in ("E", "toe_strain", "toe_curvature"))
        eps = np.asarray(lam, dtype=np.float64) - 1.0                      # (P,)
        p_t = E * eps_t * (1.0 - np.exp(-k)) / k
        scale = p_t / np.expm1(k)
        grow = np.exp(k * np.clip(eps, 0.0, eps_t) / eps_t)                # (P,)
        toe = eps <= eps_t                                                 # (P,)
        P = np.where(toe, scale * (grow - 1.0), p_t + E * (eps - eps_t))    # (P,)
        dP = np.where(toe, scale * k / eps_t * grow, E)                    # (P,)
        slack = eps <= 0.0                                                 # (P,)
        return np.where(slack, 0.0, P), np.where(slack, 0.0, dP), {}
