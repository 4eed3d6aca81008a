"""Muscle materials on the extended multi-fibre Hill law: a 3-D solid and a 1-D truss.

Both call :func:`solver.materials.hill.hill_update` (eqs. 4-8, 12) for the fibre stress and its
consistent tangent, and add the connective tissue as eq. (10) in 1-D, as ``myomesh fiber``
does.

Stretch convention (NOTES.md, "Large deformation"). The mesh is built in the imaged posture; the
fibre stretch relative to the reference (imaged) configuration is ``lam_f = sqrt(a0.C.a0)``
(``l / L`` for a truss). The sarcomeres see ``lam_p = prestretch * lam_f`` (``prestretch``,
lam0: fibre stretch of the imaged posture relative to optimal length; default 1): the Hill law
and Gordon's curve are evaluated at ``lam_p``. ``prestretch`` is one number for the material
or ``mesh``: each element's own, ``lam0 = L_f / L_opt`` from its traced fibre length in the
imaged posture (the mesh cell data ``prestretch``, docs/deck.md), at each of its points; every
formula below then holds point by point with that point's lam0. The connective tissue (eq. 9)
is stress-free in the imaged posture, as every image-based model takes its reference: its
stretch is ``lam_f``. (With
``prestretch = 1``, as in ``myomesh fiber``, the two stretches coincide.)

Cross-sections. The solver's stresses are nominal, per *reference* (imaged) cross-section
``A_ref``, so that the fibre force is ``P A_ref`` and the power per reference volume is
``P d(lam_f)``. The Hill law's stresses (sigma0, the series stresses ``sigma_s``, the passive
tension's scale ``phi sigma0``) are per cross-section *at optimal length*, as specific tension
is defined and as the PCSA ``V / L_opt`` counts it. A fascicle of volume ``V`` and imaged length
``L_f = lam0 L_opt`` has ``A_ref = V / L_f = A_opt / lam0``, so its Hill stress enters the
nominal stress times lam0, and a fibre at optimal length pulls ``sigma0 A_opt``. Along the
fibres both materials carry eq. (10) in 1-D (:func:`~solver.materials.hill.total_fibre_stress`),
with its tangent eq. (14)::

    P = (1 - phi) E_E (lam_f - 1) + phi lam0 P_f(lam_p),     P_f = sum_i phi^i sigma_s^i
    dP/dlam_f = (1 - phi) E_E + phi lam0^2 dP_f/dlam_p

with ``dP_f/dlam_p`` the consistent Hill tangent of eqs. (12)-(13) (one lam0 from the cross-
section, one from ``lam_p = lam0 lam_f``).

1-D ``hill_truss``: the nominal axial stress is ``P``, its tangent ``dP/dlam_f``.

3-D ``hill_muscle`` (eqs. 10, 13, 14 in a total-Lagrangian setting)::

    S = S_m(C; a0) + (r (P + P_t) / lam_f) a0 (x) a0
    D = D_m + r ((dP + dP_t)/dlam_f / lam_f^2 - (P + P_t) / lam_f^3) a0 (x) a0 (x) a0 (x) a0

so along the fibres the solid carries the 1-D law of ``hill_truss`` (a uniaxial test with free
lateral faces reproduces it exactly), scaled by ``r = fibre_fraction`` (default 1), the volume
fraction of the element that fascicles fill (a thick section of a fusiform muscle holds the same
fascicles as its thinnest one, pipelines/experiments/elbow/architecture.py, and the rest of it
is matrix), plus
``P_t``, a passive fibre stress in tension only (:func:`passive_tension`: Thelen's 2003
passive force-length curve, OpenSim's ``Thelen2003Muscle``, scaled by ``passive_stress``,
default 0): titin and the connective tissue resist a stretched fibre, not a shortened one. It
also keeps the fibres stable where they lengthen on the descending limb of Gordon's curve,
whose slope, ``-1.5 phi sigma0`` per unit sarcomere stretch, a 3-D body otherwise localises
on: the passive slope exceeds it from ``l ~ 1.37`` on (with ``passive_stress = phi sigma0``).

``S_m, D_m`` is the connective matrix of :mod:`solver.materials.muscle_matrix`: shear modulus
``shear_modulus`` across the fibres (twice it along them) and bulk modulus ``bulk_modulus``,
with no stiffness against a uniform fibre stretch. The paper gives the transverse directions the
modulus E_E; a continuum at large strain needs a shear and a bulk modulus instead, and a matrix
that is isotropic in fibre compression takes the active force away from a shortening muscle
(docs/validation.md).

``volume_stabilisation`` (MPa) is not part of the point law: an ``fbar`` hex adds it as a
volume term at each Gauss point (solver/elements/hex8.py).

State per point: ``sigma_s`` (P, M) series stress per fibre type (MPa) and ``lam_p`` (P,) the
sarcomere stretch (lam0 in the imaged posture, F = I), both at the start of the step;
``evaluate`` returns their trial values. With ``gordon_at: fascicle`` also ``lam_fascicle``
(P,), the start-of-step stretch smoothed along the fibres, which the solver sets after each
converged increment (solver/fascicle_stretch.py) and the step keeps.
Fibre-type fractions come per point from the mesh (``ctx.fractions``) or, without mesh data,
from the ``fraction`` of each entry of ``fibre_types``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from myomesh.configio import Section
from myomesh.errors import ConfigError, SolverError
from myomesh.solver.fascicle_stretch import STATE as FASCICLE_STATE, takes_fascicle
from myomesh.solver.fiber_history import read_fibre_type as read_fibre_type_entry, read_gordon
from myomesh.solver.materials.base import FROM_MESH, ErrorFactory, Material, Param, PointContext
from myomesh.solver.materials.muscle_matrix import (add_fibre_stress, fibre_stretch,
                                                    matrix_response, reference_fibre)
from myomesh.solver.materials.hill import (DEFAULT_GORDON, GORDON_AT, GORDON_AT_DEFAULT,
                                           GORDON_AT_SOLID, HillMuscle, hill_update,
                                           total_fibre_stress, total_fibre_tangent)

HILL_PARAMS = (
    Param("phi", "1", "active volume fraction phi (eq. 10)", minimum=0.0, maximum=1.0),
    Param("E_E", "MPa", "connective-tissue Young's modulus E_E", positive=True),
    Param("prestretch", "1", "fibre stretch lam0 of the reference (imaged) posture relative to "
          "optimal length: one number, or 'mesh' for each element's own (the mesh cell data "
          "'prestretch', e.g. traced fibre length / optimal fibre length)", default=1.0,
          positive=True, kind="field"),
    Param("fibre_types", "-", "list of fibre types: name, fraction (the type's share of the "
          "fibre cross-section), library or sigma0 (MPa, the fibres' specific tension: the "
          "muscle's maximal isometric stress is phi sum fraction sigma0), lambda_dot_m0 (1/s), "
          "c, alpha, beta (MPa), as in docs/fiber.md", kind="list"),
    Param("gordon", "-", "Gordon force-length table [[stretch, tension], ...] for every type "
          "(default NOTES.md)", optional=True, kind="list"),
    Param("gordon_at", "-", "stretch at which eq. (4) takes Gordon's curve: step_start (the "
          "paper's, explicit) or step_end (implicit, dg/dlam in the tangent)",
          default=GORDON_AT_DEFAULT, kind="choice", choices=GORDON_AT),
)


def read_fibre_types(values: dict[str, Any], error: ErrorFactory) -> tuple[HillMuscle, np.ndarray]:
    """The :class:`HillMuscle` and default fractions (M,) from validated Hill parameters.

    Fibre-type entries use the ``myomesh fiber`` keys (``solver.fiber_history``), so one
    description of a fibre type serves both the 1-D tool and the finite-element materials.
    """
    try:
        root = Section({"fibre_types": values["fibre_types"]} | (
            {"gordon": values["gordon"]} if values.get("gordon") is not None else {}), None)
        gordon = read_gordon(root) if root.has("gordon") else DEFAULT_GORDON
        types, fractions = [], []
        for i, entry in enumerate(root.list("fibre_types")):
            if not isinstance(entry, Section):
                raise root.error("fibre_types", f"item [{i}] must be a mapping, found {entry!r}")
            ft, fraction = read_fibre_type_entry(entry, gordon)
            types.append(ft)
            fractions.append(fraction)
        muscle = HillMuscle(tuple(types), phi=values["phi"], E_E=values["E_E"],
                            gordon_at=values["gordon_at"])
    except ConfigError as exc:
        raise error(str(exc)) from None
    fractions = np.array(fractions)                                        # (M,)
    if abs(fractions.sum() - 1.0) > 1e-9:
        raise error(f"fibre_types: fractions must sum to 1 (eq. 11), found {fractions.sum():.12g}")
    return muscle, fractions


class HillMaterial(Material):
    """Parameters and state shared by the 3-D and 1-D Hill materials."""

    params = HILL_PARAMS

    def __init__(self, **values: Any):
        super().__init__(**values)
        self.muscle, self.default_fractions = read_fibre_types(
            values, lambda m: ConfigError(m, where="fibre_types"))
        self.phi = values["phi"]
        self.prestretch = values["prestretch"]

    @classmethod
    def check(cls, values: dict[str, Any], error: ErrorFactory) -> None:
        read_fibre_types(values, error)

    @property
    def type_names(self) -> tuple[str, ...]:
        return tuple(ft.name for ft in self.muscle.fibre_types)

    def lam0(self, ctx: PointContext | None, n_points: int) -> np.ndarray:
        """The prestretch lam0 (P,) of each point: the material's number, or with
        ``prestretch: mesh`` the values the block took from the mesh (``ctx.field``)."""
        if self.prestretch != FROM_MESH:
            return np.full(n_points, float(self.prestretch))
        values = None if ctx is None else ctx.field.get("prestretch")
        if values is None or np.shape(values) != (n_points,):
            raise SolverError(f"material {self.name!r} has prestretch: {FROM_MESH} but its "
                              f"elements carry no per-point prestretch of shape ({n_points},) "
                              "(mesh cell data 'prestretch')")
        return np.asarray(values, dtype=np.float64)

    def initial_state(self, n_points: int, n_types: int,
                      ctx: PointContext | None = None) -> dict[str, np.ndarray]:
        """``sigma_s`` (P,M) zero series stress, ``lam_p`` (P,) = lam0 (F = I); a solid with
        ``gordon_at: fascicle`` also ``lam_fascicle`` (P,) = lam0 (the solver sets it to the
        fascicle means)."""
        state = {"sigma_s": np.zeros((n_points, len(self.type_names))),
                 "lam_p": self.lam0(ctx, n_points).copy()}
        if takes_fascicle(self):
            state[FASCICLE_STATE] = state["lam_p"].copy()
        return state

    def fractions(self, ctx: PointContext, n_points: int) -> np.ndarray:
        """Per-point fractions (P,M): the mesh's, else the defaults of ``fibre_types``."""
        if ctx.fractions is None:
            return np.broadcast_to(self.default_fractions, (n_points, len(self.type_names)))
        if ctx.fractions.shape != (n_points, len(self.type_names)):
            raise SolverError(f"material {self.name!r} has {len(self.type_names)} fibre types "
                              f"{self.type_names} but the elements carry fractions of shape "
                              f"{ctx.fractions.shape}")
        return ctx.fractions

    def series_sum(self, state: dict, ctx: PointContext) -> np.ndarray:
        """``P_f = sum_i phi^i sigma_s^i`` (P,) MPa of a converged state (not times phi)."""
        sigma_s = state["sigma_s"]                                          # (P,M)
        return np.einsum("pm,pm->p", self.fractions(ctx, len(sigma_s)), sigma_s)

    def active_outputs(self, state: dict, ctx: PointContext) -> dict[str, np.ndarray]:
        """``active_stress`` = lam0 phi sum_i phi^i sigma_s^i (P,), nominal (per reference
        cross-section, module docstring), and ``series_stress:<type>`` sigma_s (per optimal
        cross-section)."""
        sigma_s = state["sigma_s"]                                          # (P,M)
        out = {"active_stress": self.lam0(ctx, len(sigma_s)) * self.phi
               * self.series_sum(state, ctx)}
        for m, name in enumerate(self.type_names):
            out[f"series_stress:{name}"] = sigma_s[:, m].copy()
        return out

    def update(self, lam_p: np.ndarray, state: dict, ctx: PointContext):
        """Hill update from the committed state to fibre stretch ``lam_p`` (P,); Gordon's
        curve at the state's ``lam_fascicle`` where it has one (``gordon_at: fascicle``,
        solver/fascicle_stretch.py), which the step keeps."""
        lam_g = state.get(FASCICLE_STATE)
        up = hill_update(self.muscle, state["lam_p"], lam_p, ctx.dt, ctx.activation,
                         state["sigma_s"], self.fractions(ctx, len(lam_p)), lam_gordon=lam_g)
        new = {"sigma_s": up.sigma_s, "lam_p": lam_p}
        return up, new if lam_g is None else new | {FASCICLE_STATE: lam_g}


def passive_tension(lam_f: np.ndarray, prestretch, stress: float, shape: float,
                    strain: float) -> tuple[np.ndarray, np.ndarray]:
    """Passive fibre stress ``P_t`` (P,) MPa and ``dP_t/dlam_f`` (P,) at fibre stretch
    ``lam_f`` (P,) from the imaged posture and prestretch lam0 ``prestretch`` (a number or
    (P,)): Thelen's (2003) passive force-length curve at the
    sarcomere stretch ``l = prestretch lam_f``, of ``stress`` times its value, less its value in
    the imaged posture (which the unmodelled tissues hold there), in fibre tension only::

        F_PE(l) = (exp(shape (l - 1) / strain) - 1) / (exp(shape) - 1)     l > 1, else 0
        P_t = prestretch stress (F_PE(prestretch lam_f) - F_PE(prestretch))     lam_f > 1, else 0

    ``shape`` (Thelen's k_PE = 4) and ``strain`` (his epsilon_0 = 0.6, the fibre strain beyond
    optimal length where the passive force equals the maximal isometric one). ``stress`` is per
    cross-section at optimal length, hence the factor ``prestretch`` (module docstring).
    """
    lam_f = np.asarray(lam_f, dtype=np.float64)                            # (P,)
    prestretch = np.asarray(prestretch, dtype=np.float64)                  # () or (P,)

    def curve(l):
        x = np.maximum(l - 1.0, 0.0)
        return np.expm1(shape * x / strain) / np.expm1(shape), \
            np.where(l > 1.0, shape / strain * np.exp(shape * x / strain) / np.expm1(shape), 0.0)

    f, df = curve(prestretch * lam_f)                                      # (P,), (P,)
    f0 = curve(prestretch)[0]                                              # () or (P,)
    pulled = lam_f > 1.0
    return np.where(pulled, prestretch * stress * (f - f0), 0.0), \
        np.where(pulled, prestretch**2 * stress * df, 0.0)


class HillMuscleSolid(HillMaterial):
    """3-D Hill muscle: the 1-D law along a0 plus a shear-and-volume connective matrix."""

    name = "hill_muscle"
    kind = "solid"
    needs_fibre = True
    params = tuple(p if p.name != "gordon_at" else replace(
        p, choices=GORDON_AT_SOLID, doc=p.doc + ", or fascicle (the ascending limb at the "
        "point's stretch, the descending limb at the start-of-step stretch smoothed along "
        "the fibres over fascicle_length_mm: solver/fascicle_stretch.py)") for p in HILL_PARAMS) + (
        Param("shear_modulus", "MPa", "shear modulus of the connective matrix across the "
              "fibres (twice it along them)", positive=True),
        Param("bulk_modulus", "MPa", "bulk modulus of the muscle (nearly incompressible: "
              "many times the fibre stress)", positive=True),
        Param("passive_stress", "MPa", "scale of the passive fibre stress (Thelen's passive "
              "force-length curve times it: phi sigma0 for the maximal isometric stress), in "
              "fibre tension only (titin, connective tissue)", default=0.0, minimum=0.0),
        Param("passive_shape", "1", "exponential shape factor k_PE of the passive curve",
              default=4.0, positive=True),
        Param("passive_strain", "1", "fibre strain beyond optimal length at which the passive "
              "force equals passive_stress (epsilon_0)", default=0.6, positive=True),
        Param("volume_stabilisation", "MPa", "bulk modulus k_s of a volume term k_s/2 (ln J)^2 "
              "at each Gauss point of an fbar hex, on top of bulk_modulus on the element's mean "
              "dilatation: it holds the Gauss points' det F, which the mean-dilatation element "
              "leaves to the shear modulus alone (0: none; ignored by standard hexes)",
              default=0.0, minimum=0.0),
        Param("fascicle_length_mm", "mm", "length l over which gordon_at: fascicle smooths "
              "the sarcomere stretch along the fibres (solver/fascicle_stretch.py)",
              default=100.0, positive=True),
        Param("fibre_fraction", "1", "volume fraction r of the element filled by fascicles "
              "(fibres with their connective tissue); the rest is matrix only: the fibre "
              "stress r (P + P_t)", default=1.0, minimum=0.0, maximum=1.0),
    )

    def __init__(self, **values: Any):
        super().__init__(**values)
        self.mu = values["shear_modulus"]
        self.bulk = values["bulk_modulus"]
        self.passive = (values["passive_stress"], values["passive_shape"],
                        values["passive_strain"])
        self.r = values["fibre_fraction"]
        self.volume_stabilisation = values["volume_stabilisation"]
        self.fascicle_length = values["fascicle_length_mm"]

    def _fibre_stress(self, lam_f: np.ndarray, lam0: np.ndarray, stress_active: np.ndarray):
        """Nominal fibre stress ``r (P + P_t)`` (P,) MPa of the 1-D law with the passive
        tension, and ``r dP_t/dlam_f`` (P,), at fibre stretch ``lam_f`` (P,), prestretch
        ``lam0`` (P,) and series sum (P,) per optimal cross-section."""
        P_t, dP_t = passive_tension(lam_f, lam0, *self.passive)            # (P,), (P,)
        P = total_fibre_stress(self.muscle, lam_f, lam0 * stress_active)[0]
        return self.r * (P + P_t), self.r * dP_t

    def evaluate(self, F: np.ndarray, state: dict, ctx: PointContext):
        """S (P,3,3), D (P,3,3,3,3) MPa and the trial state, for F (P,3,3)."""
        a0 = reference_fibre(self.name, ctx)                               # (P,3)
        lam_f = fibre_stretch(F, a0)                                       # (P,)
        lam0 = self.lam0(ctx, len(lam_f))                                  # (P,)
        up, new_state = self.update(lam0 * lam_f, state, ctx)
        S, D = matrix_response(F, a0, self.mu, self.bulk)                  # (P,3,3), (P,3,3,3,3)
        P, dP_t = self._fibre_stress(lam_f, lam0, up.stress_active)        # (P,), (P,)
        dP = self.r * total_fibre_tangent(self.muscle, lam0**2 * up.dstress_active_dlam) + dP_t
        add_fibre_stress(S, D, a0, lam_f, P, dP)
        return S, D, new_state

    def stress(self, F: np.ndarray, state: dict, ctx: PointContext) -> np.ndarray:
        """S (P,3,3) at the converged state (no Hill update)."""
        a0 = reference_fibre(self.name, ctx)                               # (P,3)
        lam_f = fibre_stretch(F, a0)                                       # (P,)
        S, _ = matrix_response(F, a0, self.mu, self.bulk, tangent=False)    # (P,3,3)
        P = self._fibre_stress(lam_f, self.lam0(ctx, len(lam_f)),
                               self.series_sum(state, ctx))[0]             # (P,)
        add_fibre_stress(S, None, a0, lam_f, P)
        return S

    def point_outputs(self, F: np.ndarray, state: dict, ctx: PointContext) -> dict:
        out = self.active_outputs(state, ctx)
        out["active_stress"] *= self.r
        return out


class HillTruss(HillMaterial):
    """1-D Hill truss: eq. (10) in 1-D on the same law as ``myomesh fiber``."""

    name = "hill_truss"
    kind = "truss"

    def evaluate(self, lam: np.ndarray, state: dict, ctx: PointContext):
        """Nominal stress (P,) MPa, dP/dlam (P,) MPa and the trial state, for lam = l/L (P,)."""
        lam = np.asarray(lam, dtype=np.float64)                            # (P,)
        lam0 = self.lam0(ctx, len(lam))                                    # (P,)
        up, new_state = self.update(lam0 * lam, state, ctx)
        total, _ = total_fibre_stress(self.muscle, lam, lam0 * up.stress_active)
        return total, total_fibre_tangent(self.muscle, lam0**2 * up.dstress_active_dlam), \
            new_state

    def stress(self, lam: np.ndarray, state: dict, ctx: PointContext) -> np.ndarray:
        """Nominal stress (P,) at the converged state (no Hill update)."""
        lam = np.asarray(lam, dtype=np.float64)                            # (P,)
        return total_fibre_stress(self.muscle, lam,
                                  self.lam0(ctx, len(lam)) * self.series_sum(state, ctx))[0]

    def point_outputs(self, lam: np.ndarray, state: dict, ctx: PointContext) -> dict:
        return self.active_outputs(state, ctx)
