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
}

_memo: dict[str, str] = {}


def _digest_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _index_path() -> Path:
    return paths.cache_dir() / "digests.json"


def file_digest(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes, computed once per (path, size, mtime) and cached on disk."""
    path = Path(path).resolve()
    stat = path.stat()
    stamp = f"{path}|{stat.st_size}|{stat.st_mtime_ns}"
    if stamp in _memo:
        return _memo[stamp]
    index_file = _index_path()
    try:
        index = json.loads(index_file.read_text())
    except (OSError, ValueError):
        index = {}
    digest = index.get(stamp)
    if digest is None:
        digest = _digest_file(path)
        index = {k: v for k, v in index.items() if not k.startswith(f"{path}|")}
        index[stamp] = digest
        try:
            write_json(index_file, index)
        except OSError:
            pass  # a read-only cache only costs a re-hash next time
    _memo[stamp] = digest
    return digest


def tree_digest(folder: str | os.PathLike, pattern: str = "**/*") -> str:
    """sha256 over the files of ``folder`` (relative path and byte digest, sorted by path)."""
    folder = Path(folder)
    h = hashlib.sha256()
    for path in sorted(p for p in folder.glob(pattern) if p.is_file() and "__pycache__" not in p.parts):
        h.update(path.relative_to(folder).as_posix().encode() + b"\0" + file_digest(path).encode() + b"\n")
    return h.hexdigest()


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
