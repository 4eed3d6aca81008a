"""The study config: one YAML file that drives ``myomesh run`` (documented in docs/config.md).

Every key has a default, so ``myomesh run phantom --out OUT`` works with no config at all. A
config file overrides any subset; it is read with :class:`myomesh.configio.Section`, so an
unknown key, a wrong type or an out-of-range value is one error line naming the file and the
key path (``study.yaml: model.bone.youngs_modulus_mpa: must be > 0, found -1``).

The parsed config is a tree of frozen dataclasses. :func:`stage_parameters` gives, per stage,
exactly the parameters that stage depends on: the cache key of a stage hashes only those, so a
changed mesh parameter reruns the mesh stage and its downstream, and nothing upstream.

The core config knows no muscle, bone or joint by name: ``model`` holds the tissue properties
every experiment shares (defaults in myomesh/tissue.py, cited there), and the ``experiment``
section names the experiment plugin (myomesh/pipelines/experiment.py) and holds its own keys,
which the plugin validates.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, replace

from typing import Any

from myomesh import tissue
from myomesh.configio import Section
from myomesh.errors import ConfigError
from myomesh.pipelines.context import PHANTOM
from myomesh.pipelines.experiment import DEFAULT, PHANTOM_DEFAULT, Experiment, load_experiment

STAGES = ("ingest", "segment", "mesh", "qa", "model", "solve", "report")


@dataclass(frozen=True)
class PhantomConfig:
    """The synthetic arm used when INPUT is the word ``phantom`` (imaging.phantom)."""

    elbow_angle_deg: float = 0.0
    spacing_mm: float = 2.0
    seed: int = 0


@dataclass(frozen=True)
class InputConfig:
    """How INPUT is read: DICOM series choice, an optional landmarks file, and an optional
    label map of the user's own (with its label table) that the mesh stage meshes instead of
    the segmenter's output."""

    series: str | None = None
    echo: int | str | None = None
    landmarks: str | None = None
    labels: str | None = None
    label_table: str | None = None
    phantom: PhantomConfig = field(default_factory=PhantomConfig)


@dataclass(frozen=True)
class SegmentConfig:
    """``use``: which label map the mesh stage meshes: the user's ``labels``
    (``input.labels``; the default when given), the ``segmenter``'s output (the default
    otherwise) or the phantom's ``ground_truth``. ``options`` go verbatim to
    ``myomesh.imaging.segment.segment``."""

    use: str = "segmenter"
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class MeshConfig:
    """Hex element size (mm), and ``options`` merged (key by key, recursively) over the
    meshing config the experiment builds (docs/mesh_config.md keys)."""

    element_size_mm: float = 6.0
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class BoneConfig:
    """Neo-Hookean bone (cortical-bone-like): E in MPa, Poisson ratio."""

    youngs_modulus_mpa: float = tissue.BONE_YOUNGS_MODULUS_MPA
    poisson_ratio: float = tissue.BONE_POISSON_RATIO


@dataclass(frozen=True)
class TendonConfig:
    """Linear-elastic tendon trusses: E in MPa."""

    youngs_modulus_mpa: float = tissue.TENDON_YOUNGS_MODULUS_MPA


@dataclass(frozen=True)
class ModelConfig:
    """The tissue properties every experiment's model uses."""

    bone: BoneConfig = field(default_factory=BoneConfig)
    tendon: TendonConfig = field(default_factory=TendonConfig)


@dataclass(frozen=True)
class ExperimentChoice:
    """The experiment: its registered ``name``, the loaded ``plugin``
    (:class:`myomesh.pipelines.experiment.Experiment`), its parsed config section ``config``
    (the plugin's frozen dataclass) and the ``module`` its code lives in (hashed into the
    keys)."""

    name: str
    plugin: Experiment
    config: Any
    module: str


@dataclass(frozen=True)
class ReportConfig:
    render_3d: bool = True


@dataclass(frozen=True)
class StudyConfig:
    input: InputConfig = field(default_factory=InputConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    experiment: ExperimentChoice = field(
        default_factory=lambda: _experiment(Section({}, None), PHANTOM_DEFAULT))
    report: ReportConfig = field(default_factory=ReportConfig)
    source: str | None = None


# Keys of earlier configs that moved into the elbow experiment's section (docs/config.md).
_MOVED = {"protocol": "experiment.protocol", "model.muscle": "experiment.muscle",
          "model.joint": "experiment.joint"}


def _refuse_moved(s: Section) -> None:
    for old, new in _MOVED.items():
        parent, _, key = old.rpartition(".")
        if s.path == parent and s.has(key):
            raise s.error(key, f"{old} is now {new} (the elbow experiment's own section; "
                               f"docs/config.md)")


def load_config(path: str | os.PathLike | None, *, source: str | None = PHANTOM,
                labels: str | None = None, label_table: str | None = None) -> StudyConfig:
    """Parse a study YAML/JSON (``None`` -> all defaults) for the INPUT ``source`` (the
    default experiment is the elbow for the phantom, isometric for anything else).
    ``labels`` and ``label_table`` (the command line's ``--labels``/``--table``) replace
    ``input.labels`` and ``input.label_table``. Raises :class:`ConfigError`."""
    root = Section({}, None) if path is None else Section.load(path)
    _refuse_moved(root)
    inputs = _input(root.section("input", {}))
    if labels is not None:
        inputs = replace(inputs, labels=str(labels))
    if label_table is not None:
        inputs = replace(inputs, label_table=str(label_table))
    if inputs.label_table is not None and inputs.labels is None:
        raise ConfigError("a label table needs a label map (input.labels or --labels)",
                          where=f"{root.source or 'config'}: input.label_table")
    cfg = StudyConfig(
        input=inputs,
        segment=_segment(root.section("segment", {}), inputs),
        mesh=_mesh(root.section("mesh", {})),
        model=_model(root.section("model", {})),
        experiment=_experiment(root.section("experiment", {}),
                               PHANTOM_DEFAULT if source == PHANTOM else DEFAULT),
        report=_report(root.section("report", {})),
        source=None if path is None else str(path),
    )
    root.done()
    return cfg


def _experiment(s: Section, default: str) -> ExperimentChoice:
    name = s.string("name", default)
    experiment, module = load_experiment(name, where=f"{s.source or 'config'}: "
                                                     f"{s.key_path('name')}")
    return ExperimentChoice(name=name, plugin=experiment, config=experiment.configure(s),
                            module=module)


def _input(s: Section) -> InputConfig:
    series = s.raw("series", None)
    if series is not None and (not isinstance(series, str) or not series):
        raise s.error("series", f"expected a SeriesInstanceUID or description, found {series!r}")
    landmarks, labels, table = (_path(s, key) for key in ("landmarks", "labels",
                                                          "label_table"))
    echo = s.raw("echo", None)
    if echo is not None and (isinstance(echo, bool) or not isinstance(echo, (int, str))):
        raise s.error("echo", f"expected an echo index (1, 2, ...) or an echo time such as "
                              f"'12.6ms', found {echo!r}")
    p = s.section("phantom", {})
    phantom = PhantomConfig(
        elbow_angle_deg=p.number("elbow_angle_deg", 0.0, minimum=0.0, maximum=150.0),
        spacing_mm=p.number("spacing_mm", 2.0, positive=True, maximum=10.0),
        seed=p.number("seed", 0, integer=True, nonnegative=True))
    p.done()
    s.done()
    return InputConfig(series=series, echo=echo, landmarks=landmarks, labels=labels,
                       label_table=table, phantom=phantom)


def _path(s: Section, key: str) -> str | None:
    value = s.raw(key, None)
    if value is not None and (not isinstance(value, str) or not value):
        raise s.error(key, f"expected a file path, found {value!r}")
    return value


def _segment(s: Section, inputs: InputConfig) -> SegmentConfig:
    use = s.string("use", "labels" if inputs.labels else "segmenter",
                   choices=("labels", "segmenter", "ground_truth"))
    if use == "labels" and inputs.labels is None:
        raise s.error("use", "is labels but no label map is given (input.labels or --labels)")
    if use != "labels" and inputs.labels is not None:
        raise s.error("use", f"is {use} but a label map is given ({inputs.labels}): the mesh "
                             f"stage meshes one label map; drop one of them")
    out = SegmentConfig(use=use, options=s.mapping("options", {}))
    s.done()
    return out


def _mesh(s: Section) -> MeshConfig:
    out = MeshConfig(element_size_mm=s.number("element_size_mm", 6.0, positive=True,
                                              maximum=50.0),
                     options=s.mapping("options", {}))
    s.done()
    return out


def _model(s: Section) -> ModelConfig:
    _refuse_moved(s)
    b = s.section("bone", {})
    bone = BoneConfig(
        youngs_modulus_mpa=b.number("youngs_modulus_mpa", tissue.BONE_YOUNGS_MODULUS_MPA,
                                    positive=True),
        poisson_ratio=b.number("poisson_ratio", tissue.BONE_POISSON_RATIO, minimum=0.0,
                               maximum=0.49))
    b.done()
    t = s.section("tendon", {})
    tendon = TendonConfig(youngs_modulus_mpa=t.number(
        "youngs_modulus_mpa", tissue.TENDON_YOUNGS_MODULUS_MPA, positive=True))
    t.done()
    s.done()
    return ModelConfig(bone=bone, tendon=tendon)


def _report(s: Section) -> ReportConfig:
    out = ReportConfig(render_3d=s.boolean("render_3d", True))
    s.done()
    return out


def stage_parameters(cfg: StudyConfig, stage: str) -> dict:
    """The JSON-able parameters ``stage`` depends on (hashed into its cache key)."""
    experiment = {"name": cfg.experiment.name, "config": asdict(cfg.experiment.config)}
    table = {
        "ingest": {"series": cfg.input.series, "echo": cfg.input.echo,
                   "landmarks": cfg.input.landmarks,
                   "labels": cfg.input.labels, "phantom": asdict(cfg.input.phantom)},
        "segment": {**asdict(cfg.segment), "labels": cfg.input.labels,
                    "label_table": cfg.input.label_table},
        "mesh": {**asdict(cfg.mesh), "tendon_modulus_mpa": cfg.model.tendon.youngs_modulus_mpa,
                 "experiment": cfg.experiment.name,
                 **cfg.experiment.plugin.mesh_parameters(cfg.experiment.config)},
        "qa": {"render_3d": cfg.report.render_3d},
        "model": {"model": asdict(cfg.model), "experiment": experiment},
        "solve": {"experiment": experiment},
        "report": {**asdict(cfg.report), "model": asdict(cfg.model), "experiment": experiment},
    }
    return table[stage]


def template(experiment: str = PHANTOM_DEFAULT) -> str:
    """The commented study config with every default, ``experiment``'s section included."""
    plugin, _ = load_experiment(experiment)
    return _TEMPLATE.format(bone_e=tissue.BONE_YOUNGS_MODULUS_MPA,
                            bone_nu=tissue.BONE_POISSON_RATIO,
                            tendon_e=tissue.TENDON_YOUNGS_MODULUS_MPA, name=experiment,
                            summary=plugin.summary, section=plugin.template)


_TEMPLATE = """\
# myomesh study config (docs/config.md). Every key is optional: a missing key takes the
# default shown here. Units: mm, N, MPa, s; angles in degrees. Unknown keys are errors.

input:
  series: null            # DICOM: SeriesInstanceUID or SeriesDescription when the folder has several
  echo: null              # DICOM: the echo of a multi-echo series: index (1, 2, ...) or time ('12.6ms')
  landmarks: null         # landmarks file ({{name: [x, y, z]}} LPS mm, 3D Slicer .mrk.json or .fcsv);
                          # default: landmarks.json / .mrk.json / .fcsv in or beside the input
  labels: null            # your own label map (NIfTI, NRRD, Slicer .seg.nrrd) to mesh instead of
                          # segmenting; on the image's grid (or a sub-grid of it); also --labels
  label_table: null       # its label table (YAML labels: [{{id, name, role}}], ITK-SNAP); default:
                          # Slicer segment names or <stem>.labels.yaml beside it; also --table
  phantom:                # used when INPUT is the word 'phantom'
    elbow_angle_deg: 0.0  # imaged elbow angle (0 = full extension)
    spacing_mm: 2.0       # voxel size of the synthetic CT
    seed: 0               # noise seed

segment:
  # use: segmenter        # which labels are meshed: labels (input.labels; the default when given) |
                          # segmenter (its output; the default otherwise) | ground_truth (phantom)
  options: {{}}             # passed to myomesh.imaging.segment.segment (docs/imaging.md)

mesh:
  element_size_mm: 6.0         # hex edge of bones and muscles
  options: {{}}                  # merged over the experiment's meshing config (docs/config.md, docs/mesh_config.md)

model:                         # tissue properties (myomesh/tissue.py cites them)
  bone:                        # neo-Hookean, cortical bone (Reilly & Burstein 1975)
    youngs_modulus_mpa: {bone_e}
    poisson_ratio: {bone_nu}
  tendon:                      # linear-elastic trusses (Maganaris & Paul 1999)
    youngs_modulus_mpa: {tendon_e}

experiment:                    # the experiment plugin (myomesh experiments lists them) and its keys
  name: {name}                # {summary}
{section}
report:
  render_3d: true              # pyvista offscreen renders (matplotlib fallback without OpenGL)
"""
