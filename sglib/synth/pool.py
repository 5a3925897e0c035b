"""Building mini-ROAD videos in parallel: spawned worker processes, each with one OpenCV thread."""

from __future__ import annotations

import multiprocessing


def _worker_init() -> None:
    import cv2

    cv2.setNumThreads(1)  # the worker processes already use every core


def map_jobs(func, args: list[tuple], workers: int) -> list:
    """``func(*a)`` for every ``a``, in order, in ``workers`` processes (here if 1)."""
    if workers > 1:
        with multiprocessing.get_context("spawn").Pool(workers, initializer=_worker_init) as pool:
            return pool.starmap(func, args, chunksize=1)
    return [func(*a) for a in args]
