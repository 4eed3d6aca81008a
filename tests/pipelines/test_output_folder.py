"""An output path that is an existing file is one error naming it, before any work, for every
command that writes a folder (myomesh.atomic.output_folder); before, ``mesh`` and ``run``
raised a traceback after meshing."""

from __future__ import annotations

import pytest

from myomesh.pipelines.cli import main


@pytest.mark.parametrize("command", [
    ["mesh", "labels.nii.gz", "--config", "mesh.yaml"],
    ["run", "phantom"],
    ["demo"],
    ["solve", "deck.yaml"],
])
def test_out_an_existing_file_is_one_line_before_any_work(tmp_path, capsys, command):
    taken = tmp_path / "taken"
    taken.write_text("not a folder\n")
    # the inputs named do not exist: the output check comes first
    assert main([*command, "--out", str(taken)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"myomesh: error: {taken}: exists and is not a folder (give a folder for "
                   f"the output)"]
    assert taken.read_text() == "not a folder\n"
