"""Shared fixtures for the imaging tests: a small phantom, small DICOM series, the CLI runner."""

from __future__ import annotations

import pytest
from imaging_helpers import small_volume

from myomesh.imaging.dicom import write_dicom_series
from myomesh.imaging.phantom import make_arm_phantom
from myomesh.pipelines.cli import main


@pytest.fixture(scope="session")
def phantom():
    """The default phantom at 2 mm (the demo's resolution), elbow extended."""
    return make_arm_phantom(spacing_mm=2.0)


@pytest.fixture
def dicom_series(tmp_path):
    """Factory: write ``small_volume(...)`` as a DICOM series under tmp_path/name."""
    def make(name="series", description="small", **kwargs):
        volume = small_volume(**kwargs)
        paths = write_dicom_series(volume, tmp_path / name, series_description=description)
        return volume, tmp_path / name, paths
    return make


@pytest.fixture
def cli(capfd):
    """Run ``myomesh ARGS``; returns (exit code, stdout, stderr) as the terminal would see them
    (file-descriptor level, so that C++ warnings from ITK/GDCM count too)."""
    def run(*args):
        code = main([str(a) for a in args])
        captured = capfd.readouterr()
        return code, captured.out, captured.err
    return run
