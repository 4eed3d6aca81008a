"""The Snakemake workflow on a two-subject cohort: locally, then through the cluster-generic
executor with ``bash`` as the submit command (a stand-in for a scheduler)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import yaml

from myomesh.imaging.io import write_volume
from myomesh.imaging.phantom import make_arm_phantom
from myomesh.pipelines.cli import main
from myomesh.pipelines.commands.workflow import SNAKEFILE

SUBJECTS = ("s01", "s02")
UNTIL = "report"        # the whole chain, ingest -> ... -> report, for each subject
STAGES = ("ingest", "segment", "mesh", "qa", "model", "solve", "report")
# a stand-in for a scheduler's submit command (sbatch): it starts the job script in the
# background and returns at once, so both subjects' jobs run side by side
SUBMIT = "sh -c 'bash \"$0\" > /dev/null 2>&1 &'"


@pytest.fixture(scope="module")
def cohort(tmp_path_factory, tiny_config):
    root = tmp_path_factory.mktemp("cohort")
    for seed, name in enumerate(SUBJECTS):
        ph = make_arm_phantom(spacing_mm=2.0, seed=seed)
        write_volume(ph.volume, root / name / "ct.nii.gz")
        (root / name / "landmarks.json").write_text(json.dumps(
            {k: [float(v) for v in p] for k, p in ph.landmarks.items()}))
    assert main(["workflow", "init", str(root), "--config", str(tiny_config)]) == 0
    return root


def snakemake(cohort, results, *extra):
    cmd = [sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), "--configfile",
           str(cohort / "myomesh_workflow.yaml"), "--config", f"results={results}",
           f"until={UNTIL}", *extra]
    done = subprocess.run(cmd, cwd=cohort.parent, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def check_results(results):
    for name in SUBJECTS:
        stages = results / name / "stages"
        for stage in STAGES:
            record = json.loads((stages / f"{stage}.json").read_text())
            assert record["stage"] == stage and len(record["key"]) == 64
        assert (stages / "segment" / "labels.nii.gz").is_file()
        assert (stages / "report" / "report.html").is_file()
        report = json.loads((stages / "report" / "report.json").read_text())
        peak = dict(report["experiment"]["validation"]["rows"])["model peak angle"]
        assert 70.0 <= float(peak.split()[0]) <= 115.0, peak  # the paper's torque peak
        ingest = json.loads((stages / "ingest" / "ingest.json").read_text())
        assert ingest["landmark_source"].endswith(f"{name}/landmarks.json")


def test_workflow_init_lists_the_subjects(cohort, tiny_config):
    cfg = yaml.safe_load((cohort / "myomesh_workflow.yaml").read_text())
    assert sorted(cfg["subjects"]) == list(SUBJECTS)
    assert cfg["subjects"]["s01"].endswith("s01/ct.nii.gz")
    assert cfg["study_config"] == str(tiny_config.resolve()) and cfg["until"] == "report"
    assert main(["workflow", "init", str(cohort)]) == 2          # refuses to overwrite


def test_workflow_runs_locally_then_reruns_nothing(cohort):
    results = cohort.parent / "results_local"
    snakemake(cohort, results, "--cores", "2")
    check_results(results)
    again = snakemake(cohort, results, "--cores", "2")
    assert "Nothing to be done" in again.stdout + again.stderr


def test_workflow_runs_through_cluster_generic_executor(cohort):
    results = cohort.parent / "results_cluster"
    snakemake(cohort, results, "--jobs", "2", "--executor", "cluster-generic",
              "--cluster-generic-submit-cmd", SUBMIT, "--latency-wait", "5",
              "--seconds-between-status-checks", "1")
    check_results(results)


# -- workflow init --config, and the Snakefile's use of it (no stage runs) ----------------------

def _bare_cohort(root):
    """A cohort of one subject whose image is never read (init only lists the subjects)."""
    root.mkdir(parents=True)
    (root / "s01.nii.gz").write_bytes(b"")
    return root


@pytest.mark.parametrize("text, expected", [
    (None, "study.yaml: file not found"),
    ("mesh: {element_size_mm: -1}\n", "study.yaml: mesh.element_size_mm: must be > 0"),
    ("experiment:\n  hill: {phi: 3.5}\n", "study.yaml: experiment.hill.phi: must be <= 1.0"),
    ("experiment:\n  name: elbow\n  protocl: {}\n",
     "study.yaml: experiment.protocl: unknown key; did you mean 'protocol'?"),
])
def test_workflow_init_refuses_a_bad_study_config(tmp_path, capsys, text, expected):
    """The config is loaded as every subject's ``myomesh run`` will load it (a subject is an
    image, so the default experiment is isometric): a bad one is one error now, and no
    workflow config is written."""
    cohort = _bare_cohort(tmp_path / "cohort")
    config = tmp_path / "study.yaml"
    if text is not None:
        config.write_text(text)
    assert main(["workflow", "init", str(cohort), "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"myomesh: error: {tmp_path}/") \
        and expected in err, err
    assert not (cohort / "myomesh_workflow.yaml").exists()


def _dry_run(cohort):
    cmd = [sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), "--configfile",
           str(cohort / "myomesh_workflow.yaml"), "-n", "-p"]
    done = subprocess.run(cmd, cwd=cohort, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout + done.stderr


def test_snakefile_quotes_paths_and_reruns_after_the_study_config_changes(tmp_path):
    """Paths with spaces reach ``myomesh run`` quoted, and the study config is an input of
    every rule: with every stage record newer than the config there is nothing to do; once
    the config is newer, every stage is planned again (myomesh's cache then redoes only the
    stages whose keys changed)."""
    cohort = _bare_cohort(tmp_path / "my cohort")
    config = tmp_path / "my study.yaml"
    config.write_text("mesh: {element_size_mm: 8.0}\n")
    assert main(["workflow", "init", str(cohort), "--config", str(config)]) == 0
    results = cohort / "results" / "s01"
    for stage in STAGES:
        record = results / "stages" / f"{stage}.json"
        record.parent.mkdir(parents=True, exist_ok=True)
        record.write_text("{}")
        os.utime(record, (2_000_000_000, 2_000_000_000))
    os.utime(config, (1_000_000_000, 1_000_000_000))
    assert "Nothing to be done" in _dry_run(cohort)
    os.utime(config, (2_000_000_100, 2_000_000_100))
    planned = _dry_run(cohort)
    for stage in STAGES:
        assert f"rule {stage}:" in planned, stage
    assert (f"run '{cohort}/s01.nii.gz' --out '{results}' --until report "
            f"--config '{config}'") in planned
