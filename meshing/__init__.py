"""Label maps to surfaces, voxel-hex meshes, fibre fields, tendons, quality and exports.

The public API (the mesh config: docs/mesh_config.md; quality: docs/meshing.md)::

    from myomesh.meshing import mesh_from_labels, write_bundle
    bundle = mesh_from_labels(labels, config, landmarks)   # MeshBundle: mesh, quality, report
    write_bundle(bundle, "out/")                           # VTU, exports, quality, picture

- :func:`mesh_from_labels`, :func:`write_bundle`, :class:`MeshBundle` (:mod:`meshing.pipeline`):
  the whole ``myomesh mesh`` job.
- :func:`hexmesh_from_labels` (:mod:`meshing.hexmesh`): voxel hexes of labels alone.
- :func:`surfaces_from_labels` (:mod:`meshing.surface`): watertight label surfaces.
- :func:`hex_quality`, :func:`build_quality_report` (:mod:`meshing.quality`): Verdict metrics
  and the hard/soft rules.
- :func:`read_mesh`, :func:`write_mesh`: the myomesh VTU convention (:mod:`myomesh.meshfile`).

Each name loads its module on first use, so ``import myomesh.meshing`` stays cheap.
"""

from myomesh.lazy import lazy_package

__all__ = lazy_package(__name__, {
    "mesh_from_labels": "myomesh.meshing.pipeline",
    "write_bundle": "myomesh.meshing.pipeline",
    "MeshBundle": "myomesh.meshing.pipeline",
    "hexmesh_from_labels": "myomesh.meshing.hexmesh",
    "surfaces_from_labels": "myomesh.meshing.surface",
    "hex_quality": "myomesh.meshing.quality",
    "build_quality_report": "myomesh.meshing.quality",
    "read_mesh": "myomesh.meshfile",
    "write_mesh": "myomesh.meshfile",
})
