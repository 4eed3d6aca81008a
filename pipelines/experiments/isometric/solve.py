"""The isometric experiment's solve stage: the deck solved over the activation ramp, and each
muscle's force read off it.

A muscle's force is the magnitude of the force its insertion exerts on what holds it: the
reaction of the fixed ``<muscle>_insertion`` node set, or, where a tendon holds the insertion,
the resultant of the tendon trusses' axial forces along their current directions (frames of
every increment). Both are in N; ``isometric.csv`` lists them per increment with the
activation.
"""

from __future__ import annotations

import numpy as np

from myomesh.atomic import write_json, write_text
from myomesh.pipelines.context import read_json


def tendon_force(result, mesh, truss_set: str, frames: dict[float, np.ndarray]) -> np.ndarray:
    """|sum_i N_i d_i| (k,) N over the increments: N_i (k, t) the trusses' axial forces, d_i
    their unit directions in the frame of each increment."""
    conn = mesh.trusses[mesh.truss_sets[truss_set]]                           # (t, 2)
    axial = result.axial_force(truss_set)                                     # (k, t)
    out = []
    for i, t in enumerate(result.times):
        x = mesh.nodes + frames[min(frames, key=lambda s: abs(s - t))]       # (n, 3)
        d = x[conn[:, 1]] - x[conn[:, 0]]                                     # (t, 3)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        out.append(float(np.linalg.norm(axial[i] @ d)))
    return np.array(out)


def solve_stage(ctx) -> dict:
    """Solve; write ``isometric.csv`` and ``solve.json`` (per muscle: force at the end of the
    ramp and hold, and its ratio to the maximal isometric force of the model stage)."""
    from myomesh.solver import load_deck, read_frames, solve
    model_dir = ctx.inputs["model"]
    model = load_deck(model_dir / "deck.yaml")
    muscles = read_json(model_dir / "muscles.json")
    solver_dir = ctx.output("solver")
    solver_dir.mkdir(exist_ok=True)
    result = solve(model, solver_dir, progress=True)
    frames = {f.time: f.displacement for f in read_frames(solver_dir)}
    forces = {}
    for name, info in muscles.items():
        tendon = info["ends"]["insertion"]
        forces[name] = (tendon_force(result, model.mesh, tendon, frames) if tendon else
                        np.linalg.norm(result.force(f"{name}_insertion"), axis=1))
    activation = model.curves["activation"](np.asarray(result.times))
    header = ["time_s", "activation"] + [f"{name}:force_n" for name in forces]
    rows = [[t, a] + [f[i] for f in forces.values()]
            for i, (t, a) in enumerate(zip(result.times, activation))]
    write_text(ctx.output("isometric.csv"), ",".join(header) + "\n" + "".join(
        ",".join(f"{v:.6g}" for v in row) + "\n" for row in rows))
    summary = {"increments": int(len(result.times)),
               "iterations_total": int(result.iterations.sum()),
               "cutbacks": int(sum(not a["converged"] for a in result.attempts)),
               "muscles": {name: {"force_n": float(f[-1]),
                                  "force_over_max": float(f[-1] / muscles[name]
                                                          ["max_isometric_force_n"])}
                           for name, f in forces.items()}}
    write_json(ctx.output("solve.json"), summary)
    return {k: v for k, v in summary.items() if k != "muscles"}
