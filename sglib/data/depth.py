"""Box-wise relative inverse depth (RID) and proximity (paper, Data Preprocessing).

A box's RID is the median of the frame's RID map inside the box; RID maps are relative
inverse depth normalised per frame to [0, 1]. Three backends give it:

- ``dpt``: DPT-Large (MiDaS v3, Ranftl et al.) through transformers'
  ``DPTForDepthEstimation``, loaded from a local folder holding Intel/dpt-large weights
  (never downloaded);
- ``files``: RID maps on disk, ``<root>/depth/<video>/NNNNN.png`` as uint16 = RID * 65535
  (mini-ROAD ships the true RID of every frame the pipeline uses);
- ``ground``: a flat-ground estimate for users without weights: on a flat road seen by a
  level pinhole camera, inverse depth is proportional to the image row below the horizon,
  so a box's RID is ``(ymax - horizon) / (1 - horizon)`` of its bottom edge.

Per-frame results are cached (:func:`box_rids`), so depth runs once per dataset.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sglib.core.atomic import atomic_path
from sglib.core.errors import InputError

BACKENDS = ("files", "ground", "dpt")
DEFAULT_HORIZON = 0.5  # image row of the horizon, as a fraction of the height
_EDGE_TOLERANCE = 1e-3  # pixels; float32 box coordinates err by < 1e-4 pixel on 4k images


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
        out[i] = np.median(rid_map[y0[i] : y1[i], x0[i] : x1[i]])
    return out


def normalise_rid(inverse_depth: np.ndarray) -> np.ndarray:
    """Min-max normalise an inverse-depth map to [0, 1] (per frame, as in the paper)."""
    low, high = float(inverse_depth.min()), float(inverse_depth.max())
    if high - low < 1e-12:
        return np.zeros_like(inverse_depth, dtype=np.float32)
    return ((inverse_depth - low) / (high - low)).astype(np.float32)


class GroundDepth:
    """Flat-ground RID from each box's bottom edge; needs no image."""

    name = "ground"

    def __init__(self, horizon: float = DEFAULT_HORIZON):
        self.horizon = horizon

    def rid_map(self, ann, row: int) -> np.ndarray:
        """The flat-ground RID map at the frame's image size (zero above the horizon).

        A pixel row takes the RID of its bottom edge, as a box takes that of its ``ymax``:
        the last row is 1, and a box whose ``ymax`` lies on a row boundary has the RID of
        the map on its bottom row.
        """
        height, width = load_rgb(ann, row).shape[:2]
        rows = np.arange(1, height + 1, dtype=np.float32) / height
        column = np.clip((rows - self.horizon) / (1.0 - self.horizon), 0.0, 1.0)
        return np.repeat(column[:, None], width, axis=1)

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        ptr = ann.frames.box_ptr
        return [
            np.clip((ann.boxes.box[ptr[r] : ptr[r + 1], 3] - self.horizon) / (1.0 - self.horizon), 0.0, 1.0)
            for r in rows
        ]


def _frame_label(ann, row: int) -> str:
    return f"video {ann.videos[ann.frames.video[row]]} frame {int(ann.frames.frame[row])}"


def load_rgb(ann, row: int) -> np.ndarray:
    """The RGB image of FrameTable ``row``; a missing image is an InputError naming it."""
    import cv2

    path = ann.image_path(row)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: missing or unreadable image for {_frame_label(ann, row)}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


class FileDepth:
    """RID maps stored as uint16 PNGs under ``<root>/depth/<video>/NNNNN.png``."""

    name = "files"

    def depth_path(self, ann, row: int) -> Path:
        return ann.root / "depth" / ann.videos[ann.frames.video[row]] / f"{int(ann.frames.frame[row]):05d}.png"

    def rid_map(self, ann, row: int) -> np.ndarray:
        import cv2

        path = self.depth_path(ann, row)
        stored = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if stored is None:
            raise InputError(f"{path}: missing or unreadable depth map for {_frame_label(ann, row)}")
        if stored.dtype != np.uint16 or stored.ndim != 2:
            raise InputError(
                f"{path}: depth map for {_frame_label(ann, row)} is {stored.dtype} with shape {stored.shape},"
                " not a single-channel uint16 PNG (RID * 65535)"
            )
        return stored.astype(np.float32) / 65535.0

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        ptr = ann.frames.box_ptr
        out = []
        for r in rows:
            boxes = ann.boxes.box[ptr[r] : ptr[r + 1]]
            out.append(median_in_boxes(self.rid_map(ann, r), boxes) if len(boxes) else np.empty(0, dtype=np.float32))
        return out


class DptDepth:
    """DPT-Large (MiDaS v3) from a local folder: ``predicted_depth`` is relative inverse depth."""

    name = "dpt"

    def __init__(self, weights: str | Path, batch_size: int = 4, device: str = "cpu"):
        from transformers import DPTForDepthEstimation, DPTImageProcessor

        folder = Path(weights).expanduser()
        if not (folder / "config.json").is_file():
            raise InputError(f"{folder}: no DPT weights here (expected config.json and model weights)")
        try:
            self.model = DPTForDepthEstimation.from_pretrained(folder, local_files_only=True).to(device).eval()
            self.processor = DPTImageProcessor.from_pretrained(folder, local_files_only=True)
        except (OSError, ValueError) as error:
            raise InputError(f"{folder}: cannot load DPT weights ({str(error).splitlines()[0]})") from None
        self.batch_size = batch_size
        self.device = device

    def rid_maps(self, images: list[np.ndarray]) -> list[np.ndarray]:
        """Per-frame normalised RID maps, each at its image's resolution."""
        import torch
        import torch.nn.functional as F

        inputs = self.processor(images=images, return_tensors="pt").to(self.device)
        with torch.no_grad():
            predicted = self.model(**inputs).predicted_depth
        maps = []
        for image, inverse_depth in zip(images, predicted):
            resized = F.interpolate(inverse_depth[None, None], size=image.shape[:2], mode="bicubic", align_corners=False)
            maps.append(normalise_rid(resized[0, 0].cpu().numpy()))
        return maps

    def rid_map(self, ann, row: int) -> np.ndarray:
        return self.rid_maps([load_rgb(ann, row)])[0]

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        """Box RIDs per row; frames without boxes need neither their image nor the model."""
        ptr = ann.frames.box_ptr
        rows = np.asarray(rows)
        out = [np.empty(0, dtype=np.float32) for _ in rows]
        with_boxes = np.flatnonzero(ptr[rows + 1] > ptr[rows])
        for start in range(0, len(with_boxes), self.batch_size):
            chunk = with_boxes[start : start + self.batch_size]
            images = [load_rgb(ann, rows[i]) for i in chunk]
            for i, rid_map in zip(chunk, self.rid_maps(images)):
                out[i] = median_in_boxes(rid_map, ann.boxes.box[ptr[rows[i]] : ptr[rows[i] + 1]])
        return out


def make_backend(name: str, ann, dpt_weights: str | None = None):
    """Build a backend; ``auto`` = files if ``<root>/depth`` exists, else dpt with weights, else ground."""
    if name == "auto":
        name = "files" if (ann.root / "depth").is_dir() else ("dpt" if dpt_weights else "ground")
    if name == "files":
        return FileDepth()
    if name == "ground":
        return GroundDepth()
    if name == "dpt":
        if not dpt_weights:
            raise InputError("depth backend 'dpt' needs dpt_weights: a local folder with Intel/dpt-large weights")
        return DptDepth(dpt_weights)
    raise InputError(f"unknown depth backend {name!r} (choose from auto, {', '.join(BACKENDS)})")


def box_rids(ann, rows: np.ndarray, backend, cache_file: Path | None = None) -> np.ndarray:
    """RID of every box in ``ann.boxes`` for the frame ``rows`` (NaN elsewhere), cached per frame.

    The cache holds one RID per box and a done-flag per frame row; only frames not yet
    done are computed, and the file is replaced atomically.
    """
    n_boxes = len(ann.boxes.box)
    rid = np.full(n_boxes, np.nan, dtype=np.float32)
    done = np.zeros(len(ann.frames.frame), dtype=bool)
    if cache_file is not None and cache_file.is_file():
        with np.load(cache_file) as cached:
            if cached["rid"].shape == rid.shape and cached["done"].shape == done.shape:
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
                    np.savez(handle, rid=rid, done=done)
    return rid
