"""Content digests for cache keys: what a run's key says about its data and code.

A key must not depend on where the repository lives or when its files were touched, so
a fresh clone computes the same keys: data enters as the sha256 of its bytes, code as
the sha256 of the sglib sources a run can execute (:func:`code_fingerprint`): the modules
its entry points import, directly or not, anywhere in their text, within the stages it
depends on, each without its comments and docstrings (editing prose retrains nothing).
Hashing a big file takes a while, so each file's digest is remembered by a
:class:`DigestIndex` under its path, size and mtime (a lookup aid, never part of a key).
"""

from __future__ import annotations

import ast
import hashlib
import io
import json
import os
import tokenize
from pathlib import Path

from sglib.core import paths
from sglib.core.atomic import write_json

#: The sglib stages each kind of run depends on: only their modules can enter its key.
CODE_STAGES = {
    "pretrain": ("core", "data", "models", "learn"),
    "downstream": ("core", "data", "models", "learn"),
    "mini_road": ("core", "synth"),  # the generator of the embedded dataset (its recipe key)
}
#: The modules each kind of run starts from: its key covers them and what they import.
_TRAINING = ("sglib.data.dataset", "sglib.data.datamodule", "sglib.learn.modules", "sglib.learn.distributed")
CODE_ROOTS = {"pretrain": _TRAINING, "downstream": _TRAINING, "mini_road": ("sglib.synth.build",)}

_code_digests: dict[tuple, str] = {}  # this process's code fingerprints, by kind and the stat of its stages' sources


def _digest_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class DigestIndex:
    """The sha256 of files and trees, each remembered in the JSON file ``path`` under its path,
    size and mtime (read on first use, written after each new digest; a read-only cache only
    costs a re-hash; ``path`` None: remembered by this object only).
    :class:`sglib.core.cache.Cache` keeps one as ``<cache>/digests.json``."""

    def __init__(self, path: Path | None):
        self.path = None if path is None else Path(path)
        self._known: dict[str, str] | None = None if path is not None else {}

    def _lookup(self, stamp: str) -> str | None:
        if self._known is None:
            try:
                self._known = json.loads(self.path.read_text())
            except (OSError, ValueError):
                self._known = {}
        return self._known.get(stamp)

    def _remember(self, stamp: str, digest: str) -> None:
        prefix = stamp.rsplit("|", 2)[0] + "|"
        for old in [k for k in self._known if k.startswith(prefix)]:
            del self._known[old]
        self._known[stamp] = digest
        if self.path is None:
            return
        try:
            write_json(self.path, self._known)
        except OSError:
            pass

    def file(self, path: str | os.PathLike) -> str:
        """sha256 of a file's bytes, computed once per (path, size, mtime)."""
        path = Path(path).resolve()
        stat = path.stat()
        stamp = f"{path}|{stat.st_size}|{stat.st_mtime_ns}"
        digest = self._lookup(stamp)
        if digest is None:
            digest = _digest_file(path)
            self._remember(stamp, digest)
        return digest

    def tree(self, folder: str | os.PathLike, pattern: str = "**/*") -> str:
        """sha256 over the files of ``folder`` (relative path and byte digest, sorted by path),
        remembered as one entry under the folder's path, file count, total size and newest
        mtime, so a tree of many small files (mini-ROAD's depth maps) is hashed once."""
        folder = Path(folder).resolve()
        files = sorted(p for p in folder.glob(pattern) if p.is_file() and "__pycache__" not in p.parts)
        stats = [p.stat() for p in files]
        newest = max((s.st_mtime_ns for s in stats), default=0)
        stamp = f"{folder}/{pattern}|{len(files)}:{sum(s.st_size for s in stats)}|{newest}"
        digest = self._lookup(stamp)
        if digest is None:
            h = hashlib.sha256()
            for path in files:
                h.update(path.relative_to(folder).as_posix().encode() + b"\0" + _digest_file(path).encode() + b"\n")
            digest = h.hexdigest()
            self._remember(stamp, digest)
        return digest


def _module_file(package: Path, module: str) -> Path | None:
    """The source file of dotted ``module`` (``sglib.x.y``) under ``package`` (the sglib folder), if any."""
    parts = module.split(".")
    if parts[0] != package.name:
        return None
    base = package.joinpath(*parts[1:])
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imported_modules(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Dotted names every ``import`` / ``from ... import`` of a module's ``tree`` may load
    (module level or inside functions; ``from a import b`` counts ``a`` and ``a.b``)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module if is_package else module.rpartition(".")[0]
                anchor = anchor.rsplit(".", node.level - 1)[0] if node.level > 1 else anchor
                base = f"{anchor}.{base}" if base else anchor
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def import_closure(kind: str, package: Path | None = None) -> list[Path]:
    """The source files a ``kind`` of run can execute: :data:`CODE_ROOTS` and every module they
    import, transitively, with the ``__init__`` of each package on the way, kept to the
    :data:`CODE_STAGES` of ``kind``; sorted."""
    package = package or paths.REPO_ROOT / "sglib"
    allowed = {package / stage for stage in CODE_STAGES[kind]}
    found: set[Path] = set()
    todo = list(CODE_ROOTS[kind])
    while todo:
        module = todo.pop()
        path = _module_file(package, module)
        if path is None or path in found or not any(folder in path.parents for folder in allowed):
            continue
        found.add(path)
        parent = module.rpartition(".")[0]
        todo.append(parent)
        todo.extend(_imported_modules(ast.parse(path.read_bytes()), module, path.name == "__init__.py"))
    return sorted(found)


def code_text(source: bytes) -> bytes:
    """A module's source without its comments and docstrings, blank lines and trailing
    spaces: what its code does, so that editing prose leaves a key unchanged."""
    lines = source.decode("utf-8").splitlines()
    spans = [
        (tok.start, tok.end)
        for tok in tokenize.generate_tokens(io.StringIO(source.decode("utf-8")).readline)
        if tok.type == tokenize.COMMENT
    ]
    for node in ast.walk(ast.parse(source)):
        body = getattr(node, "body", None)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body:
            first = body[0]
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                start = (first.lineno, len(lines[first.lineno - 1].encode()[: first.col_offset].decode()))
                end = (first.end_lineno, len(lines[first.end_lineno - 1].encode()[: first.end_col_offset].decode()))
                spans.append((start, end))
    for (row0, col0), (row1, col1) in sorted(spans, reverse=True):  # character offsets, 1-based rows
        head, tail = lines[row0 - 1][:col0], lines[row1 - 1][col1:]
        lines[row0 - 1 : row1] = [head + tail]
    return "\n".join(line.rstrip() for line in lines if line.strip()).encode()


def code_fingerprint(kind: str, package: Path | None = None) -> str:
    """sha256 of the :func:`code_text` of the :func:`import_closure` of a ``kind`` of run
    (``package``: the sglib folder, this checkout's by default)."""
    package = package or paths.REPO_ROOT / "sglib"
    sources = sorted(p for stage in CODE_STAGES[kind] for p in (package / stage).rglob("*.py"))
    stamp = (kind, str(package), *((str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in sources))
    if stamp in _code_digests:
        return _code_digests[stamp]
    h = hashlib.sha256()
    for path in import_closure(kind, package):
        h.update(path.relative_to(package).as_posix().encode() + b"\0" + code_text(path.read_bytes()) + b"\0")
    _code_digests[stamp] = h.hexdigest()
    return _code_digests[stamp]
