"""The machine's cache of derived data, outside git and never part of a key: mini-ROAD
builds, parsed annotations, box RIDs, scene graphs, kept checkpoints and the digest index.

An entry point (the command line, a notebook's :func:`sglib.session.setup`, ``sglib
reproduce``, a benchmark) makes one with :meth:`Cache.from_environment` and passes it down;
no module below reads the environment for it, and pool workers get it as an argument.
"""

from __future__ import annotations

from pathlib import Path

from sglib.core import paths
from sglib.core.fingerprint import DigestIndex

#: The cache's folders, one per kind of derived data.
MINI_ROAD, ANNOTATIONS, DEPTH, GRAPHS, CHECKPOINTS = "mini-road", "annotations", "depth", "graphs", "checkpoints"


class Cache:
    """The cache folder ``root``: :meth:`path` names an entry of one kind, ``digests`` is its
    :class:`~sglib.core.fingerprint.DigestIndex` (``<root>/digests.json``)."""

    def __init__(self, root: str | Path):
        self.root = Path(root).expanduser().resolve()
        self.digests = DigestIndex(self.root / "digests.json")

    @classmethod
    def from_environment(cls) -> Cache:
        """The cache an entry point uses: SGLIB_CACHE, else the checkout's ``.cache`` (:func:`.paths.cache_dir`)."""
        return cls(paths.cache_dir())

    def path(self, kind: str, name: str) -> Path:
        """The entry ``name`` of the folder ``kind`` (:data:`MINI_ROAD`, :data:`DEPTH`, ...)."""
        return self.root / kind / name

    def __repr__(self) -> str:
        return f"Cache({str(self.root)!r})"
