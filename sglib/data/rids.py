"""Box RIDs from any depth backend (:mod:`sglib.data.depth`): the median of the frame's RID
map in each box, computed on a process pool, cached per frame, and exact-against-estimated
proximity counts.
"""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sglib.core import paths
from sglib.core.atomic import atomic_path
from sglib.core.config import stable_hash
from sglib.core.fingerprint import file_digest
from sglib.core.proximity import NUM_PROXIMITY, proximity_from_rid

_EDGE_TOLERANCE = 1e-3  # pixels; float32 box coordinates err by < 1e-4 pixel on 4k images
_ROWS_PER_WORKER = 64  # fewer rows per process than this run in one: a pool starts in ~0.4 s
_CHUNKS_PER_WORKER = 8
_worker_state: tuple = ()  # (backend, annotations) of a pool process


def median_in_boxes(rid_map: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Median of ``rid_map`` (H, W) inside each normalised box (M, 4) -> (M,).

    A box covers every pixel it overlaps, and at least one pixel. Edges within
    ``_EDGE_TOLERANCE`` pixels of a pixel boundary snap to it, so that a float32 box edge
    on a boundary (float32 0.7 * 100 = 69.9999988) does not take in the row or column
    beside it.
    """
    height, width = rid_map.shape
    boxes = np.asarray(boxes, dtype=np.float64)
    out = np.empty(len(boxes), dtype=np.float32)
    x0 = np.minimum(np.floor(boxes[:, 0] * width + _EDGE_TOLERANCE).astype(int), width - 1)
    y0 = np.minimum(np.floor(boxes[:, 1] * height + _EDGE_TOLERANCE).astype(int), height - 1)
    x1 = np.maximum(np.ceil(boxes[:, 2] * width - _EDGE_TOLERANCE).astype(int), x0 + 1)
    y1 = np.maximum(np.ceil(boxes[:, 3] * height - _EDGE_TOLERANCE).astype(int), y0 + 1)
    for i in range(len(boxes)):
        out[i] = _median(rid_map[y0[i] : y1[i], x0[i] : x1[i]].ravel())
    return out


def _median(values: np.ndarray):
    """``np.median(values)`` of a non-empty 1-d array, bit for bit, without its per-call overhead:
    the same partition, NaN check (NaN sorts last) and mean of the two middle values."""
    n = len(values)
    half = n // 2
    part = np.partition(values, (half - 1, half, n - 1) if n % 2 == 0 else (half, n - 1))
    if np.isnan(part[-1]):
        return part[-1]
    return 0.0 + part[half] if n % 2 else (0.0 + part[half - 1] + part[half]) / 2  # np.mean's sum: 0 + ...


def map_frame_rids(backend, ann, rows: np.ndarray) -> list[np.ndarray]:
    """Box medians of ``backend.rid_map`` per frame row; frames without boxes need no map.

    Frames are independent (an estimate is seeded per frame), so chunks of rows run on a
    pool of :func:`pool_workers` spawned processes, with the same result as in one; they see
    ``ann``'s root, videos, frames and box coordinates only.
    """
    rows = np.asarray(rows, dtype=np.int64)
    workers = min(pool_workers(), len(rows) // _ROWS_PER_WORKER)
    if workers <= 1:
        return _serial_rids(backend, ann, rows)
    slim = SimpleNamespace(root=ann.root, videos=ann.videos, frames=ann.frames, boxes=SimpleNamespace(box=ann.boxes.box))
    with multiprocessing.get_context("spawn").Pool(workers, _worker_init, (backend, slim)) as pool:
        parts = pool.map(_chunk_rids, np.array_split(rows, workers * _CHUNKS_PER_WORKER))
    return [values for part in parts for values in part]


def pool_workers() -> int:
    """Processes of the depth pool: SGLIB_WORKERS, else the machine's cores."""
    return int(os.environ.get("SGLIB_WORKERS") or os.cpu_count() or 1)


def _worker_init(backend, ann) -> None:
    import cv2

    cv2.setNumThreads(1)  # the pool's processes already use every core
    global _worker_state
    _worker_state = (backend, ann)
    # glibc maps blocks above its mmap threshold afresh, with page faults on every frame's
    # ~0.6 MB arrays, until a large block is freed: one is, now (frames ~30 % faster).
    bytearray(1 << 23)


def _chunk_rids(rows: np.ndarray) -> list[np.ndarray]:
    return _serial_rids(*_worker_state, rows)


def _serial_rids(backend, ann, rows: np.ndarray) -> list[np.ndarray]:
    ptr = ann.frames.box_ptr
    out = []
    for r in rows:
        boxes = ann.boxes.box[ptr[r] : ptr[r + 1]]
        out.append(median_in_boxes(backend.rid_map(ann, r), boxes) if len(boxes) else np.empty(0, dtype=np.float32))
    return out


def box_rids(ann, rows: np.ndarray, backend, cache_file: Path | None = None) -> np.ndarray:
    """RID of every box in ``ann.boxes`` for the frame ``rows`` (NaN elsewhere), cached per frame.

    The cache holds one RID per box, a done-flag per frame row and the backend's
    ``cache_tag`` (its name if it has none): a cache written under another tag (another
    normalisation, error model or seed) is recomputed. Only frames not yet done are
    computed, and the file is replaced atomically.
    """
    n_boxes = len(ann.boxes.box)
    rid = np.full(n_boxes, np.nan, dtype=np.float32)
    done = np.zeros(len(ann.frames.frame), dtype=bool)
    tag = str(getattr(backend, "cache_tag", backend.name))
    if cache_file is not None and cache_file.is_file():
        with np.load(cache_file) as cached:
            same = "tag" in cached.files and str(cached["tag"]) == tag
            if same and cached["rid"].shape == rid.shape and cached["done"].shape == done.shape:
                rid, done = cached["rid"].copy(), cached["done"].copy()
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    todo = rows[~done[rows]]
    if len(todo):
        ptr = ann.frames.box_ptr
        for r, values in zip(todo, backend.frame_rids(ann, todo)):
            rid[ptr[r] : ptr[r + 1]] = values
        done[todo] = True
        if cache_file is not None:
            with atomic_path(cache_file) as tmp:
                with open(tmp, "wb") as handle:
                    np.savez(handle, rid=rid, done=done, tag=np.array(tag))
    return rid


def proximity_confusion(ann, rows, exact_backend, estimated_backend, cached: bool = False) -> np.ndarray:
    """(3, 3) box counts over the frames ``rows``: exact proximity on rows, estimated on columns.

    With ``cached``, each backend's box RIDs come from (and go to) the cache that
    :func:`sglib.data.dataset.load_sequences` fills, :func:`rid_cache_file`.
    """
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    in_rows = np.zeros(len(ann.frames.frame), dtype=bool)
    in_rows[rows] = True
    boxes = np.repeat(in_rows, np.diff(ann.frames.box_ptr))
    exact, estimated = (box_rids(ann, rows, b, rid_cache_file(ann, b) if cached else None)[boxes]
                        for b in (exact_backend, estimated_backend))
    flat = proximity_from_rid(exact) * NUM_PROXIMITY + proximity_from_rid(estimated)
    return np.bincount(flat, minlength=NUM_PROXIMITY**2).reshape(NUM_PROXIMITY, NUM_PROXIMITY)


def rid_cache_file(ann, backend, dpt_weights: str | None = None) -> Path:
    """The box-RID cache of ``backend`` on the annotation file ``ann.path`` (by content):
    ``cache_dir()/depth/<key>.npz``, as :func:`sglib.data.dataset.load_sequences` names it."""
    key = {"source": {"sha256": file_digest(ann.path)}, "backend": backend.name,
           "weights": dpt_weights if backend.name == "dpt" else None}
    return paths.cache_dir() / "depth" / f"{stable_hash(key)}.npz"
