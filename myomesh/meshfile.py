"""The myomesh VTU convention: one file holds a :class:`myomesh.mesh.Mesh` with its sets.

The file is an ordinary VTK unstructured grid (readable by ParaView, meshio, pyvista) with at
most two cell blocks, ``hexahedron`` then ``line``:

- per-hex fields are cell data under their own names (``label``, ``fibre`` ...), per-truss
  fields under ``truss:<name>`` (``truss:area``); each is zero-filled on the other block;
- fibre-type fractions are one cell array per type, ``fraction:<type>``, in type order;
- named sets are 0/1 ``uint8`` flags: point data ``nodeset:<name>``, cell data
  ``hexset:<name>`` and ``trussset:<name>``.

:func:`write_mesh` writes atomically; :func:`read_mesh` raises :class:`InputError` naming the
file for anything that is not such a mesh.
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np

from myomesh.atomic import atomic_path
from myomesh.errors import InputError
from myomesh.mesh import Mesh

_FRACTION = "fraction:"
_NODESET = "nodeset:"
_HEXSET = "hexset:"
_TRUSSSET = "trussset:"
_TRUSS = "truss:"


def to_meshio(mesh: Mesh) -> meshio.Mesh:
    """Convert to a :class:`meshio.Mesh` following the convention above."""
    blocks: list[tuple[str, np.ndarray]] = []
    if mesh.n_hexes:
        blocks.append(("hexahedron", mesh.hexes))
    if mesh.n_trusses:
        blocks.append(("line", mesh.trusses))
    hex_fields = {k: v for k, v in mesh.hex_data.items() if k != "fractions"}
    if "fractions" in mesh.hex_data:
        for j, name in enumerate(mesh.fibre_types):
            hex_fields[_FRACTION + name] = mesh.hex_data["fractions"][:, j]
    for name, ids in mesh.hex_sets.items():
        hex_fields[_HEXSET + name] = _flags(ids, mesh.n_hexes)
    truss_fields = {_TRUSS + k: v for k, v in mesh.truss_data.items()}
    for name, ids in mesh.truss_sets.items():
        truss_fields[_TRUSSSET + name] = _flags(ids, mesh.n_trusses)

    cell_data: dict[str, list[np.ndarray]] = {}
    for key in list(hex_fields) + [k for k in truss_fields if k not in hex_fields]:
        per_block = []
        for kind, conn in blocks:
            source = hex_fields if kind == "hexahedron" else truss_fields
            if key in source:
                per_block.append(np.asarray(source[key]))
            else:
                other = hex_fields.get(key, truss_fields.get(key))
                per_block.append(np.zeros((len(conn),) + np.asarray(other).shape[1:],
                                          dtype=np.asarray(other).dtype))
        cell_data[key] = per_block
    point_data = {_NODESET + name: _flags(ids, mesh.n_nodes) for name, ids in mesh.node_sets.items()}
    return meshio.Mesh(mesh.nodes, blocks, point_data=point_data, cell_data=cell_data)


def write_mesh(path: str | os.PathLike, mesh: Mesh) -> Path:
    """Validate ``mesh`` and write it to ``path`` (``.vtu``) atomically."""
    mesh.validate()
    path = Path(path)
    with atomic_path(path) as tmp:
        meshio.write(tmp, to_meshio(mesh), file_format="vtu")
    return path


def read_mesh(path: str | os.PathLike) -> Mesh:
    """Read a mesh written by :func:`write_mesh` (or any meshio file of hexes and lines)."""
    return from_meshio(read_meshio(path), where=path)


def read_meshio(path: str | os.PathLike) -> meshio.Mesh:
    """:func:`meshio.read` of any file; raises :class:`InputError` naming the file when it is
    missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError("mesh file not found", where=path)
    try:
        return meshio.read(path)
    except (Exception, SystemExit) as exc:  # meshio raises many types, and exits on bad XML
        raise InputError(f"cannot read mesh: {exc or type(exc).__name__}", where=path) from None


def from_meshio(m: meshio.Mesh, where: str | os.PathLike | None = None) -> Mesh:
    """Convert a :class:`meshio.Mesh` following the convention above."""
    hexes, trusses = [], []
    hex_fields: dict[str, list] = {}
    truss_fields: dict[str, list] = {}
    for b, block in enumerate(m.cells):
        if block.type == "hexahedron":
            hexes.append(block.data)
            target = hex_fields
        elif block.type == "line":
            trusses.append(block.data)
            target = truss_fields
        else:
            raise InputError(f"unsupported cell type {block.type!r}: myomesh meshes hold "
                             "hexahedron and line cells only", where=where)
        for key, arrays in m.cell_data.items():
            target.setdefault(key, []).append(np.asarray(arrays[b]))
    if not hexes and not trusses:
        raise InputError("mesh has no hexahedron or line cells", where=where)

    def cat(parts: list) -> np.ndarray:
        return np.concatenate(parts) if parts else None

    mesh = Mesh(nodes=np.asarray(m.points, dtype=np.float64)[:, :3],
                hexes=cat(hexes) if hexes else np.zeros((0, 8), np.int64),
                trusses=cat(trusses) if trusses else np.zeros((0, 2), np.int64))
    fibre_types, fractions = [], []
    for key, parts in hex_fields.items():
        arr = cat(parts)
        if key.startswith(_FRACTION):
            fibre_types.append(key[len(_FRACTION):])
            fractions.append(arr.astype(np.float64))
        elif key.startswith(_HEXSET):
            mesh.hex_sets[key[len(_HEXSET):]] = np.flatnonzero(arr)
        elif not key.startswith((_TRUSSSET, _TRUSS)):
            mesh.hex_data[key] = arr
    for key, parts in truss_fields.items():
        arr = cat(parts)
        if key.startswith(_TRUSSSET):
            mesh.truss_sets[key[len(_TRUSSSET):]] = np.flatnonzero(arr)
        elif key.startswith(_TRUSS):
            mesh.truss_data[key[len(_TRUSS):]] = arr
    if fibre_types:
        mesh.fibre_types = tuple(fibre_types)
        mesh.hex_data["fractions"] = np.stack(fractions, axis=1)
    for key, arr in m.point_data.items():
        if key.startswith(_NODESET):
            mesh.node_sets[key[len(_NODESET):]] = np.flatnonzero(np.asarray(arr))
    try:
        mesh.validate()
    except Exception as exc:
        raise InputError(str(exc), where=where) from None
    return mesh


def _flags(ids: np.ndarray, count: int) -> np.ndarray:
    flags = np.zeros(count, dtype=np.uint8)
    flags[np.asarray(ids, dtype=np.int64)] = 1
    return flags
