"""What every pipeline stage shares: its context, the reader of other stages' JSON files, and
the versions recorded with a result. Stages, experiments and the report import this module;
it imports none of them."""

from __future__ import annotations

import json
import platform
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from rich.console import Console

import myomesh
from myomesh.atomic import inside
from myomesh.errors import InputError

PHANTOM = "phantom"      # the INPUT word for the synthetic arm (myomesh.imaging.phantom)


@dataclass
class StageContext:
    """What a stage function sees: its output folder ``work``, its upstream folders
    ``inputs`` (stage name -> folder), the study config, the experiment's parsed config
    section, the INPUT argument and the console for progress lines."""

    name: str
    work: Path
    inputs: dict[str, Path]
    config: Any
    source: str
    console: Console

    @property
    def experiment_config(self) -> Any:
        """The experiment's own config section, as its ``configure`` hook parsed it."""
        return self.config.experiment.config

    def where(self, key: str) -> str:
        """Where a problem with the config key ``key`` lies, for an error: ``<file>: key``."""
        return f"{self.config.source or 'config'}: {key}"

    def output(self, name: str) -> Path:
        """A path for ``name`` inside this stage's folder (refuses escapes)."""
        path = inside(self.work, name)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path


def read_json(path: str | Path) -> Any:
    """A JSON file another stage wrote. Raises :class:`InputError` naming the file."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read stage file: {exc}", where=path) from None


def versions() -> dict[str, str]:
    """Versions of Python, the platform and the libraries whose results the stages depend on."""
    out = {"myomesh": myomesh.__version__, "python": sys.version.split()[0],
           "platform": platform.platform()}
    for dist in ("numpy", "scipy", "SimpleITK", "scikit-image", "meshio", "vtk", "pyvista",
                 "matplotlib", "jinja2", "snakemake"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out
