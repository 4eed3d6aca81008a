"""Offscreen pictures for the QA report: slice overlays, 3-D renders, histograms, curves.

Everything renders without a display: matplotlib with the Agg backend, and pyvista/VTK
offscreen through EGL (``pyvista.OFF_SCREEN = True`` and ``VTK_DEFAULT_OPENGL_WINDOW=
vtkEGLRenderWindow``, set here before VTK loads). When the OpenGL path fails (no EGL driver),
each 3-D view falls back to a matplotlib 3-D scatter/segment plot, and the returned
:class:`Picture` says which renderer drew it, so the report can warn.

Every function returns :class:`Picture` objects holding PNG bytes; the caller writes them.
Arrays: label/intensity volumes are indexed ``[i, j, k]`` (docs/conventions.md); meshes are
:class:`myomesh.mesh.Mesh` in world mm.
"""

from __future__ import annotations

import base64
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Label colours by role and name (RGB 0..1); unknown labels cycle through tab10.
_ROLE_COLOURS = {"bone": (0.93, 0.91, 0.84), "muscle": (0.80, 0.25, 0.25),
                 "tendon": (0.95, 0.85, 0.35), "other": (0.55, 0.70, 0.90)}
WINDOW = (640, 900)             # portrait: an arm is long and thin


@dataclass(frozen=True)
class Picture:
    """A PNG picture: ``name`` (file stem), ``title``, ``png`` bytes, ``renderer``."""

    name: str
    title: str
    png: bytes
    renderer: str = "matplotlib"


def render_template(path: Path, **values) -> str:
    """The HTML of the jinja2 template ``path`` with ``values``: autoescaped, and an undefined
    name is an error rather than an empty string."""
    import jinja2
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(path.parent),
                             autoescape=jinja2.select_autoescape(["html", "j2"]),
                             undefined=jinja2.StrictUndefined)
    return env.get_template(path.name).render(**values)


def embed(pic: Picture) -> dict:
    """``pic`` as the report templates show it: name, title, renderer, base64 PNG ``b64``."""
    return {"name": pic.name, "title": pic.title, "renderer": pic.renderer,
            "b64": base64.b64encode(pic.png).decode()}


def embed_folder(folder: Path, prefix: str = "") -> list[dict]:
    """The PNGs ``folder/<prefix>*.png`` (sorted by name) as :func:`embed` gives them, titled
    by their file names."""
    return [embed(Picture(p.stem, p.stem.replace("_", " "), p.read_bytes(), ""))
            for p in sorted(Path(folder).glob(f"{prefix}*.png"))]


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def label_colours(table) -> dict[int, tuple[float, float, float]]:
    """Label id -> RGB for a :class:`imaging.volume.LabelTable` (bones ivory, muscles red...)."""
    cycle = plt.get_cmap("tab10").colors
    out = {}
    for n, e in enumerate(table.entries):
        base = np.array(_ROLE_COLOURS.get(e.role, cycle[n % 10]))
        shade = 0.75 + 0.25 * ((n * 37) % 5) / 4.0      # neighbours of one role differ a bit
        out[e.id] = tuple(np.clip(base * shade, 0, 1))
    return out


def slice_overlays(intensity: np.ndarray, labels: np.ndarray, spacing, table,
                   centre_ijk=None, window=(-200.0, 1200.0)) -> list[Picture]:
    """Three orthogonal slices (i, j, k) through ``centre_ijk`` (default: the volume centre)
    with the label map drawn as translucent colours over the intensity.

    ``intensity`` (ni, nj, nk) e.g. HU, ``labels`` (ni, nj, nk) int, ``spacing`` (3,) mm.
    """
    intensity = np.asarray(intensity, dtype=np.float32)
    labels = np.asarray(labels)
    centre = (np.asarray(labels.shape) // 2 if centre_ijk is None
              else np.clip(np.round(centre_ijk).astype(int), 0, np.asarray(labels.shape) - 1))
    colours = label_colours(table)
    lut = np.zeros((max(colours, default=0) + 1, 4))
    for lid, rgb in colours.items():
        lut[lid] = (*rgb, 0.45)
    pictures = []
    for axis, name in enumerate("ijk"):
        img = np.take(intensity, centre[axis], axis=axis)                  # (a, b)
        lab = np.take(labels, centre[axis], axis=axis)                     # (a, b)
        rest = [s for n, s in enumerate(spacing) if n != axis]
        extent = (0, img.shape[0] * rest[0], 0, img.shape[1] * rest[1])
        tall = extent[3] / max(extent[1], 1e-9)                          # height / width
        fig, ax = plt.subplots(figsize=(4.0 + 2.5, 4.0 * min(max(tall, 0.5), 2.5)))
        ax.imshow(img.T, cmap="gray", origin="lower", vmin=window[0], vmax=window[1],
                  extent=extent, interpolation="nearest")
        ax.imshow(lut[np.clip(lab, 0, len(lut) - 1)].transpose(1, 0, 2), origin="lower",
                  extent=extent, interpolation="nearest")
        ax.set_title(f"{name} = {centre[axis]} (labels over intensity)")
        ax.set_xlabel("mm")
        handles = [plt.Rectangle((0, 0), 1, 1, color=colours[e.id]) for e in table.entries]
        ax.legend(handles, [e.name for e in table.entries], fontsize=7, loc="upper left",
                  bbox_to_anchor=(1.02, 1.0))
        pictures.append(Picture(f"slice_{name}", f"Segmentation on slice {name} = "
                                                 f"{centre[axis]}", png_bytes(fig)))
    return pictures


def quality_histograms(metrics: list[tuple[str, np.ndarray, tuple[float, float]]]) -> Picture:
    """One figure, a histogram per (name, values (m,), acceptable (lo, hi)) with the range
    shaded green; each title says PASS or FAIL and how many values fall outside."""
    cols = 3
    rows = -(-len(metrics) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(12, 3.2 * rows), squeeze=False)
    verdicts = []
    for ax, (name, values, (lo, hi)) in zip(axes.ravel(), metrics):
        values = np.asarray(values, dtype=float).ravel()
        bad = int(np.count_nonzero((values < lo) | (values > hi)))
        # values equal to rounding (voxel cubes all score the same) get a visible bin width
        width = max(0.05 * float(np.abs(values).max(initial=0.0)), 1e-3)
        spread = None if np.ptp(values) > 1e-9 * width else (values.min() - width,
                                                              values.max() + width)
        ax.hist(values, bins=40, range=spread, color="#4477aa")
        ax.axvspan(lo, min(hi, max(values.max(), lo) * 1.05 + 1e-9), color="#228833",
                   alpha=0.15, label=f"acceptable [{lo:g}, {hi:g}]")
        ax.set_xlabel(name.replace("_", " "))
        ax.set_ylabel("elements")
        verdict = "PASS" if bad == 0 else f"FAIL ({bad} of {values.size} outside)"
        ax.set_title(f"{name.replace('_', ' ')}: {verdict}", fontsize=9)
        ax.legend(fontsize=7)
        verdicts.append(bad == 0)
    for ax in axes.ravel()[len(metrics):]:
        ax.axis("off")
    title = "Hex quality (Verdict metrics) against acceptable ranges: " + \
        ("all PASS" if all(verdicts) else "some FAIL")
    return Picture("hist_quality", title, png_bytes(fig))


def curve(x, ys: dict[str, tuple], xlabel: str, ylabel: str, name: str, title: str,
          markers: dict[str, tuple] | None = None) -> Picture:
    """Line plot of ``ys`` (label -> (y values, style)) against ``x``; ``markers`` (label ->
    (x points, y points)) adds scattered reference points."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for lab, (y, style) in ys.items():
        ax.plot(x, y, style, label=lab)
    for lab, (mx, my) in (markers or {}).items():
        ax.plot(mx, my, "ks", mfc="none", label=lab)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return Picture(name, title, png_bytes(fig))


# -- 3-D views ----------------------------------------------------------------------------

def mesh_views(mesh, surfaces: dict, colours: dict[str, tuple], muscle_sets: tuple[str, ...],
               only: tuple[str, ...] | None = None) -> list[Picture]:
    """Four 3-D views: the label surfaces, the hex mesh, the fibre field (arrows at muscle
    element centroids), the tendon trusses with translucent bones.

    ``mesh``: :class:`myomesh.mesh.Mesh`; ``surfaces``: name -> (vertices (v, 3) mm,
    triangles (f, 3)); ``colours``: set/surface name -> RGB; ``muscle_sets``: hex set names
    whose fibres are drawn; ``only``: the subset of view names (surfaces, hexmesh, fibres,
    tendons) to draw. pyvista offscreen, matplotlib fallback per view.
    """
    views = (("surfaces", "Label surfaces (marching cubes)", _surfaces_pv, _surfaces_mpl),
             ("hexmesh", "Hexahedral mesh by label", _hexes_pv, _hexes_mpl),
             ("fibres", "Fibre field (muscle element centroids)", _fibres_pv, _fibres_mpl),
             ("tendons", "Tendon trusses and bones", _tendons_pv, _tendons_mpl))
    out = []
    for name, title, with_pv, with_mpl in views:
        if only is not None and name not in only:
            continue
        try:
            png, renderer = with_pv(mesh, surfaces, colours, muscle_sets), "pyvista"
        except Exception as exc:   # OpenGL/EGL missing or broken: draw with matplotlib
            png, renderer = with_mpl(mesh, surfaces, colours, muscle_sets), \
                f"matplotlib (pyvista failed: {type(exc).__name__})"
        out.append(Picture(f"render_{name}", title, png, renderer))
    return out


def _plotter():
    import pyvista as pv
    pv.OFF_SCREEN = True
    p = pv.Plotter(off_screen=True, window_size=WINDOW)
    p.set_background("white")
    return pv, p


def _shot(p) -> bytes:
    """Screenshot from the side (along world x, the phantom's elbow axis) and slightly from
    the front, framed on everything drawn."""
    from PIL import Image
    p.view_yz()
    p.camera.azimuth = -30
    p.camera.elevation = 10
    p.reset_camera()
    img = p.screenshot(return_img=True)
    p.close()
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def _hex_grid(pv, mesh, cells):
    import vtk
    cells = np.asarray(cells, dtype=np.int64)
    conn = np.hstack([np.full((len(cells), 1), 8), mesh.hexes[cells]]).ravel()   # (E*9,)
    types = np.full(len(cells), vtk.VTK_HEXAHEDRON, dtype=np.uint8)            # (E,)
    return pv.UnstructuredGrid(conn, types, mesh.nodes)


def _surfaces_pv(mesh, surfaces, colours, muscle_sets) -> bytes:
    pv, p = _plotter()
    for name, (verts, tris) in surfaces.items():
        faces = np.hstack([np.full((len(tris), 1), 3), tris]).ravel()         # (F*4,)
        p.add_mesh(pv.PolyData(np.asarray(verts, float), faces), color=colours.get(name),
                   smooth_shading=True, opacity=0.6 if name in ("skin", "fat") else 1.0)
    return _shot(p)


def _hexes_pv(mesh, surfaces, colours, muscle_sets) -> bytes:
    pv, p = _plotter()
    for name, cells in mesh.hex_sets.items():
        if name in colours and len(cells):
            p.add_mesh(_hex_grid(pv, mesh, cells), color=colours[name], show_edges=True,
                       edge_color="black", line_width=0.5)
    return _shot(p)


def _fibres_pv(mesh, surfaces, colours, muscle_sets) -> bytes:
    pv, p = _plotter()
    cells = _muscle_cells(mesh, muscle_sets)
    centroids = mesh.nodes[mesh.hexes[cells]].mean(axis=1)                    # (E, 3)
    pts = pv.PolyData(centroids)
    pts["fibre"] = mesh.hex_data["fibre"][cells]                              # (E, 3)
    p.add_mesh(_hex_grid(pv, mesh, cells), color="lightgray", opacity=0.1)
    scale = 1.2 * np.cbrt(np.median(_cell_volumes(mesh, cells)))
    p.add_mesh(pts.glyph(orient="fibre", scale=False, factor=scale), color="firebrick")
    return _shot(p)


def _tendons_pv(mesh, surfaces, colours, muscle_sets) -> bytes:
    pv, p = _plotter()
    for name, cells in mesh.hex_sets.items():
        if name in colours and len(cells):
            p.add_mesh(_hex_grid(pv, mesh, cells), color=colours[name], opacity=0.25)
    if mesh.n_trusses:
        lines = np.hstack([np.full((mesh.n_trusses, 1), 2), mesh.trusses]).ravel()  # (T*3,)
        p.add_mesh(pv.PolyData(mesh.nodes, lines=lines), color="goldenrod", line_width=3)
    return _shot(p)


def _muscle_cells(mesh, muscle_sets) -> np.ndarray:
    sets = [np.asarray(mesh.hex_sets[s]) for s in muscle_sets if s in mesh.hex_sets]
    return np.unique(np.concatenate(sets)) if sets else np.zeros(0, dtype=np.int64)


def _cell_volumes(mesh, cells) -> np.ndarray:
    """Approximate hex volumes (E,) mm^3 from the box of each element's nodes."""
    x = mesh.nodes[mesh.hexes[cells]]                                         # (E, 8, 3)
    return np.prod(x.max(axis=1) - x.min(axis=1), axis=1)                     # (E,)


def _axes3d():
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    return fig, ax


def _finish3d(fig, ax, points) -> bytes:
    if len(points):
        lo, hi = points.min(axis=0), points.max(axis=0)
        mid, half = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    return png_bytes(fig)


def _surfaces_mpl(mesh, surfaces, colours, muscle_sets) -> bytes:
    fig, ax = _axes3d()
    allv = []
    for name, (verts, tris) in surfaces.items():
        verts = np.asarray(verts, float)
        ax.plot_trisurf(verts[:, 0], verts[:, 1], verts[:, 2], triangles=tris,
                        color=colours.get(name, (0.5, 0.5, 0.5)), linewidth=0, alpha=0.7)
        allv.append(verts)
    return _finish3d(fig, ax, np.vstack(allv) if allv else np.zeros((0, 3)))


def _hexes_mpl(mesh, surfaces, colours, muscle_sets) -> bytes:
    fig, ax = _axes3d()
    for name, cells in mesh.hex_sets.items():
        if name in colours and len(cells):
            c = mesh.nodes[mesh.hexes[cells]].mean(axis=1)                    # (E, 3)
            ax.scatter(c[:, 0], c[:, 1], c[:, 2], s=4, color=colours[name], label=name)
    ax.legend(fontsize=7)
    return _finish3d(fig, ax, mesh.nodes)


def _fibres_mpl(mesh, surfaces, colours, muscle_sets) -> bytes:
    fig, ax = _axes3d()
    cells = _muscle_cells(mesh, muscle_sets)
    c = mesh.nodes[mesh.hexes[cells]].mean(axis=1)                            # (E, 3)
    f = mesh.hex_data["fibre"][cells]                                         # (E, 3)
    ax.quiver(c[:, 0], c[:, 1], c[:, 2], f[:, 0], f[:, 1], f[:, 2], length=4.0,
              color="firebrick", linewidth=0.6)
    return _finish3d(fig, ax, c)


def _tendons_mpl(mesh, surfaces, colours, muscle_sets) -> bytes:
    fig, ax = _axes3d()
    for a, b in mesh.trusses:
        seg = mesh.nodes[[a, b]]                                              # (2, 3)
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="goldenrod")
    return _finish3d(fig, ax, mesh.nodes)
