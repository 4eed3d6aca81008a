"""The solver's own deck (``docs/deck.md``, version 1) for a meshed model: an isometric
contraction to start from.

The deck refers to the mesh file (``mesh.vtu``) beside it and holds:

- ``materials``: per bone ``neo_hookean``, per muscle ``hill_muscle`` (hexes) or
  ``hill_truss`` (line muscles), with the tissue defaults of myomesh/tissue.py (bone E and
  nu, the muscle's phi and E_E, and for hexes its connective matrix), and one entry per
  ``Mesh.fibre_types`` (:func:`mesh_fibre_types`); per tendon truss set ``tendon_linear``
  with E = ``truss_data["modulus"]``;
- ``blocks``: one per bone and muscle hex set and per tendon or line-muscle truss set (bones
  ``standard``, muscles the tissue defaults' formulation), muscles driven by the curve
  ``activation``;
- ``curves``: ``activation`` rising from 0 to 1 in 0.2 s and held;
- ``bcs``: every bone's node set fixed (isometric: the reaction forces on the bones are the
  muscle-tendon forces);
- ``steps``: one step ``isometric`` to t = 1 s with dt = 0.05 s.

Edit materials, conditions and steps for the experiment at hand; the parameters above are
documented defaults, not fitted values.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from myomesh import tissue
from myomesh.errors import MeshingError
from myomesh.mesh import Mesh
from myomesh.meshing.tendons import tendon_modulus
from myomesh.solver.materials.fibre_library import FIBRE_LIBRARY

BONE = {"type": "neo_hookean", "E": tissue.BONE_YOUNGS_MODULUS_MPA,
        "nu": tissue.BONE_POISSON_RATIO}
ACTIVATION = [[0.0, 0.0], [0.2, 1.0], [1.0, 1.0]]
STEP = {"name": "isometric", "t_end": 1.0, "dt": 0.05}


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


def build_deck(mesh: Mesh, roles: dict[str, str], mesh_file: str = "mesh.vtu") -> dict:
    """The deck mapping (module docstring). ``roles`` maps hex/truss set names to ``bone``,
    ``muscle``, ``tendon`` or ``muscle_line``; sets without a role are left out."""
    materials, blocks, bcs = {}, [], []
    for name, role in roles.items():
        if role == "bone":
            materials[name] = dict(BONE)
            blocks.append({"name": name, "material": name, "hex_set": name,
                           "formulation": "standard"})
            if name not in mesh.node_sets:
                raise MeshingError(f"bone {name!r} has no node set to fix in the deck")
            bcs.append({"type": "fixed", "node_set": name})
        elif role == "muscle":
            materials[name] = {"type": "hill_muscle", **tissue.MUSCLE_HILL,
                               **tissue.MUSCLE_MATRIX,
                               "fibre_types": mesh_fibre_types(mesh, mesh.hex_sets[name])}
            blocks.append({"name": name, "material": name, "hex_set": name,
                           "formulation": tissue.MUSCLE_HEX_FORMULATION,
                           "activation": "activation"})
        elif role == "muscle_line":
            materials[name] = {"type": "hill_truss", **tissue.MUSCLE_HILL,
                               "fibre_types": mesh_fibre_types(mesh, None)}
            blocks.append({"name": name, "material": name, "truss_set": name,
                           "activation": "activation"})
        elif role == "tendon":
            materials[name] = {"type": "tendon_linear", "E": tendon_modulus(mesh, [name])}
            blocks.append({"name": name, "material": name, "truss_set": name})
        else:
            raise MeshingError(f"set {name!r}: unknown role {role!r}")
    return {"version": 1, "mesh": mesh_file, "curves": {"activation": ACTIVATION},
            "materials": materials, "blocks": blocks, "bcs": bcs, "steps": [dict(STEP)]}


def write_deck(path: str | os.PathLike, mesh: Mesh, roles: dict[str, str],
               mesh_file: str = "mesh.vtu") -> Path:
    """Write :func:`build_deck`, validated by the solver's reader before it takes its name
    (:func:`myomesh.solver.write_deck`: a muscle that nothing holds is an error naming it)."""
    from myomesh.solver.deck import write_deck as write_checked
    return write_checked(path, build_deck(mesh, roles, mesh_file),
                         "myomesh deck (docs/deck.md) written by `myomesh mesh`: an isometric "
                         "contraction with every bone fixed; material values are the tissue "
                         "defaults (myomesh/tissue.py)")
