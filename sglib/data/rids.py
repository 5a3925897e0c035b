"""Box RIDs from any depth backend (:mod:`sglib.data.depth`): the median of the frame's RID
map in each box, computed on a process pool, cached in shards, and exact-against-estimated
proximity counts.

The cache of one backend on one annotation file is a folder, :func:`rid_cache_dir`, keyed by
the file's content, the backend's ``cache_tag`` (DPT's precision), the content digest of
what it reads besides the images (``input_digest``: depth maps or weights, never their
path) and that of the frames where it reads them (``frames_digest``: DPT). It holds
shards ``<video>/<first frame>-<last frame>.npz`` of at most :data:`SHARD_FRAMES` frames of
one video, each written atomically by :func:`write_shard` once computed, so an interrupted
computation keeps its finished shards and a rerun computes only the frames no shard holds.
A shard keeps each frame's boxes beside their RIDs; :func:`read_shards` takes a frame's
RIDs only where its boxes are the annotation's (``skip_bad_boxes`` may drop some).
"""

from __future__ import annotations

import multiprocessing
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sglib.core.atomic import atomic_path
from sglib.core.cache import DEPTH, Cache
from sglib.core.config import stable_hash
from sglib.core.proximity import NUM_PROXIMITY, proximity_from_rid
from sglib.core.workers import pool_workers

_EDGE_TOLERANCE = 1e-3  # pixels; float32 box coordinates err by < 1e-4 pixel on 4k images
_ROWS_PER_WORKER = 64  # fewer rows per process than this run in one: a pool starts in ~0.4 s
_CHUNKS_PER_WORKER = 8
SHARD_FRAMES = 256  # frames of one video per cache shard
CACHE_FORMAT = 2  # 1: one file per backend, written after the last frame
_worker_state: tuple = ()  # (backend, annotations) of a pool process


def median_in_boxes(rid_map: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Median of ``rid_map`` (H, W) inside each normalised box (M, 4) -> (M,).

    A box covers every pixel it overlaps, and at least one pixel. Edges within
    ``_EDGE_TOLERANCE`` pixels of a pixel boundary snap to it, so that a float32 box edge
    on a boundary (float32 0.7 * 100 = 69.9999988) does not take in the row or column
    beside it.
    """
    x0, y0, x1, y1 = box_pixels(boxes, *rid_map.shape)
    out = np.empty(len(x0), dtype=np.float32)
    for i in range(len(x0)):
        out[i] = _median(rid_map[y0[i] : y1[i], x0[i] : x1[i]].ravel())
    return out


def box_pixels(boxes: np.ndarray, height: int, width: int) -> tuple[np.ndarray, ...]:
    """The pixels of normalised boxes (M, 4) in a (``height``, ``width``) map, as integer
    bounds ``x0, y0, x1, y1`` (columns ``x0:x1``, rows ``y0:y1``): the rule of
    :func:`median_in_boxes`."""
    boxes = np.asarray(boxes, dtype=np.float64)
    x0 = np.minimum(np.floor(boxes[:, 0] * width + _EDGE_TOLERANCE).astype(int), width - 1)
    y0 = np.minimum(np.floor(boxes[:, 1] * height + _EDGE_TOLERANCE).astype(int), height - 1)
    x1 = np.maximum(np.ceil(boxes[:, 2] * width - _EDGE_TOLERANCE).astype(int), x0 + 1)
    y1 = np.maximum(np.ceil(boxes[:, 3] * height - _EDGE_TOLERANCE).astype(int), y0 + 1)
    return x0, y0, x1, y1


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
    """Box medians of ``backend.rid_map`` per frame row; frames without boxes need no map
    (:func:`imap_frame_rids` of one shard)."""
    return next(imap_frame_rids(backend, ann, [rows]))


def imap_frame_rids(backend, ann, shards: list[np.ndarray]):
    """Yield the box medians of ``backend.rid_map`` per frame row of each shard (a list of
    row arrays), in order, each as soon as it is computed.

    Frames are independent (an estimate is seeded per frame), so chunks of rows run on one
    pool of :func:`pool_workers` spawned processes for all shards, with the same result as
    in one process; the processes see ``ann``'s root, videos, frames and box coordinates only.
    """
    shards = [np.asarray(rows, dtype=np.int64) for rows in shards]
    total = sum(len(rows) for rows in shards)
    workers = min(pool_workers(), total // _ROWS_PER_WORKER)
    if workers <= 1:
        yield from (_serial_rids(backend, ann, rows) for rows in shards)
        return
    size = max(1, -(-total // (workers * _CHUNKS_PER_WORKER)))
    chunks = [
        (i, piece) for i, rows in enumerate(shards) for piece in np.array_split(rows, max(1, -(-len(rows) // size)))
    ]
    slim = SimpleNamespace(
        root=ann.root, videos=ann.videos, frames=ann.frames, boxes=SimpleNamespace(box=ann.boxes.box)
    )
    with multiprocessing.get_context("spawn").Pool(workers, _worker_init, (backend, slim)) as pool:
        parts, current = [], 0
        for (i, _), values in zip(chunks, pool.imap(_chunk_rids, [piece for _, piece in chunks])):
            while i > current:  # shard ``current`` had all its chunks
                yield [v for part in parts for v in part]
                parts, current = [], current + 1
            parts.append(values)
        for _ in range(current, len(shards)):
            yield [v for part in parts for v in part]
            parts = []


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


def cache_tag(backend) -> str:
    """What a backend's RIDs depend on besides its inputs: its ``cache_tag``, else its name."""
    return str(getattr(backend, "cache_tag", backend.name))


def plan_shards(ann, rows: np.ndarray) -> list[np.ndarray]:
    """The frame ``rows`` (sorted, unique) cut into shards: runs of at most SHARD_FRAMES rows of one video."""
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    video = ann.frames.video[rows]
    out = []
    for v in np.unique(video):
        mine = rows[video == v]
        out.extend(mine[i : i + SHARD_FRAMES] for i in range(0, len(mine), SHARD_FRAMES))
    return out


def shard_path(folder: Path, ann, rows: np.ndarray) -> Path:
    """The shard file of the rows ``rows`` (one video, sorted): ``<video>/<first>-<last>.npz``."""
    frames = ann.frames.frame[rows]
    return Path(folder) / ann.videos[int(ann.frames.video[rows[0]])] / f"{int(frames[0])}-{int(frames[-1])}.npz"


def write_shard(folder: Path, ann, rows: np.ndarray, values: list[np.ndarray], tag: str) -> Path:
    """Write the box RIDs ``values`` of the frame ``rows`` (one video) as a shard, atomically."""
    rows = np.asarray(rows, dtype=np.int64)
    ptr = ann.frames.box_ptr
    path = shard_path(folder, ann, rows)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(
                handle,
                tag=np.array(tag),
                frame=ann.frames.frame[rows].astype(np.int64),
                count=np.array([len(v) for v in values], dtype=np.int64),
                box=np.concatenate([ann.boxes.box[ptr[r] : ptr[r + 1]] for r in rows])
                .astype(np.float32)
                .reshape(-1, 4),
                rid=np.concatenate([np.asarray(v, np.float32) for v in values]) if values else np.empty(0, np.float32),
            )
    return path


def read_shards(folder: Path, ann, tag: str) -> tuple[np.ndarray, np.ndarray]:
    """The cached RID of every box (NaN where none) and a done-flag per frame row, from the
    shards in ``folder`` written under ``tag``. A frame counts as done only where the shard's
    boxes are the annotation's; unreadable shards (never left by :func:`write_shard`) are skipped."""
    rid = np.full(len(ann.boxes.box), np.nan, dtype=np.float32)
    done = np.zeros(len(ann.frames.frame), dtype=bool)
    ptr = ann.frames.box_ptr
    for v, video in enumerate(ann.videos):
        if not (Path(folder) / video).is_dir():
            continue
        rows_of = dict(
            zip(ann.frames.frame[ann.frames.video == v].tolist(), np.flatnonzero(ann.frames.video == v).tolist())
        )
        for path in sorted((Path(folder) / video).glob("*.npz")):
            try:
                with np.load(path) as shard:
                    if str(shard["tag"]) != tag:
                        continue
                    frames, counts, boxes, values = shard["frame"], shard["count"], shard["box"], shard["rid"]
            except (OSError, ValueError, KeyError, zipfile.BadZipFile):
                continue
            starts = np.concatenate([[0], np.cumsum(counts)])
            for frame, start, end in zip(frames.tolist(), starts[:-1], starts[1:]):
                r = rows_of.get(frame)
                if r is not None and np.array_equal(boxes[start:end], ann.boxes.box[ptr[r] : ptr[r + 1]]):
                    rid[ptr[r] : ptr[r + 1]] = values[start:end]
                    done[r] = True
    return rid, done


def box_rids(ann, rows: np.ndarray, backend, cache: Path | None = None) -> np.ndarray:
    """RID of every box in ``ann.boxes`` for the frame ``rows`` (NaN elsewhere), cached in shards.

    With a ``cache`` folder (:func:`rid_cache_dir`), frames its shards hold under the backend's
    tag are read; the others are computed shard by shard (:func:`plan_shards`, through the
    backend's ``shard_rids``), each shard written as soon as it is done. Frames without boxes
    need nothing.
    """
    tag = cache_tag(backend)
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    ptr = ann.frames.box_ptr
    if cache is not None:
        rid, done = read_shards(cache, ann, tag)
    else:
        rid, done = np.full(len(ann.boxes.box), np.nan, dtype=np.float32), np.zeros(len(ann.frames.frame), dtype=bool)
    todo = rows[~done[rows] & (ptr[rows + 1] > ptr[rows])]
    shards = plan_shards(ann, todo)
    for shard, values in zip(shards, backend.shard_rids(ann, shards) if shards else ()):
        for r, v in zip(shard, values):
            rid[ptr[r] : ptr[r + 1]] = v
        if cache is not None:
            write_shard(cache, ann, shard, values, tag)
    return rid


def proximity_confusion(ann, rows, exact_backend, estimated_backend, cache: Cache | None = None) -> np.ndarray:
    """(3, 3) box counts over the frames ``rows``: exact proximity on rows, estimated on columns.

    With a ``cache``, each backend's box RIDs come from (and go to) its folder that
    :func:`sglib.data.dataset.load_sequences` fills, :func:`rid_cache_dir`.
    """
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    in_rows = np.zeros(len(ann.frames.frame), dtype=bool)
    in_rows[rows] = True
    boxes = np.repeat(in_rows, np.diff(ann.frames.box_ptr))
    exact, estimated = (
        box_rids(ann, rows, b, None if cache is None else rid_cache_dir(ann, b, cache))[boxes]
        for b in (exact_backend, estimated_backend)
    )
    flat = proximity_from_rid(exact) * NUM_PROXIMITY + proximity_from_rid(estimated)
    return np.bincount(flat, minlength=NUM_PROXIMITY**2).reshape(NUM_PROXIMITY, NUM_PROXIMITY)


def rid_cache_dir(ann, backend, cache: Cache) -> Path:
    """The sharded box-RID cache of ``backend`` on the annotation file ``ann.path``:
    ``<cache>/depth/<key>/``, keyed by the file's content, the backend's tag (DPT's
    precision), the content digest of its inputs (``backend.input_digest(ann, cache.digests)``) and, where
    its RIDs depend on the frames' pixels, theirs (``backend.frames_digest(ann, cache.digests)``), as
    :func:`sglib.data.dataset.load_sequences` and ``sglib depth`` name it."""
    key = {
        "source": {"sha256": cache.digests.file(ann.path)},
        "tag": cache_tag(backend),
        "inputs": backend.input_digest(ann, cache.digests),
        "format": CACHE_FORMAT,
    }
    frames = backend.frames_digest(ann, cache.digests) if hasattr(backend, "frames_digest") else None
    if frames is not None:  # DPT: the content of the JPEGs or videos it reads
        key["frames"] = frames
    return cache.path(DEPTH, stable_hash(key))
