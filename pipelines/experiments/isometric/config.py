"""The isometric experiment's config section (``experiment: {name: isometric, ...}``,
docs/config.md): every muscle of the label table held at both ends at its imaged length and
activated to the maximum.

Every key has a default. ``ends`` overrides the origin/insertion selectors of the named
muscles (docs/mesh_config.md region selectors); ``tendons`` adds tendon trusses from a muscle
end to a bone (docs/mesh_config.md "Tendons"); ``hill`` overrides the Hill material of every
muscle (docs/fiber.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from myomesh.configio import Section


@dataclass(frozen=True)
class IsometricConfig:
    """``activation_ramp_s`` s from 0 to ``max_activation``, then held ``hold_s`` s, solved in
    ``steps`` increments; ``prestretch`` = fibre length at the imaged posture / optimal fibre
    length, for every muscle (1: the scan shows the fibres at their optimal length);
    ``muscles``: the muscle labels to model (all the table's muscles when empty);
    ``end_fraction``: the share of a muscle's length its automatic ends take where it touches
    no bone or tendon label."""

    muscles: tuple[str, ...] = ()
    max_activation: float = 1.0
    activation_ramp_s: float = 0.1
    hold_s: float = 0.05
    steps: int = 6
    prestretch: float = 1.0
    end_fraction: float = 0.05
    hill: dict = field(default_factory=dict)
    ends: dict = field(default_factory=dict)
    tendons: dict = field(default_factory=dict)


def configure(s: Section) -> IsometricConfig:
    """Parse the ``experiment`` section (its ``name`` already read). Raises ConfigError."""
    muscles = s.list("muscles", [])
    if not all(isinstance(m, str) and m for m in muscles):
        raise s.error("muscles", f"expected a list of muscle label names, found {muscles!r}")
    out = IsometricConfig(
        muscles=tuple(muscles),
        max_activation=s.number("max_activation", 1.0, positive=True, maximum=1.0),
        activation_ramp_s=s.number("activation_ramp_s", 0.1, positive=True),
        hold_s=s.number("hold_s", 0.05, nonnegative=True),
        steps=s.number("steps", 6, integer=True, minimum=2, maximum=1000),
        prestretch=s.number("prestretch", 1.0, minimum=0.5, maximum=1.8),
        end_fraction=s.number("end_fraction", 0.05, positive=True, maximum=0.45),
        hill=s.mapping("hill", {}), ends=s.mapping("ends", {}), tendons=s.mapping("tendons", {}))
    s.done()
    return out


def mesh_parameters(cfg: IsometricConfig) -> dict:
    """What the meshing depends on: the ends and tendons of the muscles."""
    return {"muscles": list(cfg.muscles), "end_fraction": cfg.end_fraction, "ends": cfg.ends,
            "tendons": cfg.tendons}


TEMPLATE = """\
  muscles: []                  # muscle labels to model; [] = every muscle of the label table
  max_activation: 1.0          # activation at the end of the ramp
  activation_ramp_s: 0.1       # s, 0 -> max_activation
  hold_s: 0.05                 # s held at max_activation
  steps: 6                     # increments over ramp + hold
  prestretch: 1.0              # fibre length in the scan / optimal fibre length (1: optimal)
  end_fraction: 0.05           # automatic ends of a muscle touching no bone: 5 % of its length
  hill: {}                     # overrides of every muscle's Hill material (docs/fiber.md)
  ends: {}                     # per muscle {origin: selector, insertion: selector} (docs/mesh_config.md)
  tendons: {}                  # per muscle a list of tendons to bones (docs/mesh_config.md)
"""
