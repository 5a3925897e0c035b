"""Content digests for cache keys: what a run's key says about its data and code.

A key must not depend on where the repository lives or when its files were touched, so
a fresh clone computes the same keys: data enters as the sha256 of its bytes, code as
the sha256 of the sglib sources a run depends on (relative paths and bytes, sorted).
Hashing a big file takes a while, so each file's digest is remembered in
``<cache>/digests.json`` under its path, size and mtime (a lookup aid, never part of a key).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from sglib.core import paths
from sglib.core.atomic import write_json

#: The sglib stages each kind of run depends on (a change there makes its runs stale).
CODE_STAGES = {
    "pretrain": ("core", "data", "models", "learn"),
    "downstream": ("core", "data", "models", "learn"),
    "mini_road": ("core", "synth"),  # the generator of the embedded dataset (its recipe key)
}

_index: dict[str, str] | None = None  # this process's copy of <cache>/digests.json


def _digest_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _index_path() -> Path:
    return paths.cache_dir() / "digests.json"


def _known() -> dict[str, str]:
    """The digest index, read once per process."""
    global _index
    if _index is None:
        try:
            _index = json.loads(_index_path().read_text())
        except (OSError, ValueError):
            _index = {}
    return _index


def _remember(stamp: str, digest: str) -> None:
    """Add one digest to the index and write it (a read-only cache only costs a re-hash)."""
    index = _known()
    prefix = stamp.rsplit("|", 2)[0] + "|"
    for old in [k for k in index if k.startswith(prefix)]:
        del index[old]
    index[stamp] = digest
    try:
        write_json(_index_path(), index)
    except OSError:
        pass


def file_digest(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes, computed once per (path, size, mtime) and cached on disk."""
    path = Path(path).resolve()
    stat = path.stat()
    stamp = f"{path}|{stat.st_size}|{stat.st_mtime_ns}"
    digest = _known().get(stamp)
    if digest is None:
        digest = _digest_file(path)
        _remember(stamp, digest)
    return digest


def tree_digest(folder: str | os.PathLike, pattern: str = "**/*") -> str:
    """sha256 over the files of ``folder`` (relative path and byte digest, sorted by path).

    Cached as one index entry under the folder's path, file count, total size and newest
    mtime, so a tree of many small files (mini-ROAD's depth maps) is hashed once."""
    folder = Path(folder).resolve()
    files = sorted(p for p in folder.glob(pattern) if p.is_file() and "__pycache__" not in p.parts)
    stats = [p.stat() for p in files]
    stamp = f"{folder}/{pattern}|{len(files)}:{sum(s.st_size for s in stats)}|{max((s.st_mtime_ns for s in stats), default=0)}"
    digest = _known().get(stamp)
    if digest is None:
        h = hashlib.sha256()
        for path in files:
            h.update(path.relative_to(folder).as_posix().encode() + b"\0" + _digest_file(path).encode() + b"\n")
        digest = h.hexdigest()
        _remember(stamp, digest)
    return digest


def code_fingerprint(kind: str) -> str:
    """sha256 of the sglib sources (``*.py``) of the stages a ``kind`` of run depends on."""
    package = paths.REPO_ROOT / "sglib"
    h = hashlib.sha256()
    for stage in CODE_STAGES[kind]:
        for path in sorted((package / stage).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            h.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()
