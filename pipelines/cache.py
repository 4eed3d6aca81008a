"""Content-addressed stage cache: each stage's output folder is reused while its key matches.

A stage's **key** is the SHA-256 of (stage name, its parameters, the digest of its code, the
digests of the outputs of the stages it reads, the digest of the input data for the first
stage). The code digest hashes the myomesh version and the source files of the modules the
stage uses, so an edited module reruns the stages that use it.

Layout inside the output folder ``OUT``::

    OUT/stages/<name>/       the stage's files, swapped in whole (myomesh.atomic.atomic_dir)
    OUT/stages/<name>.json   the stage record, written last: key, outputs digest, timings

A stage is *valid* when its record exists, the record's key equals the key computed now, and
the folder's content digest equals the one recorded. A run killed mid-stage leaves a
``.tmp-<name>-*`` folder and no record; the next run removes the temporaries and redoes that
stage only. One run at a time per output folder (an exclusive ``fcntl`` lock).
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib.util
import json
import os
import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import myomesh
from myomesh.atomic import atomic_dir, inside, write_json
from myomesh.errors import InputError

_CHUNK = 1 << 20


def digest_json(data) -> str:
    """SHA-256 hex of canonical JSON (sorted keys)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def digest_tree(path: str | os.PathLike) -> str:
    """SHA-256 hex over every file below ``path`` (relative names and bytes, sorted); a file
    hashes its bytes. Raises :class:`InputError` if ``path`` does not exist."""
    path = Path(path)
    if not path.exists():
        raise InputError("input not found", where=path)
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        h.update(str(f.relative_to(path) if f != path else f.name).encode() + b"\0")
        with open(f, "rb") as fh:
            while chunk := fh.read(_CHUNK):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


def code_digest(modules: tuple[str, ...]) -> str:
    """SHA-256 hex of the myomesh version plus the source of ``modules`` (a package name
    hashes every file below it but compiled bytecode: its modules, templates and package data,
    such as the elbow experiment's reference tables). A module that cannot be found hashes as
    ``missing``, so installing it later changes the key."""
    h = hashlib.sha256(myomesh.__version__.encode())
    for name in sorted(set(modules)):
        h.update(name.encode() + b"\0")
        for f in _module_files(name):
            h.update(f.read_bytes())
    return h.hexdigest()


def _module_files(name: str) -> list[Path]:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        return []
    if spec.submodule_search_locations:            # a package (or a plain data folder)
        return sorted(p for root in spec.submodule_search_locations for p in Path(root).rglob("*")
                      if p.is_file() and p.suffix != ".pyc" and "__pycache__" not in p.parts)
    return [Path(spec.origin)] if spec.origin else []


class StageStore:
    """The ``OUT/stages`` folder: records, validity checks and atomic stage folders."""

    def __init__(self, out_dir: str | os.PathLike):
        self.out_dir = Path(out_dir)
        self.root = inside(self.out_dir, "stages")

    def folder(self, name: str) -> Path:
        return inside(self.root, name)

    def record_path(self, name: str) -> Path:
        return inside(self.root, f"{name}.json")

    def record(self, name: str) -> dict | None:
        path = self.record_path(name)
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None

    def valid_record(self, name: str, key: str) -> dict | None:
        """The record of ``name`` if its key is ``key`` and its folder is intact, else None."""
        rec = self.record(name)
        folder = self.folder(name)
        if rec is None or rec.get("key") != key or not folder.is_dir():
            return None
        if digest_tree(folder) != rec.get("outputs_digest"):
            return None
        return rec

    def remove_temporaries(self) -> list[str]:
        """Delete leftovers of interrupted runs (``.tmp-*``, ``.old-*``); return their names."""
        if not self.root.is_dir():
            return []
        gone = []
        for p in self.root.iterdir():
            if p.name.startswith((".tmp-", ".old-")):
                shutil.rmtree(p) if p.is_dir() else p.unlink()
                gone.append(p.name)
        return gone

    @contextmanager
    def writing(self, name: str) -> Iterator[Path]:
        """Yield a temporary folder for stage ``name``; on success it replaces the stage
        folder. The old record is removed first, so an interrupted stage is never valid."""
        self.record_path(name).unlink(missing_ok=True)
        with atomic_dir(self.folder(name)) as tmp:
            yield tmp

    def commit(self, name: str, key: str, started: float, summary: dict) -> dict:
        """Write the record of a completed stage (last, atomically) and return it."""
        folder = self.folder(name)
        rec = {
            "stage": name,
            "key": key,
            "outputs_digest": digest_tree(folder),
            "files": sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                            if p.is_file()),
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
            "seconds": round(time.time() - started, 3),
            "summary": summary,
        }
        write_json(self.record_path(name), rec)
        return rec


@contextmanager
def exclusive(out_dir: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock on ``OUT/.myomesh.lock`` for one run; a second concurrent run on
    the same folder fails with :class:`InputError` instead of corrupting it."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fh = open(inside(out_dir, ".myomesh.lock"), "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError("another myomesh run is using this output folder",
                             where=out_dir) from None
        yield
    finally:
        fh.close()
