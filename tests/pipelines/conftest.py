"""Shared fixtures of the pipeline tests: a tiny study config and one end-to-end run of it.

The tiny config keeps the whole arm experiment under a minute: a 2 mm phantom (the segmenter's
seeds need it), 8 mm hexes, and the paper's protocol at 15 deg/s with at most 9 s / 5 per
flexion increment and 6 return increments (torque-angle points every 18.3 deg from 135 to
25 deg).
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import pytest

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

TINY = """\
input:
  phantom: {spacing_mm: 2.0}
mesh:
  element_size_mm: 8.0
experiment:
  name: elbow
  imaged_angle_deg: 0.0
  protocol:
    angular_speed_deg_s: 15.0
    steps_flex: 5
    steps_return: 6
"""


@pytest.fixture(scope="session")
def tiny_config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("config") / "tiny.yaml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="session")
def demo_run(tiny_config, tmp_path_factory):
    """``myomesh run phantom --out OUT --config tiny.yaml`` once: (OUT, stdout lines)."""
    from myomesh.pipelines.cli import main
    out = tmp_path_factory.mktemp("run") / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["run", "phantom", "--out", str(out), "--config", str(tiny_config)])
    assert code == 0
    return out, buf.getvalue().splitlines()
