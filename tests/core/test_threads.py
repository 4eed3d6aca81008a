"""Idle solver threads sleep instead of spinning (myomesh/threads.py): the OpenMP settings are
set on ``import myomesh`` unless the user set them."""

from __future__ import annotations

import os
import subprocess
import sys

from myomesh.threads import SETTINGS, configure


def test_configure_sets_only_what_the_environment_leaves_unset():
    environ = {"OMP_WAIT_POLICY": "ACTIVE"}
    assert configure(environ) == {"KMP_BLOCKTIME": "0"}
    assert environ == {"OMP_WAIT_POLICY": "ACTIVE", "KMP_BLOCKTIME": "0"}
    empty: dict[str, str] = {}
    assert configure(empty) == SETTINGS and empty == SETTINGS


def _after_import(extra: dict[str, str]) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k not in SETTINGS} | extra
    code = "import os, myomesh; print(os.environ['OMP_WAIT_POLICY'], os.environ['KMP_BLOCKTIME'])"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True)
    return done.stdout.split()


def test_import_myomesh_makes_threads_wait_passively_unless_told_otherwise():
    assert _after_import({}) == ["PASSIVE", "0"]
    assert _after_import({"OMP_WAIT_POLICY": "ACTIVE", "KMP_BLOCKTIME": "200"}) == ["ACTIVE", "200"]
