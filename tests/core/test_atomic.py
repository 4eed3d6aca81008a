"""Atomic writes leave nothing under the final name on failure; outputs stay inside OUT."""

import pytest

from myomesh.atomic import atomic_path, inside, write_text
from myomesh.errors import InputError


def test_failed_write_leaves_no_final_file(tmp_path):
    final = tmp_path / "result.csv"
    with pytest.raises(RuntimeError):
        with atomic_path(final) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert not final.exists()
    assert list(tmp_path.iterdir()) == []


def test_write_replaces_whole(tmp_path):
    final = write_text(tmp_path / "a.txt", "one")
    write_text(final, "two")
    assert final.read_text() == "two"


@pytest.mark.parametrize("name", ["../escape.txt", "/etc/passwd", "a/../../b"])
def test_names_escaping_the_output_folder_are_refused(tmp_path, name):
    with pytest.raises(InputError, match="output"):
        inside(tmp_path, name)


def test_written_files_get_ordinary_permissions(tmp_path):
    import os
    umask = os.umask(0o022)
    os.umask(umask)
    final = write_text(tmp_path / "shared.txt", "x")
    assert final.stat().st_mode & 0o777 == 0o666 & ~umask


def test_json_has_no_bare_nan_or_infinity(tmp_path):
    """NaN and infinities (e.g. the quality of a degenerate hex in qa.json) are written as
    null: Python's NaN/Infinity tokens are not JSON."""
    import json

    import numpy as np

    from myomesh.atomic import write_json
    path = write_json(tmp_path / "q.json", {"min": float("nan"), "max": np.inf,
                                            "values": np.array([1.0, -np.inf, 2.0]),
                                            "n": np.int64(3), "ok": 0.5})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"min": None, "max": None, "values": [1.0, None, 2.0], "n": 3,
                                "ok": 0.5}
