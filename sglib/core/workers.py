"""How many processes each of sglib's pools uses (depth, mini-ROAD videos, training runs, reports)."""

from __future__ import annotations

import os


def pool_workers() -> int:
    """Processes of each pool: SGLIB_WORKERS, else the machine's cores."""
    return int(os.environ.get("SGLIB_WORKERS") or os.cpu_count() or 1)


def worker_count(wanted: int | None, jobs: int) -> int:
    """``wanted`` processes (None: :func:`pool_workers`), never more than there are jobs."""
    return min(jobs, wanted or pool_workers())
