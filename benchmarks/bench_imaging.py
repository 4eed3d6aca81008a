"""Benchmark: read and segment a ~512 x 512 x 400 phantom CT DICOM series, side by side with a
plain SimpleITK ``ImageSeriesReader`` read of the same series, in the same run.

The phantom (0.3 x 0.3 mm in-plane on a 512 matrix, 1.5 mm slices, like a clinical arm CT) is
written once as DICOM into a temporary folder (~200 MB). Each measurement then runs in a fresh
Python process so that its peak resident memory (``ru_maxrss``) is its own; the time excludes
imports. ``baseline`` is the same process doing nothing, for reference.

    python benchmarks/bench_imaging.py            # prints a table, writes results/imaging.json

The machine is shared (2 cores, other jobs running): timings are noisy; ratios are what to
read.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).parent / "results" / "imaging.json"
TASKS = ("baseline", "simpleitk_read", "myomesh_read", "myomesh_read_segment")


def segment_config(landmarks: dict) -> dict:
    """Bones seeded by the phantom landmarks; the biceps grown inside a box around the arm."""
    return {"landmarks": landmarks,
            "bones": {"threshold_hu": 400, "labels": [
                {"name": "humerus", "seed": "humerus_shaft"},
                {"name": "radius", "seed": "radius_shaft"},
                {"name": "ulna", "seed": "ulna_shaft"}]},
            "muscles": [{"name": "biceps", "id": 4, "seeds": ["biceps_belly"],
                         "window_hu": [-15, 80], "opening_mm": 2.5, "closing_mm": 2.0,
                         "roi": {"min": [-45, -85, 30], "max": [50, -15, 310]}}]}


def worker(task: str, folder: Path) -> dict:
    """Run one task in this process; returns seconds and peak RSS (MB)."""
    import numpy as np
    import SimpleITK as sitk

    from myomesh.imaging.io import read_volume
    from myomesh.imaging.segment import segment
    start = time.perf_counter()
    out = {}
    if task == "simpleitk_read":
        reader = sitk.ImageSeriesReader()
        reader.SetFileNames(reader.GetGDCMSeriesFileNames(str(folder / "ct")))
        out["shape"] = list(reader.Execute().GetSize())
    elif task in ("myomesh_read", "myomesh_read_segment"):
        volume = read_volume(folder / "ct")
        out["shape"] = list(volume.shape)
        if task == "myomesh_read_segment":
            landmarks = json.loads((folder / "landmarks.json").read_text())
            labels = segment(volume, segment_config(landmarks))
            seconds = time.perf_counter() - start
            np.save(folder / "segmented.npy", labels.array)     # for the Dice, not timed
            out["ids"] = {e.name: e.id for e in labels.table.entries}
            return {"seconds": seconds, "peak_rss_mb": _peak_mb(), **out}
    return {"seconds": time.perf_counter() - start, "peak_rss_mb": _peak_mb(), **out}


def dice_scores(folder: Path, ids: dict) -> dict:
    """Dice of the segmented bones and biceps against the phantom ground truth."""
    import numpy as np

    from myomesh.imaging.phantom import LABELS
    seg, truth = np.load(folder / "segmented.npy"), np.load(folder / "truth.npy")
    out = {}
    for name in ("humerus", "radius", "ulna", "biceps"):
        a, b = seg == ids[name], truth == LABELS.by_name(name).id
        out[name] = round(float(2 * (a & b).sum() / (a.sum() + b.sum())), 4)
    return out


def _peak_mb() -> float:
    """Peak resident memory of this process image (VmHWM: unlike ru_maxrss on Linux, it does
    not inherit the parent's high-water mark across fork + exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def generate(folder: Path, spacing_xy: float, spacing_z: float, matrix: int) -> dict:
    import numpy as np

    from myomesh.imaging.dicom import write_dicom_series
    from myomesh.imaging.phantom import make_arm_phantom
    start = time.perf_counter()
    ph = make_arm_phantom(spacing_mm=(spacing_xy, spacing_xy, spacing_z), matrix=matrix)
    made = time.perf_counter() - start
    write_dicom_series(ph.volume, folder / "ct")
    written = time.perf_counter() - start - made
    (folder / "landmarks.json").write_text(json.dumps(
        {k: [float(v) for v in p] for k, p in ph.landmarks.items()}))
    np.save(folder / "truth.npy", ph.labels.array)
    size = sum(p.stat().st_size for p in (folder / "ct").iterdir())
    return {"shape": list(ph.volume.shape), "spacing_mm": [spacing_xy, spacing_xy, spacing_z],
            "phantom_seconds": made, "dicom_write_seconds": written,
            "dicom_mb": size / 2 ** 20}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", choices=TASKS)
    parser.add_argument("folder", nargs="?", type=Path)
    parser.add_argument("--spacing-xy", type=float, default=0.3)
    parser.add_argument("--spacing-z", type=float, default=1.5)
    parser.add_argument("--matrix", type=int, default=512)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker, args.folder)))
        return 0
    folder = Path(tempfile.mkdtemp(prefix="myomesh-bench-imaging-"))
    try:
        print("generating the phantom series ...", flush=True)
        setup = generate(folder, args.spacing_xy, args.spacing_z, args.matrix)
        print(f"  {'x'.join(map(str, setup['shape']))} voxels, {setup['dicom_mb']:.0f} MB of "
              f"DICOM (phantom {setup['phantom_seconds']:.1f} s, DICOM write "
              f"{setup['dicom_write_seconds']:.1f} s)", flush=True)
        results = {}
        for task in TASKS:
            out = subprocess.run([sys.executable, __file__, "--worker", task, str(folder)],
                                 check=True, capture_output=True, text=True)
            results[task] = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"  {task}: {results[task]['seconds']:.2f} s", flush=True)
        results["myomesh_read_segment"]["dice"] = dice_scores(
            folder, results["myomesh_read_segment"].pop("ids"))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    base = results["simpleitk_read"]
    print(f"\n{'task':24s} {'seconds':>9s} {'peak RSS MB':>12s} {'time / SimpleITK':>17s}")
    for task in TASKS:
        r = results[task]
        ratio = r["seconds"] / base["seconds"] if task != "baseline" else float("nan")
        print(f"{task:24s} {r['seconds']:9.2f} {r['peak_rss_mb']:12.0f} {ratio:17.2f}")
    print(f"Dice vs ground truth: {results['myomesh_read_segment']['dice']}")
    ratios = {"read_time_vs_simpleitk": results["myomesh_read"]["seconds"] / base["seconds"],
              "read_segment_time_vs_simpleitk_read":
                  results["myomesh_read_segment"]["seconds"] / base["seconds"],
              "read_peak_rss_vs_simpleitk":
                  results["myomesh_read"]["peak_rss_mb"] / base["peak_rss_mb"]}
    from myomesh.atomic import write_json
    write_json(RESULTS, {"benchmark": "imaging: read + segment a phantom CT DICOM series",
                         "peer": "SimpleITK ImageSeriesReader (GDCM)", "setup": setup,
                         "results": results, "ratios": ratios,
                         "machine": {"python": platform.python_version(),
                                     "platform": platform.platform(),
                                     "note": "shared 2-core machine, noisy timings"}})
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
