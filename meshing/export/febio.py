"""FEBio ``.feb`` export (febio_spec 4.0): mesh, domains, fibres as ``mat_axis``, fractions.

Layout (names made safe by :func:`meshing.export.names.safe_names`, node sets and element sets
separately; FEBio ids are 1-based)::

    <febio_spec version="4.0">
      <Module type="solid"/>
      <Material> one material per domain (below) </Material>
      <Mesh>
        <Nodes name="all"> <node id="1">x,y,z</node> ... </Nodes>
        <Elements type="hex8" name="biceps"> <elem id="1">n1,...,n8</elem> ... </Elements>
        <Elements type="truss2" name="biceps_tendon_distal"> ... </Elements>
        <NodeSet name="...">1,2,...</NodeSet>     every node set
        <ElementSet name="...">1,2,...</ElementSet> hex and truss sets that are not domains
      </Mesh>
      <MeshDomains>
        <SolidDomain name="biceps" mat="biceps"/>
        <BeamDomain name="biceps_tendon_distal" mat="biceps_tendon_distal">
          <cross_sectional_area>A</cross_sectional_area></BeamDomain>
      </MeshDomains>
      <MeshData>
        <ElementData type="mat_axis" elem_set="biceps">
          <e lid="1"><a>ax,ay,az</a><d>dx,dy,dz</d></e> ...   (lid: 1-based within the set)
        </ElementData>
        <ElementData name="fraction_type_I" elem_set="biceps"> <e lid="1">0.45</e> ...
      </MeshData>
    </febio_spec>

Hex domains are the labels (``hex_data["label"]``, named by the hex set holding exactly that
label's hexes, else ``label_<id>``); truss domains are the truss sets (a truss in none is in
``trusses``). ``a`` is the fibre, ``d`` a unit normal to it (FEBio builds the local frame
e1 = a, e2 from d). Materials: hex domains get a placeholder ``neo-Hookean`` (``E``, ``v``
from ``solid_materials`` or the defaults ``PLACEHOLDER_SOLID``: the passive muscle law and
FEBio's own muscle materials are the user's choice); truss domains get ``linear truss`` with
the tendon modulus ``truss_data["modulus"]``, and their area as the domain's
``cross_sectional_area`` (uniform per set, as :mod:`meshing.tendons` makes it). Line-of-action
muscle chains (modulus 0) get E = 0 and must be given a muscle material by the user. Check
material type names against your FEBio version.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from myomesh.meshing.export.names import fibre_frames, safe_names
from myomesh.atomic import atomic_path
from myomesh.errors import MeshingError
from myomesh.mesh import Mesh

SPEC_VERSION = "4.0"
PLACEHOLDER_SOLID = {"E": 1.0, "v": 0.45}   # MPa, -: to be replaced by the user's law


def _vec(v) -> str:
    return ",".join(repr(float(x)) for x in v)


def _domains(mesh: Mesh) -> tuple[list[tuple[str, np.ndarray]], list[tuple[str, np.ndarray]]]:
    """Hex domains (name, hex ids) by label, truss domains (name, truss ids) by truss set."""
    hex_domains = []
    label = mesh.hex_data.get("label", np.zeros(mesh.n_hexes, dtype=np.int64))
    for lid in np.unique(label):
        ids = np.flatnonzero(label == lid)
        name = next((n for n, s in mesh.hex_sets.items()
                     if len(s) == len(ids) and np.array_equal(np.sort(s), ids)), f"label_{lid}")
        hex_domains.append((name, ids))
    truss_domains = []
    owner = np.full(mesh.n_trusses, -1)
    for k, (name, ids) in enumerate(mesh.truss_sets.items()):
        ids = np.asarray(ids)
        if (owner[ids] >= 0).any():
            raise MeshingError(f"truss set {name!r} overlaps another truss set; FEBio domains "
                               "must not share elements")
        owner[ids] = k
        truss_domains.append((name, ids))
    if (owner < 0).any():
        truss_domains.append(("trusses", np.flatnonzero(owner < 0)))
    return hex_domains, truss_domains


def build_feb(mesh: Mesh, solid_materials: dict[str, dict] | None = None) -> ET.ElementTree:
    """The febio_spec 4.0 XML tree of ``mesh`` (module docstring)."""
    mesh.validate()
    hex_domains, truss_domains = _domains(mesh)
    domain_names = [n for n, _ in hex_domains] + [n for n, _ in truss_domains]
    other_sets = [n for n in list(mesh.hex_sets) + list(mesh.truss_sets) if n not in domain_names]
    safe = safe_names(domain_names + other_sets)           # element sets: one namespace
    safe_nodes = safe_names(mesh.node_sets)                 # node sets: their own
    root = ET.Element("febio_spec", version=SPEC_VERSION)
    ET.SubElement(root, "Module", type="solid")
    materials = ET.SubElement(root, "Material")
    geometry = ET.SubElement(root, "Mesh")
    domains = ET.SubElement(root, "MeshDomains")

    nodes = ET.SubElement(geometry, "Nodes", name="all")
    for i, x in enumerate(mesh.nodes):
        ET.SubElement(nodes, "node", id=str(i + 1)).text = _vec(x)
    mat_id = 0
    element_id = np.zeros(mesh.n_hexes + mesh.n_trusses, dtype=np.int64)  # hexes, then trusses
    next_id = 1
    for name, ids in hex_domains:
        block = ET.SubElement(geometry, "Elements", type="hex8", name=safe[name])
        for e in ids:
            element_id[e] = next_id
            ET.SubElement(block, "elem", id=str(next_id)).text = ",".join(
                str(n + 1) for n in mesh.hexes[e])
            next_id += 1
        mat_id += 1
        params = {**PLACEHOLDER_SOLID, **(solid_materials or {}).get(name, {})}
        mat = ET.SubElement(materials, "material", id=str(mat_id), name=safe[name],
                            type="neo-Hookean")
        for key, value in params.items():
            ET.SubElement(mat, key).text = repr(float(value))
        ET.SubElement(domains, "SolidDomain", name=safe[name], mat=safe[name])
    area = mesh.truss_data.get("area", np.zeros(mesh.n_trusses))
    modulus = mesh.truss_data.get("modulus", np.zeros(mesh.n_trusses))
    for name, ids in truss_domains:
        if np.ptp(area[ids]) or np.ptp(modulus[ids]):
            raise MeshingError(f"truss set {name!r}: FEBio needs one area and modulus per "
                               "truss domain, the set's vary")
        block = ET.SubElement(geometry, "Elements", type="truss2", name=safe[name])
        for t in ids:
            element_id[mesh.n_hexes + t] = next_id
            ET.SubElement(block, "elem", id=str(next_id)).text = ",".join(
                str(n + 1) for n in mesh.trusses[t])
            next_id += 1
        mat_id += 1
        mat = ET.SubElement(materials, "material", id=str(mat_id), name=safe[name],
                            type="linear truss")
        ET.SubElement(mat, "E").text = repr(float(modulus[ids[0]]))
        dom = ET.SubElement(domains, "BeamDomain", name=safe[name], mat=safe[name])
        ET.SubElement(dom, "cross_sectional_area").text = repr(float(area[ids[0]]))
    for name, ids in mesh.node_sets.items():
        ET.SubElement(geometry, "NodeSet", name=safe_nodes[name]).text = ",".join(
            str(i + 1) for i in np.asarray(ids))
    for name in other_sets:
        ids = (np.asarray(mesh.hex_sets[name]) if name in mesh.hex_sets
               else mesh.n_hexes + np.asarray(mesh.truss_sets[name]))
        ET.SubElement(geometry, "ElementSet", name=safe[name]).text = ",".join(
            str(i) for i in element_id[ids])
    _mesh_data(root, mesh, hex_domains, safe)
    ET.indent(root, space=" ")
    return ET.ElementTree(root)


def _mesh_data(root: ET.Element, mesh: Mesh, hex_domains, safe: dict[str, str]) -> None:
    fibre = mesh.hex_data.get("fibre")
    frac = mesh.hex_data.get("fractions")
    data = ET.Element("MeshData")
    for name, ids in hex_domains:
        if fibre is not None and (np.linalg.norm(fibre[ids], axis=1) > 0).all():
            a = fibre[ids] / np.linalg.norm(fibre[ids], axis=1, keepdims=True)
            d = fibre_frames(a)
            block = ET.SubElement(data, "ElementData", type="mat_axis", elem_set=safe[name])
            for lid, (ai, di) in enumerate(zip(a, d)):
                e = ET.SubElement(block, "e", lid=str(lid + 1))
                ET.SubElement(e, "a").text = _vec(ai)
                ET.SubElement(e, "d").text = _vec(di)
        if frac is not None and np.allclose(frac[ids].sum(axis=1), 1.0, atol=1e-9):
            for j, ftype in enumerate(mesh.fibre_types):
                block = ET.SubElement(data, "ElementData", name=f"fraction_{ftype}",
                                      elem_set=safe[name])
                for lid, value in enumerate(frac[ids, j]):
                    ET.SubElement(block, "e", lid=str(lid + 1)).text = repr(float(value))
    if len(data):
        root.append(data)


def write_feb(path: str | os.PathLike, mesh: Mesh,
              solid_materials: dict[str, dict] | None = None) -> Path:
    """Write ``mesh`` as a febio_spec 4.0 file (atomically)."""
    path = Path(path)
    tree = build_feb(mesh, solid_materials)
    with atomic_path(path) as tmp:
        tree.write(tmp, encoding="ISO-8859-1", xml_declaration=True)
    return path
