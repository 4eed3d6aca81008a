"""The Hill material of a meshed muscle, as every experiment builds it (docs/fiber.md keys).

:func:`hill_parameters`: the tissue defaults' phi and E_E (myomesh/tissue.py), the mesh's
fibre types (:func:`mesh_fibre_types`: library types with the muscle's mean fractions; the
hexes' own fractions take precedence over that mean), for 3-D hexes the
tissue defaults' connective matrix and Thelen's (2003) passive fibre tension scaled by the
maximal isometric stress, and the user's overrides last. Without the passive tension, or with
a linear 0.45 MPa (Morrow et al. 2010's small-strain modulus), the elbow's fleshy ends localised
on the descending limb of Gordon's curve in the eccentric return (fibre stretch up to 1.8;
docs/validation.md).

:func:`max_isometric_stress`: ``phi sum_i fraction_i sigma0_i`` (MPa), the stress a fully
active muscle at optimal fibre length exerts per unit physiological cross-section.
"""

from __future__ import annotations

import numpy as np

from myomesh import tissue
from myomesh.errors import ConfigError
from myomesh.mesh import Mesh
from myomesh.solver.materials.fibre_library import FIBRE_LIBRARY, library_fibre


def mesh_fibre_types(mesh: Mesh, hex_ids: np.ndarray | None) -> list[dict]:
    """The Hill material's ``fibre_types`` for the mesh's fibre types (``Mesh.fibre_types``;
    ``generic`` without any): each the solver's built-in ``library`` type of that name, else
    ``generic``, with ``fraction`` the mean over the hexes ``hex_ids`` of the mesh's
    per-element fractions (equal shares without them), to 6 digits."""
    types = mesh.fibre_types or ("generic",)
    frac = mesh.hex_data.get("fractions")
    if frac is not None and hex_ids is not None and len(hex_ids):
        mean = frac[hex_ids].mean(axis=0)
        mean = mean / mean.sum()
    else:
        mean = np.full(len(types), 1.0 / len(types))
    return [{"name": t, "library": t if t in FIBRE_LIBRARY else "generic",
             "fraction": round(float(f), 6)} for t, f in zip(types, mean)]


def max_isometric_stress(hill: dict, where: str) -> float:
    """``phi sum_i fraction_i sigma0_i`` (MPa) of the Hill parameters ``hill``: each fibre
    type's ``sigma0``, or its library type's. Errors name ``where`` (the config key of the
    overrides)."""
    total = 0.0
    for i, entry in enumerate(hill["fibre_types"]):
        try:
            sigma0 = entry["sigma0"] if "sigma0" in entry else \
                library_fibre(entry["library"]).sigma0
            total += float(entry["fraction"]) * float(sigma0)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"needs a numeric fraction and a library type or sigma0 ({exc})",
                              where=f"{where}.fibre_types[{i}]") from None
    try:
        return float(hill["phi"]) * total
    except (TypeError, ValueError):
        raise ConfigError(f"expected a number, found {hill['phi']!r}",
                          where=f"{where}.phi") from None


def hill_parameters(overrides: dict, hex3d: bool, fibre_types: list[dict],
                    where: str) -> dict:
    """The Hill material parameters (module docstring) with ``overrides`` (from the config key
    ``where``)."""
    hill = {**tissue.MUSCLE_HILL, "fibre_types": fibre_types,
            **(tissue.MUSCLE_MATRIX if hex3d else {}), **overrides}
    if hex3d and "passive_stress" not in overrides:
        hill["passive_stress"] = round(max_isometric_stress(hill, where), 6)
    return hill
