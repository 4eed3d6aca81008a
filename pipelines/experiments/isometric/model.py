"""The isometric experiment's model stage: one solver deck (docs/deck.md) per muscle, which
holds it at its imaged length and activates it: ``decks/<muscle>/deck.yaml`` + ``mesh.vtu``
(the muscle, its tendons and the bones they reach). The muscles share no node (the mesh
stage's ``interfaces: separate``) and the bones are held, so the muscles are independent and
each is solved alone, which keeps every linear system small.

- Each muscle label is one ``hill_muscle`` block (myomesh/pipelines/muscle_law.py: the tissue
  defaults with the stiffer ISOMETRIC_MATRIX, the mesh's fibre types, ``experiment.hill``
  overrides) at ``experiment.prestretch``.
- Each muscle end is held: the end's node set (``<muscle>_origin`` / ``<muscle>_insertion``,
  as the mesh stage found them) is fixed, unless a tendon of ``experiment.tendons`` leaves
  from it; then its tendon trusses (``tendon_linear``, the modulus the mesh gave them) hold it
  from the bone.
- Bones are neo-Hookean (``model.bone``) with every node fixed: an isometric test holds them.
- Activation rises linearly from 0 to ``max_activation`` over ``activation_ramp_s`` and is
  held for ``hold_s``; one step of ``steps`` increments, a frame written at every increment.

A muscle the mesh stage gave no origin or insertion cannot be held: that is one error naming
the muscles, before any deck is written. Each deck is validated by the solver's own reader
before it is written (myomesh.solver.write_deck).
"""

from __future__ import annotations

import numpy as np

from myomesh import tissue
from myomesh.atomic import write_json
from myomesh.errors import InputError
from myomesh.mesh import submesh
from myomesh.meshfile import read_mesh, write_mesh
from myomesh.meshing.export.deck import mesh_fibre_types
from myomesh.meshing.tendons import tendon_modulus
from myomesh.pipelines.context import read_json
from myomesh.solver.deck import write_deck
from myomesh.pipelines.muscle_law import hill_parameters, max_isometric_stress

HILL_KEY = "experiment.hill"
# The connective matrix of a muscle held at both ends and fully activated: 5x the tissue
# default's shear modulus (myomesh/tissue.py), 10x its bulk modulus (nu 0.45 kept). With the
# passive-muscle default of 10 kPa three of the twenty real thigh muscles (10 mm hexes)
# inverted an element next to a clamped end at full activation; with 50 kPa all twenty solve,
# and the end force of one moved by 3.6 % between 10 and 50 kPa (docs/validation.md).
# Active muscle is stiffer across its fibres than passive muscle.
ISOMETRIC_MATRIX = {"shear_modulus": 0.05, "bulk_modulus": 0.5}


def muscle_ends(cfg, muscle: str) -> dict[str, str | None]:
    """End (origin/insertion) -> the tendon truss set that holds it, or None (fixed)."""
    held = {t.get("end"): t.get("name") for t in cfg.tendons.get(muscle, [])}
    return {end: held.get(end) for end in ("origin", "insertion")}


def build_deck(mesh, roles: dict[str, str], study, cfg, mesh_file: str = "mesh.vtu") -> dict:
    """The deck of the module docstring for ``mesh`` with the set ``roles`` of the mesh stage
    (set name -> bone | muscle | tendon)."""
    muscles = [n for n, r in roles.items() if r == "muscle"]
    unheld = [m for m in muscles if {f"{m}_origin", f"{m}_insertion"} - set(mesh.node_sets)]
    if unheld:
        raise InputError(f"muscle{'s' if len(unheld) > 1 else ''} {', '.join(unheld)} "
                         f"{'have' if len(unheld) > 1 else 'has'} no origin or insertion region "
                         f"(mesh_report.json warnings say why), so nothing would hold "
                         f"{'them' if len(unheld) > 1 else 'it'}: give experiment.ends",
                         where=mesh_file)
    t_end = cfg.activation_ramp_s + cfg.hold_s
    materials, blocks, bcs = {}, [], []
    for name in [n for n, r in roles.items() if r == "bone"]:
        materials[name] = {"type": "neo_hookean", "E": study.model.bone.youngs_modulus_mpa,
                           "nu": study.model.bone.poisson_ratio}
        blocks.append({"name": name, "material": name, "hex_set": name,
                       "formulation": "standard"})
        bcs.append({"type": "fixed", "node_set": name})
    for name in muscles:
        hill = hill_parameters({**ISOMETRIC_MATRIX, **cfg.hill}, True,
                               mesh_fibre_types(mesh, mesh.hex_sets[name]), HILL_KEY)
        materials[name] = {"type": "hill_muscle", "prestretch": cfg.prestretch, **hill}
        blocks.append({"name": name, "material": name, "hex_set": name,
                       "formulation": tissue.MUSCLE_HEX_FORMULATION,
                       "activation": "activation"})
        for end, tendon in muscle_ends(cfg, name).items():
            if tendon is None:
                bcs.append({"type": "fixed", "node_set": f"{name}_{end}"})
    for name in [n for n, r in roles.items() if r == "tendon"]:
        materials[name] = {"type": "tendon_linear", "E": tendon_modulus(mesh, [name])}
        blocks.append({"name": name, "material": name, "truss_set": name})
    return {"version": 1, "mesh": mesh_file,
            "curves": {"activation": [[0.0, 0.0], [cfg.activation_ramp_s, cfg.max_activation]]
                       + ([[t_end, cfg.max_activation]] if cfg.hold_s > 0 else [])},
            "materials": materials, "blocks": blocks, "bcs": bcs,
            "steps": [{"name": "activate", "t_end": round(t_end, 9),
                       "dt": round(t_end / cfg.steps, 9), "output_every": 1}]}


def muscle_part(mesh, roles: dict[str, str], muscle: str, cfg) -> tuple:
    """(the part of ``mesh`` one muscle's deck holds, its roles): the muscle's hexes, its
    tendons' trusses and the bones they reach, with the muscle's end node sets and the bones'
    node sets."""
    tendons = [t for t in muscle_ends(cfg, muscle).values() if t]
    reached = np.unique(mesh.trusses[np.concatenate([mesh.truss_sets[t] for t in tendons])]) \
        if tendons else np.zeros(0, np.int64)
    bones = [b for b, r in roles.items() if r == "bone"
             and np.isin(mesh.hexes[mesh.hex_sets[b]], reached).any()]
    hexes = np.unique(np.concatenate([mesh.hex_sets[s] for s in [muscle, *bones]]))
    trusses = np.unique(np.concatenate([mesh.truss_sets[t] for t in tendons])) if tendons \
        else np.zeros(0, np.int64)
    sets = {k: v for k, v in mesh.node_sets.items()
            if k in bones or k in (f"{muscle}_origin", f"{muscle}_insertion")}
    part = submesh(mesh, hexes, trusses, sets, [muscle, *bones], tendons)
    return part, {muscle: "muscle", **{b: "bone" for b in bones}, **{t: "tendon" for t in tendons}}


def model_stage(ctx) -> dict:
    """Write one deck per muscle and ``muscles.json`` (per muscle: its architecture from the
    mesh stage, its maximal isometric stress and force, its deck)."""
    cfg = ctx.experiment_config
    mesh_dir = ctx.inputs["mesh"]
    mesh = read_mesh(mesh_dir / "mesh.vtu")
    report = read_json(mesh_dir / "mesh_report.json")
    roles = report["roles"]
    muscles = {}
    for name, entry in report["muscles"].items():
        part, part_roles = muscle_part(mesh, roles, name, cfg)
        deck = build_deck(part, part_roles, ctx.config, cfg,
                          mesh_file=str(mesh_dir / "mesh_report.json"))
        deck["mesh"] = "mesh.vtu"
        write_mesh(ctx.output(f"decks/{name}/mesh.vtu"), part)
        write_deck(ctx.output(f"decks/{name}/deck.yaml"), deck,
                   f"myomesh isometric experiment, muscle {name} (docs/deck.md); run: myomesh "
                   f"solve deck.yaml --out DIR")
        stress = max_isometric_stress(deck["materials"][name], HILL_KEY)
        architecture = entry["architecture"]
        muscles[name] = {**architecture, "max_isometric_stress_mpa": stress,
                         "max_isometric_force_n": stress * architecture["pcsa_mm2"],
                         "fibre_method": entry["fibre_method"],
                         "ends": muscle_ends(cfg, name), "deck": f"decks/{name}/deck.yaml",
                         "hexes": part.n_hexes}
    write_json(ctx.output("muscles.json"), muscles)
    return {"muscles": len(muscles), "hexes": mesh.n_hexes, "nodes": mesh.n_nodes,
            "trusses": mesh.n_trusses}
