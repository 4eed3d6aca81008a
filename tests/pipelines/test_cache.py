"""The stage store: keys, validity, tamper detection, leftovers of killed runs, the run lock."""

from __future__ import annotations

import time

import pytest

from myomesh.errors import InputError
from myomesh.pipelines.cache import StageStore, code_digest, digest_json, digest_tree, exclusive


def test_digests_are_content_based(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        (d / "sub").mkdir(parents=True)
        (d / "sub" / "x.txt").write_text("same")
    assert digest_tree(a) == digest_tree(b)
    (b / "sub" / "x.txt").write_text("different")
    assert digest_tree(a) != digest_tree(b)
    (b / "sub" / "x.txt").write_text("same")
    (b / "sub" / "x.txt").rename(b / "sub" / "y.txt")          # a renamed file changes it
    assert digest_tree(a) != digest_tree(b)
    assert digest_json({"a": 1, "b": [1, 2]}) == digest_json({"b": [1, 2], "a": 1})
    with pytest.raises(InputError, match="input not found"):
        digest_tree(tmp_path / "missing")


def test_code_digest_tracks_package_data(tmp_path, monkeypatch):
    """A plugin package's data (the elbow's reference tables) is part of its code digest: an
    edited table reruns the stages that read it."""
    package = tmp_path / "digest_probe_pkg"
    (package / "data").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    table = package / "data" / "reference.csv"
    table.write_text("angle_deg,torque_nm\n0,1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = code_digest(("digest_probe_pkg",))
    table.write_text("angle_deg,torque_nm\n0,2\n")
    assert code_digest(("digest_probe_pkg",)) != before


def test_code_digest_tracks_module_sources():
    assert code_digest(("myomesh.pipelines.cache",)) == code_digest(("myomesh.pipelines.cache",))
    assert code_digest(("myomesh.pipelines.cache",)) != code_digest(("myomesh.pipelines.config",))
    # a package hashes all its files; a missing module still gives a (different) digest
    assert code_digest(("myomesh.pipelines",)) != code_digest(("myomesh.pipelines.cache",))
    assert code_digest(("no_such_module_xyz",)) != code_digest(("myomesh.pipelines.cache",))


def test_record_is_valid_only_for_its_key_and_intact_folder(tmp_path):
    store = StageStore(tmp_path)
    started = time.time()
    with store.writing("mesh") as work:
        (work / "mesh.vtu").write_text("mesh")
    store.commit("mesh", "key1", started, {"n": 1})
    assert store.valid_record("mesh", "key1")["summary"] == {"n": 1}
    assert store.valid_record("mesh", "key2") is None            # parameters changed
    (store.folder("mesh") / "mesh.vtu").write_text("edited")     # output tampered with
    assert store.valid_record("mesh", "key1") is None


def test_failed_stage_leaves_no_record_and_old_output_intact(tmp_path):
    store = StageStore(tmp_path)
    with store.writing("qa") as work:
        (work / "qa.json").write_text("{}")
    store.commit("qa", "k", time.time(), {})
    with pytest.raises(RuntimeError):
        with store.writing("qa") as work:
            (work / "qa.json").write_text("half")
            raise RuntimeError("killed")
    assert store.record("qa") is None                            # never valid again
    assert (store.folder("qa") / "qa.json").read_text() == "{}"  # old folder not replaced
    assert not [p for p in store.root.iterdir() if p.name.startswith(".tmp-")]


def test_leftovers_of_a_killed_run_are_removed(tmp_path):
    store = StageStore(tmp_path)
    (store.root / ".tmp-solve-abc").mkdir(parents=True)
    (store.root / ".tmp-solve-abc" / "frame.vtu").write_text("partial")
    (store.root / ".tmp-solve.json").write_text("{")
    assert sorted(store.remove_temporaries()) == [".tmp-solve-abc", ".tmp-solve.json"]
    assert list(store.root.iterdir()) == []


def test_one_run_per_output_folder(tmp_path):
    with exclusive(tmp_path):
        with pytest.raises(InputError, match="another myomesh run"):
            with exclusive(tmp_path):
                pass
    with exclusive(tmp_path):       # released after the first run
        pass
