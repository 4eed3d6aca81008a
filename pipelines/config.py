"""The study config: one YAML file that drives ``myomesh run`` (documented in docs/config.md).

Every key has a default, so ``myomesh run phantom --out OUT`` works with no config at all. A
config file overrides any subset; it is read with :class:`myomesh.configio.Section`, so an
unknown key, a wrong type or an out-of-range value is one error line naming the file and the
key path (``study.yaml: model.bone.youngs_modulus_mpa: must be > 0, found -1``).

The parsed config is a tree of frozen dataclasses. :func:`stage_parameters` gives, per stage,
exactly the parameters that stage depends on: the cache key of a stage hashes only those, so a
changed mesh parameter reruns the mesh stage and its downstream, and nothing upstream.

Literature values used as defaults (units mm, N, MPa, s):

- Cortical bone, E = 17 000 MPa, nu = 0.3: Reilly & Burstein (1975) J Biomech 8:393-405
  (human femoral cortical bone, longitudinal modulus 17.0 +- 3.9 GPa in tension).
- Tendon, E = 1 200 MPa: Maganaris & Paul (1999) J Physiol 521:307-313 (in vivo human tendon
  Young's modulus ~1.2 GPa).
- Biceps optimal fibre (fascicle) length 128 mm: Murray, Buchanan & Delp (2000) J Biomech
  33:943-952 (long head of biceps brachii, optimal fascicle length 12.8 cm; its fascicle length
  change over the elbow's range of motion is 56 % of that optimal length).
- Fibre length at full extension 164 mm = (1 + 0.56 / 2) x 128 mm, so ``prestretch`` = 1.28.
  The 56 % excursion is Murray et al.'s; placing that excursion symmetrically about the
  optimum is *our assumption* (not a measurement); docs/validation.md says what it implies.
- The Hill parameters (sigma0 per fibre type, lambda_m0 rate, SE constants, Gordon's curve) are
  the solver's Hill material defaults (solver/materials/hill.py, cited there); ``model.muscle.hill``
  overrides them key by key.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

from myomesh.configio import Section
from myomesh.errors import ConfigError

STAGES = ("ingest", "segment", "mesh", "qa", "model", "solve", "report")


@dataclass(frozen=True)
class PhantomConfig:
    """The synthetic arm used when INPUT is the word ``phantom`` (imaging.phantom)."""

    elbow_angle_deg: float = 0.0
    spacing_mm: float = 2.0
    seed: int = 0


@dataclass(frozen=True)
class InputConfig:
    """How INPUT is read: DICOM series choice, and an optional landmarks file."""

    series: str | None = None
    landmarks: str | None = None
    phantom: PhantomConfig = field(default_factory=PhantomConfig)


@dataclass(frozen=True)
class SegmentConfig:
    """``use``: which label map the mesh stage meshes: ``segmenter`` output (default, honest) or
    the phantom's ``ground_truth``. ``options`` go verbatim to ``imaging.segment.segment``."""

    use: str = "segmenter"
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class MeshConfig:
    """Hex element size (mm), and ``options`` merged (key by key, recursively) over the
    meshing config the mesh stage builds for the arm (docs/mesh_config.md keys)."""

    element_size_mm: float = 6.0
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class BoneConfig:
    """Neo-Hookean bone (cortical-bone-like): E in MPa, Poisson ratio."""

    youngs_modulus_mpa: float = 17000.0
    poisson_ratio: float = 0.3


@dataclass(frozen=True)
class TendonConfig:
    """Linear-elastic tendon trusses: E in MPa."""

    youngs_modulus_mpa: float = 1200.0


@dataclass(frozen=True)
class MuscleConfig:
    """The biceps: 3-D Hill hexes (``hex3d``) or the paper's 1-D Hill truss (``truss1d``).

    ``prestretch`` = fibre length at the imaged posture (0 deg) / optimal fibre length.
    ``hill`` goes verbatim to the solver's Hill material (its own parameter names).
    """

    kind: str = "hex3d"
    optimal_fibre_length_mm: float = 128.0
    fibre_length_at_extension_mm: float = 164.0
    hill: dict = field(default_factory=dict)

    @property
    def prestretch(self) -> float:
        return self.fibre_length_at_extension_mm / self.optimal_fibre_length_mm


@dataclass(frozen=True)
class JointConfig:
    """Elbow axis: two world points (mm) or ``None`` to take the input's landmarks."""

    axis: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    hand: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class ModelConfig:
    bone: BoneConfig = field(default_factory=BoneConfig)
    tendon: TendonConfig = field(default_factory=TendonConfig)
    muscle: MuscleConfig = field(default_factory=MuscleConfig)
    joint: JointConfig = field(default_factory=JointConfig)


@dataclass(frozen=True)
class ProtocolConfig:
    """The paper's torque-angle protocol (deg, s): flex 0 -> ``flex_to_deg`` while activation
    ramps to ``max_activation``, then return to ``return_to_deg`` at max activation."""

    flex_to_deg: float = 135.0
    return_to_deg: float = 25.0
    angular_speed_deg_s: float = 10.0
    activation_ramp_s: float = 2.0
    max_activation: float = 1.0
    steps_flex: int = 14
    steps_return: int = 11


@dataclass(frozen=True)
class ReportConfig:
    render_3d: bool = True


@dataclass(frozen=True)
class StudyConfig:
    input: InputConfig = field(default_factory=InputConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    source: str | None = None


def load_config(path: str | os.PathLike | None) -> StudyConfig:
    """Parse a study YAML/JSON (``None`` -> all defaults). Raises :class:`ConfigError`."""
    if path is None:
        return StudyConfig()
    root = Section.load(path)
    cfg = StudyConfig(
        input=_input(root.section("input", {})),
        segment=_segment(root.section("segment", {})),
        mesh=_mesh(root.section("mesh", {})),
        model=_model(root.section("model", {})),
        protocol=_protocol(root.section("protocol", {})),
        report=_report(root.section("report", {})),
        source=str(path),
    )
    root.done()
    return cfg


def _input(s: Section) -> InputConfig:
    series = s.raw("series", None)
    if series is not None and (not isinstance(series, str) or not series):
        raise s.error("series", f"expected a SeriesInstanceUID or description, found {series!r}")
    landmarks = s.raw("landmarks", None)
    if landmarks is not None and (not isinstance(landmarks, str) or not landmarks):
        raise s.error("landmarks", f"expected a file path, found {landmarks!r}")
    p = s.section("phantom", {})
    phantom = PhantomConfig(
        elbow_angle_deg=p.number("elbow_angle_deg", 0.0, minimum=0.0, maximum=150.0),
        spacing_mm=p.number("spacing_mm", 2.0, positive=True, maximum=10.0),
        seed=p.number("seed", 0, integer=True, nonnegative=True))
    p.done()
    s.done()
    return InputConfig(series=series, landmarks=landmarks, phantom=phantom)


def _segment(s: Section) -> SegmentConfig:
    out = SegmentConfig(use=s.string("use", "segmenter", choices=("segmenter", "ground_truth")),
                        options=_mapping(s, "options"))
    s.done()
    return out


def _mesh(s: Section) -> MeshConfig:
    out = MeshConfig(element_size_mm=s.number("element_size_mm", 6.0, positive=True,
                                              maximum=50.0),
                     options=_mapping(s, "options"))
    s.done()
    return out


def _model(s: Section) -> ModelConfig:
    b = s.section("bone", {})
    bone = BoneConfig(youngs_modulus_mpa=b.number("youngs_modulus_mpa", 17000.0, positive=True),
                      poisson_ratio=b.number("poisson_ratio", 0.3, minimum=0.0, maximum=0.49))
    b.done()
    t = s.section("tendon", {})
    tendon = TendonConfig(youngs_modulus_mpa=t.number("youngs_modulus_mpa", 1200.0,
                                                      positive=True))
    t.done()
    m = s.section("muscle", {})
    muscle = MuscleConfig(
        kind=m.string("kind", "hex3d", choices=("hex3d", "truss1d")),
        optimal_fibre_length_mm=m.number("optimal_fibre_length_mm", 128.0, positive=True),
        fibre_length_at_extension_mm=m.number("fibre_length_at_extension_mm", 164.0,
                                              positive=True),
        hill=_mapping(m, "hill"))
    if not 0.5 <= muscle.prestretch <= 1.8:
        raise m.error("fibre_length_at_extension_mm",
                      f"prestretch = fibre length at extension / optimal fibre length = "
                      f"{muscle.prestretch:.3f} is outside the physiological 0.5..1.8")
    m.done()
    j = s.section("joint", {})
    axis = j.raw("axis", None)
    if axis is not None:
        axis = tuple(_point(j, "axis", a, f"[{i}]") for i, a in enumerate(_pair(j, axis)))
        if sum((a - b) ** 2 for a, b in zip(*axis)) < 1e-6:
            raise j.error("axis", "the two axis points coincide")
    hand = j.raw("hand", None)
    joint = JointConfig(axis=axis, hand=None if hand is None else _point(j, "hand", hand, ""))
    j.done()
    s.done()
    return ModelConfig(bone=bone, tendon=tendon, muscle=muscle, joint=joint)


def _protocol(s: Section) -> ProtocolConfig:
    out = ProtocolConfig(
        flex_to_deg=s.number("flex_to_deg", 135.0, minimum=10.0, maximum=170.0),
        return_to_deg=s.number("return_to_deg", 25.0, minimum=0.0, maximum=170.0),
        angular_speed_deg_s=s.number("angular_speed_deg_s", 10.0, positive=True),
        activation_ramp_s=s.number("activation_ramp_s", 2.0, positive=True),
        max_activation=s.number("max_activation", 1.0, positive=True, maximum=1.0),
        steps_flex=s.number("steps_flex", 14, integer=True, minimum=2),
        steps_return=s.number("steps_return", 11, integer=True, minimum=2))
    if out.return_to_deg >= out.flex_to_deg:
        raise s.error("return_to_deg", f"must be below flex_to_deg ({out.flex_to_deg:g}), "
                                       f"found {out.return_to_deg:g}")
    s.done()
    return out


def _report(s: Section) -> ReportConfig:
    out = ReportConfig(render_3d=s.boolean("render_3d", True))
    s.done()
    return out


def _mapping(s: Section, key: str) -> dict:
    value = s.raw(key, {})
    if not isinstance(value, dict):
        raise s.error(key, f"expected a mapping, found {type(value).__name__}")
    return value


def _pair(s: Section, value) -> list:
    if not isinstance(value, list) or len(value) != 2:
        raise s.error("axis", f"expected two points [[x, y, z], [x, y, z]] in mm, found {value!r}")
    return value


def _point(s: Section, key: str, value, index: str) -> tuple[float, float, float]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ConfigError(f"expected a point [x, y, z] in mm, found {value!r}",
                          where=f"{s.source}: {s.key_path(key)}{index}")
    return tuple(float(v) for v in value)


def stage_parameters(cfg: StudyConfig, stage: str) -> dict:
    """The JSON-able parameters ``stage`` depends on (hashed into its cache key)."""
    table = {
        "ingest": {"series": cfg.input.series, "landmarks": cfg.input.landmarks,
                   "phantom": asdict(cfg.input.phantom)},
        "segment": asdict(cfg.segment),
        "mesh": {**asdict(cfg.mesh), "muscle_kind": cfg.model.muscle.kind,
                 "tendon_modulus_mpa": cfg.model.tendon.youngs_modulus_mpa},
        "qa": {},
        "model": {"model": asdict(cfg.model), "protocol": asdict(cfg.protocol)},
        "solve": {},
        "report": asdict(cfg.report),
    }
    return table[stage]


TEMPLATE = """\
# myomesh study config (docs/config.md). Every key is optional: a missing key takes the
# default shown here. Units: mm, N, MPa, s; angles in degrees. Unknown keys are errors.

input:
  series: null            # DICOM: SeriesInstanceUID or SeriesDescription when the folder has several
  landmarks: null         # landmarks file ({name: [x, y, z]} LPS mm, or a 3D Slicer .mrk.json);
                          # default: landmarks.json / landmarks.mrk.json beside the image
  phantom:                # used when INPUT is the word 'phantom'
    elbow_angle_deg: 0.0  # imaged elbow angle (0 = full extension)
    spacing_mm: 2.0       # voxel size of the synthetic CT
    seed: 0               # noise seed

segment:
  use: segmenter          # which labels are meshed: segmenter (its output) | ground_truth (phantom)
  options: {}             # passed to imaging.segment.segment (docs/imaging.md)

mesh:
  element_size_mm: 6.0         # hex edge of bones and biceps (demo: < 5 min on 2 cores)
  options: {}                  # merged over the arm's meshing config (docs/config.md, docs/mesh_config.md)

model:
  bone:                        # neo-Hookean, cortical bone (Reilly & Burstein 1975)
    youngs_modulus_mpa: 17000.0
    poisson_ratio: 0.3
  tendon:                      # linear-elastic trusses (Maganaris & Paul 1999)
    youngs_modulus_mpa: 1200.0
  muscle:
    kind: hex3d                # hex3d: 3-D Hill hexes + tendon trusses | truss1d: the paper's 1-D Hill truss
    optimal_fibre_length_mm: 128.0       # Murray, Buchanan & Delp 2000 (biceps long head)
    fibre_length_at_extension_mm: 164.0  # prestretch = 164 / 128 at the imaged posture (docs/validation.md)
    hill: {}                   # overrides of the solver's Hill material parameters (docs/fiber.md)
  joint:
    axis: null                 # [[x, y, z], [x, y, z]] elbow axis points; default: the landmarks
    hand: null                 # [x, y, z] where the forearm is driven; default: landmark 'hand'

protocol:                      # Stojanovic & Kojic 3.2: flex while activating, return at max activation
  flex_to_deg: 135.0
  return_to_deg: 25.0
  angular_speed_deg_s: 10.0    # quasi-static: fibre rate ~1 % of the Hill maximum
  activation_ramp_s: 2.0       # activation rises 0 -> max over this time from the start
  max_activation: 1.0
  steps_flex: 14               # increments of the flexion step (at most; it starts at 0.25 s)
  steps_return: 11             # increments of the return step: the torque-angle points (10 deg)

report:
  render_3d: true              # pyvista offscreen renders (matplotlib fallback without OpenGL)
"""
