"""Abaqus ``.inp`` export: nodes, C3D8 hexes, T3D2 trusses, sets, fibre orientations,
fibre-type fractions and tendon sections (mm, N, MPa, s).

meshio's Abaqus writer drops cell data, so this writer is our own. The file holds, in order:

- ``*NODE``; ``*ELEMENT, TYPE=C3D8`` (VTK and Abaqus share the C3D8 node order) with ids
  1..m in mesh order; ``*ELEMENT, TYPE=T3D2`` with ids m+1..m+t;
- ``*NSET`` / ``*ELSET`` for every node, hex and truss set (names made safe by
  :func:`meshing.export.names.safe_names`, node sets and element sets separately; a ``**``
  comment lists each renaming);
- fibres, for the hexes with a non-zero ``fibre``: ``*DISTRIBUTION TABLE`` (``COORD3D,
  COORD3D``), ``*DISTRIBUTION, LOCATION=ELEMENT`` with per element the point a on the local
  1-axis (the fibre) and a point b in the local 1-2 plane (a unit normal of the fibre), and
  ``*ORIENTATION, NAME=FIBRE_ORIENTATION`` referring to it. Use it in the muscle section:
  ``*SOLID SECTION, ELSET=biceps, MATERIAL=..., ORIENTATION=FIBRE_ORIENTATION``;
- fractions, for the hexes whose fraction row sums to 1, as solution-dependent state
  variables: ``*INITIAL CONDITIONS, TYPE=SOLUTION`` with ``element, phi_1, ..., phi_k`` in the
  order of ``Mesh.fibre_types`` (SDV1..SDVk; the muscle's user material must declare
  ``*DEPVAR`` >= k). A comment line ``** fibre types: ...`` names the columns;
- for every truss set with a positive uniform ``modulus``: ``*MATERIAL`` (``*ELASTIC`` E,
  Poisson 0.3, unused by trusses) and ``*SOLID SECTION`` with the truss area. Line-of-action
  muscles (modulus 0) get no section: their Hill law is the user's material.

:func:`read_orientations` and :func:`read_fractions` parse those blocks back (meshio reads the
geometry and sets).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from myomesh.meshing.export.names import fibre_frames, safe_names
from myomesh.atomic import atomic_path
from myomesh.errors import InputError
from myomesh.mesh import Mesh

ORIENTATION = "FIBRE_ORIENTATION"
DISTRIBUTION = "FIBRE_DISTRIBUTION"
TABLE = "FIBRE_TABLE"
_PER_LINE = 16          # Abaqus: at most 16 entries on a data line


def write_inp(path: str | os.PathLike, mesh: Mesh) -> Path:
    """Write ``mesh`` as an Abaqus input file (atomically)."""
    mesh.validate()
    path = Path(path)
    m = mesh.n_hexes
    names = safe_names(mesh.node_sets)                      # NSET and ELSET: two namespaces
    elsets = safe_names(list(mesh.hex_sets) + list(mesh.truss_sets))
    lines = ["*HEADING", "myomesh mesh export; units mm, N, MPa, s"]
    lines += [f"** set {old!r} written as {new}" for table in (names, elsets)
              for old, new in table.items() if old != new]
    lines.append("*NODE")
    lines += [f"{i + 1}, {x!r}, {y!r}, {z!r}" for i, (x, y, z) in enumerate(mesh.nodes.tolist())]
    if m:
        lines.append("*ELEMENT, TYPE=C3D8")
        lines += [", ".join(map(str, [e + 1, *(h + 1)])) for e, h in enumerate(mesh.hexes)]
    if mesh.n_trusses:
        lines.append("*ELEMENT, TYPE=T3D2")
        lines += [f"{m + t + 1}, {a + 1}, {b + 1}" for t, (a, b) in enumerate(mesh.trusses)]
    for name, ids in mesh.node_sets.items():
        lines += [f"*NSET, NSET={names[name]}"] + _id_lines(np.asarray(ids) + 1)
    for name, ids in mesh.hex_sets.items():
        lines += [f"*ELSET, ELSET={elsets[name]}"] + _id_lines(np.asarray(ids) + 1)
    for name, ids in mesh.truss_sets.items():
        lines += [f"*ELSET, ELSET={elsets[name]}"] + _id_lines(np.asarray(ids) + 1 + m)
    lines += _orientation_lines(mesh)
    lines += _fraction_lines(mesh)
    lines += _truss_section_lines(mesh, elsets)
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _id_lines(ids: np.ndarray) -> list[str]:
    ids = np.asarray(ids, dtype=np.int64)
    return [", ".join(map(str, ids[i:i + _PER_LINE])) for i in range(0, len(ids), _PER_LINE)]


def _orientation_lines(mesh: Mesh) -> list[str]:
    fibre = mesh.hex_data.get("fibre")
    if fibre is None:
        return []
    has = np.flatnonzero(np.linalg.norm(fibre, axis=1) > 0)
    if not has.size:
        return []
    a = fibre[has] / np.linalg.norm(fibre[has], axis=1, keepdims=True)
    b = fibre_frames(a)
    lines = [f"*DISTRIBUTION TABLE, NAME={TABLE}", "COORD3D, COORD3D",
             f"*DISTRIBUTION, NAME={DISTRIBUTION}, LOCATION=ELEMENT, TABLE={TABLE}",
             ", 1., 0., 0., 0., 1., 0."]
    lines += [", ".join([str(e + 1)] + [repr(v) for v in (*ai, *bi)])
              for e, ai, bi in zip(has.tolist(), a.tolist(), b.tolist())]
    lines += [f"*ORIENTATION, NAME={ORIENTATION}, DEFINITION=COORDINATES, SYSTEM=RECTANGULAR",
              DISTRIBUTION, "1, 0."]
    return lines


def _fraction_lines(mesh: Mesh) -> list[str]:
    frac = mesh.hex_data.get("fractions")
    if frac is None or not len(mesh.fibre_types):
        return []
    has = np.flatnonzero(np.abs(frac.sum(axis=1) - 1.0) < 1e-9)
    if not has.size:
        return []
    lines = [f"** fibre types: {', '.join(mesh.fibre_types)} (SDV1..SDV{len(mesh.fibre_types)})",
             "*INITIAL CONDITIONS, TYPE=SOLUTION"]
    for e in has.tolist():
        values = [repr(v) for v in frac[e].tolist()]
        first, rest = values[:7], values[7:]           # 8 entries on the first line
        lines.append(", ".join([str(e + 1)] + first))
        lines += [", ".join(rest[i:i + 8]) for i in range(0, len(rest), 8)]
    return lines


def _truss_section_lines(mesh: Mesh, names: dict[str, str]) -> list[str]:
    area = mesh.truss_data.get("area")
    modulus = mesh.truss_data.get("modulus")
    if area is None or modulus is None:
        return []
    lines = []
    for name, ids in mesh.truss_sets.items():
        ids = np.asarray(ids)
        if not ids.size or not (modulus[ids] > 0).all():
            continue
        if np.ptp(modulus[ids]) or np.ptp(area[ids]):
            lines.append(f"** truss set {names[name]}: area/modulus vary, no section written")
            continue
        lines += [f"*MATERIAL, NAME={names[name]}_MAT", "*ELASTIC",
                  f"{float(modulus[ids[0]])!r}, 0.3",
                  f"*SOLID SECTION, ELSET={names[name]}, MATERIAL={names[name]}_MAT",
                  f"{float(area[ids[0]])!r}"]
    return lines


def _blocks(path: Path, keyword: str) -> list[list[str]]:
    """Data lines of every block whose keyword line starts with ``keyword`` (upper case)."""
    if not path.is_file():
        raise InputError("Abaqus file not found", where=path)
    blocks, current = [], None
    for raw in path.read_text(encoding="utf-8").splitlines():
        line = raw.strip()
        if line.startswith("**") or not line:
            continue
        if line.startswith("*"):
            current = [] if line.upper().startswith(keyword) else None
            if current is not None:
                blocks.append(current)
        elif current is not None:
            current.append(line)
    return blocks


def read_orientations(path: str | os.PathLike) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Element id (1-based) -> (a (3,), b (3,)) from the ``*DISTRIBUTION`` written above."""
    out = {}
    for block in _blocks(Path(path), f"*DISTRIBUTION, NAME={DISTRIBUTION}"):
        for line in block[1:]:                          # first line: the default
            v = [float(x) for x in line.split(",")]
            out[int(v[0])] = (np.array(v[1:4]), np.array(v[4:7]))
    return out


def read_fractions(path: str | os.PathLike) -> dict[int, np.ndarray]:
    """Element id (1-based) -> fractions (k,) from ``*INITIAL CONDITIONS, TYPE=SOLUTION``."""
    out: dict[int, np.ndarray] = {}
    path = Path(path)
    blocks = _blocks(path, "*INITIAL CONDITIONS, TYPE=SOLUTION")
    k = None
    for raw in path.read_text(encoding="utf-8").splitlines():
        if raw.startswith("** fibre types:"):
            k = len(raw.split(":", 1)[1].split("(")[0].split(","))
    if blocks and k is None:
        raise InputError("fractions without a '** fibre types:' comment naming the columns",
                         where=path)
    for block in blocks:
        values = [float(x) for line in block for x in line.split(",")]
        step = 1 + k
        for i in range(0, len(values), step):
            out[int(values[i])] = np.array(values[i + 1:i + step])
    return out
