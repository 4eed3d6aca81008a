"""Meshing benchmark: a 512 x 512 x 400 phantom label map at 0.5 mm to hexes at 1 mm and 2 mm.

Work: the arm phantom's ground-truth label map (``imaging.phantom.make_arm_phantom`` at 1 mm,
nearest-upsampled to 0.5 mm, 400 slices around the elbow, padded to a 512 x 512 matrix; the
phantom at 0.5 mm directly is 512 x 512 x 1153 voxels) meshed into hexes of every label:

- ``myomesh majority``: ``hexmesh_from_labels`` (exact partial-volume fractions, node sets,
  interface sets), then Laplace fibres of the biceps when ``meshing.fibers`` is importable;
- ``myomesh centre``: the same with ``partial_volume="centre"`` (no fraction computation);
- ``pyvista threshold``: the peer route: the label map sampled at the cell centres (numpy
  stride), ``pv.ImageData`` with cell labels, ``threshold`` to an unstructured grid of
  VTK_VOXEL cells, and the node permutation [0, 1, 3, 2, 4, 5, 7, 6] to true HEXAHEDRON cells.
  It produces the hex cells only (no sets, shared nodes across labels).

Each case runs in a fresh process; peak memory is that process's max RSS (it includes the
~100 MB input label map every case loads). The machine (2 cores) is shared with other jobs, so
timings are noisy: compare the ratios. Writes ``benchmarks/results/meshing.json``.

Quality section: on each ``myomesh majority`` mesh (1 mm and 2 mm), in the same process after
meshing, the 19 hex metrics of ``meshing.quality.hex_quality`` against the peer computing the
same metrics: ``pyvista cell_quality`` with the 18 pyvista measures plus ``vtkMeshQuality``'s
hex edge ratio (building the UnstructuredGrid is not timed). Also the scaled Jacobian alone
(``min_scaled_jacobian`` vs ``cell_quality("scaled_jacobian")``), the report statistics, and
the largest relative difference to VTK over all metrics. ``--before REF`` also times
``meshing/quality.py`` as it was at git commit REF (e.g. the NumPy formulation, 7843b72).
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing as mp
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHAPE = (512, 512, 400)
SPACING = 0.5
SIZES_MM = (1.0, 2.0)


def build_label_map(path: Path) -> dict:
    """Write the benchmark label map (uint8 (512, 512, 400)) to ``path`` (.npy)."""
    from myomesh.imaging.phantom import make_arm_phantom

    phantom = make_arm_phantom(spacing_mm=1.0)
    coarse = phantom.labels.array  # (ni, nj, nk) at 1 mm
    fine = coarse.repeat(2, 0).repeat(2, 1).repeat(2, 2)  # 0.5 mm, nearest
    elbow_k = int(round(phantom.labels.geometry.world_to_index([0.0, 0.0, 0.0])[2] * 2))
    k0 = max(0, min(elbow_k - SHAPE[2] // 2, fine.shape[2] - SHAPE[2]))
    fine = fine[:, :, k0:k0 + SHAPE[2]]
    out = np.zeros(SHAPE, dtype=np.uint8)
    ni, nj = min(fine.shape[0], SHAPE[0]), min(fine.shape[1], SHAPE[1])
    oi, oj = (SHAPE[0] - ni) // 2, (SHAPE[1] - nj) // 2
    out[oi:oi + ni, oj:oj + nj] = fine[:ni, :nj]
    np.save(path, out)
    return {"labels": [e.name for e in phantom.labels.table.entries],
            "labelled_voxels": int(np.count_nonzero(out))}


def _case(kind: str, h: float, path: str, before: str | None, queue) -> None:
    from myomesh.imaging.phantom import LABELS
    from myomesh.imaging.volume import Geometry, LabelMap

    import pyvista as pv  # imports stay outside the timed region

    from myomesh.meshing.hexmesh import hexmesh_from_labels

    array = np.load(path)
    labels = LabelMap(array, Geometry((SPACING,) * 3), LABELS)
    result: dict = {"case": kind, "element_mm": h}
    t0 = time.perf_counter()
    if kind == "pyvista threshold":
        f = int(round(h / SPACING))
        centre = array[f // 2::f, f // 2::f, f // 2::f]  # (nI, nJ, nK) cell-centre samples
        image = pv.ImageData(dimensions=np.array(centre.shape) + 1, spacing=(h,) * 3,
                             origin=(-0.5 * SPACING,) * 3)
        image.cell_data["label"] = centre.ravel(order="F")
        grid = image.threshold(0.5, scalars="label")
        voxels = grid.cells_dict[pv.CellType.VOXEL]  # (m, 8) voxel order
        hexes = voxels[:, [0, 1, 3, 2, 4, 5, 7, 6]]  # (m, 8) VTK HEXAHEDRON order
        result["hexes"] = int(len(hexes))
        result["nodes"] = int(grid.n_points)
        result["seconds"] = time.perf_counter() - t0
    else:
        rule = "majority" if kind.endswith("majority") else "centre"
        mesh = hexmesh_from_labels(labels, element_size_mm=h, partial_volume=rule)
        result["hexes"], result["nodes"] = mesh.n_hexes, mesh.n_nodes
        result["seconds"] = time.perf_counter() - t0  # meshing only; fibres timed apart
        if rule == "majority":
            result |= _fibres(mesh)
    result["elements_per_s"] = result["hexes"] / result["seconds"]
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if kind == "myomesh majority":
        result["quality"] = _quality(mesh, before)
    queue.put(result)


def _quality_before(ref: str):
    """``meshing/quality.py`` as at git commit ``ref``, imported as a separate module."""
    source = subprocess.run(["git", "show", f"{ref}:meshing/quality.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "quality_before.py"
        path.write_text(source)
        spec = importlib.util.spec_from_file_location("quality_before", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return module


def _timed(fn, *args, **kwargs):
    """(value, wall seconds, CPU seconds of all threads) of fn(*args, **kwargs)."""
    t0, c0 = time.perf_counter(), time.process_time()
    value = fn(*args, **kwargs)
    return value, time.perf_counter() - t0, time.process_time() - c0


def _quality(mesh, before: str | None) -> dict:
    """Hex quality of ``mesh``: myomesh vs pyvista/VTK on the same 19 metrics (seconds)."""
    import numba
    import pyvista as pv
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy

    from myomesh.meshing.quality import build_quality_report, hex_quality, min_scaled_jacobian

    grid = pv.UnstructuredGrid({pv.CellType.HEXAHEDRON: mesh.hexes}, mesh.nodes)
    hex_quality(mesh.nodes, mesh.hexes[:8])  # loads the cached numba kernels (not timed)
    min_scaled_jacobian(mesh.nodes, mesh.hexes[:8])
    ours, t_ours, cpu_ours = _timed(hex_quality, mesh.nodes, mesh.hexes)
    names = sorted(set(ours) - {"edge_ratio"})

    def peer():
        cells = grid.cell_quality(names).cell_data
        f = vtk.vtkMeshQuality()
        f.SetInputData(grid)
        f.SetHexQualityMeasureToEdgeRatio()
        f.Update()
        edge = vtk_to_numpy(f.GetOutput().GetCellData().GetArray("Quality"))
        return {n: np.asarray(cells[n]) for n in names} | {"edge_ratio": edge}

    theirs, t_peer, cpu_peer = _timed(peer)
    diff = max(float(np.max(np.abs(ours[n] - theirs[n])
                            / np.maximum(1.0, np.abs(theirs[n])))) for n in ours)
    _, t_sj, _ = _timed(min_scaled_jacobian, mesh.nodes, mesh.hexes)
    _, t_sj_peer, _ = _timed(grid.cell_quality, "scaled_jacobian")
    _, t_report, _ = _timed(build_quality_report, mesh, quality=ours)
    out = {"metrics": len(ours), "numba_threads": numba.get_num_threads(), "myomesh_s": t_ours,
           "myomesh_cpu_s": cpu_ours, "us_per_hex": t_ours / mesh.n_hexes * 1e6,
           "pyvista_s": t_peer, "pyvista_cpu_s": cpu_peer,
           "time_ratio_vs_pyvista": t_ours / t_peer,
           "max_relative_difference_vs_vtk": diff, "scaled_jacobian_myomesh_s": t_sj,
           "scaled_jacobian_pyvista_s": t_sj_peer,
           "scaled_jacobian_ratio_vs_pyvista": t_sj / t_sj_peer, "report_statistics_s": t_report}
    if before:
        old = _quality_before(before)
        _, t_before, cpu_before = _timed(old.hex_quality, mesh.nodes, mesh.hexes)
        out |= {"before_ref": before, "before_s": t_before, "before_cpu_s": cpu_before,
                "speedup_vs_before": t_before / t_ours,
                "cpu_speedup_vs_before": cpu_before / cpu_ours}
    return out


def _fibres(mesh) -> dict:
    """Fibres of the biceps: Laplace between its automatic origin and insertion; when the
    400-slice crop leaves it only one contact region (its humeral origin lies above the
    crop), the principal-axis fallback."""
    try:
        from myomesh.meshing.attachments import choose_ends, contact_patches
        from myomesh.meshing.fibers import laplace_fibres, principal_axis_fibres
    except ImportError as exc:
        return {"fibres": f"not available ({exc})"}
    from myomesh.errors import MeshingError

    t0 = time.perf_counter()
    muscle = mesh.hex_sets["biceps"]
    partners = {n: mesh.hex_sets[n] for n in ("humerus", "radius", "biceps_tendon")
                if n in mesh.hex_sets}
    try:
        origin, insertion = choose_ends(contact_patches(mesh, muscle, partners), "biceps",
                                        mesh.nodes)
        laplace_fibres(mesh, muscle, origin.nodes, insertion.nodes, muscle="biceps",
                       unreached="principal_axis")
        method = "laplace"
    except MeshingError as exc:
        principal_axis_fibres(mesh, muscle)
        method = "principal axis"
        reason = str(exc)
    out = {"fibres": method, "fibres_s": time.perf_counter() - t0,
           "biceps_hexes": int(len(muscle))}
    if method != "laplace":
        out["laplace_not_used_because"] = reason
    return out


def run_case(kind: str, h: float, path: Path, before: str | None) -> dict:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_case, args=(kind, h, str(path), before, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", metavar="REF",
                        help="also time meshing/quality.py as at this git commit")
    args = parser.parse_args()
    from rich.console import Console
    from rich.table import Table

    from myomesh.atomic import write_json

    console = Console(width=150)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "labels.npy"
        t0 = time.perf_counter()
        info = build_label_map(path)
        console.print(f"label map {SHAPE} at {SPACING} mm built in "
                      f"{time.perf_counter() - t0:.1f} s ({info['labelled_voxels']} labelled)")
        results = []
        for h in SIZES_MM:
            for kind in ("myomesh majority", "myomesh centre", "pyvista threshold"):
                console.print(f"running {kind} at {h:g} mm ...")
                results.append(run_case(kind, h, path, args.before))
    table = Table(title="meshing benchmark (2 shared cores: timings are noisy)")
    for col in ("case", "h (mm)", "hexes", "seconds", "hexes/s", "peak RSS (MB)",
                "vs pyvista", "fibres"):
        table.add_column(col)
    ratios = {}
    for r in results:
        peer = next(p for p in results if p["case"] == "pyvista threshold"
                    and p["element_mm"] == r["element_mm"])
        r["time_ratio_vs_pyvista"] = r["seconds"] / peer["seconds"]
        ratios[f"{r['case']} @ {r['element_mm']:g} mm"] = r["time_ratio_vs_pyvista"]
        fib = r.get("fibres", "-")
        if "fibres_s" in r:
            fib += f" {r['fibres_s']:.1f} s"
        table.add_row(r["case"], f"{r['element_mm']:g}", str(r["hexes"]), f"{r['seconds']:.2f}",
                      f"{r['elements_per_s']:.3g}", f"{r['peak_rss_mb']:.0f}",
                      f"{r['time_ratio_vs_pyvista']:.2f}x", fib)
    console.print(table)
    console.print(_quality_table(results))
    out = ROOT / "benchmarks" / "results" / "meshing.json"
    write_json(out, {"label_map": {"shape": SHAPE, "spacing_mm": SPACING} | info,
                     "note": "2 shared cores; seconds include each case's own work only "
                             "(not loading the label map); peak RSS includes the input",
                     "results": results, "time_ratio_vs_pyvista": ratios,
                     "quality_time_ratio_vs_pyvista": {
                         f"{r['element_mm']:g} mm": r["quality"]["time_ratio_vs_pyvista"]
                         for r in results if "quality" in r}})
    console.print(f"wrote {out}")
    return 0


def _quality_table(results: list[dict]):
    from rich.table import Table

    table = Table(title="hex quality, 19 metrics (2 shared cores: timings are noisy)")
    for col in ("h (mm)", "hexes", "myomesh s (CPU)", "µs/hex", "pyvista s (CPU)", "vs pyvista",
                "SJ only vs pyvista", "before s (CPU)", "speedup", "max rel diff vs VTK"):
        table.add_column(col)
    for r in results:
        q = r.get("quality")
        if q is None:
            continue
        table.add_row(f"{r['element_mm']:g}", str(r["hexes"]),
                      f"{q['myomesh_s']:.2f} ({q['myomesh_cpu_s']:.2f})",
                      f"{q['us_per_hex']:.2f}", f"{q['pyvista_s']:.2f} ({q['pyvista_cpu_s']:.2f})",
                      f"{q['time_ratio_vs_pyvista']:.2f}x",
                      f"{q['scaled_jacobian_ratio_vs_pyvista']:.2f}x",
                      f"{q['before_s']:.1f} ({q['before_cpu_s']:.1f})" if "before_s" in q else "-",
                      f"{q['speedup_vs_before']:.0f}x" if "before_s" in q else "-",
                      f"{q['max_relative_difference_vs_vtk']:.1e}")
    return table


if __name__ == "__main__":
    sys.exit(main())
