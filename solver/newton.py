"""Incremental–iterative Newton–Raphson with automatic time-step cut-back and state rollback.

One **increment** t → t + Δt (:func:`newton_increment`) starts from the last converged
displacement u_n (:func:`start`). Its first iteration is the consistent tangent predictor, in
which the increment Δu_c of the constrained dofs enters through the tangent, so that the body
follows the prescribed motion instead of the constrained nodes alone jumping

    K_ff(u_n) Δu_f = R_f(u_n) − K_fc(u_n) Δu_c,    R = f_ext(t + Δt) − f_int(u; t + Δt, Δt)

unless the prescribed motion moves whole bodies (no hex has both a moved and a free dof,
:meth:`solver.system.System.moves_rigidly`, e.g. a rotated bone): then the first iterate is
the jump start, the constrained dofs at their new values and the free ones at u_n, whose
residual is exact, so a prescribed *rigid* motion (the rotated forearm) leaves the stiff links
and the tendons it carries unstrained. (The consistent predictor linearises a rotation: its
error in a 10⁸ N/mm link rotated by 2.5° made the first correction of the elbow model 10⁴
times its residual. The jump start is wrong where one face of a body moves: on a block
stretched by 20 % in one increment the layer next to the moved face is grossly stretched,
Newton inverted elements there and cut back three times.) A jump start that inverts an element
or that a material refuses falls back to the consistent predictor. The deck's ``predictor``
chooses (:func:`first_iterate`): ``auto`` (the above), ``tangent`` or ``jump`` always, or
``extrapolate``, the first iterate of Abaqus's default linear extrapolation: the free dofs at

    u_f = u_n,f + (Δt / Δt_last) Δu_last,f,    the constrained dofs at u_c(t + Δt)

with Δu_last the displacement increment of the last converged increment of the step (Δt_last
its time step); exact when the solution is linear in t, e.g. a linear problem under a linear
ramp. It is ``auto`` in the first increment of a step, and falls back to the consistent
predictor like the jump start.

(R_0 denotes the first residual, or this right-hand side; R already holds the new activation
and loads). Then, with the constrained dofs at their new values, Newton iterates on the free dofs f

    K_ff(u_k) Δu_k = R_f(u_k),   u_(k+1) = u_k + Δu_k

until every norm whose tolerance is > 0 passes (by default all three: FEBio's displacement
and energy norms and Abaqus/Standard's residual against the force carried):

    ‖R_f(u_k)‖ ≤ rtol · min(‖R_0‖, ‖q_k‖),
    |Δu_(k−1) · R_f(u_(k−1))| ≤ etol · |Δu_0 · R_0|,
    ‖Δu_(k−1)‖ ≤ dtol · ‖u_k − u_n‖

(Δu_(k−1) the last correction, scaled by the line search; u_k − u_n the increment so far over
all dofs, the prescribed ones included), or the iterate has settled to rounding: ‖R_f‖ ≤
10⁻¹² ‖f_int‖, or |Δu_(k−1) · R_f(u_(k−1))| ≤
10⁻¹² |Δu_0 · R_0| (the correction is ~10⁻⁶ of the first one; the residual of 10⁸ N/mm links
computed from ~10² mm positions cannot fall below ~10⁻⁶ N, which a tiny carried force would
otherwise demand). Here ‖q_k‖ is the force the body
carries at the iterate, the loads on the free dofs and the reactions on the constrained ones
(:func:`force_scale`; Abaqus's reference force). ‖R_0‖ alone is no scale when the motion is
prescribed through stiff elements: the linear predictor's error in a 10⁸ N/mm link rotated by
1° is ~10⁵ N per link, so in the elbow model ‖R_0‖ reached 3·10⁸ N and "converged" increments
kept ~10² N out of balance on a muscle carrying ~10² N, which drifted until its elements
collapsed. The default tolerances (solver/definitions.py ``SolverOptions``) are the
production defaults of FEBio (dtol 10⁻³, etol 10⁻²; its residual norm is off) and of
Abaqus/Standard (the largest residual ≤ 5·10⁻³ of the time-averaged force, here in 2-norms
against the force carried); docs/deck.md gives the sources. The material history of the
trial states is evaluated against the committed state of u_n at every iteration (so iterating
never accumulates history) and becomes the committed state only when the increment converges.

With ``line_search`` on (off by default: on a bent soft bar it slowed a 10-iteration full-
Newton increment to a crawl) each correction is scaled by s ∈ [0.01, 1] from FEBio's
secant line search on the energy g(s) = Δu · R(u + s Δu) (:func:`line_search`), which damps
the oscillation of Newton across the branches of the Hill law (slack, eccentric saturation)
and backs off a correction that would invert an element. Once ‖R‖ < 10⁻⁶ ‖R_0‖ (the
quadratic range) s = 1 always.

With ``augmented_lagrangian`` > 0 (a tolerance on ``|v/V − 1|``), a converged increment is
followed by Uzawa passes (:func:`augmented_passes`): each ``fbar`` element's pressure takes
``p ← p + K ln(v/V)`` (solver/elements/hex8.py, "Augmented Lagrangian") and the increment is
solved again from the same committed history, starting at its last solution (the
``extrapolate`` first iterate), until every element is within the tolerance; a pass that
fails, or ``AL_PASSES`` passes without reaching it, fail the increment. The pressures are part
of the committed state, so the next increment starts from them. A converged increment's states
then pass through the step context's ``commit`` (the system's: the fibre-smoothed stretch of
``gordon_at: fascicle``, solver/fascicle_stretch.py) before the next increment starts.

An increment **fails** on: an inverted element (det F ≤ 0 at a Gauss point), a material that
refuses an iterate (raises, e.g. a fibre stretch ≤ 0), a non-finite residual or correction,
the residual growing 10⁶-fold over ‖R_0‖, or ``max_iterations``
without convergence. The **step driver** (:func:`run_step`) then discards it (u and the states
roll back to the last converged increment, which was never modified) and retries with
Δt · cutback; after an increment that took at most ``opt_iterations`` iterations Δt grows by
``growth``, capped by ``max_dt`` and the step end. Below ``min_dt`` it raises
:class:`ConvergenceError` naming the step, the time, Δt and the worst element.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from myomesh.errors import ConvergenceError, MyomeshError
from myomesh.solver.definitions import SolverOptions, Step

DIVERGENCE_FACTOR = 1e6
ROUNDOFF = 1e-12
LS_TOL, LS_MAX, LS_MIN = 0.9, 5, 0.01   # FEBio's lstol, lsiter, lsmin
LS_NEAR = 1e-6   # no line search once ‖R‖ < LS_NEAR ‖R_0‖: in the quadratic range, and g(s) is
#                  round-off noise near the solution
# What a material may raise at an unphysical Newton iterate (not at a converged state): our own
# errors (e.g. the Hill law refusing a fibre stretch <= 0) and arithmetic failures of kernels.
EVALUATION_ERRORS = (MyomeshError, ArithmeticError, ValueError)
AL_PASSES = 10   # augmented-Lagrangian passes per increment before it is cut back


@dataclass
class Worst:
    """The most distorted element: block index, element index in the block, its min det F."""

    block: int
    element: int
    det_f: float


@dataclass
class Increment:
    """Outcome of one Newton increment. ``u`` (3n,), ``f_int`` (3n,) at the last iterate."""

    converged: bool
    u: np.ndarray
    f_int: np.ndarray
    states: list
    iterations: int
    history: list[tuple[float, float]] = field(default_factory=list)  # (‖R‖, energy) per it
    reason: str = ""
    worst: Worst | None = None


def worst_element(det_f_min: list[np.ndarray]) -> Worst | None:
    """The element with the smallest det F over all blocks (``det_f_min``: (E_b,) per block)."""
    best = None
    for b, det in enumerate(det_f_min):
        if len(det):
            e = int(np.argmin(det))
            if best is None or det[e] < best.det_f:
                best = Worst(b, e, float(det[e]))
    return best


def inverted(det_f_min: list[np.ndarray]) -> bool:
    """Whether any element of any block has det F <= 0 (``det_f_min``: (E_b,) per block)."""
    return any(len(d) and d.min() <= 0 for d in det_f_min)


def force_scale(f_int: np.ndarray, f_ext: np.ndarray, free: np.ndarray,
                constrained: np.ndarray) -> float:
    """The force the body carries at an iterate (N): the norm of the applied loads on the free
    dofs and the reactions f_int - f_ext on the constrained ones (Abaqus's reference flux)."""
    return float(np.hypot(np.linalg.norm(f_ext[free]),
                          np.linalg.norm((f_int - f_ext)[constrained])))


def converged(options: SolverOptions, r_norm: float, r_ref: float, energy: float, e0: float,
              step_norm: float, increment_norm: float) -> bool:
    """Whether an iterate passes every norm whose tolerance is > 0 (module docstring): the
    residual ``r_norm`` ≤ rtol ``r_ref`` (N), the energy of the last correction ``energy`` ≤
    etol ``e0`` (N·mm, the first one's), the last correction's norm ``step_norm`` ≤ dtol
    ``increment_norm`` (mm, ‖u_k − u_n‖ over all dofs)."""
    return ((options.rtol == 0 or r_norm <= options.rtol * r_ref)
            and (options.etol == 0 or energy <= options.etol * e0)
            and (options.dtol == 0 or step_norm <= options.dtol * increment_norm))


def newton_increment(assemble: Callable, solve_linear: Callable, u_prev: np.ndarray,
                     free: np.ndarray, constrained: np.ndarray, target: np.ndarray,
                     f_ext: np.ndarray, states: list, dt: float,
                     options: SolverOptions, first: str,
                     guess: np.ndarray | None = None) -> Increment:
    """Solve one increment; see the module docstring.

    ``assemble(u (3n,), states, dt) -> (K csr (3n, 3n), f_int (3n,), trial_states,
    det_f_min list)``; ``solve_linear(K, rhs) -> x`` solves K_ff x = rhs on the free dofs
    (the driver reduces K, once per step's pattern map); ``u_prev`` (3n,) the converged u_n;
    ``free`` (f,) and ``constrained`` (c,) dof ids; ``target`` (c,) the prescribed values at
    t + Δt; ``f_ext`` (3n,) N at t + Δt; ``states`` the committed states at t (not modified);
    ``first``: the first iterate, ``"jump"``, ``"tangent"`` or ``"extrapolate"`` (then
    ``guess`` (f,) mm is the extrapolated increment of the free dofs), see :func:`start`.
    """
    u, K, f_int, trial, det, r = start(assemble, u_prev, free, constrained, target, f_ext,
                                       states, dt, first, guess)
    r0 = float(np.linalg.norm(r))
    history = [(r0, np.nan)]
    e0 = None
    step_norm = 0.0                                     # ‖Δu_(k−1)‖ of the last correction
    for k in range(options.max_iterations + 1):
        worst = worst_element(det)
        if k > 0 and worst is not None and worst.det_f <= 0:
            return Increment(False, u, f_int, trial, k, history, "inverted element", worst)
        r_norm = history[-1][0]
        if not np.isfinite(r_norm):
            return Increment(False, u, f_int, trial, k, history, "non-finite residual", worst)
        floor = ROUNDOFF * max(float(np.linalg.norm(f_int)), float(np.linalg.norm(f_ext)))
        if k > 0 and (r_norm <= floor or history[-1][1] <= ROUNDOFF * e0 or converged(
                options, r_norm, min(r0, force_scale(f_int, f_ext, free, constrained)),
                history[-1][1], e0, step_norm, float(np.linalg.norm(u - u_prev)))):
            return Increment(True, u, f_int, trial, k, history, "converged", worst)
        if r_norm > DIVERGENCE_FACTOR * max(r0, floor):
            return Increment(False, u, f_int, trial, k, history, "residual diverged", worst)
        if k == options.max_iterations:
            break
        du = solve_linear(K, r)  # (f,)
        if not np.all(np.isfinite(du)):
            return Increment(False, u, f_int, trial, k, history,
                             "linear solve failed (singular stiffness: an unconstrained body?)",
                             worst)
        try:
            searching = options.line_search and r_norm > LS_NEAR * r0
            s, (K, f_int, trial, det) = line_search(assemble, u, du, r, free, f_ext, states, dt,
                                                    searching)
        except EVALUATION_ERRORS as exc:     # a material refused the iterate (e.g. λ ≤ 0)
            history.append((np.nan, np.nan))
            return Increment(False, u, f_int, trial, k + 1, history,
                             f"material evaluation failed ({exc})", worst_element(det))
        energy = abs(float(s * du @ r))
        e0 = energy if e0 is None else e0
        u[free] += s * du
        step_norm = s * float(np.linalg.norm(du))
        r = (f_ext - f_int)[free]  # (f,)
        history.append((float(np.linalg.norm(r)), energy))
    return Increment(False, u, f_int, trial, options.max_iterations, history,
                     f"no convergence in {options.max_iterations} iterations",
                     worst_element(det))


def start(assemble: Callable, u_prev: np.ndarray, free: np.ndarray, constrained: np.ndarray,
          target: np.ndarray, f_ext: np.ndarray, states: list, dt: float, first: str,
          guess: np.ndarray | None = None) -> tuple:
    """The first iterate of an increment: ``(u (3n,), K, f_int, trial, det_f_min, r (f,))``.

    ``first``: ``"jump"`` (the constrained dofs at ``target``, the free ones at u_n) or
    ``"extrapolate"`` (the constrained dofs at ``target``, the free ones at u_n + ``guess``
    (f,) mm), each kept when it inverts no element and every material accepts it; otherwise,
    and for ``"tangent"``, the consistent predictor, whose right-hand side R_f(u_n) − K_fc Δu_c
    carries the prescribed increment into the free dofs through the tangent at u_n (module
    docstring).
    """
    if first in ("jump", "extrapolate"):
        u = u_prev.copy()  # (3n,)
        u[constrained] = target
        if first == "extrapolate":
            u[free] += guess
        try:
            K, f_int, trial, det = assemble(u, states, dt)
            if not inverted(det):
                return u, K, f_int, trial, det, (f_ext - f_int)[free]
        except EVALUATION_ERRORS:
            pass
    u = u_prev.copy()  # (3n,)
    K, f_int, trial, det = assemble(u, states, dt)
    step_c = target - u[constrained]  # (c,)
    r = (f_ext - f_int)[free] - K[free][:, constrained] @ step_c  # (f,) predictor residual
    u[constrained] = target
    return u, K, f_int, trial, det, r


def first_iterate(predictor: str, rigid: bool, last: tuple | None, dt: float,
                  free: np.ndarray) -> tuple[str, np.ndarray | None]:
    """The first iterate :func:`start` makes, and its ``guess``, for the deck's ``predictor``
    (``auto``, ``tangent``, ``jump``, ``extrapolate``): ``auto`` is the jump start where the
    prescribed motion moves whole bodies (``rigid``) and the tangent predictor elsewhere;
    ``extrapolate`` scales the free dofs' increment of the last converged increment of the
    step, ``last = (Δu (3n,) mm, Δt s)``, by Δt / Δt_last, and is ``auto`` in the step's
    first increment (no ``last``)."""
    if predictor == "extrapolate" and last is not None:
        return "extrapolate", last[0][free] * (dt / last[1])
    if predictor in ("tangent", "jump"):
        return predictor, None
    return ("jump" if rigid else "tangent"), None


def line_search(assemble: Callable, u: np.ndarray, du: np.ndarray, r: np.ndarray,
                free: np.ndarray, f_ext: np.ndarray, states: list, dt: float,
                enabled: bool) -> tuple[float, tuple]:
    """Step length s ∈ [LS_MIN, 1] along the Newton correction ``du`` (f,) and the assembly at
    u + s du (FEBio's secant line search on g(s) = du · R_f(u + s du)).

    s = 1 is kept when |g(1)| ≤ LS_TOL |g(0)| and no element inverts (always near the solution,
    where g(1) is quadratically small, so the convergence rate is untouched); otherwise s moves
    to the secant root s g(0) / (g(0) − g(s)) (halved if an element inverted, a material refused
    the iterate, or g grew), at most LS_MAX times.
    """
    g0 = float(du @ r)
    s = 1.0
    for attempt in range(LS_MAX + 1):
        u_try = u.copy()  # (3n,)
        u_try[free] += s * du
        try:
            out = assemble(u_try, states, dt)
        except EVALUATION_ERRORS:       # a material refused u + s du (e.g. an inverted point)
            if not enabled or attempt == LS_MAX:
                raise
            s *= 0.5
            continue
        if not enabled or attempt == LS_MAX:
            return s, out
        g = float(du @ (f_ext - out[1])[free])
        bad = inverted(out[3])
        if not bad and abs(g) <= LS_TOL * abs(g0):
            return s, out
        s_new = s * g0 / (g0 - g) if (not bad and g0 - g > 0) else 0.5 * s
        s_new = min(max(s_new, LS_MIN), 1.0)
        if abs(s_new - s) < 1e-3 * s:
            return s, out
        s = s_new
    return s, out


def augmented_passes(ctx, assemble: Callable, u_prev: np.ndarray, target: np.ndarray,
                     f_ext: np.ndarray, states: list, dt: float, inc: Increment,
                     on_attempt: Callable[[Increment], None]) -> Increment:
    """Uzawa passes of the augmented Lagrangian on a converged increment ``inc``: while some
    fbar element's ``|v/V - 1|`` exceeds ``augmented_lagrangian``, its pressure takes
    ``p <- p + K ln(v/V)`` (:meth:`solver.system.System.augment`) and the increment is solved
    again from the same committed ``states`` (the Hill history of t), starting at the last
    solution. At most ``AL_PASSES`` passes; returns the last pass (not converged if it failed
    or the volume still violates the bound, so that the driver cuts back)."""
    opts = ctx.step.options
    for done in range(AL_PASSES + 1):
        updated, violation = ctx.augment(inc.u, inc.states, states)
        if violation <= opts.augmented_lagrangian:
            return inc
        if done == AL_PASSES:
            break
        inc = newton_increment(assemble, ctx.solve_linear, u_prev, ctx.free, ctx.constrained,
                               target, f_ext, updated, dt, opts, first="extrapolate",
                               guess=(inc.u - u_prev)[ctx.free])
        on_attempt(inc)
        if not inc.converged:
            return inc
    return Increment(False, inc.u, inc.f_int, inc.states, inc.iterations, inc.history,
                     f"volume ratio off by {violation:.3g} after {AL_PASSES} augmented-"
                     "Lagrangian passes", inc.worst)


@dataclass
class StepContext:
    """What :func:`run_step` needs from the discretised model for one step."""

    step: Step
    index: int
    t_start: float
    free: np.ndarray                                    # (f,) dof ids
    constrained: np.ndarray                             # (c,) dof ids
    prescribed: Callable[[float], np.ndarray]           # t -> (c,) values on ``constrained``
    external: Callable[[float], np.ndarray]             # t -> f_ext (3n,)
    assemble: Callable                                  # (u, states, dt, t) -> see above
    solve_linear: Callable                              # (K (3n,3n), rhs (f,)) -> x: K_ff x = rhs
    describe: Callable[[Worst], str]                    # worst element -> text
    moves_rigidly: Callable[[np.ndarray], bool]         # moved dof ids -> jump start exact?
    augment: Callable | None = None                     # (u, trial, committed) -> (states, |v/V-1|)
    commit: Callable | None = None                      # converged states -> committed states


def run_step(ctx: StepContext, u: np.ndarray, states: list,
             on_increment: Callable[[float, Increment, bool], None],
             on_attempt: Callable[[float, float, Increment], None]) -> tuple[np.ndarray, list]:
    """March ``ctx.step`` from ``ctx.t_start`` to its ``t_end``; return the converged (u, states).

    ``on_increment(t, increment, last)`` is called for each converged increment (``last`` at
    the step end); ``on_attempt(t, dt, increment)`` for every attempt, converged or not (log).
    """
    step, opts = ctx.step, ctx.step.options
    t, dt = ctx.t_start, step.dt
    span = step.t_end - ctx.t_start
    last = None                     # (Δu (3n,) mm, Δt s) of the last converged increment
    while t < step.t_end - 1e-12 * span:
        dt_try = min(dt, step.t_end - t)
        if step.t_end - (t + dt_try) < 1e-3 * dt_try:   # do not leave a sliver at the end
            dt_try = step.t_end - t
        t_new = step.t_end if dt_try == step.t_end - t else t + dt_try
        bound = lambda uu, ss, h, tt=t_new: ctx.assemble(uu, ss, h, tt)  # noqa: E731
        target = ctx.prescribed(t_new)
        moved = ctx.constrained[target != u[ctx.constrained]]
        first, guess = first_iterate(opts.predictor, ctx.moves_rigidly(moved), last, dt_try,
                                     ctx.free)
        inc = newton_increment(bound, ctx.solve_linear, u, ctx.free, ctx.constrained, target,
                               ctx.external(t_new), states, dt_try, opts, first=first,
                               guess=guess)
        on_attempt(t_new, dt_try, inc)
        if inc.converged and opts.augmented_lagrangian > 0 and ctx.augment is not None:
            inc = augmented_passes(ctx, bound, u, target, ctx.external(t_new), states, dt_try,
                                   inc, lambda i, tt=t_new, h=dt_try: on_attempt(tt, h, i))
        if inc.converged:
            if ctx.commit is not None:
                inc.states = ctx.commit(inc.states)
            if opts.predictor == "extrapolate":      # only extrapolation reads it
                last = (inc.u - u, dt_try)
            u, states, t = inc.u, inc.states, t_new
            on_increment(t, inc, t >= step.t_end - 1e-12 * span)
            if inc.iterations <= opts.opt_iterations:
                dt = min(dt_try * opts.growth, step.max_dt)
            else:
                dt = dt_try
            continue
        dt = dt_try * opts.cutback
        if dt < step.min_dt * (1 - 1e-9):
            where = ctx.describe(inc.worst) if inc.worst is not None else "no elements"
            raise ConvergenceError(
                f"step {ctx.index + 1} ({step.name!r}) failed at t = {t:.6g} s: {inc.reason} "
                f"with dt = {dt_try:.3g} s, and the next cut-back ({dt:.3g} s) is below min_dt "
                f"= {step.min_dt:.3g} s; worst element: {where}")
    return u, states
