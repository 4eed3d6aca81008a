"""Gordon's stretch of the Hill hexes with ``gordon_at: fascicle``: smoothed along the fibres.

Such a hex takes the descending limb of Gordon's curve (eq. 4's σ0 g) at λ_g, the
start-of-step sarcomere stretch λ_p smoothed along the fibres over the length ℓ (mm, the
material's ``fascicle_length_mm``): the field of the screened Poisson problem along the fibres
(the gradient regularisation of softening materials, Peerlings, de Borst, Brekelmans & de
Vree 1996, Int J Numer Meth Eng 39:3391-3403, with a diffusivity along a0 alone)::

    λ_g - div(ℓ² (a0 ⊗ a0) grad λ_g) = λ_p      in the muscle's hexes, natural boundaries

discretised on the hexes' nodes (Q1; the reference configuration, Gauss points of the hex
element) with a lumped mass: (M + K) λ_node = M λ_e, M the nodes' share V_e / 8 of each hex,
K_ab = Σ_q W_q ℓ² (a0 · ∇N_a)(a0 · ∇N_b), λ_e the mean of ^tλ_p over hex e's Gauss points;
each hex takes the mean of its 8 nodes. Along a fibre of length L it is a moving average over
about ℓ (ℓ ≫ L: the fibre's mean); across fibres nothing is smoothed beyond the one element
that the projection to the nodes mixes. The hexes of all such blocks are one domain (a
fusiform muscle's fibre-fraction zones are blocks of one muscle; muscles that share nodes
share them here too).

Why: on the descending limb of Gordon's curve a local Hill law softens, and a continuum there
splits into a short phase and a long one, with a mesh-dependent share of each
(docs/validation.md). Sarcomeres in series along a fascicle share one force; the paper's 1-D
Hill fibre gives them one stretch. Explicit, as eq. (4)'s ^tσ0: λ_g is fixed within a step, so
it adds nothing to the tangent. The kernel takes the descending limb of Gordon's curve at λ_g
and its ascending limb at the point's own stretch (solver/materials/hill.py), so that a point
shorter than its neighbours still loses force.

:meth:`FascicleStretch.commit` sets ``lam_fascicle`` (E, 8) in those blocks' states from their
``lam_p``; the solver calls it on the initial states and on each converged increment.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix, diags

from myomesh.solver.materials.hill import FASCICLE

STATE = "lam_fascicle"


def takes_fascicle(material) -> bool:
    """Whether a block's material takes Gordon's curve at the fibre-smoothed stretch."""
    muscle = getattr(material, "muscle", None)
    return getattr(muscle, "gordon_at", None) == FASCICLE and material.kind == "solid"


class FascicleStretch:
    """The smoothing over the hex blocks ``block_ids`` (indices into the system's blocks),
    each a :class:`solver.elements.hex8.Hex8Block` with its material's
    ``fascicle_length_mm`` ℓ."""

    def __init__(self, block_ids: list[int], blocks: list):
        from scipy.sparse.linalg import splu   # only a model with such blocks loads it
        self.block_ids = block_ids
        cells = np.concatenate([b.cells for b in blocks])                  # (h, 8) node ids
        nodes, local = np.unique(cells, return_inverse=True)
        self.local = local.reshape(cells.shape)                            # (h, 8)
        self.sizes = [b.n_elements for b in blocks]
        G = np.concatenate([b.G for b in blocks])                          # (h, 8, 8, 3)
        W = np.concatenate([b.W for b in blocks])                          # (h, 8)
        a0 = np.concatenate([b.fibre for b in blocks])                     # (h, 3)
        ell = np.concatenate([np.full(b.n_elements, b.material.fascicle_length)
                              for b in blocks])                            # (h,) mm
        along = np.einsum("eqaj,ej->eqa", G, a0)                           # (h, 8, 8)
        ke = np.einsum("e,eq,eqa,eqb->eab", ell**2, W, along, along)       # (h, 8, 8) mm^3
        self.volume = W.sum(axis=1)                                        # (h,) mm^3
        n = len(nodes)
        rows = np.repeat(self.local, 8, axis=1).ravel()
        cols = np.tile(self.local, (1, 8)).ravel()
        K = coo_matrix((ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()
        self.mass = np.bincount(self.local.ravel(), np.repeat(self.volume / 8.0, 8),
                                minlength=n)                               # (n,) mm^3
        self.solve = splu((K + diags(self.mass)).tocsc()).solve

    @classmethod
    def build(cls, model_blocks, blocks) -> "FascicleStretch | None":
        """For a model's blocks and the built ``blocks``, or None when no hex block takes
        ``gordon_at: fascicle``."""
        chosen = [i for i, (b, blk) in enumerate(zip(model_blocks, blocks))
                  if b.kind == "hex" and takes_fascicle(blk.material)]
        return cls(chosen, [blocks[i] for i in chosen]) if chosen else None

    def smooth(self, lam_e: np.ndarray) -> np.ndarray:
        """λ_g (h,) per hex of the smoothed field for hex values ``lam_e`` (h,)."""
        rhs = np.bincount(self.local.ravel(), np.repeat(self.volume * lam_e / 8.0, 8),
                          minlength=len(self.mass))                        # (n,)
        return self.solve(rhs)[self.local].mean(axis=1)

    def commit(self, states: list) -> list:
        """``states`` with ``lam_fascicle`` (E, 8) of the chosen blocks set from their
        ``lam_p`` (E, 8) (module docstring); the other states are passed through."""
        lam_e = np.concatenate([states[b]["lam_p"].mean(axis=1) for b in self.block_ids])
        smooth = self.smooth(lam_e)
        out, start = list(states), 0
        for b, size in zip(self.block_ids, self.sizes):
            part = smooth[start:start + size]
            start += size
            out[b] = states[b] | {STATE: np.repeat(part[:, None], 8, axis=1)}
        return out
