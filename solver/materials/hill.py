r"""The extended multi-fibre Hill law (Stojanovic & Kojic, paper §2, eqs. 1–14).

Units: stretch 1, time s, stress MPa (nominal: force per undeformed fibre cross-section).

A muscle point is ``M`` fibre types in parallel, each a contractile element (CE) in series with
a series elastic element (SE), and all of them in parallel with the connective tissue (PEE).

Equations (numbers as in the paper)
-----------------------------------
(1)  Hill:  (v + b)(S + a) = b (S0 + a)
(2)  dimensionless:  S/S0 = (1 − v/v0) / (1 + c v/v0),   v0 = b S0 / a,   c = S0 / a
(3)  SE:  S = (S* + β) exp(α (λ − λ*)) − β
(4)  CE, per type i, with the CE stretch increment Δλ_m (lengthening positive):
         σ_m = σ0 α_a (1 + Δλ_m/Δλ_m0) / (1 − c Δλ_m/Δλ_m0)
     σ0 = σ0^i · g(λ_g): the fibre-type maximum times Gordon's curve at λ_g, chosen by
     :attr:`HillMuscle.gordon_at`: ``step_start`` (the default) takes the stretch at the start
     of the step, λ_g = ^tλ_p (the paper's ^tσ0; explicit in g, so σ0 does not depend on
     ^{t+Δt}λ_p); ``step_end`` takes λ_g = ^{t+Δt}λ_p (implicit Euler in g as well, the
     continuous model of NOTES.md, whose σ0 is g at the current stretch), and its tangent
     carries dg/dλ (below). A 3-D muscle may also take ``fascicle``:
         g = g(min(^{t+Δt}λ_p, λ_rise)) g(max(λ_g, λ_rise)) / g(λ_rise)
     with λ_g here the start-of-step stretch smoothed along the fibres
     (solver/fascicle_stretch.py) and λ_rise the stretch of the curve's first maximum: the
     ascending limb at the point's own stretch (implicit, its dg/dλ in the tangent as with
     step_end), the descending limb at its fascicle's. Where λ_g = ^{t+Δt}λ_p (a uniform
     fibre held still) it is g(λ_p).
(5)  Δλ_m0 = Δt λ̇_m0
(6)  SE increment:  σ_s = (^tσ_s + β) exp(α Δλ_s) − β
(7)  σ_m = σ_s with Δλ_m = a1 − k Δλ_s (k = 1, all stretches share one reference length):
         f(Δλ_s) = (a2 + a3 Δλ_s) exp(α Δλ_s) + a4 Δλ_s + a5 = 0
(8)  a1 = Δλ_p,  a2 = (^tσ_s + β)(1 − a1 c/Δλ_m0),  a3 = (^tσ_s + β) k c/Δλ_m0,
     a4 = k (σ0 α_a − β c)/Δλ_m0            (corrected, NOTES.md; the printed k σ0/Δλ_m0 is wrong),
     a5 = −σ0 α_a − β − a1 (σ0 α_a − β c)/Δλ_m0
(9)  σ^E = C^E e   (connective tissue; in 1-D here σ^E = E_E (λ − 1))
(10) σ = (1 − φ) σ^E + φ Σ_i φ^i σ_s^i
(11) Σ_i φ^i = 1
(12) ∂σ_s/∂λ_p = α (^tσ_s + β) exp(α Δλ_s) ∂Δλ_s/∂λ_p
(13) E_1^a = Σ_i φ^i ∂σ_s^i/∂e_1 = λ_p Σ_i φ^i ∂σ_s^i/∂λ_p
(14) E_1 = (1 − φ) E_E + φ E_1^a

Derivation of (7)–(8) and of the tangent
----------------------------------------
Write x = Δλ_m/Δλ_m0 (the CE rate as a fraction of its maximum) and A = σ0 α_a. Multiplying
σ_s(Δλ_s) = σ_m(x) by (1 − c x) > 0 and substituting x = (a1 − Δλ_s)/Δλ_m0 gives (7): the
exponential term carries (^tσ_s + β)(1 − c x) = a2 + a3 Δλ_s; −β(1 − c x) − A(1 + x) is linear in
Δλ_s with slope (A − β c)/Δλ_m0 = a4 and intercept a5. Eq. (4) inverts to x = (s − 1)/(1 + c s)
with s = σ/A, so eqs. (4)–(6) are implicit Euler on the continuous model of NOTES.md
(dL/dt = λ̇_p − λ̇_m0 x, σ_s = β(exp(α L) − 1)), first order in Δt.

The kernel solves the same equation in the unknown σ = ^{t+Δt}σ_s, as the residual
    R(σ) = σ − A F(x(σ)),        x(σ) = (a1 − Δλ_s(σ))/Δλ_m0,
    Δλ_s(σ) = ln(1 + (σ − ^tσ_s)/(^tσ_s + β))/α
(eq. 6 inverted; F(x) = (1 + x)/(1 − c x) is eq. 4 / A), which is strictly increasing in σ, so
its root is unique. Differentiating R = 0 in a1 = Δλ_p at fixed state: with
k_s = α(σ_s + β) (the SE stiffness, eq. 12) and k_m = A F'(x)/Δλ_m0 (the CE's incremental
stiffness),
    ∂Δλ_s/∂λ_p = k_m/(k_s + k_m),      ∂σ_s/∂λ_p = k_s k_m/(k_s + k_m),
the two elements in series. This is the consistent tangent of the discrete update with g at
the start of the step. With g at the end of the step, A = σ0 α_a g(λ_p) depends on λ_p too:
differentiating R = 0 adds ∂A/∂λ_p F = σ_s g'/g (σ_s = A F at the root) to the CE's pull, so

    ∂σ_s/∂λ_p = k_s (k_m + σ_s g'/g)/(k_s + k_m)
              = k_s k_m/(k_s + k_m) + σ_s (g'/g)(1 − (k_s k_m/(k_s + k_m))/k_s),

the step-start tangent plus a term computed from the solve's σ_s and tangent. g is piecewise
linear, so g' is its segment's slope (the left one at a breakpoint); where g = 0 the rules give
σ_s = 0 and the term is 0. On the descending limb g' < 0 and the tangent is smaller (it can be
negative: the fibre softens as it lengthens, as real muscle does there).

The bracketed, safeguarded solve (NOTES.md, "which root")
---------------------------------------------------------
The physical root keeps −1 ≤ x (x = −1 is shortening at maximum speed, σ_m = 0) and, with the
eccentric rule below, σ_m < F_max A. So the root lies in the stress bracket [0, F_max A]:
R(0) = −A F(x(0)) ≤ 0 because x(0) ≥ −1 outside the slack rule, and R(F_max A) > 0. (An
iterate with x < −1 continues eq. (4) with F < 0, which keeps R increasing; it is never a
root.) The unknown is the stress, not the CE rate: the SE's exponential then never has to be
evaluated far from the root. The earlier kernel iterated on x in [−1, x_hi]; from σ_s = 0 its
first iterates lay near x = −1, where (^tσ_s + β) exp(α(Δλ_p + Δλ_m0)) overflows once
α Δλ_m0 ≳ 700 (type IIx at Δt = 0.5 s), and it returned σ_s = inf with a NaN tangent. In σ
the SE stress is also resolved to rounding for any Δt (in x, one ulp moved σ_s by α Δλ_m0 ulps).

Iteration 0 evaluates at the state σ = ^tσ_s, where Δλ_s = 0 costs no logarithm (and which is
the root of an isometric steady state). Where σ ≤ F_knee A (below the eccentric knee) the
residual evaluated is the compliance form, the stretch increments of SE and CE at stress σ less
the imposed one,
    G(σ) = Δλ_s(σ) + Δλ_m0 X(σ/A) − Δλ_p,   X(s) = F⁻¹(s) = (s − 1)/(1 + c s)   (eq. 4 inverted),
which has the sign of R, and is increasing and concave (both terms are). Its logarithm and its
division are independent of each other, where R's division needs the logarithm's result, so
an evaluation's dependency chain is a division shorter. The stress residual is
|σ_s − σ_m| = A |G|/(Δλ_m0 X'(s)) to first order, and the stopping test below applies to it.
Above the knee R itself is evaluated (its F is flat there; X has a logarithmic pole at F_max).
Each evaluation tightens the bracket by the sign of the residual and is followed by a Halley
step (the second derivative is free once the first is known; cubic convergence), or a Newton
step where Halley's denominator is not positive, taken as the relative increment
u = Δσ/(σ + β), so Δλ_s is updated by ln(1 + u)/α (a series for |u| < 0.3, log1p otherwise).
A step that would leave the bracket, or that fails to halve the step before last (slow
progress where the residual is flat), is replaced by bisection (the rule of Numerical Recipes'
rtsafe). It stops when |σ_s − σ_m| ≤ 1e-13 (σ_s + σ_m) (plus a few ulps of the terms of σ_m),
or when the bracket has shrunk to rounding, so σ_m = σ_s holds to far better than 1e-10
relative. Below the knee a step is also accepted without an evaluation at its end when even a
Newton step's remainder there, G''(σ) Δσ²/2 (the next term of G's Taylor series; Halley's
remainder is of third order and smaller still), is at most 1 % of that tolerance: the
tangent at the new σ needs no Δλ_s (k_m = A F'(X(s))/Δλ_m0 = A (1 + c s)²/((1 + c) Δλ_m0)),
so the evaluation that would only confirm convergence is saved. The kernel solves two points'
solves of one fibre type in lockstep: their dependency chains (divisions, the logarithm) then
overlap in the CPU: ~1.5x faster than one at a time.

Explicit rules
--------------
* **Slack rule.** If even a CE shortening at maximum speed (x = −1) would leave the SE below its
  slack length (σ_s(a1 + Δλ_m0) ≤ 0), the fibre is shortening faster than its CE can follow: it
  goes slack, σ_s = 0, and the tangent is 0. The state is then σ_s = 0 (SE at slack length):
  any slack beyond that is taken up by the CE at once, so no slack length is remembered.
* **Eccentric rule.** Eq. (4) is used exactly wherever it gives F ≤ F_knee = 1.5 (i.e. for
  x ≤ x_knee = (F_knee − 1)/(1 + c F_knee)). Beyond it, where eq. (4) would exceed 1.5 σ0 g α_a
  and grow without bound toward x = 1/c, it is replaced by a C¹ exponential saturation to
  F_max = 1.8 (lengthening muscle saturates at about 1.5–1.8 σ0, NOTES.md; Katz 1939):
      F(x) = F_max − (F_max − F_knee) exp(−κ (x − x_knee)),   κ = F'(x_knee)/(F_max − F_knee),
      F'(x_knee) = (1 + c F_knee)²/(1 + c),
  which matches eq. (4) in value and slope at the knee, increases monotonically and stays below
  F_max, so the CE can lengthen at any rate.
* **Zero activation** (α_a = 0, or g(^tλ_p) = 0 outside Gordon's curve). The CE carries no
  force, so the target σ_m is 0 and the SE relaxes to its slack length within the step:
  σ_s = 0, tangent 0. This is the limit A → 0 of the rules above (σ_s ≤ F_max A).

Public interface
----------------
:class:`GordonCurve`, :data:`DEFAULT_GORDON`, :data:`GORDON_AT` (:data:`GORDON_AT_DEFAULT`),
:class:`FibreType`, :class:`HillMuscle`,
:func:`hill_update` → :class:`HillUpdate`, :func:`total_fibre_stress`,
:func:`total_fibre_tangent`, :func:`force_velocity` (F and dF/dx of the CE law with the
eccentric rule), and the constants :data:`ECCENTRIC_KNEE`, :data:`ECCENTRIC_MAX`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit, prange

from myomesh.errors import ConfigError, ConvergenceError, SolverError

ECCENTRIC_KNEE = 1.5  # F above which eq. (4) is replaced (issue: only where it exceeds 1.5)
ECCENTRIC_MAX = 1.8   # saturation of the lengthening force, in units of σ0 g α_a
_NEWTON_RTOL = 1e-13  # |σ_s − σ_m| / (σ_s + σ_m) at convergence
_NEWTON_MAX_ITER = 200  # bisection alone needs < 120 halvings of any float64 bracket
_ACCEPT_FRACTION = 0.01  # a step is accepted unevaluated if its predicted residual is ≤ 1 % of tol
_EPS = np.finfo(np.float64).eps


# -- Gordon's force–length curve ----------------------------------------------------------------
@dataclass(frozen=True)
class GordonCurve:
    """Piecewise-linear relative isometric tension g(λ) against fibre stretch λ (Gordon 1966).

    ``stretch`` strictly increasing (≥ 2 points, > 0), ``tension`` ≥ 0, dimensionless. Outside
    the table g takes the end values (the default table ends at 0 on both sides).
    """

    stretch: tuple[float, ...]
    tension: tuple[float, ...]

    def __post_init__(self):
        s = np.asarray(self.stretch, dtype=float)  # (K,)
        g = np.asarray(self.tension, dtype=float)  # (K,)
        if s.ndim != 1 or s.shape != g.shape or s.size < 2:
            raise ConfigError(f"needs at least 2 [stretch, tension] pairs of equal count, found "
                              f"{s.size} stretches and {g.size} tensions", where="gordon")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(g))):
            raise ConfigError("stretches and tensions must be finite", where="gordon")
        if s[0] <= 0 or np.any(np.diff(s) <= 0):
            raise ConfigError(f"stretches must be > 0 and strictly increasing, found {s.tolist()}",
                              where="gordon")
        if np.any(g < 0):
            raise ConfigError(f"tensions must be >= 0, found {g.tolist()}", where="gordon")
        object.__setattr__(self, "stretch", tuple(float(v) for v in s))
        object.__setattr__(self, "tension", tuple(float(v) for v in g))

    def __call__(self, lam: np.ndarray) -> np.ndarray:
        """g(λ): (N,) stretch → (N,) relative tension."""
        return np.interp(lam, self.stretch, self.tension)

    def slope(self, lam: np.ndarray) -> np.ndarray:
        """dg/dλ: (N,) → (N,); right-sided at breakpoints, 0 outside the table."""
        s = np.asarray(self.stretch)  # (K,)
        g = np.asarray(self.tension)  # (K,)
        seg_slope = np.diff(g) / np.diff(s)  # (K-1,)
        seg = np.searchsorted(s, lam, side="right") - 1  # (N,)
        inside = (seg >= 0) & (seg < s.size - 1)  # (N,)
        return np.where(inside, seg_slope[np.clip(seg, 0, s.size - 2)], 0.0)


GORDON_AT = ("step_start", "step_end")  # where g is evaluated in eq. (4): ^tλ_p or ^{t+Δt}λ_p
# a 3-D muscle's choices: also its stretch smoothed along the fibres (solver/fascicle_stretch.py)
FASCICLE = "fascicle"
GORDON_AT_SOLID = GORDON_AT + (FASCICLE,)
GORDON_AT_DEFAULT = "step_start"  # the paper's ^tσ0


_SARCOMERE_UM = (1.27, 1.67, 2.00, 2.25, 3.65)  # Gordon, Huxley & Julian 1966 (NOTES.md)
_REFERENCE_SARCOMERE_UM = 2.1  # λ = 1 at the plateau centre
DEFAULT_GORDON = GordonCurve(
    stretch=tuple(sl / _REFERENCE_SARCOMERE_UM for sl in _SARCOMERE_UM),
    tension=(0.0, 0.87, 1.0, 1.0, 0.0),
)


# -- parameters -----------------------------------------------------------------------------------
def _require_positive(field: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value <= 0:
        raise ConfigError(f"must be a finite number > 0, found {value!r}", where=field)


@dataclass(frozen=True)
class FibreType:
    """One fibre type: CE (eqs. 2, 4, 5) and SE (eqs. 3, 6) parameters.

    sigma0         specific tension: maximum isometric nominal stress of the fibres at optimal
                   length, per unit fibre cross-section (the muscle's is phi times it), MPa
    lambda_dot_m0  maximum shortening stretch rate of the CE, 1/s
    c              Hill curvature S0/a, dimensionless
    alpha          SE exponent α, per unit stretch (dimensionless)
    beta           SE stress parameter β, MPa
    gordon         force–length curve g(λ)
    Invalid values raise :class:`ConfigError` whose ``where`` is the field name.
    """

    name: str
    sigma0: float
    lambda_dot_m0: float
    c: float
    alpha: float
    beta: float
    gordon: GordonCurve = DEFAULT_GORDON

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"expected a non-empty string, found {self.name!r}", where="name")
        for field in ("sigma0", "lambda_dot_m0", "c", "alpha", "beta"):
            _require_positive(field, getattr(self, field))


@dataclass(frozen=True)
class HillMuscle:
    """A muscle point: fibre types, active volume fraction φ (0..1) and E_E (MPa, ≥ 0).

    ``gordon_at`` (one of :data:`GORDON_AT_SOLID`) is the stretch at which eq. (4)'s σ0 takes
    Gordon's curve: ``step_start`` (^tλ_p, the paper's), ``step_end`` (^{t+Δt}λ_p, with
    dg/dλ in the tangent; module docstring) or, for a 3-D muscle, ``fascicle`` (the ascending
    limb at the point's stretch, the descending limb at the stretch smoothed along the fibres
    that :func:`hill_update` is given). The per-type fractions φ^i are per point and go
    to :func:`hill_update`.
    """

    fibre_types: tuple[FibreType, ...]
    phi: float
    E_E: float
    gordon_at: str = GORDON_AT_DEFAULT

    def __post_init__(self):
        object.__setattr__(self, "fibre_types", tuple(self.fibre_types))
        if not self.fibre_types:
            raise ConfigError("needs at least one fibre type", where="fiber_types")
        names = [ft.name for ft in self.fibre_types]
        if len(set(names)) != len(names):
            raise ConfigError(f"fibre type names must be unique, found {names}",
                              where="fiber_types")
        if isinstance(self.phi, bool) or not isinstance(self.phi, (int, float)) \
                or not 0.0 <= self.phi <= 1.0:
            raise ConfigError(f"must be a number in [0, 1], found {self.phi!r}", where="phi")
        if isinstance(self.E_E, bool) or not isinstance(self.E_E, (int, float)) \
                or not math.isfinite(self.E_E) or self.E_E < 0:
            raise ConfigError(f"must be a finite number >= 0, found {self.E_E!r}", where="E_E")
        if self.gordon_at not in GORDON_AT_SOLID:
            raise ConfigError(f"must be one of {', '.join(GORDON_AT_SOLID)}, found "
                              f"{self.gordon_at!r}", where="gordon_at")


@dataclass(frozen=True)
class HillUpdate:
    """Result of :func:`hill_update` for N points × M types.

    sigma_s              (N, M) new series stress per type, MPa (the state at t+Δt)
    stress_active        (N,) Σ_i φ^i σ_s^i, nominal MPa, NOT multiplied by φ
    dstress_active_dlam  (N,) d(stress_active)/dλ at fixed state at t, MPa
    newton_iterations    largest Newton/bisection iteration count over all point-types
    """

    sigma_s: np.ndarray
    stress_active: np.ndarray
    dstress_active_dlam: np.ndarray
    newton_iterations: int


# -- scalar kernels (numba) ---------------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def _eccentric_constants(c):
    """(x_knee, κ) of the eccentric rule for Hill curvature c (module docstring)."""
    x_knee = (ECCENTRIC_KNEE - 1.0) / (1.0 + c * ECCENTRIC_KNEE)
    kappa = (1.0 + c * ECCENTRIC_KNEE) ** 2 / ((1.0 + c) * (ECCENTRIC_MAX - ECCENTRIC_KNEE))
    return x_knee, kappa


@njit(cache=True, inline="always", error_model="numpy")
def _force_velocity_scalar(x, c, x_knee, kappa):
    """F(x) = σ_m/(σ0 g α_a), dF/dx and d²F/dx²: eq. (4) up to the knee, saturation above.

    For x < −1 this continues eq. (4) (F < 0): the solve may probe there, never ends there.
    """
    if x <= x_knee:
        inv = 1.0 / (1.0 - c * x)
        df = (1.0 + c) * inv * inv
        return (1.0 + x) * inv, df, 2.0 * c * df * inv
    gap = (ECCENTRIC_MAX - ECCENTRIC_KNEE) * math.exp(-kappa * (x - x_knee))
    return ECCENTRIC_MAX - gap, kappa * gap, -kappa * kappa * gap


@njit(cache=True, inline="always", error_model="numpy")
def _gordon_scalar(lam, stretch, tension, slope, count):
    """(g(λ), dg/dλ) from one padded table row (the rule of :meth:`GordonCurve.__call__`;
    the slope is the segment's, the left one at a breakpoint, 0 outside the table)."""
    if lam <= stretch[0]:
        return tension[0], 0.0
    if lam >= stretch[count - 1]:
        return tension[count - 1], 0.0
    j = 0
    for k in range(1, count - 1):  # branch-free count of the breakpoints below λ
        j += stretch[k] < lam
    return tension[j] + (lam - stretch[j]) * slope[j], slope[j]


@njit(cache=True, inline="always", error_model="numpy")
def _gordon_value(lam, stretch, tension, slope, count):
    """g(λ) alone: :func:`_gordon_scalar` without the slope, for the default loop, which the
    pair's return slowed by ~20 % (docs/solver.md, "Speed of the Hill point update")."""
    if lam <= stretch[0]:
        return tension[0]
    if lam >= stretch[count - 1]:
        return tension[count - 1]
    j = 0
    for k in range(1, count - 1):
        j += stretch[k] < lam
    return tension[j] + (lam - stretch[j]) * slope[j]


@njit(cache=True, inline="always", error_model="numpy")
def _log1p_small(u):
    """ln(1 + u) = 2 atanh(t) = 2 t (1 + z Q(z)), t = u/(2 + u), z = t², Q(z) = Σ z^k/(2k + 3)
    for k ≤ 9, if |u| < 0.3 (|t| < 0.18, z < 0.031: the remainder is below z¹¹/23, < 2e-18, far
    below rounding; Q by Estrin's scheme, half the latency of Horner's, its rounding damped by
    z), else by log1p (42 ns latency measured here; most steps of the solve are smaller)."""
    if abs(u) < 0.3:
        t = u / (2.0 + u)
        z = t * t
        z2 = z * z
        z4 = z2 * z2
        q = ((1.0 / 3.0 + z * (1.0 / 5.0)) + z2 * (1.0 / 7.0 + z * (1.0 / 9.0))) \
            + z4 * ((1.0 / 11.0 + z * (1.0 / 13.0)) + z2 * (1.0 / 15.0 + z * (1.0 / 17.0))) \
            + (z4 * z4) * (1.0 / 19.0 + z * (1.0 / 21.0))
        return 2.0 * t * (1.0 + z * q)
    return math.log1p(u)


@njit(cache=True, inline="always", error_model="numpy")
def _is_live(a1, dm0, drive, sigma_prev, alpha, beta):
    """False where the rules fix σ_s = 0, tangent 0 without a solve: zero activation (σ_m
    target 0, the SE relaxes) or the slack rule (the CE rate at σ_s = 0 is ≤ −1, only possible
    when Δλ_p < −Δλ_m0)."""
    if drive <= 0.0:
        return False
    return not (a1 + dm0 < 0.0 and a1 + dm0 + math.log1p(sigma_prev / beta) / alpha <= 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _solve_iteration(sigma, y, lo, hi, step_before_last, step_last, a1, dm0, inv_dm0, alpha_dm0,
                     inv_alpha, drive, knee, c, alpha, beta, x_knee, kappa):
    """One evaluation at the iterate (σ_s, y = Δλ_s), then a step (module docstring).

    inv_dm0 = 1/Δλ_m0, alpha_dm0 = α Δλ_m0, inv_alpha = 1/α, knee = F_knee A (hoisted).
    Returns (σ_s, y, lo, hi, step_before_last, step_last, converged, tangent): when converged,
    σ_s is the solution and tangent = dσ_s/dλ_p; otherwise the next iterate.
    """
    b = sigma + beta
    k_s = alpha * b  # SE stiffness, eq. (12)
    if sigma <= knee:
        # compliance form: αG = α(Δλ_s + Δλ_m0 X(s) − Δλ_p), X = F⁻¹ of eq. (4), s = σ_s/A
        v = 1.0 / (drive + c * sigma)
        w = drive * v  # 1/(1 + c s)
        xs = (sigma - drive) * v  # X(s)
        dxs = (1.0 + c) * w * w  # X'(s) = 1/F'(X)
        g = alpha * (y - a1) + alpha_dm0 * xs
        if g > 0.0:
            hi = sigma
        else:
            lo = sigma
        # |σ_s − σ_m| = A |G|/(Δλ_m0 X') to first order; tolerance as in the stress form
        scale = alpha_dm0 * dxs * sigma
        floor = 8.0 * _EPS * drive * (alpha_dm0 * abs(xs) + alpha * (abs(a1) + abs(y)))
        if drive * abs(g) <= (2.0 * _NEWTON_RTOL + 16.0 * _EPS) * scale + floor \
                or hi - lo <= 4.0 * _EPS * hi:
            return sigma, y, lo, hi, step_before_last, step_last, True, \
                k_s * drive / (k_s * dm0 * dxs + drive)
        # derivatives in u = Δσ_s/(σ_s + β): p = dαG/du, q = d²αG/du²
        ce = alpha_dm0 * (1.0 + c) * b * w * v  # α Δλ_m0 X'(s) (σ_s + β)/A
        p = 1.0 + ce
        q = -1.0 - 2.0 * c * ce * b * v
        denominator = 2.0 * p * p - g * q
        if denominator > 0.0:
            u = -2.0 * g * p / denominator  # Halley
        else:
            u = -g / p  # Newton
        sigma_new = sigma + u * b
        if lo < sigma_new < hi and abs(sigma_new - sigma) <= 0.5 * step_before_last:
            # accept without a further evaluation when even a Newton step's remainder,
            # q u²/2 (in αG), is 1 % of the tolerance there and the iterate stays below the knee
            if sigma_new <= knee and \
                    0.5 * drive * abs(q) * u * u <= _ACCEPT_FRACTION * 2.0 * _NEWTON_RTOL * scale:
                k_s = alpha * (sigma_new + beta)
                k_m = (drive + c * sigma_new) ** 2  # A Δλ_m0 (1 + c) k_m, eq. (4) at X(s_new)
                return sigma_new, y, lo, hi, step_before_last, step_last, True, \
                    k_s * k_m / (k_s * dm0 * (1.0 + c) * drive + k_m)
        else:  # bisect: the step leaves the bracket or fails to halve the step before last
            sigma_new = 0.5 * (lo + hi)
            u = (sigma_new - sigma) / b
    else:
        # stress form above the knee: R = σ_s − A F(x), x = (Δλ_p − Δλ_s)/Δλ_m0
        x = (a1 - y) * inv_dm0
        f, df, ddf = _force_velocity_scalar(x, c, x_knee, kappa)
        sigma_m = drive * f
        r = sigma - sigma_m
        if r > 0.0:
            hi = sigma
        else:
            lo = sigma
        k_m = drive * df  # dσ_m/dx
        tol = (_NEWTON_RTOL * (sigma + abs(sigma_m)) + 8.0 * _EPS
               * (sigma + abs(sigma_m) + k_m * (abs(x) + (abs(a1) + abs(y)) * inv_dm0)))
        if abs(r) <= tol or hi - lo <= 4.0 * _EPS * hi:
            k_m = k_m * inv_dm0  # CE stiffness dσ_m/dλ_m
            tangent = k_s * k_m / (k_s + k_m) if k_s + k_m > 0.0 else 0.0
            return sigma, y, lo, hi, step_before_last, step_last, True, tangent
        # Halley step in u: with D = α Δλ_m0 (σ_s + β) (dx/dσ_s = −1/D): R' D = p, R'' D² = q
        p = alpha_dm0 * b + k_m
        q = -drive * (ddf + alpha_dm0 * df)
        denominator = 2.0 * p * p - r * q
        if denominator > 0.0:
            u = -2.0 * alpha_dm0 * r * p / denominator  # Halley
        else:
            u = -alpha_dm0 * r / p  # Newton
        sigma_new = sigma + u * b
        # bisect if the step leaves the bracket or fails to halve the step before last
        # (slow progress in a flat region), as in Numerical Recipes' rtsafe
        if not (lo < sigma_new < hi) or abs(sigma_new - sigma) > 0.5 * step_before_last:
            sigma_new = 0.5 * (lo + hi)
            u = (sigma_new - sigma) / b
    y += _log1p_small(u) * inv_alpha
    return sigma_new, y, lo, hi, step_last, abs(sigma_new - sigma), False, 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _series_update_pair(a1_a, a1_b, dm0, drive_a, drive_b, sigma_prev_a, sigma_prev_b, c,
                        alpha, beta, x_knee, kappa):
    """Two independent point-types of one fibre type (points a and b), solved in lockstep so
    that their dependency chains overlap in the CPU (instruction-level parallelism): solve
    σ_s = σ_m (eq. 7) for σ_s in [0, F_max A] by safeguarded Halley iteration.

    a1 = Δλ_p, dm0 = Δλ_m0 (eq. 5), drive = σ0 g(^tλ_p) α_a (MPa), sigma_prev = ^tσ_s (MPa).
    Returns (σ_s, dσ_s/dλ_p, iterations) for a, then for b; iterations is −1 on failure.
    """
    done_a = not _is_live(a1_a, dm0, drive_a, sigma_prev_a, alpha, beta)
    done_b = not _is_live(a1_b, dm0, drive_b, sigma_prev_b, alpha, beta)
    # iteration 0 at the state, where Δλ_s = 0 costs no logarithm; bracket [0, F_max A]:
    # R(0) ≤ 0 (at σ_s = 0 the CE rate is ≥ −1, so σ_m ≥ 0), R(F_max A) > 0 (σ_m < F_max A)
    s_a, y_a, lo_a, hi_a = sigma_prev_a, 0.0, 0.0, ECCENTRIC_MAX * drive_a
    s_b, y_b, lo_b, hi_b = sigma_prev_b, 0.0, 0.0, ECCENTRIC_MAX * drive_b
    sbl_a = sl_a = hi_a
    sbl_b = sl_b = hi_b
    t_a = t_b = 0.0
    it_a = it_b = 0
    inv_dm0, alpha_dm0, inv_alpha = 1.0 / dm0, alpha * dm0, 1.0 / alpha
    knee_a, knee_b = ECCENTRIC_KNEE * drive_a, ECCENTRIC_KNEE * drive_b
    if done_a:
        s_a = 0.0
    if done_b:
        s_b = 0.0
    for it in range(_NEWTON_MAX_ITER + 1):
        if not done_a:
            s_a, y_a, lo_a, hi_a, sbl_a, sl_a, done_a, t_a = _solve_iteration(
                s_a, y_a, lo_a, hi_a, sbl_a, sl_a, a1_a, dm0, inv_dm0, alpha_dm0, inv_alpha,
                drive_a, knee_a, c, alpha, beta, x_knee, kappa)
            it_a = it
        if not done_b:
            s_b, y_b, lo_b, hi_b, sbl_b, sl_b, done_b, t_b = _solve_iteration(
                s_b, y_b, lo_b, hi_b, sbl_b, sl_b, a1_b, dm0, inv_dm0, alpha_dm0, inv_alpha,
                drive_b, knee_b, c, alpha, beta, x_knee, kappa)
            it_b = it
        if done_a and done_b:
            return s_a, t_a, it_a, s_b, t_b, it_b
    if not done_a:
        s_a, t_a, it_a = math.nan, math.nan, -1
    if not done_b:
        s_b, t_b, it_b = math.nan, math.nan, -1
    return s_a, t_a, it_a, s_b, t_b, it_b


@njit(cache=True, inline="always", error_model="numpy")
def _gordon_tangent_term(sigma, tangent, g, dg, alpha, beta):
    """σ_s (g'/g)(1 − t/k_s), k_s = α(σ_s + β): the tangent's dg/dλ term with g at the end
    of the step (module docstring); 0 where g = 0 (σ_s = 0 there)."""
    if g <= 0.0:
        return 0.0
    return sigma * dg / g * (1.0 - tangent / (alpha * (sigma + beta)))


@njit(cache=True, inline="always", error_model="numpy")
def _fascicle_gordon(lam, lam_g, rise, top, stretch, tension, slope, count):
    """(g, dg/dλ) of ``gordon_at: fascicle``: the curve's ascending limb at the point's own
    end-of-step stretch λ times its descending limb at the fibre-smoothed start-of-step
    stretch λ_g, over the curve's maximum ``top`` = g(λ_rise) (module docstring)."""
    if top <= 0.0:
        return 0.0, 0.0
    own, d_own = _gordon_scalar(min(lam, rise), stretch, tension, slope, count)
    shared = _gordon_value(max(lam_g, rise), stretch, tension, slope, count) / top
    return own * shared, (d_own * shared if lam < rise else 0.0)


def _hill_loop_for(gordon_at: str):
    """The kernel's loop with Gordon's curve at ``gordon_at`` (:data:`GORDON_AT_SOLID`): at
    the end of the step (g at λ, with its tangent term), at its start (g at lam_gordon =
    lam_prev), or at the fascicle's stretch (the ascending limb at λ, with its tangent term,
    times the descending limb at lam_gordon). The choice is a constant of the compiled loop
    (numba freezes a closure's variables, and its cache keys on them), so the default loop
    carries no branch of the others."""
    gordon_at_end = gordon_at == "step_end"
    fascicle = gordon_at == FASCICLE

    def _hill_loop(lam_prev, lam, lam_gordon, dt, activation, sigma_prev, fractions, sigma0,
                   lambda_dot_m0, c, alpha, beta, x_knee, kappa, g_stretch, g_tension, g_slope,
                   g_count, g_rise, g_top, sigma_s, stress_active, dstress_active_dlam,
                   iterations):
        """Loop over point pairs (a, b) = (2k, 2k + 1) (parallel build: prange; an odd last
        point is paired with itself) and types m; fills the outputs in place.

        Inputs (N,) lam_prev, lam, lam_gordon (λ_g at the start of the step), activation;
        (N, M) sigma_prev, fractions; (M,) parameters and eccentric constants; (M, K) padded
        Gordon tables (stretch, tension, segment slope) with (M,) counts, (M,) the stretch
        of each table's first maximum and (M,) that maximum. Outputs (N, M) sigma_s; (N,) stress_active,
        dstress_active_dlam, iterations (largest over the types, −1 on failure).
        """
        n_points, n_types = sigma_prev.shape
        for k in prange((n_points + 1) // 2):
            a = 2 * k
            b = min(a + 1, n_points - 1)
            a1_a = lam[a] - lam_prev[a]  # Δλ_p, eq. (8)
            a1_b = lam[b] - lam_prev[b]
            lam_g_a = lam[a] if gordon_at_end else lam_gordon[a]  # λ_g of eq. (4)
            lam_g_b = lam[b] if gordon_at_end else lam_gordon[b]
            stress_a = stress_b = tangent_a = tangent_b = 0.0
            worst_a = worst_b = 0
            for m in range(n_types):
                if gordon_at_end:
                    g_a, dg_a = _gordon_scalar(lam_g_a, g_stretch[m], g_tension[m],
                                               g_slope[m], g_count[m])
                    g_b, dg_b = _gordon_scalar(lam_g_b, g_stretch[m], g_tension[m],
                                               g_slope[m], g_count[m])
                elif fascicle:
                    g_a, dg_a = _fascicle_gordon(lam[a], lam_g_a, g_rise[m], g_top[m],
                                                 g_stretch[m], g_tension[m], g_slope[m],
                                                 g_count[m])
                    g_b, dg_b = _fascicle_gordon(lam[b], lam_g_b, g_rise[m], g_top[m],
                                                 g_stretch[m], g_tension[m], g_slope[m],
                                                 g_count[m])
                else:
                    g_a = _gordon_value(lam_g_a, g_stretch[m], g_tension[m], g_slope[m],
                                        g_count[m])
                    g_b = _gordon_value(lam_g_b, g_stretch[m], g_tension[m], g_slope[m],
                                        g_count[m])
                s_a, ds_a, it_a, s_b, ds_b, it_b = _series_update_pair(
                    a1_a, a1_b, dt * lambda_dot_m0[m], sigma0[m] * g_a * activation[a],
                    sigma0[m] * g_b * activation[b], sigma_prev[a, m], sigma_prev[b, m], c[m],
                    alpha[m], beta[m], x_knee[m], kappa[m])
                if gordon_at_end or fascicle:
                    ds_a += _gordon_tangent_term(s_a, ds_a, g_a, dg_a, alpha[m], beta[m])
                    ds_b += _gordon_tangent_term(s_b, ds_b, g_b, dg_b, alpha[m], beta[m])
                sigma_s[a, m] = s_a
                sigma_s[b, m] = s_b
                stress_a += fractions[a, m] * s_a
                stress_b += fractions[b, m] * s_b
                tangent_a += fractions[a, m] * ds_a
                tangent_b += fractions[b, m] * ds_b
                worst_a = -1 if (it_a < 0 or worst_a < 0) else max(worst_a, it_a)
                worst_b = -1 if (it_b < 0 or worst_b < 0) else max(worst_b, it_b)
            stress_active[a] = stress_a
            stress_active[b] = stress_b
            dstress_active_dlam[a] = tangent_a
            dstress_active_dlam[b] = tangent_b
            iterations[a] = worst_a
            iterations[b] = worst_b

    return _hill_loop


# Each loop compiled twice: thread start-up costs ~0.1–1 ms per call, which dominates small
# batches (a 1-D history, a small mesh), so those run the serial build. fastmath "contract"
# only lets a·b + c be fused into one FMA (one rounding); nothing is reassociated, so both builds
# give bit-identical, run-to-run deterministic results (tested). numba compiles each on its
# first call. Keys (gordon_at, parallel).
_HILL_KERNELS = {
    (at, parallel): njit(cache=True, parallel=parallel, error_model="numpy",
                         fastmath={"contract"})(_hill_loop_for(at))
    for at in GORDON_AT_SOLID for parallel in (False, True)}
_PARALLEL_MIN_POINTS = 20_000


@njit(cache=True, error_model="numpy")
def _force_velocity_array(x, c):
    x_knee, kappa = _eccentric_constants(c)
    f = np.empty_like(x)  # (N,)
    df = np.empty_like(x)  # (N,)
    for n in range(x.size):
        f[n], df[n], _ = _force_velocity_scalar(x[n], c, x_knee, kappa)
    return f, df


def force_velocity(x: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
    """CE law in units of σ0 g α_a: F(x) and dF/dx for x = Δλ_m/Δλ_m0 ≥ −1, (N,) → (N,), (N,).

    Eq. (4) for F ≤ :data:`ECCENTRIC_KNEE`, the eccentric saturation above (module docstring).
    """
    x = np.ascontiguousarray(x, dtype=np.float64).ravel()  # (N,)
    return _force_velocity_array(x, float(c))


# -- the vectorised update ----------------------------------------------------------------------
@lru_cache(maxsize=64)
def _packed_parameters(muscle: HillMuscle) -> tuple[np.ndarray, ...]:
    """Per-type parameter arrays (M,), eccentric constants x_knee, κ (M,), padded Gordon
    tables (M, K), the stretch of each table's first maximum (M,) and that maximum (M,) for
    the kernel."""
    types = muscle.fibre_types
    width = max(len(ft.gordon.stretch) for ft in types)
    g_stretch = np.zeros((len(types), width))  # (M, K)
    g_tension = np.zeros((len(types), width))  # (M, K)
    g_count = np.zeros(len(types), dtype=np.int64)  # (M,)
    for m, ft in enumerate(types):
        k = len(ft.gordon.stretch)
        g_stretch[m, :k] = ft.gordon.stretch
        g_tension[m, :k] = ft.gordon.tension
        g_count[m] = k
    g_slope = np.zeros((len(types), width))  # (M, K) slope of the segment starting at k
    for m, k in enumerate(g_count):
        g_slope[m, :k - 1] = np.diff(g_tension[m, :k]) / np.diff(g_stretch[m, :k])
    params = [np.array([getattr(ft, f) for ft in types], dtype=np.float64)  # (M,) each
              for f in ("sigma0", "lambda_dot_m0", "c", "alpha", "beta")]
    eccentric = np.array([_eccentric_constants(ft.c) for ft in types])  # (M, 2)
    peak = [int(np.argmax(ft.gordon.tension)) for ft in types]
    g_rise = np.array([ft.gordon.stretch[k] for ft, k in zip(types, peak)])  # (M,)
    g_top = np.array([ft.gordon.tension[k] for ft, k in zip(types, peak)])   # (M,)
    return (*params, eccentric[:, 0].copy(), eccentric[:, 1].copy(), g_stretch, g_tension,
            g_slope, g_count, g_rise, g_top)


def hill_update(muscle: HillMuscle, lam_prev, lam, dt, activation, sigma_s_prev,
                fractions, lam_gordon=None) -> HillUpdate:
    """Advance N points × M fibre types over one step (eqs. 4–8, 12).

    lam_prev, lam  (N,) fibre stretch λ_p at t and t+Δt
    dt             step Δt, s (> 0)
    activation     (N,) (or scalar) α_a at t+Δt, in [0, 1]
    sigma_s_prev   (N, M) series stress per type at t, MPa (the state)
    fractions      (N, M) φ^i per point, ≥ 0, rows summing to 1 (eq. 11)
    lam_gordon     (N,) λ_g of ``gordon_at: fascicle``, the start-of-step stretch smoothed
                   along the fibres (solver/fascicle_stretch.py; default lam_prev); used only
                   by fascicle
    Returns :class:`HillUpdate` (new state, stress_active = Σ φ^i σ_s^i, its consistent tangent;
    Gordon's curve at ``muscle.gordon_at``).
    Raises :class:`SolverError` for inconsistent input, :class:`ConvergenceError` if a solve
    fails (it does not for finite input: bisection alone converges).
    """
    lam_prev = np.ascontiguousarray(lam_prev, dtype=np.float64)  # (N,)
    lam = np.ascontiguousarray(lam, dtype=np.float64)  # (N,)
    sigma_prev = np.ascontiguousarray(sigma_s_prev, dtype=np.float64)  # (N, M)
    fractions = np.ascontiguousarray(fractions, dtype=np.float64)  # (N, M)
    n_points, n_types = lam.size, len(muscle.fibre_types)
    activation = np.ascontiguousarray(np.broadcast_to(activation, (n_points,)),
                                      dtype=np.float64)  # (N,)
    _check_update_input(n_points, n_types, dt, lam_prev, lam, activation, sigma_prev, fractions)
    lam_g = lam_prev
    if lam_gordon is not None and muscle.gordon_at == FASCICLE:
        lam_g = np.ascontiguousarray(lam_gordon, dtype=np.float64)  # (N,)
        if lam_g.shape != (n_points,) or not np.all(lam_g > 0):
            raise SolverError(f"lam_gordon must be shaped ({n_points},) and > 0")

    sigma_s = np.empty((n_points, n_types))  # (N, M)
    stress_active = np.empty(n_points)  # (N,)
    tangent = np.empty(n_points)  # (N,)
    iterations = np.empty(n_points, dtype=np.int64)  # (N,)
    kernel = _HILL_KERNELS[muscle.gordon_at, n_points >= _PARALLEL_MIN_POINTS]
    kernel(lam_prev, lam, lam_g, float(dt), activation, sigma_prev, fractions,
           *_packed_parameters(muscle), sigma_s, stress_active, tangent, iterations)
    if n_points and iterations.min() < 0:
        bad = int(np.argmin(iterations))
        raise ConvergenceError(f"Hill update did not converge at point {bad} (stretch "
                               f"{lam_prev[bad]:.6g} -> {lam[bad]:.6g}, dt {dt:g} s)")
    worst = int(iterations.max()) if n_points else 0
    return HillUpdate(sigma_s, stress_active, tangent, worst)


def _check_update_input(n_points, n_types, dt, lam_prev, lam, activation, sigma_prev, fractions):
    if lam_prev.shape != (n_points,) or lam.shape != (n_points,):
        raise SolverError(f"lam_prev and lam must both be shaped ({n_points},), found "
                          f"{lam_prev.shape} and {lam.shape}")
    if sigma_prev.shape != (n_points, n_types) or fractions.shape != (n_points, n_types):
        raise SolverError(f"sigma_s_prev and fractions must be shaped ({n_points}, {n_types}), "
                          f"found {sigma_prev.shape} and {fractions.shape}")
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        raise SolverError(f"dt must be a finite number > 0 s, found {dt!r}")
    if n_points == 0:
        return
    fault = _input_fault(lam_prev, lam, activation, sigma_prev, fractions)
    if fault == 1:
        raise SolverError("fibre stretch must be > 0 (and finite) at every point")
    if fault == 2:
        raise SolverError(f"activation must lie in [0, 1], found range "
                          f"[{activation.min():g}, {activation.max():g}]")
    if fault == 3:
        raise SolverError("series stress state must be >= 0 MPa (the slack rule keeps it so)")
    if fault == 4:
        raise SolverError("fibre-type fractions must be >= 0 and sum to 1 at every point "
                          "(eq. 11)")


@njit(cache=True, error_model="numpy")
def _input_fault(lam_prev, lam, activation, sigma_prev, fractions):
    """One pass over the inputs (NaN fails every test): 0 if valid, else the first fault:
    1 stretch not > 0, 2 activation outside [0, 1], 3 σ_s < 0, 4 fractions < 0 or a row sum
    off 1 by more than 1e-9 (eq. 11)."""
    stretch_ok = activation_ok = sigma_ok = fractions_ok = True
    for p in range(lam.size):
        stretch_ok &= lam[p] > 0.0 and lam_prev[p] > 0.0
        activation_ok &= 0.0 <= activation[p] <= 1.0
        row = 0.0
        for m in range(fractions.shape[1]):
            sigma_ok &= sigma_prev[p, m] >= 0.0
            fractions_ok &= fractions[p, m] >= 0.0
            row += fractions[p, m]
        fractions_ok &= abs(row - 1.0) <= 1e-9
    for fault, ok in enumerate((stretch_ok, activation_ok, sigma_ok, fractions_ok)):
        if not ok:
            return fault + 1
    return 0


# -- the 1-D total (eq. 10) and its tangent (eq. 14) --------------------------------------------
def total_fibre_stress(muscle: HillMuscle, lam: np.ndarray,
                       stress_active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (10) in 1-D: (total, passive), each (N,) nominal MPa.

    passive = (1 − φ) E_E (λ − 1)   (the connective tissue as a linear 1-D element, weighted)
    total   = passive + φ · stress_active
    """
    passive = (1.0 - muscle.phi) * muscle.E_E * (np.asarray(lam, dtype=float) - 1.0)  # (N,)
    return passive + muscle.phi * np.asarray(stress_active), passive


def total_fibre_tangent(muscle: HillMuscle, dstress_active_dlam: np.ndarray) -> np.ndarray:
    """d(total)/dλ of :func:`total_fibre_stress`: (1 − φ) E_E + φ d(stress_active)/dλ, (N,) MPa.

    This is eq. (14) written per unit stretch; eq. (13)'s E_1^a per unit strain is λ times it.
    """
    return (1.0 - muscle.phi) * muscle.E_E + muscle.phi * np.asarray(dstress_active_dlam)
