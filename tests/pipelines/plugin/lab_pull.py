"""A lab's own experiment, outside myomesh: the first bone of the label table clamped at its
lower end and pulled along z at its upper end by ``strain`` of its height (the meshing wants a
muscle too: the first muscle is meshed and left out of the model). It uses only
myomesh's public API and the experiment interface; tests/pipelines/test_experiment_plugin.py
registers it through the entry-point group ``myomesh.experiments`` and runs it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yaml

from myomesh.atomic import write_json, write_text
from myomesh.mesh import submesh
from myomesh.meshfile import read_mesh, write_mesh
from myomesh.pipelines.context import read_json
from myomesh.pipelines.experiment import Experiment, ReportSection
from myomesh.solver import load_deck, solve


@dataclass(frozen=True)
class Config:
    strain: float = 1e-3


def configure(section) -> Config:
    out = Config(strain=section.number("strain", 1e-3, positive=True, maximum=0.01))
    section.done()
    return out


def mesh_config(ctx, labels, landmarks) -> dict:
    muscle = labels.table.with_role("muscle")[0].name
    return {"bones": [labels.table.with_role("bone")[0].name],
            "muscles": {muscle: {"model": "solid", "fibres": {"method": "principal_axis"}}},
            "exports": ["vtu"], "picture": False}


def model(ctx) -> dict:
    meshed = read_mesh(ctx.inputs["mesh"] / "mesh.vtu")
    report = read_json(ctx.inputs["mesh"] / "mesh_report.json")
    bone_set = next(n for n, role in report["roles"].items() if role == "bone")
    mesh = submesh(meshed, meshed.hex_sets[bone_set], [], node_sets={}, hex_sets=[bone_set],
                   truss_sets=[])
    h = report["element_size_mm"]
    z = mesh.nodes[:, 2]
    mesh.node_sets = {"bottom": np.flatnonzero(z < z.min() + h / 2),
                      "top": np.flatnonzero(z > z.max() - h / 2)}
    pull = ctx.experiment_config.strain * float(np.ptp(z))
    bone = ctx.config.model.bone
    deck = {"version": 1, "mesh": "mesh.vtu",
            "materials": {"bone": {"type": "neo_hookean", "E": bone.youngs_modulus_mpa,
                                   "nu": bone.poisson_ratio}},
            "blocks": [{"name": n, "hex_set": n, "material": "bone"} for n in mesh.hex_sets],
            "bcs": [{"type": "fixed", "node_set": "bottom"},
                    {"type": "displacement", "node_set": "top", "dofs": "z", "value": pull}],
            "steps": [{"name": "pull", "t_end": 1.0, "dt": 1.0}]}
    write_mesh(ctx.output("mesh.vtu"), mesh)
    write_text(ctx.output("deck.yaml"), yaml.safe_dump(deck, sort_keys=False))
    return {"pull_mm": pull, "height_mm": float(np.ptp(z)), "hexes": mesh.n_hexes}


def run(ctx) -> dict:
    result = solve(load_deck(ctx.inputs["model"] / "deck.yaml"), ctx.output("solver"),
                   progress=False)
    summary = {"force_n": float(result.force("top")[-1][2])}
    write_json(ctx.output("pull.json"), summary)
    return summary


def report(ctx) -> ReportSection:
    force = read_json(ctx.inputs["solve"] / "pull.json")["force_n"]
    return ReportSection(title="Bone pull", html=f'<section id="pull"><h2>Bone pull</h2>'
                                                 f"<p>Axial force {force:.1f} N.</p></section>",
                         data={"force_n": force}, summary={"headline": f"pull {force:.1f} N"})


EXPERIMENT = Experiment(name="lab_pull", summary="pull the first bone along z",
                        configure=configure, mesh_config=mesh_config, model=model, solve=run,
                        report=report, template="  strain: 0.001\n")
