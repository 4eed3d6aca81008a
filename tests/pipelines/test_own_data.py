"""A scan of one's own, as a user brings it: the phantom written to disk by ``myomesh
phantom`` (a CT DICOM folder, its ground-truth labels as a 3D Slicer ``.seg.nrrd``, and
``landmarks.json`` beside the DICOM folder), run through ``myomesh run DICOM --labels SEG``
with the elbow experiment: the landmarks are found beside the folder, the user's labels (not
the segmenter's) are meshed, and the model solves. Without the landmarks, every missing one
is listed in one error with the places searched."""

from __future__ import annotations

import json
import shutil

import pytest

from myomesh.pipelines.cli import main

ELBOW = """\
mesh: {element_size_mm: 8.0}
experiment:
  name: elbow
  imaged_angle_deg: 0.0
  protocol: {angular_speed_deg_s: 15.0, steps_flex: 5, steps_return: 6}
report: {render_3d: false}
"""


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scan")
    assert main(["phantom", "--out", str(folder / "arm")]) == 0
    config = folder / "elbow.yaml"
    config.write_text(ELBOW)
    return folder / "arm", config


def test_dicom_folder_and_own_labels_solve(scan, tmp_path):
    arm, config = scan
    out = tmp_path / "out"
    assert main(["run", str(arm / "ct_dicom"), "--labels", str(arm / "labels.seg.nrrd"),
                 "--out", str(out), "--config", str(config)]) == 0
    ingest = json.loads((out / "stages" / "ingest" / "ingest.json").read_text())
    assert ingest["landmark_source"] == str(arm / "landmarks.json")     # beside the folder
    seg = json.loads((out / "stages" / "segment" / "segmentation.json").read_text())
    assert seg["use"] == "labels" and set(seg["roles"]) >= {"humerus", "radius", "ulna",
                                                            "biceps"}
    assert seg["roles"]["biceps"] == "muscle"                        # from the Slicer tags
    solve = json.loads((out / "stages" / "solve" / "solve.json").read_text())
    assert solve["peak_torque_nm"] > 0 and 70.0 <= solve["peak_angle_deg"] <= 115.0
    html = (out / "stages" / "report" / "report.html").read_text()
    assert "label map you gave (input.labels)" in html


def test_missing_landmarks_are_listed_at_once(scan, tmp_path, capsys):
    arm, config = scan
    alone = tmp_path / "scan" / "ct_dicom"
    shutil.copytree(arm / "ct_dicom", alone)
    out = tmp_path / "out"
    assert main(["run", str(alone), "--labels", str(arm / "labels.seg.nrrd"), "--out",
                 str(out), "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]          # after the progress lines
    assert err.startswith(f"myomesh: error: {config}: experiment elbow: missing landmarks ")
    for name in ("biceps_origin", "biceps_insertion", "biceps_musculotendinous_junction",
                 "elbow_axis_medial", "elbow_axis_lateral", "hand"):
        assert name in err
    assert str(alone / "landmarks.json") in err and str(alone.parent / "landmarks.fcsv") in err
    assert not (out / "stages" / "mesh.json").exists()
