"""``myomesh mesh LABELS --config mesh.yaml --out DIR``: a label map to a muscle-bone mesh.

LABELS is a label map read by :func:`imaging.io.read_labelmap` (NIfTI, NRRD, MetaImage, 3D
Slicer ``.seg.nrrd``); its label table (id, name, role) comes from ``--table`` (YAML/JSON
``labels: [{id: 1, name: humerus, role: bone}, ...]`` or an ITK-SNAP label file), the Slicer
segment metadata, or the sidecar ``<stem>.labels.yaml`` beside the image; without any, ids are
named ``label_<id>``. ``--landmarks`` is a YAML/JSON
mapping ``name: [x, y, z]`` (world LPS mm) for ``landmark:`` selectors in the config. The
config is documented in ``docs/mesh_config.md``; the folder's contents in the same place.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

from myomesh.imaging.io import read_labelmap
from myomesh.meshing.pipeline import mesh_from_labels, write_bundle
from myomesh.configio import Section, load_mapping
from myomesh.errors import ConfigError

NAME = "mesh"
HELP = "label map -> hex mesh with fibres, fibre-type fractions, tendon trusses and exports"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("labels", type=Path, help="label map (NIfTI, NRRD or MetaImage)")
    parser.add_argument("--config", type=Path, required=True, help="mesh config (YAML/JSON)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--table", type=Path, help="label table (YAML/JSON or ITK-SNAP); "
                        "default: Slicer segment metadata or <stem>.labels.yaml beside the map")
    parser.add_argument("--landmarks", type=Path, help="landmarks, name: [x, y, z] mm")


def run(args: argparse.Namespace) -> int:
    config = Section.load(args.config)
    labels = read_labelmap(args.labels, table=args.table)
    landmarks = read_landmarks(args.landmarks) if args.landmarks else None
    console = Console(stderr=True, log_path=False)
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("mesh", total=None)

        def progress(stage: str) -> None:
            bar.update(task, description=stage)
            console.log(stage)

        bundle = mesh_from_labels(labels, config, landmarks, progress)
        files = write_bundle(bundle, args.out, progress)
    c = bundle.report["counts"]
    console.print(f"mesh: {c['hexes']} hexes, {c['trusses']} trusses, {c['nodes']} nodes -> "
                  f"{args.out} ({len(files)} files)")
    for warning in bundle.report["warnings"]:
        console.print(f"warning: {warning}")
    return 0


def read_landmarks(path: Path) -> dict[str, np.ndarray]:
    """``name: [x, y, z]`` (mm) from a YAML/JSON file."""
    data = load_mapping(path)
    out = {}
    for name, value in data.items():
        if (not isinstance(value, list) or len(value) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise ConfigError(f"landmark must be [x, y, z] in mm, found {value!r}",
                              where=f"{path}: {name}")
        out[str(name)] = np.asarray(value, dtype=np.float64)
    return out
