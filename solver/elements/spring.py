"""Linear axial springs, node-node or node-ground, valid at large rotation.

A spring of stiffness ``k`` (N/mm) and rest length ``L`` (the reference distance of its two
ends) carries the axial force ``N = k (l - L)`` along its current direction; with the shared
axial kernel of :mod:`solver.elements.truss2`::

    f_int = [-N n, N n],   K = [[k_t, -k_t], [-k_t, k_t]],   k_t = k n (x) n + N / l (I - n (x) n)

A rigid rotation leaves ``l = L`` and so produces no force. A ground spring ties node ``pairs[:,
0]`` to a fixed ``anchor`` point; only the node's 3 dofs enter the system (``dofs`` (E,3)). A
spring of zero rest length is the isotropic ``N n = k (x2 - x1)`` with ``K = k I`` blocks.
"""

from __future__ import annotations

import numpy as np

from myomesh.errors import SolverError
from myomesh.solver.elements.hex8 import BlockEval, element_buffers
from myomesh.solver.elements.truss2 import axial_pair


class SpringBlock:
    """Springs ``pairs`` (E,2) node ids with ``stiffness`` (E,) N/mm.

    With ``anchors`` (E,3) mm the springs go from node ``pairs[:, 0]`` to the fixed anchor point
    (the second column is ignored), and ``dofs`` is (E,3); otherwise ``dofs`` is (E,6).
    """

    def __init__(self, X: np.ndarray, pairs: np.ndarray, stiffness: np.ndarray, *,
                 anchors: np.ndarray | None = None):
        self.X = np.ascontiguousarray(X, dtype=np.float64)                # (n,3)
        self.pairs = np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 2)  # (E,2)
        n_el = len(self.pairs)
        self.stiffness = np.broadcast_to(np.asarray(stiffness, dtype=np.float64),
                                         (n_el,)).copy()                   # (E,)
        if not np.all(self.stiffness > 0):
            raise SolverError("spring stiffness must be > 0 N/mm, found "
                              f"{self.stiffness.min():g}")
        self.anchors = None if anchors is None else \
            np.asarray(anchors, dtype=np.float64).reshape(n_el, 3)         # (E,3)
        nodes = self.pairs[:, :1] if self.grounded else self.pairs        # (E,1|2)
        self.dofs = (3 * nodes[:, :, None] + np.arange(3)).reshape(n_el, -1)  # (E,3|6)
        self.rest_length = np.linalg.norm(self._vector(np.zeros_like(self.X)), axis=1)  # (E,)

    @property
    def grounded(self) -> bool:
        return self.anchors is not None

    @property
    def n_elements(self) -> int:
        return len(self.pairs)

    def initial_state(self) -> dict:
        return {}

    def _vector(self, u: np.ndarray) -> np.ndarray:
        """Current spring vector ``x2 - x1`` (E,3); for ground springs ``x_node - anchor``."""
        x = self.X + np.asarray(u, dtype=np.float64).reshape(-1, 3)        # (n,3)
        if self.grounded:
            return x[self.pairs[:, 0]] - self.anchors
        return x[self.pairs[:, 1]] - x[self.pairs[:, 0]]

    def _force(self, d: np.ndarray) -> np.ndarray:
        return self.stiffness * (np.linalg.norm(d, axis=1) - self.rest_length)  # (E,)

    def evaluate(self, u: np.ndarray, state_committed: dict, dt: float, activation: float,
                 out: tuple[np.ndarray, np.ndarray] | None = None) -> BlockEval:
        """``ke`` (E,6,6) or (E,3,3), ``fe`` (E,6) or (E,3) at ``u`` (n,3) mm; ``det_f_min`` is
        ones (springs cannot invert)."""
        n_dof = self.dofs.shape[1]
        ke, fe = element_buffers(self.n_elements, n_dof, out)
        d = self._vector(u)                                                # (E,3)
        ke6 = np.empty((self.n_elements, 6, 6))                            # (E,6,6)
        fe6 = np.empty((self.n_elements, 6))                               # (E,6)
        axial_pair(d, self._force(d), self.stiffness, ke6, fe6)
        # a ground spring is the pair (anchor, node): keep the node's (second) block
        ke[:] = ke6[:, 3:, 3:] if self.grounded else ke6
        fe[:] = fe6[:, 3:] if self.grounded else fe6
        return BlockEval(ke, fe, {}, np.ones(self.n_elements))

    def outputs(self, u: np.ndarray, state: dict) -> dict[str, np.ndarray]:
        """``force`` (E,) N axial (tension > 0) and ``length`` (E,) mm."""
        d = self._vector(u)
        return {"force": self._force(d), "length": np.linalg.norm(d, axis=1)}
