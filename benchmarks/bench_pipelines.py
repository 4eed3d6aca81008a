"""Up-to-date checks of the cached pipeline: myomesh's content-hash cache against Snakemake's.

Same work in both: decide, for one subject whose seven stages are all complete, that nothing
has to run. myomesh (``run_pipeline(..., dry_run=True)``) recomputes every stage key and
re-hashes every stage folder's content (SHA-256 over all files), so an output edited by hand
is caught; Snakemake (``snakemake -n`` on pipelines/workflow/Snakefile, the same stages as rules)
compares file modification times of the stage records and its own metadata. Both are run on
the output of one tiny-phantom run (the tests' config: 2 mm phantom, 8 mm hexes, 6 return
increments), which is made first if missing (about a minute).

Also timed: hashing the whole output folder (``pipelines.cache.digest_tree``) against plain
``hashlib.sha256`` over the same bytes read in one go, to show the digest's overhead.

Prints a table and writes ``benchmarks/results/pipelines.json`` (atomically). The machine is
shared (2 cores, 7 people): timings are noisy; each figure is the best of ``REPEATS`` runs.
Snakemake's figure includes its process start (it is a command-line tool), myomesh's does not
(it is also the library call the CLI makes); the start-up of ``myomesh run --dry-run`` is
timed separately for a like-for-like comparison.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from myomesh.atomic import write_json
from myomesh.pipelines.cache import digest_tree
from myomesh.pipelines.commands.workflow import SNAKEFILE
from myomesh.pipelines.config import load_config
from myomesh.pipelines.context import PHANTOM
from myomesh.pipelines.stages import run_pipeline

ROOT = Path(__file__).resolve().parent
WORK = Path(tempfile.gettempdir()) / "myomesh_bench_pipelines"
REPEATS = 3
TINY = {"input": {"phantom": {"spacing_mm": 2.0}}, "mesh": {"element_size_mm": 8.0},
        "experiment": {"name": "elbow", "protocol": {"angular_speed_deg_s": 15.0,
                                                     "steps_flex": 5, "steps_return": 6}}}


def best(fn) -> float:
    times = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> int:
    WORK.mkdir(parents=True, exist_ok=True)
    config = WORK / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    cfg = load_config(config)
    results = WORK / "results"
    out = results / "phantom"
    run_pipeline(PHANTOM, out, cfg)                       # the complete subject (or cached)
    workflow = WORK / "workflow.yaml"
    workflow.write_text(yaml.safe_dump({
        "results": str(results), "study_config": str(config),
        "myomesh": str(Path(sys.executable).with_name("myomesh")), "until": "report",
        "subjects": {"phantom": PHANTOM}}))

    def myomesh_check():
        status = run_pipeline(PHANTOM, out, cfg, dry_run=True).status
        assert set(status.values()) == {"cached"}, status

    def myomesh_cli():
        subprocess.run([str(Path(sys.executable).with_name("myomesh")), "run", PHANTOM,
                        "--out", str(out), "--config", str(config), "--dry-run"],
                       check=True, capture_output=True)

    def snakemake_check():
        done = subprocess.run([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE),
                               "--configfile", str(workflow), "-n"], cwd=WORK,
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr[-2000:]
        return done

    # Snakemake has never run these rules: mark the records as its own outputs first, so that
    # its dry run sees a complete workflow (otherwise it would plan every stage).
    subprocess.run([sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), "--configfile",
                    str(workflow), "--touch", "--cores", "1"], cwd=WORK, check=True,
                   capture_output=True)
    assert "Nothing to be done" in (snakemake_check().stdout + snakemake_check().stderr)

    stages = out / "stages"
    size = sum(p.stat().st_size for p in stages.rglob("*") if p.is_file())

    def plain_sha():
        h = hashlib.sha256()
        for p in sorted(q for q in stages.rglob("*") if q.is_file()):
            h.update(p.read_bytes())
        return h.hexdigest()

    rows = {
        "myomesh_dry_run_library_s": best(myomesh_check),
        "myomesh_dry_run_cli_s": best(myomesh_cli),
        "snakemake_dry_run_cli_s": best(snakemake_check),
        "digest_tree_s": best(lambda: digest_tree(stages)),
        "plain_sha256_s": best(plain_sha),
    }
    ratios = {"myomesh_cli_over_snakemake": rows["myomesh_dry_run_cli_s"]
              / rows["snakemake_dry_run_cli_s"],
              "digest_tree_over_plain_sha256": rows["digest_tree_s"] / rows["plain_sha256_s"]}
    print(f"one complete subject, {size / 1e6:.1f} MB of stage outputs; best of {REPEATS}")
    print(f"{'what':<40}{'seconds':>10}")
    for k, v in rows.items():
        print(f"{k:<40}{v:>10.3f}")
    for k, v in ratios.items():
        print(f"{k:<40}{v:>10.2f}x")
    write_json(ROOT / "results" / "pipelines.json",
               {"stage_output_bytes": size, "repeats": REPEATS, "seconds": rows,
                "ratios": ratios, "note": "shared 2-core machine; timings are noisy"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
