"""A meshed muscle's architecture: fibre length and pennation per element, PCSA.

**Fibre length.** The fibre through an element runs down the fibre potential u to the origin
and up it to the insertion (the Laplace potential of meshing/fibers.py: u = 0 on the origin,
1 on the insertion, no interior extremum, so every element but those at an end has a
neighbour below it and one above). Along a fibre the potential rises at the rate
g = grad u . a0 per mm (|grad u| for Laplace fibres, which follow grad u), so a rise du is
ds = du / g of fibre. Element by element in order of u, each element's *predecessor* is the
neighbour (sharing a node) strictly below it whose centroid lies most nearly backwards along
the element's fibre a0, and the fibre's length from the origin to the centroid c_e is

    T_o(e) = T_o(p) + (u_e - u_p) / ((g_e + g_p) / 2)                               [mm]

starting at T_o = u_e / g_e in an element with no neighbour below (the rise from the origin's
u = 0; g is floored at a tenth of its median, as inside an end region u is flat, and a start
takes at least the median g: an element below which no neighbour lies though its u is well
above 0 is a discrete local minimum of the centroid values, not an end). T_i, up to the
insertion (u = 1), is the same with u reversed, and L_e = T_o + T_i.
The length follows the potential, not the element chain: a potential linear along straight
fibres gives every fibre length exactly, whichever neighbours the chain steps through, and the
chain never leaves the muscle, so coarse voxel surfaces do not cut fibres short. Without a
Laplace potential (principal-axis fibres, or a piece no end reaches) u is the position along
the fibre, u = c . a0, g = 1, and the fibre starts half an element (h/2) before the first
element.

**Pennation.** theta_e, the angle between a0_e and the muscle's line of action, the unit
vector from the origin region's centroid to the insertion region's (else the mean fibre).

**PCSA** (physiological cross-sectional area, as Choi & Blemker 2013 and Blemker & Delp 2005
compute it on a fibre field): the volume each fibre length holds, projected on the line of
action,

    PCSA = sum_e V_e cos(theta_e) / L_e                                           [mm^2]

which is V / L for a parallel-fibred muscle of uniform fibre length L. The maximal isometric
force of the muscle is then phi sigma0 PCSA (docs/fiber.md): each fibre at its optimal length
pulls sigma0 per unit fibre cross-section, phi of the volume is fibres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from myomesh.meshing.attachments import median_edge_mm
from myomesh.meshing.hexbasis import centroid_gradients
from myomesh.meshing.hexfaces import hex_volumes
from myomesh.mesh import Mesh


@dataclass(frozen=True)
class Architecture:
    """Per element of ``hex_ids`` (e,): ``fibre_length_mm`` (e,), ``pennation_deg`` (e,),
    ``volume_mm3`` (e,); the ``line_of_action`` (3,) unit vector and ``pcsa_mm2``."""

    hex_ids: np.ndarray
    fibre_length_mm: np.ndarray
    pennation_deg: np.ndarray
    volume_mm3: np.ndarray
    line_of_action: np.ndarray
    pcsa_mm2: float

    @property
    def summary(self) -> dict:
        """JSON-able figures: volume (ml), fibre length and pennation (volume-weighted mean,
        min, max), PCSA (mm^2), the line of action."""
        w = self.volume_mm3 / self.volume_mm3.sum()
        return {"volume_ml": float(self.volume_mm3.sum() / 1e3),
                "fibre_length_mm": {"mean": float(w @ self.fibre_length_mm),
                                    "min": float(self.fibre_length_mm.min()),
                                    "max": float(self.fibre_length_mm.max())},
                "pennation_deg": {"mean": float(w @ self.pennation_deg),
                                  "max": float(self.pennation_deg.max())},
                "pcsa_mm2": self.pcsa_mm2,
                "line_of_action": self.line_of_action.tolist()}


def _neighbours(hexes: np.ndarray) -> sp.csr_matrix:
    """Element adjacency (e, e) through shared nodes, without the diagonal."""
    e = len(hexes)
    incidence = sp.csr_matrix((np.ones(hexes.size), (np.repeat(np.arange(e), 8),
                                                      hexes.ravel())))         # (e, n)
    adjacency = (incidence @ incidence.T).tocsr()
    adjacency.setdiag(0)
    adjacency.eliminate_zeros()
    return adjacency


def _length_from_end(u: np.ndarray, rate: np.ndarray, start: np.ndarray,
                     adjacency: sp.csr_matrix, centroids: np.ndarray,
                     fibres: np.ndarray) -> np.ndarray:
    """T (e,) mm from the end where ``u`` (e,) is least: ``rate`` (e,) du/ds along the
    ``fibres`` (e, 3), which point away from that end; ``start`` (e,) mm the length before an
    element with no neighbour below."""
    tol = 1e-9 * max(float(np.ptp(u)), 1e-300)
    length = np.zeros(len(u))
    for e in np.argsort(u, kind="stable"):
        row = adjacency.indices[adjacency.indptr[e]:adjacency.indptr[e + 1]]
        below = row[u[row] < u[e] - tol]
        if below.size == 0:
            length[e] = start[e]
            continue
        step = centroids[e] - centroids[below]                                   # (b, 3)
        p = below[np.argmax(step @ fibres[e] / np.linalg.norm(step, axis=1))]
        length[e] = length[p] + (u[e] - u[p]) / (0.5 * (rate[e] + rate[p]))
    return length


def fibre_lengths(mesh: Mesh, hex_ids: np.ndarray, fibres: np.ndarray,
                  potential: np.ndarray | None = None) -> np.ndarray:
    """Length (mm) of the fibre through each element of ``hex_ids`` (e,): ``fibres`` (e, 3)
    unit a0 from origin to insertion, ``potential`` (n_nodes,) the fibre potential, 0 at the
    origin and 1 at the insertion (None, or NaN on an element: u = c . a0; module
    docstring)."""
    hex_ids = np.asarray(hex_ids, dtype=np.int64)
    hexes = mesh.hexes[hex_ids]                                                  # (e, 8)
    coords = mesh.nodes[hexes]                                                   # (e, 8, 3)
    centroids = coords.mean(axis=1)                                              # (e, 3)
    h = median_edge_mm(mesh, hex_ids)
    u = np.einsum("ei,ei->e", centroids, fibres)                                 # (e,) mm
    rate = np.ones(len(hex_ids))                                                 # (e,) 1/mm
    start_o = start_i = np.full(len(hex_ids), 0.5 * h)                           # (e,) mm
    if potential is not None:
        nodal = potential[hexes]                                                 # (e, 8)
        known = ~np.isnan(nodal).any(axis=1)        # pieces no end reaches: u = c . a0
        grad = np.einsum("eai,ea->ei", centroid_gradients(coords[known]), nodal[known])
        g = np.einsum("ei,ei->e", grad, fibres[known])                           # (k,) 1/mm
        floor = 0.1 * float(np.median(g[g > 0])) if (g > 0).any() else 1.0
        rate[known] = np.maximum(g, floor)          # flat inside an end region
        u[known] = nodal[known].mean(axis=1)
        start_o, start_i = start_o.copy(), start_i.copy()
        # a start below the median rate is a discrete local extremum of u, not an end
        start_rate = np.maximum(rate[known], float(np.median(rate[known])))
        start_o[known] = u[known] / start_rate
        start_i[known] = (1.0 - u[known]) / start_rate
    adjacency = _neighbours(hexes)
    return (_length_from_end(u, rate, start_o, adjacency, centroids, fibres)
            + _length_from_end(-u, rate, start_i, adjacency, centroids, -fibres))


def muscle_architecture(mesh: Mesh, hex_ids: np.ndarray, fibres: np.ndarray,
                        origin: np.ndarray | None, insertion: np.ndarray | None,
                        potential: np.ndarray | None = None) -> Architecture:
    """The architecture of the muscle ``hex_ids`` (e,) with fibres (e, 3) and its fibre
    ``potential`` (n_nodes,; None for principal-axis fibres); its line of action runs from
    the centroid of the ``origin`` nodes to that of the ``insertion`` nodes, or along the
    mean fibre direction when the ends are not known."""
    hex_ids = np.asarray(hex_ids, dtype=np.int64)
    if origin is not None and insertion is not None:
        line = mesh.nodes[insertion].mean(axis=0) - mesh.nodes[origin].mean(axis=0)   # (3,)
    else:
        line = fibres.mean(axis=0)
    line = line / np.linalg.norm(line)
    cos = np.clip(np.abs(fibres @ line), 0.0, 1.0)                              # (e,)
    lengths = fibre_lengths(mesh, hex_ids, fibres, potential)
    volumes = hex_volumes(mesh.nodes, mesh.hexes[hex_ids])                      # (e,) mm^3
    return Architecture(hex_ids, lengths, np.degrees(np.arccos(cos)), volumes, line,
                        float(np.sum(volumes * cos / lengths)))
