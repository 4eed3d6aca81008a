"""Study config: defaults, the template, and one clear error per kind of bad config."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from myomesh.errors import ConfigError
from myomesh.pipelines.cli import main
from myomesh.pipelines.config import StudyConfig, load_config, stage_parameters, template


def write(tmp_path, text, name="study.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_no_config_is_all_defaults():
    cfg = load_config(None)
    assert cfg == StudyConfig()
    # the fibres optimal at 66 deg (arm26's 60-72), L_opt 128 mm (Murray et al. 2000)
    assert cfg.experiment.name == "elbow"
    muscle = cfg.experiment.config.muscle
    assert (muscle.prestretch_source, muscle.optimal_angle_deg, muscle.optimal_fibre_length_mm) \
        == ("from_optimal_angle", 66.0, 128.0)


def test_template_parses_to_the_defaults(tmp_path):
    cfg = load_config(write(tmp_path, template()))
    assert dataclasses.replace(cfg, source=None) == StudyConfig()


def test_partial_override_keeps_other_defaults(tmp_path):
    cfg = load_config(write(tmp_path, "mesh:\n  element_size_mm: 7\n"
                                      "experiment:\n  protocol:\n    angular_speed_deg_s: 5\n"))
    assert cfg.mesh.element_size_mm == 7.0
    assert cfg.experiment.config.protocol.angular_speed_deg_s == 5.0
    assert cfg.experiment.config.muscle == StudyConfig().experiment.config.muscle
    assert cfg.model == StudyConfig().model


def test_stage_parameters_separate_stages(tmp_path):
    base = load_config(None)
    changed = load_config(write(tmp_path, "mesh:\n  element_size_mm: 7\n"))
    differs = [s for s in ("ingest", "segment", "mesh", "qa", "model", "solve", "report")
               if stage_parameters(base, s) != stage_parameters(changed, s)]
    assert differs == ["mesh"]


@pytest.mark.parametrize("text, stages", [
    ("experiment:\n  protocol:\n    flex_to_deg: 120\n", ["model", "solve", "report"]),
    ("experiment:\n  muscle:\n    kind: truss1d\n", ["mesh", "model", "solve", "report"]),
    ("model:\n  bone:\n    youngs_modulus_mpa: 15000\n", ["model", "report"]),
    ("model:\n  tendon:\n    youngs_modulus_mpa: 1000\n", ["mesh", "model", "report"]),
])
def test_experiment_keys_rerun_only_what_uses_them(tmp_path, text, stages):
    """The experiment's section reaches the keys of the stages after the mesh; the mesh key
    sees only what the experiment says the meshing needs (the 3-D biceps' meshed tendon)."""
    base = load_config(None)
    changed = load_config(write(tmp_path, text))
    differs = [s for s in ("ingest", "segment", "mesh", "qa", "model", "solve", "report")
               if stage_parameters(base, s) != stage_parameters(changed, s)]
    assert differs == stages


@pytest.mark.parametrize("text, where, problem", [
    ("mesh:\n  element_size: 3\n", "mesh.element_size", "unknown key"),
    ("mesh:\n  element_size_mm: -1\n", "mesh.element_size_mm", "must be > 0"),
    ("mesh:\n  element_size_mm: fine\n", "mesh.element_size_mm", "expected a number"),
    ("segment:\n  use: oracle\n", "segment.use", "must be one of"),
    ("experiment:\n  muscle:\n    kind: spring\n", "experiment.muscle.kind", "must be one of"),
    ("experiment:\n  muscle:\n    prestretch: from_extension_length\n"
     "    fibre_length_at_extension_mm: 400\n",
     "experiment.muscle.fibre_length_at_extension_mm", "outside the physiological"),
    ("experiment:\n  muscle:\n    fibre_length_at_extension_mm: 170\n",
     "experiment.muscle.fibre_length_at_extension_mm",
     "applies only with experiment.muscle.prestretch: from_extension_length (it is "
     "from_optimal_angle)"),
    ("experiment:\n  muscle: {prestretch: from_extension_length, optimal_angle_deg: 70}\n",
     "experiment.muscle.optimal_angle_deg",
     "applies only with experiment.muscle.prestretch: from_optimal_angle"),
    ("experiment:\n  muscle: {optimal_angle_deg: 200}\n", "experiment.muscle.optimal_angle_deg",
     "must be <= 150"),
    ("experiment:\n  muscle: {optimal_angle_deg: right}\n",
     "experiment.muscle.optimal_angle_deg", "expected a number"),
    ("experiment:\n  muscle:\n    distal_wrap_radius_mm: -2\n",
     "experiment.muscle.distal_wrap_radius_mm", "must be > 0"),
    ("experiment:\n  muscle:\n    distal_wrap_radius_mm: big\n",
     "experiment.muscle.distal_wrap_radius_mm", "expected a number"),
    ("experiment:\n  joint:\n    axis: [[0, 0, 0]]\n", "experiment.joint.axis",
     "expected two points"),
    ("experiment:\n  joint:\n    axis: [[0, 0, 0], [0, 0, 0]]\n", "experiment.joint.axis",
     "coincide"),
    ("experiment:\n  joint:\n    hand: [1, 2]\n", "experiment.joint.hand", "expected a point"),
    ("experiment:\n  protocol:\n    return_to_deg: 140\n", "experiment.protocol.return_to_deg",
     "must be below"),
    ("experiment:\n  protocol:\n    steps_flex: 2.5\n", "experiment.protocol.steps_flex",
     "whole number"),
    ("experiment:\n  imaged_angle_deg: 200\n", "experiment.imaged_angle_deg", "must be <="),
    ("experiment:\n  name: knee\n", "experiment.name", "unknown experiment 'knee'"),
    ("experiment:\n  name: elbow\n  torque: 3\n", "experiment.torque", "unknown key"),
    ("protocol:\n  return_to_deg: 20\n", "protocol", "protocol is now experiment.protocol"),
    ("model:\n  muscle:\n    kind: truss1d\n", "model.muscle",
     "model.muscle is now experiment.muscle"),
    ("report:\n  render_3d: maybe\n", "report.render_3d", "expected true or false"),
    # did you mean: the closest key (or choice) the reader knows
    ("mesh:\n  element_size: 3\n", "mesh.element_size",
     "unknown key; did you mean 'element_size_mm'?"),
    ("mesh:\n  zzz: 3\n", "mesh.zzz", "unknown key; the keys here are element_size_mm, options"),
    ("repport: {}\n", "repport", "did you mean 'report'?"),
    ("segment:\n  use: segmentr\n", "segment.use", "did you mean 'segmenter'?"),
    ("experiment:\n  name: isometrc\n", "experiment.name", "did you mean 'isometric'?"),
    # physical ranges of the core keys
    ("input:\n  phantom: {spacing_mm: 0}\n", "input.phantom.spacing_mm", "must be > 0"),
    ("input:\n  phantom: {elbow_angle_deg: -5}\n", "input.phantom.elbow_angle_deg",
     "must be >= 0"),
    ("input:\n  phantom: {seed: 1.5}\n", "input.phantom.seed", "whole number"),
    ("mesh:\n  element_size_mm: 100\n", "mesh.element_size_mm", "must be <= 50"),
    ("model:\n  bone: {youngs_modulus_mpa: 0}\n", "model.bone.youngs_modulus_mpa",
     "must be > 0"),
    ("model:\n  bone: {poisson_ratio: 0.5}\n", "model.bone.poisson_ratio", "must be <= 0.49"),
    ("model:\n  tendon: {youngs_modulus_mpa: -1200}\n", "model.tendon.youngs_modulus_mpa",
     "must be > 0"),
    # the elbow's protocol
    ("experiment:\n  imaged_angle_deg: 140\n", "experiment.imaged_angle_deg",
     "must be below experiment.protocol.flex_to_deg (135)"),
    ("experiment:\n  protocol: {max_activation: 1.5}\n", "experiment.protocol.max_activation",
     "must be <= 1"),
    ("experiment:\n  protocol: {max_activation: 0}\n", "experiment.protocol.max_activation",
     "must be > 0"),
    ("experiment:\n  protocol: {steps_return: 1000000}\n", "experiment.protocol.steps_return",
     "must be <= 1000"),
    ("experiment:\n  protocol: {angular_speed_deg_s: 0}\n",
     "experiment.protocol.angular_speed_deg_s", "must be > 0"),
    # Hill overrides: refused at load by the solver's own rules for the material
    ("experiment:\n  muscle: {hill: {phi: 3.5}}\n", "experiment.muscle.hill.phi",
     "must be <= 1.0, found 3.5"),
    ("experiment:\n  muscle: {hill: {phi: 0}}\n", "experiment.muscle.hill.phi", "must be > 0"),
    ("experiment:\n  muscle: {hill: {ph: 0.5}}\n", "experiment.muscle.hill.ph",
     "did you mean 'phi'?"),
    ("experiment:\n  muscle: {hill: {E_E: -0.05}}\n", "experiment.muscle.hill.E_E",
     "must be > 0"),
    ("experiment:\n  muscle: {hill: {shear_modulus: stiff}}\n",
     "experiment.muscle.hill.shear_modulus", "expected a number"),
    ("experiment:\n  muscle: {hill: {passive_stress: -1}}\n",
     "experiment.muscle.hill.passive_stress", "must be >= 0"),
    ("experiment:\n  muscle: {kind: truss1d, hill: {bulk_modulus: 1}}\n",
     "experiment.muscle.hill.bulk_modulus", "not a parameter of the solver's hill_truss"),
    ("experiment:\n  muscle: {hill: {prestretch: 1.1}}\n", "experiment.muscle.hill.prestretch",
     "is set by experiment.muscle.prestretch"),
    ("experiment:\n  muscle: {hill: {fibre_fraction: 0.5}}\n",
     "experiment.muscle.hill.fibre_fraction", "is set by the biceps' architecture"),
    ("experiment:\n  muscle:\n    hill:\n      fibre_types:\n"
     "        - {name: a, library: type_I, fraction: 0.7}\n"
     "        - {name: b, library: type_IIa, fraction: 0.7}\n",
     "experiment.muscle.hill.fibre_types", "fractions must sum to 1 (eq. 11), found 0.7 + 0.7"),
    ("experiment:\n  muscle:\n    hill:\n      fibre_types:\n"
     "        - {name: a, library: type_I, fraction: null}\n",
     "experiment.muscle.hill.fibre_types[0].fraction", "expected a number, found None"),
    ("experiment:\n  muscle:\n    hill:\n      fibre_types:\n"
     "        - {name: a, library: typeI, fraction: 1}\n",
     "experiment.muscle.hill.fibre_types[0].library", "did you mean 'type_I'?"),
    ("experiment:\n  muscle:\n    hill:\n      fibre_types: []\n",
     "experiment.muscle.hill.fibre_types", "needs at least one fibre type"),
    ("experiment:\n  muscle:\n    hill: {gordon: [[1.0, 1.0]]}\n",
     "experiment.muscle.hill.gordon", "needs at least 2"),
    ("experiment:\n  muscle:\n    hill: [0.9]\n", "experiment.muscle.hill",
     "expected a mapping"),
    ("experiment:\n  muscle:\n    hill: {gordon_at: end}\n", "experiment.muscle.hill.gordon_at",
     "must be one of step_start, step_end, fascicle; found 'end'"),
    ("experiment:\n  muscle: {kind: truss1d, hill: {gordon_at: fascicle}}\n",
     "experiment.muscle.hill.gordon_at", "must be one of step_start, step_end; found 'fascicle'"),
    # the isometric experiment
    ("experiment:\n  name: isometric\n  hill: {phi: 3.5}\n", "experiment.hill.phi",
     "must be <= 1.0, found 3.5"),
    ("experiment:\n  name: isometric\n  hill: {fibre_fraction: 1.5}\n",
     "experiment.hill.fibre_fraction", "must be <= 1.0"),
    ("experiment:\n  name: isometric\n  hill: {prestretch: 1.2}\n",
     "experiment.hill.prestretch", "is set by experiment.prestretch"),
    ("experiment:\n  name: isometric\n  max_activation: 1.01\n",
     "experiment.max_activation", "must be <= 1"),
    ("experiment:\n  name: isometric\n  steps: 1\n", "experiment.steps", "must be >= 2"),
    ("experiment:\n  name: isometric\n  hold_s: -0.1\n", "experiment.hold_s",
     "must be >= 0"),
    ("experiment:\n  name: isometric\n  prestretch: 3\n", "experiment.prestretch",
     "must be <= 1.8"),
    ("experiment:\n  name: isometric\n  end_fraction: 0.5\n", "experiment.end_fraction",
     "must be <= 0.45"),
    ("experiment:\n  name: isometric\n  muscles: [biceps, 3]\n", "experiment.muscles",
     "expected a list of muscle label names"),
    ("mesh: [1, 2]\n", "mesh", "expected a mapping"),
    ("mesh:\n  element_size_mm: [\n", "", "malformed YAML"),
    ("- just\n- a list\n", "", "top level must be a mapping"),
])
def test_bad_config_one_line_error(tmp_path, capsys, text, where, problem):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(path) in str(info.value) and where in str(info.value)
    assert problem in str(info.value)
    # through the CLI: one line on stderr, exit code 2, nothing written
    out = tmp_path / "out"
    assert main(["run", "phantom", "--out", str(out), "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("myomesh: error: ") and problem in err
    assert not out.exists()


def test_missing_config_file(tmp_path, capsys):
    assert main(["run", "phantom", "--out", str(tmp_path / "o"),
                 "--config", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml: file not found" in capsys.readouterr().err


def test_config_init_writes_template_atomically(tmp_path, capsys):
    target = tmp_path / "study.yaml"
    assert main(["config", "init", str(target)]) == 0
    assert target.read_text() == template()
    assert [p.name for p in tmp_path.iterdir()] == ["study.yaml"]      # no temporaries left
    assert main(["config", "init", str(target)]) == 2                 # refuses to overwrite
    assert "already exists" in capsys.readouterr().err
    assert main(["config", "init", str(target), "--force"]) == 0


def test_unknown_input_and_stage_errors(tmp_path, capsys):
    assert main(["run", str(tmp_path / "missing.nii.gz"), "--out", str(tmp_path / "o")]) == 2
    assert "input not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "phantom", "--out", str(tmp_path / "o"), "--until", "nonsense"])
    assert main(["run", "phantom", "--out", str(tmp_path / "o"), "--from", "solve",
                 "--until", "mesh"]) == 2
    assert "--from solve comes after --until mesh" in capsys.readouterr().err


def test_valid_hill_overrides_are_kept_verbatim(tmp_path):
    """Overrides the solver accepts pass the load unchanged (the model stage merges them over
    the mesh's fibre types and the tissue defaults); the elbow adds its Gordon-curve choice
    unless the overrides give one."""
    hill = {"phi": 0.8, "E_E": 0.1, "passive_stress": 0.2,
            "fibre_types": [{"name": "slow", "library": "type_I", "fraction": 0.25},
                            {"name": "fast", "sigma0": 0.3, "lambda_dot_m0": 2.0, "c": 0.25,
                             "alpha": 2.0, "beta": 0.05, "fraction": 0.75}]}
    elbow = load_config(write(tmp_path, yaml.safe_dump({"experiment": {"muscle": {
        "hill": hill}}})))
    assert elbow.experiment.config.muscle.hill == {"gordon_at": "fascicle", **hill}
    truss = load_config(write(tmp_path, yaml.safe_dump({"experiment": {"muscle": {
        "kind": "truss1d"}}}), "truss.yaml"))
    assert truss.experiment.config.muscle.hill == {"gordon_at": "step_end"}
    explicit = load_config(write(tmp_path, yaml.safe_dump({"experiment": {"muscle": {
        "hill": {"gordon_at": "step_start"}}}}), "explicit.yaml"))
    assert explicit.experiment.config.muscle.hill == {"gordon_at": "step_start"}
    iso = load_config(write(tmp_path, yaml.safe_dump({"experiment": {
        "name": "isometric", "hill": {"phi": 0.7, "fibre_fraction": 0.9}}}), "iso.yaml"))
    assert iso.experiment.config.protocol.hill == {"phi": 0.7, "fibre_fraction": 0.9}


def test_the_phantoms_angle_must_lie_below_the_flexion_target():
    """Without experiment.imaged_angle_deg the elbow takes the phantom's angle in the model
    stage, before building the deck: at or beyond flex_to_deg it is refused naming the key."""
    from myomesh.pipelines.experiments.elbow.arm import imaged_angle
    elbow = load_config(None).experiment.config
    assert imaged_angle(elbow, {"phantom": {"elbow_angle_deg": 30.0}}, str) == 30.0
    with pytest.raises(ConfigError, match=r"^study.yaml: input.phantom.elbow_angle_deg: the "
                                          r"scan's elbow angle 140 deg must be below"):
        imaged_angle(elbow, {"phantom": {"elbow_angle_deg": 140.0}},
                     lambda key: f"study.yaml: {key}")


def test_segment_options_errors_name_the_study_config(tmp_path, capsys):
    """segment.options go to the segmenter's reader when the segment stage starts: its error
    names the study config and the full key path, and the stage leaves no record."""
    path = write(tmp_path, "segment:\n  options: {boness: {}}\nreport: {render_3d: false}\n")
    out = tmp_path / "out"
    assert main(["run", "phantom", "--out", str(out), "--config", str(path),
                 "--until", "segment"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (f"myomesh: error: {path}: segment.options.boness: unknown key; did you "
                   f"mean 'bones'?")
    assert (out / "stages" / "ingest.json").is_file()
    assert not (out / "stages" / "segment.json").exists()
