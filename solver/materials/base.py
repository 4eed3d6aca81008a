"""The material base class, its parameter declarations, and the point context.

Each material class declares its parameters as :class:`Param` (name, unit, default, bounds,
doc); :mod:`solver.materials.registry` maps deck names to the classes and validates a deck's
values against those declarations.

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
