"""Where a solve's 3-D muscle fibres sit on Gordon's force–length curve, frame by frame.

The sarcomere stretch of a muscle hex is λ_p = λ₀ λ_f (1): λ₀ the prestretch (the fibre
stretch at the imaged posture over the optimal length, a number or per hex), λ_f the frame's
``fibre_stretch``, √(a₀·C̄·a₀) averaged over the hex's Gauss points (the deformed length of
a unit fibre of the imaged posture; solver/elements/hex8.py). Per frame, the percentiles of λ_p
over the activated hexes tell the force–length state the muscle's force is made of: a narrow
band near the plateau of Gordon's curve (0.95–1.07 for the default table) pulls the PCSA's
force; a band split into fibres below the plateau and fibres held long by the passive curve
is the descending limb's material instability (σ falls as λ_p grows between the plateau and
the stretch where the passive curve's slope exceeds the limb's; docs/solver.md, docs/validation.md).

The percentiles count hexes: voxel hexes of one size (meshing/hexmesh.py), so each counts its
reference volume (exactly, unless ``smooth_boundary_iterations`` moved the boundary nodes). The
elbow experiment draws them against the elbow angle (its ``torque.py``); the isometric
experiment reports each muscle's at the end of the hold.
"""

from __future__ import annotations

import numpy as np

from myomesh.solver.materials.base import FROM_MESH
from myomesh.solver.materials.hill import DEFAULT_GORDON

PERCENTILES = (5, 25, 50, 75, 95)


def muscle_blocks(model) -> list:
    """The activated hex blocks of ``model``: its Hill muscle hexes."""
    return [b for b in model.blocks if b.kind == "hex" and b.activation is not None]


def muscle_prestretch(model) -> tuple[np.ndarray, np.ndarray] | None:
    """(hex ids (m,), λ₀ (m,)) of the activated hexes of ``model`` (Hill muscle blocks), or
    None without any. λ₀ is the block material's ``prestretch``, or the mesh cell data of that
    name where the material takes it from the mesh."""
    ids, lam0 = [], []
    for block in muscle_blocks(model):
        value = model.materials[block.material].prestretch
        ids.append(block.cells)
        lam0.append(model.mesh.hex_data["prestretch"][block.cells] if value == FROM_MESH
                    else np.full(len(block.cells), float(value)))
    if not ids:
        return None
    return np.concatenate(ids), np.concatenate(lam0)


def sarcomere_stretch_bands(model, solver_frames: list) -> dict | None:
    """The percentiles :data:`PERCENTILES` of λ_p = λ₀ λ_f over the activated hexes in each
    of ``solver_frames`` (:func:`myomesh.solver.read_frames`), or None for a model without
    muscle hexes: ``{"time_s", "step", "p05", ..., "p95", "on_plateau"}``, lists (k,) in
    frame order (``on_plateau`` the fraction of the hexes within ``plateau``), and
    ``plateau``, the stretch range (1) where Gordon's curve is 1."""
    muscle = muscle_prestretch(model)
    if muscle is None:
        return None
    ids, lam0 = muscle
    bands = {"time_s": [float(f.time) for f in solver_frames],
             "step": [f.step for f in solver_frames]}
    stretch = np.array([lam0 * f.hex_data["fibre_stretch"][ids] for f in solver_frames])
    for p, values in zip(PERCENTILES, np.percentile(stretch, PERCENTILES, axis=1)):
        bands[f"p{p:02d}"] = [float(v) for v in values]
    plateau = gordon_plateau()
    bands["on_plateau"] = [float(v) for v in np.mean((stretch >= plateau[0])
                                                     & (stretch <= plateau[1]), axis=1)]
    bands["plateau"] = plateau
    return bands


def bands_at(bands: dict, time_s: float) -> dict:
    """The row of ``bands`` (:func:`sarcomere_stretch_bands`, and any other per-frame list an
    experiment added to it) at the frame nearest ``time_s``: ``{"time_s", "p05", ..., "p95",
    "on_plateau", ...}``."""
    k = int(np.argmin(np.abs(np.asarray(bands["time_s"]) - time_s)))
    return {key: values[k] for key, values in bands.items()
            if key not in ("step", "plateau")}


def gordon_plateau() -> list[float]:
    """[first, last] stretch of the default Gordon table at its largest tension (1)."""
    s, g = np.asarray(DEFAULT_GORDON.stretch), np.asarray(DEFAULT_GORDON.tension)
    top = np.flatnonzero(g == g.max())
    return [float(s[top[0]]), float(s[top[-1]])]
