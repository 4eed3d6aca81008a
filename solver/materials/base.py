"""Material parameter declarations, the material registry, and the point context.

Materials are registered by name, FEBio style: each class declares its parameters as
:class:`Param` (name, unit, default, bounds, doc), and :func:`make_material` validates a deck's
values against those declarations, so the deck maps a name to a class and every bad value is
reported with the deck path, the parameter and its unit.

Two kinds of material exist:

- ``kind = "solid"``: ``evaluate(F (P,3,3), state, ctx) -> (S (P,3,3), D (P,3,3,3,3), state)``
  with ``S`` the 2nd Piola-Kirchhoff stress (MPa) and ``D = dS/dE`` (MPa), minor- and
  major-symmetric.
- ``kind = "truss"``: ``evaluate(lam (P,), state, ctx) -> (P (P,), dP/dlam (P,), state)`` with the
  nominal (1st Piola-Kirchhoff) axial stress (MPa, force per reference cross-section).

``evaluate`` is pure: it returns a *trial* state and never writes into the state it is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from myomesh.configio import check_number

ErrorFactory = Callable[[str], Exception]


@dataclass(frozen=True)
class Param:
    """One declared material parameter.

    ``default=None`` with ``optional=False`` makes it required. ``kind`` is ``"number"`` (a
    scalar checked against ``positive``/``minimum``/``maximum``) or ``"list"`` (a list of
    mappings, validated by the material itself).
    """

    name: str
    unit: str
    doc: str
    default: Any = None
    positive: bool = False
    minimum: float | None = None
    maximum: float | None = None
    optional: bool = False
    kind: str = "number"


@dataclass
class PointContext:
    """What a material needs besides F and its state, for P material points.

    ``dt`` s; ``activation`` (P,) in [0, 1]; ``fibre`` (P,3) unit reference fibre direction a0 or
    None; ``fractions`` (P,M) fibre-type fractions or None (the material's own then apply).
    """

    dt: float
    activation: np.ndarray
    fibre: np.ndarray | None = None
    fractions: np.ndarray | None = None


class Material:
    """Base class of all materials. Subclasses set ``name``, ``kind``, ``params``, ``evaluate``."""

    name: ClassVar[str]
    kind: ClassVar[str]
    params: ClassVar[tuple[Param, ...]] = ()

    def __init__(self, **values: Any):
        self.values = dict(values)

    def initial_state(self, n_points: int, n_types: int) -> dict[str, np.ndarray]:
        """History arrays at t = 0, each shaped (n_points, ...); none for elastic materials."""
        return {}

    def stress(self, F: np.ndarray, state: dict, ctx: PointContext) -> np.ndarray:
        """2nd Piola-Kirchhoff stress (P,3,3) MPa for results, given the *converged* state."""
        return self.evaluate(F, state, ctx)[0]

    def point_outputs(self, F: np.ndarray, state: dict, ctx: PointContext) -> dict:
        """Extra per-point result fields ``name -> (P,)`` (none for elastic materials)."""
        return {}

    @classmethod
    def check(cls, values: dict[str, Any], error: ErrorFactory) -> None:
        """Cross-parameter validation (e.g. exactly one of two parameter pairs); override."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.values.items() if v is not None)
        return f"{type(self).__name__}({args})"


_REGISTRY: dict[str, type[Material]] = {}


def register(cls: type[Material]) -> type[Material]:
    """Class decorator adding ``cls`` to the registry under ``cls.name``."""
    if cls.kind not in ("solid", "truss"):
        raise ValueError(f"material {cls.name!r}: kind must be 'solid' or 'truss'")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"material name {cls.name!r} registered twice")
    _REGISTRY[cls.name] = cls
    return cls


def _load_builtin() -> None:
    # Importing the modules registers their classes; done lazily to avoid import cycles.
    from myomesh.solver.materials import elastic, muscle, tendon, tendon_solid  # noqa: F401


def material_names(kind: str | None = None) -> list[str]:
    """Registered material names, optionally only those of ``kind`` ("solid" or "truss")."""
    _load_builtin()
    return sorted(n for n, c in _REGISTRY.items() if kind is None or c.kind == kind)


def material_class(name: str) -> type[Material]:
    _load_builtin()
    return _REGISTRY[name]


def make_material(name: str, values: dict[str, Any], error: ErrorFactory) -> Material:
    """Validate ``values`` against the declared parameters of material ``name``; build it.

    ``error`` turns a message into the exception to raise (``Section.error_at(key)``), so that
    messages name the deck path; each message also names the parameter and its unit.
    """
    _load_builtin()
    if name not in _REGISTRY:
        raise error(f"unknown material {name!r}; known materials: {', '.join(material_names())}")
    cls = _REGISTRY[name]
    if not isinstance(values, dict):
        raise error(f"material {name!r}: parameters must be a mapping, found "
                    f"{type(values).__name__}")
    declared = {p.name: p for p in cls.params}
    unknown = sorted(set(values) - set(declared))
    if unknown:
        raise error(f"material {name!r}: unknown parameter {unknown[0]!r} (parameters: "
                    f"{', '.join(declared)})")
    checked: dict[str, Any] = {}
    for p in cls.params:
        value = values.get(p.name)
        if value is None:
            if p.default is None and not p.optional:
                raise error(f"material {name!r}: parameter {p.name!r} ({p.unit}) is required")
            checked[p.name] = p.default
            continue
        if p.kind == "list":
            if not isinstance(value, list) or not value:
                raise error(f"material {name!r}: parameter {p.name!r} must be a non-empty list")
            checked[p.name] = value
            continue
        checked[p.name] = check_number(
            value, lambda msg, p=p: error(f"material {name!r}: {p.name} ({p.unit}): {msg}"),
            positive=p.positive, minimum=p.minimum, maximum=p.maximum)
    cls.check(checked, lambda msg: error(f"material {name!r}: {msg}"))
    return cls(**checked)
