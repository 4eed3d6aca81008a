"""An offscreen picture of a mesh's fibre field: glyphs at muscle element centroids.

pyvista renders off screen (``pyvista.OFF_SCREEN = True``, EGL window via
``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow``): translucent hexes coloured by label, and
one line glyph per muscle element along its fibre (length 0.8 x the median edge), coloured
by the fibre's angle to the muscle's mean fibre axis. When OpenGL is not available the
fallback is a matplotlib (Agg) 3-D quiver of the same glyphs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from myomesh.meshing.hexfaces import hex_centroids
from myomesh.atomic import atomic_path
from myomesh.mesh import Mesh

MAX_GLYPHS = 4000


def _glyphs(mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Centroids (g, 3), fibres (g, 3), angle to the mean axis (g,) degrees, glyph length."""
    fibre = mesh.hex_data.get("fibre", np.zeros((mesh.n_hexes, 3)))
    has = np.flatnonzero(np.linalg.norm(fibre, axis=1) > 0)
    if len(has) > MAX_GLYPHS:
        has = has[np.linspace(0, len(has) - 1, MAX_GLYPHS).astype(int)]
    c = hex_centroids(mesh.nodes, mesh.hexes[has])
    a = fibre[has]
    if len(a):
        _, v = np.linalg.eigh(a.T @ a)
        cos = np.abs(a @ v[:, -1])
    else:
        cos = np.zeros(0)
    edge = np.linalg.norm(mesh.nodes[mesh.hexes[:, 1]] - mesh.nodes[mesh.hexes[:, 0]], axis=1)
    return c, a, np.degrees(np.arccos(np.clip(cos, 0, 1))), 0.8 * float(np.median(edge))


def render_fibres(mesh: Mesh, path: str | os.PathLike) -> Path:
    """Write a PNG of the fibre field to ``path`` (atomically); returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        try:
            _render_pyvista(mesh, tmp)
        except Exception:   # no OpenGL context (EGL/OSMesa missing): matplotlib instead
            _render_matplotlib(mesh, tmp)
    return path


def _render_pyvista(mesh: Mesh, out: Path) -> None:
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv
    pv.OFF_SCREEN = True
    c, a, angle, length = _glyphs(mesh)
    grid = pv.UnstructuredGrid({pv.CellType.HEXAHEDRON: mesh.hexes}, mesh.nodes)
    grid.cell_data["label"] = mesh.hex_data.get("label", np.zeros(mesh.n_hexes))
    plotter = pv.Plotter(off_screen=True, window_size=(1000, 800))
    plotter.add_mesh(grid, scalars="label", opacity=0.15, show_scalar_bar=False,
                     cmap="Pastel1")
    if len(c):
        half = 0.5 * length * a
        lines = pv.line_segments_from_points(np.stack([c - half, c + half], 1).reshape(-1, 3))
        lines.cell_data["angle to axis (deg)"] = angle
        plotter.add_mesh(lines, scalars="angle to axis (deg)", line_width=2, cmap="viridis")
    plotter.view_isometric()
    plotter.screenshot(str(out))
    plotter.close()


def _render_matplotlib(mesh: Mesh, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    c, a, angle, length = _glyphs(mesh)
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    if len(c):
        colours = plt.get_cmap("viridis")(angle / max(angle.max(), 1e-9))
        ax.quiver(*(c - 0.5 * length * a).T, *a.T, length=length, colors=colours,
                  normalize=True, linewidth=0.8)
        lo, hi = c.min(axis=0), c.max(axis=0)
        ax.set_box_aspect(np.maximum(hi - lo, 1e-9))
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)",
           title="fibre directions (colour: angle to mean axis)")
    fig.savefig(out, dpi=110, format="png")
    plt.close(fig)
