"""``solve(model, out_dir)``: march every step of a model with Newton and write the results.

The pipeline's entry point. It builds the discretised :class:`solver.system.System`, runs
:func:`solver.newton.run_step` for each step (t = 0 at the start, steps end at their absolute
``t_end``), records reactions and truss/spring forces at every converged increment, writes VTU
frames at the requested frequency (and always at each step end; frame 0 is the reference
state) and returns a :class:`Result`. The results are staged and moved into the folder only
when every step converged (solver/results.py); on failure the output folder gets only the
convergence log and a manifest with ``complete: false`` before the error propagates.

Getting numbers out of a :class:`Result` (n = converged increments)::

    result.times                          # (n,) s
    result.force("base")                  # (n, 3) N reaction resultant of node set "base"
    result.moment("forearm", point=p)     # (n, 3) N·mm about p (current positions)
    result.moment("forearm", point=p, axis=n)   # (n,) N·mm about the axis through p along n
    result.axial_force("biceps")          # (n, E) N per truss of block "biceps" (or springs)
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from myomesh.errors import MyomeshError, SolverError
from myomesh.solver.definitions import RotationBC
from myomesh.solver.model import Model
from myomesh.solver.newton import StepContext, run_step
from myomesh.solver.results import ResultsWriter
from myomesh.solver.system import System


@dataclass
class Result:
    """Per-increment history of a solve. Arrays are indexed by converged increment."""

    out_dir: Path
    times: np.ndarray                                   # (n,) s
    steps: np.ndarray                                   # (n,) step index (0-based)
    iterations: np.ndarray                              # (n,) Newton iterations
    displacement: np.ndarray                            # (nodes, 3) mm at the end
    files: list[str]
    reaction_force: dict[str, np.ndarray] = field(default_factory=dict)    # set -> (n, 3) N
    reaction_moment: dict[str, np.ndarray] = field(default_factory=dict)   # set -> (n, 3) N·mm
    element_force: dict[str, np.ndarray] = field(default_factory=dict)     # block -> (n, E) N
    attempts: list[dict] = field(default_factory=list)  # every Newton attempt (log records)

    def force(self, node_set: str) -> np.ndarray:
        """Reaction resultant (n, 3) N on ``node_set`` (a set with a BC or a reaction entry)."""
        return self._get(self.reaction_force, node_set, "reaction set")

    def moment(self, node_set: str, point=(0.0, 0.0, 0.0), axis=None) -> np.ndarray:
        """Reaction moment (n, 3) N·mm about ``point``, or (n,) about the axis along ``axis``."""
        m = self._get(self.reaction_moment, node_set, "reaction set") - np.cross(
            np.asarray(point, dtype=np.float64), self.force(node_set))  # (n, 3)
        if axis is None:
            return m
        axis = np.asarray(axis, dtype=np.float64)
        return m @ (axis / np.linalg.norm(axis))

    def axial_force(self, block: str) -> np.ndarray:
        """Axial force (n, E) N of every truss (or spring) of ``block``, tension positive."""
        return self._get(self.element_force, block, "truss or spring block")

    @staticmethod
    def _get(table: dict, key: str, what: str) -> np.ndarray:
        if key not in table:
            raise SolverError(f"{key!r} is not a {what} of this result (known: "
                              f"{', '.join(sorted(table)) or 'none'})")
        return table[key]


def reaction_sets(model: Model) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
    """Node sets to report: every constrained set, rotated sets about their axis, and the
    model's reaction entries (which override the point and axis)."""
    sets: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    for c in model.constraints + [c for s in model.steps for c in s.constraints]:
        if isinstance(c, RotationBC):
            sets[c.node_set] = (c.point, c.axis)
        else:
            sets.setdefault(c.node_set, (np.zeros(3), None))
    for r in model.reactions:
        sets[r.node_set] = (r.point, r.axis)
    return sets


def solve(model: Model, out_dir: str | os.PathLike, progress: bool = True) -> Result:
    """Solve every step of ``model``; write the results into ``out_dir``; see the module doc."""
    from myomesh.solver.amg import ReusableAMG
    from myomesh.solver.linalg import StepLinearChoice, rigid_body_modes, solve_linear, \
        uses_direct

    system = System(model)
    writer = ResultsWriter(out_dir, system, reaction_sets(model))
    writer.begin()
    history = {"times": [], "steps": [], "iterations": [], "force": [], "moment": [],
               "elements": []}
    attempts: list[dict] = []
    u = np.zeros(system.n_dofs)  # (3n,)
    states = system.initial_states()
    bar = _Progress(progress, model.steps[-1].t_end)
    t_start = 0.0
    amg, amg_free = None, None
    try:
        writer.frame(0, 0.0, u, states)
        # A diverging trial iterate may overflow in the material laws; Newton refuses the
        # non-finite residual it gives and cuts back (solver/newton.py), so numpy's floating-
        # point warnings about it would only be noise.
        with bar, np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for index, step in enumerate(model.steps):
                cond = system.conditions(index)
                cond.begin(u)

                # The direct solver factors the upper triangle of K[free][:, free], gathered
                # straight from K; AMG gets the whole reduced matrix.
                upper = uses_direct(step.options.linear, len(cond.dofmap.free))
                reduce = system.assembler.reduction(cond.dofmap.free, upper=upper)
                # One AMG hierarchy for all consecutive AMG steps with the same free dofs (and
                # so the same pattern and rigid-body modes): only the first Newton iteration of
                # the analysis pays the setup; ReusableAMG rebuilds when CG with the stale
                # hierarchy fails or needs too many extra iterations.
                if not upper and (amg_free is None
                                  or not np.array_equal(amg_free, cond.dofmap.free)):
                    amg_free = np.array(cond.dofmap.free)
                    amg = ReusableAMG(rigid_body_modes(system.X, amg_free))

                # after an AMG breakdown the rest of the step is solved directly (linalg.py)
                choice = StepLinearChoice()

                def linear(K, rhs, method=step.options.linear, amg=None if upper else amg,
                           reduce=reduce, upper=upper, choice=choice):
                    return solve_linear(reduce(K), rhs, method=method, amg=amg, log=writer.log,
                                        upper=upper, choice=choice)

                counter = {"n": 0}

                def on_increment(t, inc, last, index=index, step=step, cond=cond, counter=counter):
                    counter["n"] += 1
                    f_ext = cond.external(system.n_dofs, t)
                    reactions, forces = writer.record(index, t, inc.iterations, inc.u,
                                                      inc.f_int, f_ext, inc.states)
                    history["times"].append(t)
                    history["steps"].append(index)
                    history["iterations"].append(inc.iterations)
                    history["force"].append({k: v[0] for k, v in reactions.items()})
                    history["moment"].append({k: v[1] for k, v in reactions.items()})
                    history["elements"].append(forces)
                    every = step.output_every
                    if last or (every and counter["n"] % every == 0):
                        writer.frame(index, t, inc.u, inc.states)
                    bar.update(t, f"{step.name}: t = {t:.4g} s, {inc.iterations} it")

                def on_attempt(t, dt, inc, index=index, step=step):
                    attempts.append({"step": index, "time": t, "dt": dt,
                                     "converged": inc.converged, "reason": inc.reason,
                                     "iterations": inc.iterations, "history": inc.history})
                    writer.log(_log_line(index, step.name, t, dt, inc))

                ctx = StepContext(step, index, t_start, cond.dofmap.free, cond.constrained,
                                  cond.prescribed, lambda t, c=cond: c.external(system.n_dofs, t),
                                  system.assemble, linear, system.describe,
                                  lambda moved, free=cond.dofmap.free:
                                  system.moves_rigidly(moved, free), system.augment,
                                  system.commit)
                u, states = run_step(ctx, u, states, on_increment, on_attempt)
                t_start = step.t_end
    except MyomeshError as exc:
        writer.log(f"FAILED: {exc}")
        writer.finish(False, str(exc), _summary(history, attempts))
        raise
    except BaseException:           # interrupted, or a bug: the manifest still says running
        writer.discard()
        raise
    files = writer.finish(True, None, _summary(history, attempts))
    return Result(
        out_dir=Path(out_dir), times=np.array(history["times"]),
        steps=np.array(history["steps"], dtype=np.int64),
        iterations=np.array(history["iterations"], dtype=np.int64),
        displacement=system.displacement(u), files=files,
        reaction_force={k: np.array([h[k] for h in history["force"]])
                        for k in writer.reaction_sets},
        reaction_moment={k: np.array([h[k] for h in history["moment"]])
                         for k in writer.reaction_sets},
        element_force={k: np.array([h[k] for h in history["elements"]])
                       for k in (history["elements"][0] if history["elements"] else {})},
        attempts=attempts)


def _summary(history: dict, attempts: list[dict]) -> dict:
    return {"increments": len(history["times"]), "attempts": len(attempts),
            "cutbacks": sum(not a["converged"] for a in attempts),
            "newton_iterations": int(sum(history["iterations"]))}


def _log_line(index: int, name: str, t: float, dt: float, inc) -> str:
    norms = " ".join(f"{r:.3e}/{e:.3e}" for r, e in inc.history)
    status = (f"converged in {inc.iterations} it" if inc.converged
              else f"CUT BACK ({inc.reason})")
    return (f"step {index + 1} {name!r} t={t:.6g} dt={dt:.4g}: {status}; "
            f"|R|/energy per iteration: {norms}")


class _Progress:
    """A rich progress bar over simulated time (stderr), or nothing."""

    def __init__(self, enabled: bool, total: float):
        self.enabled, self.total = enabled, total
        self._bar = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
            self._bar = Progress(TextColumn("solve"), BarColumn(), TextColumn("{task.description}"),
                                 TimeElapsedColumn(), console=Console(stderr=True))
            self._bar.__enter__()
            self._task = self._bar.add_task("", total=self.total)
        return self

    def update(self, t: float, text: str) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=t, description=text)

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)
        return False
