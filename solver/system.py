"""The discretised model: element blocks on merged nodes, the assembler, constraints per step.

:class:`System` turns a :class:`solver.model.Model` into what Newton works on: global vectors
of 3n dofs (``3 * node + component``), an assembler over all element and spring blocks built
on representative (merged) node ids, and per step the constrained dofs with their prescribed
values u_c(t) (mm), the free dofs and the external force f_ext(t) (N).

Reactions: at a converged state the reaction on the nodes of a set S is
R_a = f_int,a − f_ext,a (N, per representative node a of S); the set's resultant is F = Σ R_a
and its moment about the origin M_0 = Σ x_a × R_a with x_a = X_a + u_a the current position.
The moment about any point p is then M_p = M_0 − p × F and about an axis through p with unit
direction n, M_p · n — so :class:`solver.solve.Result` can answer for any point afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from myomesh.errors import SolverError
from myomesh.solver.constraints import DofMap, factor, merge_groups, step_constraints, \
    step_window
from myomesh.solver.fascicle_stretch import FascicleStretch
from myomesh.solver.model import Model
from myomesh.solver.newton import Worst


@dataclass
class BlockInfo:
    """What results need about an assembled block: name, kind, mesh element ids (E,)."""

    name: str
    kind: str               # "hex" | "truss" | "spring"
    cells: np.ndarray       # (E,) ids into mesh.hexes / mesh.trusses / the spring list
    activation: object      # LoadCurve or None


@dataclass
class StepConditions:
    """Constraints and loads of one step, evaluated at time t."""

    dofmap: DofMap
    constrained: np.ndarray                 # (c,) dof ids in evaluation order
    values: list                            # per constraint: t -> (k,) values
    weights: list                           # per constraint: t -> weight of the start value
    loads: list                             # (dofs (k, 3), force (3,), factor t -> scalar)
    start: np.ndarray | None = None         # (c,) mm: u on ``constrained`` at the step start

    def begin(self, u: np.ndarray) -> None:
        """Record the displacement ``u`` (3n,) at the step start (a ramped displacement of
        the step starts from it)."""
        self.start = u[self.constrained].copy()

    def prescribed(self, t: float) -> np.ndarray:
        """Prescribed values (c,) mm on ``constrained`` at time t."""
        if not self.values:
            return np.zeros(0)
        parts = [f(t) for f in self.values]
        out = np.concatenate(parts)
        if self.start is not None:
            out += np.concatenate([np.full(len(p), g(t)) for p, g in
                                   zip(parts, self.weights)]) * self.start
        return out

    def external(self, n_dofs: int, t: float) -> np.ndarray:
        """External nodal force (3n,) N at time t."""
        f = np.zeros(n_dofs)  # (3n,)
        for dofs, force, curve in self.loads:
            np.add.at(f, dofs, np.broadcast_to(force * curve(t), dofs.shape))
        return f


class System:
    """See the module docstring. ``X`` (n, 3) mm reference nodes of the model."""

    def __init__(self, model: Model):
        from myomesh.solver.assembly import Assembler
        from myomesh.solver.elements.hex8 import Hex8Block

        model.check()
        self.model = model
        mesh = model.mesh
        self.X = mesh.nodes  # (n, 3)
        self.n_nodes = mesh.n_nodes
        self.master = merge_groups(self.n_nodes, model.merged_pairs)  # (n,)
        self.blocks, self.info = [], []
        for b in model.blocks:
            material = model.materials[b.material]
            curve = None if b.activation is None else model.curve(b.activation)
            data = mesh.hex_data if b.kind == "hex" else mesh.truss_data
            fields = {k: data[k][b.cells] for k in material.mesh_fields if k in data}
            if b.kind == "hex":
                fibre = mesh.hex_data.get("fibre")
                fractions = None if b.fraction_columns is None else \
                    mesh.hex_data["fractions"][b.cells][:, b.fraction_columns]  # (E, M)
                block = Hex8Block(self.X, self.master[mesh.hexes[b.cells]], material,
                                  fibre=None if fibre is None else fibre[b.cells],
                                  fractions=fractions, formulation=b.formulation,
                                  fields=fields)
            else:
                from myomesh.solver.elements.truss2 import Truss2Block
                from myomesh.solver.elements.wrapping_truss import WrappingTruss2Block
                args = (self.X, self.master[mesh.trusses[b.cells]], material,
                        mesh.truss_data["area"][b.cells])
                from myomesh.solver.elements.via_truss import ViaTruss2Block
                block = WrappingTruss2Block(*args, wrap=b.wrap, fields=fields) \
                    if b.wrap is not None else \
                    ViaTruss2Block(*args, via=b.via, fields=fields) if b.via is not None else \
                    Truss2Block(*args, fields=fields)
            self.blocks.append(block)
            self.info.append(BlockInfo(b.name, b.kind, b.cells, curve))
        for s in model.springs:
            from myomesh.solver.elements.spring import SpringBlock
            pairs = self.master[s.pairs]
            self.blocks.append(SpringBlock(self.X, pairs, s.stiffness, anchors=s.anchors))
            self.info.append(BlockInfo(s.name, "spring", np.arange(len(pairs)), None))
        self.assembler = Assembler(self.n_nodes, self.blocks)
        hex_dofs = [blk.dofs for blk in self.blocks if isinstance(blk, Hex8Block)]
        self.hex_dofs = hex_dofs[0] if len(hex_dofs) == 1 else \
            np.concatenate(hex_dofs) if hex_dofs else np.zeros((0, 24), np.int64)  # (H,24)
        self.used_nodes = np.unique(np.concatenate([blk.dofs.ravel() // 3 for blk in self.blocks]))
        self.fascicles = FascicleStretch.build(model.blocks, self.blocks)

    def moves_rigidly(self, moved: np.ndarray, free: np.ndarray) -> bool:
        """Whether moving the dofs ``moved`` (k,) alone, the ``free`` (f,) dofs kept, strains
        no hex: no hex has both a moved and a free dof (the prescribed motion carries whole
        bodies, e.g. a rotated bone, not one face of a body). Trusses and springs may straddle:
        Newton stretches them back at once."""
        if not len(moved) or not len(self.hex_dofs):
            return True
        mask = np.zeros(self.n_dofs, dtype=bool)
        mask[moved] = True
        touched = mask[self.hex_dofs].any(axis=1)                          # (H,)
        if not touched.any():
            return True
        mask[:] = False
        mask[free] = True
        return not mask[self.hex_dofs[touched]].any()

    @property
    def n_dofs(self) -> int:
        return 3 * self.n_nodes

    def displacement(self, u: np.ndarray) -> np.ndarray:
        """Displacement (n, 3) mm of every node from u (3n,); merged nodes take their
        representative's."""
        return u.reshape(-1, 3)[self.master]

    def initial_states(self) -> list:
        return self.commit([blk.initial_state() for blk in self.blocks])

    def commit(self, states: list) -> list:
        """Converged ``states`` as the next increment starts from them: the fascicle-mean
        smoothed stretch of the ``gordon_at: fascicle`` blocks set (solver/fascicle_stretch.py)."""
        return states if self.fascicles is None else self.fascicles.commit(states)

    def augment(self, u: np.ndarray, trial: list, committed: list) -> tuple[list, float]:
        """The augmented-Lagrangian update at a converged ``u`` (3n,): the ``committed``
        states with each fbar block's element pressures updated from its ``trial`` state
        (:meth:`solver.elements.hex8.Hex8Block.augment`), and the largest ``|v/V - 1|`` of
        those blocks' elements before the update."""
        out, worst = [], 0.0
        for blk, tr, com in zip(self.blocks, trial, committed):
            new, violation = blk.augment(u.reshape(-1, 3), tr) if hasattr(blk, "augment") \
                else ({}, 0.0)
            out.append(com | new)
            worst = max(worst, violation)
        return out, worst

    def activations(self, t: float) -> list[float]:
        return [0.0 if i.activation is None else i.activation(t) for i in self.info]

    def assemble(self, u: np.ndarray, states: list, dt: float, t: float):
        """(K csr (3n, 3n), f_int (3n,), trial states, det F min per block) at u (3n,)."""
        return self.assembler.assemble(u.reshape(-1, 3), states, dt, self.activations(t))

    def conditions(self, index: int) -> StepConditions:
        """Constraints (global + step ``index``) and loads of a step."""
        model = self.model
        step = model.steps[index]
        constrained, values, weights = step_constraints(model, index, self.master)
        loads = [(3 * self.master[model.node_set(ld.node_set)][:, None] + np.arange(3), ld.force,
                  factor(model, ld.curve, ld.ramp, step_window(model, defined)))
                 for ld, defined in [(ld, None) for ld in model.loads]
                 + [(ld, index) for ld in step.loads]]
        dofmap = DofMap.build(self.n_nodes, self.master, self.used_nodes, constrained)
        if dofmap.free.size == 0:
            raise SolverError(f"step {index + 1} ({step.name!r}) has no free degree of freedom")
        return StepConditions(dofmap, constrained, values, weights, loads)

    def reaction(self, node_set: str, u: np.ndarray, f_int: np.ndarray,
                 f_ext: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Resultant force (3,) N and moment about the origin (3,) N·mm on ``node_set``."""
        reps = np.unique(self.master[self.model.node_set(node_set)])  # (k,)
        dofs = 3 * reps[:, None] + np.arange(3)  # (k, 3)
        r = (f_int - f_ext)[dofs]  # (k, 3)
        x = self.X[reps] + u.reshape(-1, 3)[reps]  # (k, 3)
        return r.sum(axis=0), np.cross(x, r).sum(axis=0)

    def describe(self, worst: Worst) -> str:
        """Human text for the worst element: block, mesh element id, det F."""
        info = self.info[worst.block]
        kind = {"hex": "hex", "truss": "truss", "spring": "spring"}[info.kind]
        return (f"{kind} {int(info.cells[worst.element])} of block {info.name!r} "
                f"(min det F = {worst.det_f:.3g})")
