"""Degree-of-freedom maps: merged (shared) nodes, fixed and prescribed dofs, free dofs.

Dof numbering is ``3 * node + component`` (component 0, 1, 2 = x, y, z) over all model nodes.

**Shared nodes.** A cylindrical joint in the paper joins two bodies "by two nodes": the bodies
share the nodes on the axis. Coincident node pairs of the two bodies are merged: every node gets
a representative (``master``, the smallest id of its group, union-find) and element blocks are
built on representative ids, so the pair carries one set of dofs. A merged node's displacement
is its representative's.

**Prescribed rotation.** A node set rotated about the axis through point p with unit direction
n by angle θ moves exactly (finite rotation, Rodrigues' formula)::

    R(θ) = cos θ I + sin θ [n]x + (1 − cos θ) n⊗n,     u = R(θ)(X − p) + p − X

so a body driven this way stays strain-free whatever θ is.

**Per step** (:func:`step_constraints`) the model's global conditions and those of the step
are gathered into constrained dof ids and their prescribed values u_c(t) (mm); a dof that two
conditions constrain is an error.

**Ramps.** A displacement, rotation or load without a curve is ramped over the step that
defines it (Abaqus's and CalculiX's default in a static step): with s(t) = (t − t_0) /
(t_1 − t_0) clipped to [0, 1] over that step's window (a global condition: the first step's),
a displacement goes from the step's start displacement u_0 to its value,
u(t) = u_0 (1 − s) + value · s; a rotation's angle and a load's force from 0, θ = angle · s,
f = force · s. ``apply: step`` gives the value in full from the step's first increment; a
curve gives value · curve(t) in absolute time. A ``fixed`` condition is u = 0 throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from myomesh.errors import SolverError
from myomesh.solver.definitions import DisplacementBC, FixedBC, RotationBC


def merge_groups(n_nodes: int, pairs: np.ndarray) -> np.ndarray:
    """Representative node of each node after merging ``pairs`` (k, 2): ``master`` (n_nodes,).

    Groups are closed transitively (a~b, b~c → a~b~c); the representative is the group's
    smallest id.
    """
    parent = np.arange(n_nodes)

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in np.asarray(pairs, dtype=np.int64).reshape(-1, 2):
        ra, rb = root(int(a)), root(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([root(a) for a in range(n_nodes)], dtype=np.int64)


def rotation_matrix(axis: np.ndarray, theta: float) -> np.ndarray:
    """Rotation (3, 3) by ``theta`` rad about the unit vector ``axis`` (3,), right-handed."""
    n = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)  # (3,)
    nx = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])  # (3, 3)
    return (np.cos(theta) * np.eye(3) + np.sin(theta) * nx
            + (1.0 - np.cos(theta)) * np.outer(n, n))


def rotation_displacement(X: np.ndarray, point: np.ndarray, axis: np.ndarray,
                          theta: float) -> np.ndarray:
    """Displacement (k, 3) mm of points ``X`` (k, 3) rotated by ``theta`` rad about the axis."""
    R = rotation_matrix(axis, theta)  # (3, 3)
    rel = X - point  # (k, 3)
    return rel @ R.T - rel  # (k, 3)


@dataclass
class DofMap:
    """Which dofs are constrained and which are solved for.

    ``master`` (n,) representative node ids; ``constrained`` (c,) sorted dof ids that are fixed
    or prescribed (on representative nodes); ``free`` (f,) sorted dof ids of representative
    nodes that some element or spring touches and that are not constrained. Dofs of merged-away
    nodes and of nodes no element touches are neither (their displacement is copied from the
    representative, or zero).
    """

    n_nodes: int
    master: np.ndarray
    constrained: np.ndarray
    free: np.ndarray

    @classmethod
    def build(cls, n_nodes: int, master: np.ndarray, used_nodes: np.ndarray,
              constrained: np.ndarray) -> DofMap:
        """``used_nodes`` representative ids carrying stiffness; ``constrained`` dof ids."""
        constrained = np.unique(np.asarray(constrained, dtype=np.int64))
        used = np.zeros(3 * n_nodes, dtype=bool)
        used_nodes = np.unique(np.asarray(used_nodes, dtype=np.int64))
        used[(3 * used_nodes[:, None] + np.arange(3)).ravel()] = True
        used[constrained] = False
        return cls(n_nodes, np.asarray(master, dtype=np.int64), constrained, np.flatnonzero(used))


def check_disjoint(owner: dict[int, str], dofs: np.ndarray, label: str) -> None:
    """Record ``dofs`` as owned by constraint ``label``; raise if another one already owns one.

    ``owner`` maps dof id → label of the constraint that set it (shared over all constraints of
    a step). Two constraints on one dof (fixed and prescribed, two displacements) are a model
    error, not a silent override.
    """
    for dof in np.asarray(dofs, dtype=np.int64).ravel():
        previous = owner.setdefault(int(dof), label)
        if previous != label:
            raise SolverError(f"{label} constrains node {int(dof) // 3} {'xyz'[int(dof) % 3]}, "
                              f"which {previous} already constrains")


def step_window(model, index: int | None) -> tuple[float, float]:
    """(t_0, t_1) s of step ``index`` (None: a global condition, the first step)."""
    i = 0 if index is None else index
    return (model.steps[i - 1].t_end if i > 0 else 0.0), model.steps[i].t_end


def factor(model, curve: str | None, ramp: bool, window: tuple[float, float]):
    """t -> the condition's factor: its curve, else the ramp s(t) over ``window`` (module
    docstring), else 1."""
    if curve is not None or not ramp:
        return model.curve(curve)
    t0, t1 = window
    return lambda t: min(max((t - t0) / (t1 - t0), 0.0), 1.0)


def step_constraints(model, index: int, master: np.ndarray) -> tuple[np.ndarray, list, list]:
    """Constrained dof ids (c,) of step ``index`` of ``model`` (a :class:`solver.model.Model`:
    its global + step conditions, on representative nodes ``master`` (n,)), per condition a
    function t -> its (k,) values in mm, and per condition a function t -> the weight of the
    step's start displacement in them (1 − s(t) for a ramped displacement of this step, else 0:
    module docstring); raises :class:`SolverError` (``where="bcs"``) when two conditions
    constrain one dof."""
    step = model.steps[index]
    owner: dict[int, str] = {}
    dofs_all, values, weights = [], [], []
    conditions = [(c, None) for c in model.constraints] + [(c, index) for c in step.constraints]
    for c, defined in conditions:
        nodes = model.node_set(c.node_set)
        reps, first = np.unique(master[nodes], return_index=True)
        node_dofs = 3 * reps[:, None] + np.arange(3)  # (k, 3)
        label = f"the {_KIND[type(c)]} condition on {c.node_set!r}"
        window = step_window(model, defined)
        start = lambda t: 0.0  # noqa: E731
        if isinstance(c, RotationBC):
            dofs = node_dofs.ravel()
            values.append(_rotation_values(model.mesh.nodes[nodes[first]], c,
                                           factor(model, c.curve, c.ramp, window)))
        elif isinstance(c, FixedBC):
            dofs = node_dofs[:, list(c.dofs)].ravel()
            values.append(lambda t, n=len(dofs): np.zeros(n))
        else:
            dofs = node_dofs[:, list(c.dofs)].ravel()
            g = factor(model, c.curve, c.ramp, window)
            values.append(lambda t, n=len(dofs), a=c.value, g=g: np.full(n, a * g(t)))
            if c.curve is None and c.ramp and defined is not None:
                start = lambda t, g=g: 1.0 - g(t)  # noqa: E731
        weights.append(start)
        try:
            check_disjoint(owner, dofs, label)
        except SolverError as exc:
            raise SolverError(f"step {index + 1} ({step.name!r}): {exc.message}",
                              where="bcs") from None
        dofs_all.append(dofs)
    constrained = np.concatenate(dofs_all) if dofs_all else np.zeros(0, np.int64)
    return constrained, values, weights


_KIND = {FixedBC: "fixed", DisplacementBC: "displacement", RotationBC: "rotation"}


def _rotation_values(X: np.ndarray, bc: RotationBC, curve) -> callable:
    """t -> (3k,) displacement of the rotated nodes ``X`` (k, 3) at θ = angle · curve(t)."""
    def values(t: float) -> np.ndarray:
        theta = np.deg2rad(bc.angle * curve(t))
        return rotation_displacement(X, bc.point, bc.axis, theta).ravel()  # (3k,)
    return values
