"""The report stage: one self-contained HTML page (jinja2, PNGs embedded as base64) + JSON.

Sections: warnings, input summary, segmentation (Dice, volumes, slice overlays), mesh (counts,
quality histograms with acceptable ranges and pass/fail, volumes segmentation vs mesh, 3-D
renders), model, solver convergence, torque-angle (three torque definitions), validation
against the experimental reference (``data/reference/``), stage keys and timings.

``report.json`` holds every number shown (no pictures); ``report.html`` needs no other file.
"""

from __future__ import annotations

import base64
import time
from pathlib import Path

import jinja2
import numpy as np

from myomesh.atomic import write_json, write_text
from myomesh.pipelines import render
from myomesh.pipelines.reference import comparison_figure, curve_errors, load_reference, read_csv_columns

TEMPLATES = Path(__file__).parent / "templates"
AGREEMENT_TOL = 0.02                            # torque definitions agree within 2 %
OMITTED = ("brachialis, brachioradialis, pronator teres and the wrist flexors that cross the "
           "elbow, and all passive structures (capsule, ligaments); the model has the biceps "
           "only, as the paper's (section 3.2)")


def _pictures(folder: Path, prefix: str) -> list[dict]:
    return [{"name": p.stem, "title": p.stem.replace("_", " "), "renderer": "",
             "b64": base64.b64encode(p.read_bytes()).decode()}
            for p in sorted(folder.glob(f"{prefix}*.png"))]


def _embed(pic: render.Picture) -> dict:
    return {"name": pic.name, "title": pic.title, "renderer": pic.renderer,
            "b64": base64.b64encode(pic.png).decode()}


def model_view(mesh_file: Path) -> dict:
    """The arm model's bones (translucent) and trusses: the Hill muscle line or the tendons."""
    from myomesh.meshfile import read_mesh
    mesh = read_mesh(mesh_file)
    colours = {name: (0.93, 0.91, 0.84) for name in mesh.hex_sets}
    pic = render.mesh_views(mesh, {}, colours, (), only=("tendons",))[0]
    return _embed(render.Picture("render_model", "Arm model: bones and the biceps trusses "
                                 "(Hill line or tendons) of the solver deck", pic.png,
                                 pic.renderer))


def _error_rows(label: str, span: str, e: dict | None) -> list[tuple[str, str]]:
    if e is None:
        return [(f"{label}, {span}", "no tabulated angle inside the model's range")]
    return [(f"{label}, {span}: RMS error ({e['points']} angles)",
             f"{e['rms_nm']:.1f} N·m ({e['rms_rel']:.0%} RMS relative); shape (each curve "
             f"over its peak) RMS {e['shape_rms']:.3f}"),
            (f"{label}, {span}: error at the reference peak ({e['ref_peak_angle_deg']:g} deg, "
             f"{e['ref_peak_nm']:g} N·m)",
             f"{e['peak_error_nm']:+.1f} N·m ({e['peak_error_rel']:+.0%}); model peak in range "
             f"at {e['model_peak_angle_deg']:g} deg")]


def validation(torque: dict, cols: dict) -> tuple[dict, list[str]]:
    """Compare the model's torque-angle curve with the reference: the shape criterion (peak
    angle) and, per reference table, the errors of :func:`reference.curve_errors` over the
    paper's good range and over the whole overlap. Returns (section, warnings)."""
    ref = load_reference()
    lo, hi = ref["peak_angle_range_deg"]
    peak = torque["peak_angle_deg"]
    rows = [("model peak angle", f"{peak:.1f} deg"),
            ("expected peak angle (reference)", f"{lo:g} to {hi:g} deg"),
            ("shape verdict", "PASS" if lo <= peak <= hi else "FAIL"),
            ("model peak torque", f"{torque['peak_torque_nm']:.2f} N·m")]
    warnings = [] if lo <= peak <= hi else [
        f"torque peaks at {peak:.1f} deg, outside the expected {lo:g}-{hi:g} deg"]
    good = ref["good_range_deg"]
    errors = []
    for table in ref["tables"]:
        spans = {f"{good[0]:g}-{good[1]:g} deg": good, "whole range": (-np.inf, np.inf)}
        found = {span: curve_errors(cols["angle_deg"], cols["torque_reaction_nm"],
                                    table["angle_deg"], table["torque_nm"], rng)
                 for span, rng in spans.items()}
        errors.append({"label": table["label"], "file": table["file"], **found})
        for span, e in found.items():
            rows += _error_rows(table["label"], span, e)
    return {"text": ref["note"], "rows": rows, "errors": errors, "omitted": OMITTED,
            "citation": ref["citation"], "reference": ref}, warnings


def report_stage(ctx) -> dict:
    """Assemble report.html and report.json from the upstream stage folders."""
    from myomesh.pipelines.stages import read_json, versions
    inp = {k: ctx.inputs[k] for k in ("ingest", "segment", "mesh", "qa", "model", "solve")}
    ingest = read_json(inp["ingest"] / "ingest.json")
    seg = read_json(inp["segment"] / "segmentation.json")
    mesh = read_json(inp["mesh"].with_suffix(".json"))["summary"]
    qa = read_json(inp["qa"] / "qa.json")
    arm = read_json(inp["model"] / "arm.json")
    solve = read_json(inp["solve"] / "solve.json")
    solve["seconds"] = read_json(inp["solve"].with_suffix(".json"))["seconds"]
    cols = read_csv_columns(inp["solve"] / "torque_angle.csv")
    cfg = ctx.config
    warnings = list(qa["warnings"])
    if solve["tendon_vs_reaction"] > AGREEMENT_TOL:
        warnings.append(f"torque from the tendon forces' moment differs from the reaction "
                        f"moment by {solve['tendon_vs_reaction']:.1%} (> {AGREEMENT_TOL:.0%})")
    val, val_warnings = validation(solve, cols)
    warnings += val_warnings
    comparison = comparison_figure(cols["angle_deg"], cols["torque_reaction_nm"],
                                   val.pop("reference"))
    convergence = render.curve(cols["angle_deg"], {"Newton iterations": (cols["iterations"],
                                                                         "-o")},
                               "elbow angle (deg)", "iterations", "iterations",
                               "Newton iterations per increment (return)")
    stages = [{"name": n, "seconds": read_json(p.with_suffix(".json"))["seconds"],
               "key": read_json(p.with_suffix(".json"))["key"]} for n, p in inp.items()]
    model = {"muscle_kind": arm["muscle_kind"], "prestretch": arm["prestretch"],
             "fibre_length_at_extension_mm": cfg.model.muscle.fibre_length_at_extension_mm,
             "optimal_fibre_length_mm": cfg.model.muscle.optimal_fibre_length_mm,
             "bone_E": cfg.model.bone.youngs_modulus_mpa, "bone_nu": cfg.model.bone.poisson_ratio,
             "tendon_E": cfg.model.tendon.youngs_modulus_mpa, "point": arm["frame"]["point"],
             "axis": arm["frame"]["axis"], "capture_radius": arm["capture_radius_mm"],
             "muscle_truss_length_mm": arm["muscle_truss_length_mm"],
             "architecture": arm.get("architecture"),
             "max_isometric_stress_mpa": arm["max_isometric_stress_mpa"],
             **{k: getattr(cfg.protocol, k) for k in ("flex_to_deg", "return_to_deg",
                                                      "angular_speed_deg_s",
                                                      "activation_ramp_s", "max_activation")}}
    data = {
        "generated": time.strftime("%Y-%m-%d %H:%M:%SZ", time.gmtime()),
        "versions": versions(), "input": ingest, "segmentation": seg, "mesh": mesh,
        "volumes": qa["volumes"], "quality": qa["quality"], "model": model, "solve": solve,
        "torque": solve, "validation": val, "stages": stages, "warnings": warnings,
        "torque_angle": {k: v.tolist() for k, v in cols.items()},
    }
    pictures = {"segmentation": _pictures(inp["qa"], "slice_"),
                "quality": _pictures(inp["qa"], "hist_"),
                "renders": qa["renders"],
                "convergence": [_embed(convergence)],
                "torque": _pictures(inp["solve"], ""),
                "validation": [_embed(comparison)]}
    for p in pictures["renders"]:
        p["b64"] = base64.b64encode((inp["qa"] / f"{p['name']}.png").read_bytes()).decode()
    if cfg.report.render_3d:
        pictures["renders"].append(model_view(inp["model"] / "mesh.vtu"))
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             undefined=jinja2.StrictUndefined)
    html = env.get_template("report.html.j2").render(pictures=pictures, **data)
    write_text(ctx.output("report.html"), html)
    write_json(ctx.output("report.json"), data)
    return {"warnings": len(warnings), "peak_angle_deg": solve["peak_angle_deg"],
            "peak_torque_nm": solve["peak_torque_nm"]}
