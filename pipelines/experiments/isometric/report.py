"""The isometric experiment's report: a summary table of every muscle, then one section per
muscle with its architecture, its predicted maximal isometric force phi sigma0 PCSA, the force
the model reached, and its force over the activation ramp."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from myomesh.pipelines import render
from myomesh.pipelines.context import read_json
from myomesh.pipelines.experiment import ReportSection


def read_table(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """``isometric.csv`` -> muscle -> column name -> (k,) values."""
    lines = path.read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")[1:]
    rows: dict[str, list] = {}
    for line in lines[1:]:
        name, *values = line.split(",")
        rows.setdefault(name, []).append([float(v) for v in values])
    return {name: {h: np.array(r)[:, k] for k, h in enumerate(header)}
            for name, r in rows.items()}


def report(ctx) -> ReportSection:
    """The sections from the model and solve stages' folders."""
    muscles = read_json(ctx.inputs["model"] / "muscles.json")
    solve = read_json(ctx.inputs["solve"] / "solve.json")
    table = read_table(ctx.inputs["solve"] / "isometric.csv")
    rows, pictures = [], {}
    for name, info in muscles.items():
        reached = solve["muscles"][name]
        rows.append({"name": name, **info, **reached})
        pictures[name] = render.embed(render.curve(
            table[name]["activation"], {"model": (table[name]["force_n"], "-o")},
            "activation", "force (N)", f"force_{name}", f"{name}: force over the activation "
            f"ramp (phi sigma0 PCSA = {info['max_isometric_force_n']:.0f} N)"))
    html = render.render_template(Path(__file__).parent / "report.html.j2", rows=rows,
                                  solve=solve, pictures=pictures)
    total = sum(r["force_n"] for r in rows)
    return ReportSection(
        title="Isometric contraction of every muscle", html=html,
        data={"muscles": {r["name"]: r for r in rows}, "solve": solve},
        summary={"headline": f"{len(rows)} muscles, maximal isometric forces "
                             f"{min(r['force_n'] for r in rows):.0f}-"
                             f"{max(r['force_n'] for r in rows):.0f} N (sum {total:.0f} N)",
                 "muscles": len(rows)})
