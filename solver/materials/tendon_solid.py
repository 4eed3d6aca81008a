"""A 3-D tendon or aponeurosis: the linear tendon law along the fibres in the muscle's matrix.

The solid counterpart of the ``tendon_linear`` truss (:mod:`solver.materials.tendon`), for the
tendinous parts of an imaged muscle label (the musculotendinous ends of the arm model's biceps,
pipelines/experiments/elbow/architecture.py). With the fibre stretch ``lam_f = sqrt(a0.C.a0)``
from the reference (imaged) posture, the nominal stress along the fibres is the truss law::

    P = E (lam_f - 1),   dP/dlam_f = E

and the shear-and-volume matrix of :mod:`solver.materials.muscle_matrix` (shear modulus ``mu``
across the fibres, ``2 mu`` along them, bulk modulus ``K``, nothing against a uniform fibre
stretch) adds the transverse response::

    S = S_m(C; a0) + (P / lam_f) a0 (x) a0
    D = D_m + (E / lam_f^2 - P / lam_f^3) a0 (x) a0 (x) a0 (x) a0

so a bar of it stretched along its fibres with free lateral faces carries exactly the truss
force ``E (lam - 1) A``. Units: MPa.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from myomesh.solver.materials.base import Material, Param, PointContext
from myomesh.solver.materials.muscle_matrix import (add_fibre_stress, fibre_stretch,
                                                    matrix_response, reference_fibre)


class TendonSolid(Material):
    """Linear tendon along a0 plus the muscle matrix across it."""

    name = "tendon_solid"
    kind = "solid"
    needs_fibre = True
    params = (
        Param("E", "MPa", "Young's modulus along the fibres", positive=True),
        Param("shear_modulus", "MPa", "shear modulus of the matrix across the fibres (twice "
              "it along them)", positive=True),
        Param("bulk_modulus", "MPa", "bulk modulus", positive=True),
    )

    def __init__(self, **values: Any):
        super().__init__(**values)
        self.E, self.mu, self.bulk = (values[k] for k in ("E", "shear_modulus", "bulk_modulus"))

    def evaluate(self, F: np.ndarray, state: dict, ctx: PointContext):
        """S (P,3,3), D (P,3,3,3,3) MPa and no state, for F (P,3,3)."""
        a0 = reference_fibre(self.name, ctx)                               # (P,3)
        lam_f = fibre_stretch(F, a0)                                       # (P,)
        S, D = matrix_response(F, a0, self.mu, self.bulk)                  # (P,3,3), (P,3,3,3,3)
        add_fibre_stress(S, D, a0, lam_f, self.E * (lam_f - 1.0), np.full_like(lam_f, self.E))
        return S, D, {}
