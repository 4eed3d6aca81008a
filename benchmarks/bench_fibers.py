"""Laplace fibre field: myomesh (vectorised hex8 assembly + AMG-CG) against scikit-fem.

Same work in both: the hex8 Laplace stiffness on a structured, smoothly distorted box mesh
(2x2x2 Gauss points), Dirichlet u = 0 / u = 1 on the two end faces, and the solve. scikit-fem
assembles with its own basis machinery and solves with its default sparse direct solver
(``skfem.solve``, scipy's SuperLU); myomesh with :func:`meshing.fibers.laplace_fibres`, which
also computes the per-element fibres. The two potentials are compared (max |du|).

Prints a table and writes ``benchmarks/results/fibers.json`` (atomically). The machine is
shared (2 cores, 7 people): timings are noisy, each is the best of ``REPEATS`` runs.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import skfem
from skfem.helpers import dot, grad
from skfem.io.meshio import to_meshio

from myomesh.meshing.fibers import laplace_fibres, laplace_stiffness
from myomesh.atomic import write_json
from myomesh.mesh import Mesh

SIZES = (16, 30)          # elements per side: 4k and 27k hexes
REPEATS = 2


@skfem.BilinearForm
def _laplace(u, v, _):
    return dot(grad(u), grad(v))


def _best(fn):
    best, out = np.inf, None
    for _ in range(REPEATS):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def case(n: int) -> dict:
    g = np.linspace(0, 1, n + 1)
    m = skfem.MeshHex.init_tensor(g, g, g)
    x, y, z = m.p
    m = skfem.MeshHex(np.array([x + 0.1 * np.sin(np.pi * z) * y, y * (1 + 0.2 * x), 4 * z]), m.t)
    zero = np.flatnonzero(np.isclose(m.p[2], 0))
    one = np.flatnonzero(np.isclose(m.p[2], 4))

    def peer():
        basis = skfem.Basis(m, skfem.ElementHex1(), intorder=3)   # 2x2x2 Gauss
        k = _laplace.assemble(basis)
        u = np.zeros(m.p.shape[1])
        u[one] = 1.0
        return skfem.solve(*skfem.condense(k, np.zeros_like(u), x=u, D=np.r_[zero, one]))

    def peer_assembly():
        return _laplace.assemble(skfem.Basis(m, skfem.ElementHex1(), intorder=3))

    mm = to_meshio(m)
    mesh = Mesh(nodes=mm.points, hexes=mm.cells_dict["hexahedron"])
    ids = np.arange(mesh.n_hexes)

    def ours():
        return laplace_fibres(mesh, ids, zero, one)

    def ours_assembly():
        return laplace_stiffness(mesh.nodes[mesh.hexes], mesh.hexes, mesh.n_nodes)

    t_peer, u_peer = _best(peer)
    t_ours, res = _best(ours)
    ta_peer, _ = _best(peer_assembly)
    ta_ours, _ = _best(ours_assembly)
    return {"hexes": mesh.n_hexes, "nodes": mesh.n_nodes,
            "skfem_s": t_peer, "myomesh_s": t_ours, "ratio_total": t_peer / t_ours,
            "skfem_assembly_s": ta_peer, "myomesh_assembly_s": ta_ours,
            "ratio_assembly": ta_peer / ta_ours,
            "max_abs_du": float(np.abs(res.potential - u_peer).max()),
            "myomesh_elements_per_s": mesh.n_hexes / t_ours}


def main() -> None:
    rows = [case(n) for n in SIZES]
    print(f"{'hexes':>8} {'skfem s':>9} {'myomesh s':>10} {'ratio':>6} "
          f"{'asm skfem':>10} {'asm ours':>9} {'ratio':>6} {'max|du|':>9}")
    for r in rows:
        print(f"{r['hexes']:>8} {r['skfem_s']:>9.3f} {r['myomesh_s']:>10.3f} "
              f"{r['ratio_total']:>6.2f} {r['skfem_assembly_s']:>10.3f} "
              f"{r['myomesh_assembly_s']:>9.3f} {r['ratio_assembly']:>6.2f} "
              f"{r['max_abs_du']:>9.1e}")
    out = Path(__file__).resolve().parent / "results" / "fibers.json"
    write_json(out, {"benchmark": "Laplace fibre field, hex8, structured distorted box",
                     "peer": f"scikit-fem {skfem.__version__} (assembly + skfem.solve)",
                     "note": "shared 2-core machine, best of %d runs; ratio = skfem / myomesh"
                             % REPEATS, "rows": rows})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
