"""Box-wise relative inverse depth (RID) and proximity (paper, Data Preprocessing).

A box's RID is the median of the frame's RID map inside the box. Every backend normalises
its frame's inverse depth with ONE rule, :func:`normalise_rid`: per-frame min-max to [0, 1]
(as DPT's output is normalised in the paper); a constant map is an error naming its frame.
Four backends give it:

- ``files``: the exact RID maps on disk, ``<root>/depth/<video>/NNNNN.png`` as uint16 =
  RID * 65535 (mini-ROAD ships the true RID of every frame the pipeline uses);
- ``estimated``: what a monocular network would output for those exact maps
  (:func:`sglib.data.estimate.simulate_estimate`, calibrated to DPT-Large's published
  zero-shot error);
- ``dpt``: DPT-Large (MiDaS v3, Ranftl et al.) through transformers' ``DPTForDepthEstimation``
  from a local folder holding Intel/dpt-large weights (never downloaded);
- ``ground``: a flat-ground estimate for users without weights: on a flat road seen by a
  level pinhole camera, inverse depth is proportional to the image row below the horizon,
  so a box's RID is ``(ymax - horizon) / (1 - horizon)`` of its bottom edge.

``auto`` picks ``estimated`` on mini-ROAD (a root with ``MINI_ROAD.json``: the paper's
pipeline estimates depth), else ``files`` where a user's own maps exist under ``<root>/depth``
(used as they are), else ``dpt`` with weights, else ``ground``; ``files`` stays selectable on
mini-ROAD as the exact-depth option, and ``estimated`` is refused on any other folder. Every
backend names what it reads besides the images by content (:meth:`input_digest`), never by
path. Box RIDs, their pool and their sharded cache are :mod:`sglib.data.rids`.
"""

from __future__ import annotations

import json
import sys
from itertools import islice
from pathlib import Path

import numpy as np

from sglib.core.errors import InputError
from sglib.core.fingerprint import DigestIndex
from sglib.core.road_layout import DEPTH_MAPS, depth_map_path
from sglib.data.estimate import ERROR_SCALE, frame_rng, simulate_estimate
from sglib.data.rids import imap_frame_rids, map_frame_rids
from sglib.data.device_median import medians_in_boxes
from sglib.data.dpt_settings import check_precision, check_weights, precision_tag, torch_device, weights_digest
from sglib.data.video import frame_images, frame_name, frames_digest

BACKENDS = ("files", "estimated", "ground", "dpt")
DEFAULT_HORIZON = 0.5  # image row of the horizon, as a fraction of the height
MINI_ROAD_META = "MINI_ROAD.json"  # sglib.synth.build.META_FILE


def normalise_rid(
    inverse_depth: np.ndarray, low: float | None = None, high: float | None = None, where: str = "depth map"
) -> np.ndarray:
    """The normalisation rule of every backend: per-frame min-max of inverse depth to [0, 1].

    ``low`` and ``high`` default to the map's minimum and maximum; a backend that knows its
    frame's extremes without drawing the map (``ground``) passes them. A constant or
    underflowing map (range under 1e-12, or not finite) has no relative depth: an InputError
    naming ``where`` (the frame and its file; paper, Data Preprocessing). A torch tensor (DPT's
    output on its device) is normalised in torch, with the same float64 arithmetic."""
    low = float(inverse_depth.min()) if low is None else float(low)
    high = float(inverse_depth.max()) if high is None else float(high)
    if not high - low >= 1e-12:
        raise InputError(
            f"{where}: constant or underflowing inverse depth (min {low:.6g}, max {high:.6g}): "
            "no relative depth to normalise; check or replace this frame"
        )
    if isinstance(inverse_depth, getattr(sys.modules.get("torch"), "Tensor", ())):  # no tensor without torch
        return ((inverse_depth.double() - low) / (high - low)).float()
    shifted = np.subtract(inverse_depth, low, dtype=np.float64)
    return np.divide(shifted, high - low, out=np.empty(shifted.shape, np.float32), casting="unsafe")


class Backend:
    """What :func:`sglib.data.rids.box_rids` asks of a backend: ``name`` (and ``cache_tag``
    where its RIDs depend on more than its name), ``frame_rids(ann, rows)``, the content
    digest of what it reads besides the images (``input_digest(ann, digests)``), that of the
    images where its RIDs depend on them (``frames_digest(ann, digests)``) and ``shard_rids``;
    ``digests`` is the cache's :class:`~sglib.core.fingerprint.DigestIndex`."""

    def frames_digest(self, ann, digests: DigestIndex) -> str | None:
        """None: the RIDs depend on no frame's pixels (maps, boxes)."""
        return None

    def shard_rids(self, ann, shards: list[np.ndarray]):
        """The box RIDs of each shard of frame rows in turn, as each is computed."""
        return (self.frame_rids(ann, rows) for rows in shards)


class PerFrameBackend(Backend):
    """A backend with a ``rid_map(ann, row)`` per frame, computed on a process pool."""

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        return map_frame_rids(self, ann, rows)

    def shard_rids(self, ann, shards: list[np.ndarray]):
        return imap_frame_rids(self, ann, shards)

    def input_digest(self, ann, digests: DigestIndex) -> str:
        """The content digest of the maps under ``<root>/depth`` (:func:`maps_digest`)."""
        return maps_digest(ann.root, digests)


def maps_digest(root: Path, digests: DigestIndex) -> str:
    """Content digest of the depth maps of the ROAD folder ``root`` (its ``depth/`` tree)."""
    return digests.tree(Path(root) / DEPTH_MAPS)


class GroundDepth(Backend):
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
        return np.repeat(self._normalised(rows)[:, None], width, axis=1)

    def _normalised(self, y: np.ndarray) -> np.ndarray:
        """RID at image rows ``y``: inverse depth ~ max(y - horizon, 0), whose frame minimum
        is 0 (above the horizon) and maximum ``1 - horizon`` (the bottom row)."""
        return normalise_rid(np.clip(np.asarray(y, np.float64) - self.horizon, 0.0, None), 0.0, 1.0 - self.horizon)

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        ptr = ann.frames.box_ptr
        return [np.clip(self._normalised(ann.boxes.box[ptr[r] : ptr[r + 1], 3]), 0.0, 1.0) for r in rows]

    def input_digest(self, ann, digests: DigestIndex) -> None:
        """Nothing but the boxes: the annotation file's digest names them."""
        return None


def _frame_label(ann, row: int) -> str:
    return f"video {ann.videos[ann.frames.video[row]]} frame {int(ann.frames.frame[row])}"


def frame_key(ann, row: int) -> tuple[str, int]:
    """The (video, frame) of FrameTable ``row``."""
    return ann.videos[int(ann.frames.video[row])], int(ann.frames.frame[row])


def frame_source_name(ann, row: int) -> str:
    """Where FrameTable ``row`` is read from (its JPEG, or its video) and its video and frame, for errors."""
    return f"{frame_name(ann.root, *frame_key(ann, row))} ({_frame_label(ann, row)})"


def load_rgb(ann, row: int) -> np.ndarray:
    """The RGB image of FrameTable ``row``, wherever it is (:func:`sglib.data.video.frame_images`);
    a missing image is an InputError naming it."""
    try:
        return next(frame_images(ann.root, [frame_key(ann, row)]))
    except InputError as error:
        raise InputError(f"{error} ({_frame_label(ann, row)})") from None


class FileDepth(PerFrameBackend):
    """RID maps stored as uint16 PNGs under ``<root>/depth/<video>/NNNNN.png``."""

    name = "files"
    cache_tag = "files/minmax"

    def depth_path(self, ann, row: int) -> Path:
        return depth_map_path(ann.root, ann.videos[ann.frames.video[row]], int(ann.frames.frame[row]))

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
        return normalise_rid(stored.astype(np.float32) / 65535.0, where=f"{path} ({_frame_label(ann, row)})")


class DptDepth(Backend):
    """DPT-Large (MiDaS v3) from a local folder: ``predicted_depth`` is relative inverse depth.

    Three steps, so that an engine may run them apart (decode and :meth:`preprocess` in
    loader workers, :meth:`predict` and :meth:`box_rids` on a GPU): :meth:`frame_rids` is
    their composition on batches of ``batch_size`` frames. ``precision`` (``32``,
    ``16-mixed``, ``bf16-mixed``) runs the forward under ``torch.autocast``: it changes the
    rounding of the RIDs, so it is part of the cache tag (``dpt`` at 32, ``dpt/<precision>``
    else: a default build never takes fp16 RIDs); the frames' content is keyed too.
    """

    name = "dpt"

    def __init__(
        self,
        weights: str | Path,
        batch_size: int = 4,
        device: str = "cpu",
        precision: str = "32",
        digests: DigestIndex | None = None,
    ):
        from transformers import DPTForDepthEstimation, DPTImageProcessor

        folder = check_weights(weights)
        self.weights_digest = weights_digest(folder, digests or DigestIndex(None))  # of the weights loaded here
        self.precision = check_precision(precision)
        self.cache_tag = precision_tag(self.precision)
        self.device = torch_device(device)
        if batch_size < 1:
            raise InputError(f"DPT batch size must be at least 1, got {batch_size}")
        try:
            self.model = DPTForDepthEstimation.from_pretrained(folder, local_files_only=True).to(self.device).eval()
            self.processor = DPTImageProcessor.from_pretrained(folder, local_files_only=True)
        except (OSError, ValueError) as error:
            raise InputError(f"{folder}: cannot load DPT weights ({str(error).splitlines()[0]})") from None
        self.batch_size = batch_size

    def input_digest(self, ann, digests: DigestIndex) -> str:
        """The content digest of the weights the model was loaded from (taken when loading)."""
        return self.weights_digest

    def frames_digest(self, ann, digests: DigestIndex) -> str | None:
        """The content digest of the frames DPT reads (:func:`sglib.data.video.frames_digest`)."""
        return frames_digest(ann.root, digests)

    def preprocess(self, images: list[np.ndarray]):
        """DPT's input tensor (N, 3, h, w) of RGB images, on the CPU."""
        return self.processor(images=images, return_tensors="pt")["pixel_values"]

    def predict(self, pixel_values):
        """The model's inverse depth (N, h, w), float32, on the model's device."""
        import torch

        device = torch.device(self.device)
        dtype = {"16-mixed": torch.float16, "bf16-mixed": torch.bfloat16}.get(self.precision)
        with torch.inference_mode(), torch.autocast(device.type, dtype=dtype, enabled=dtype is not None):
            return self.model(pixel_values=pixel_values.to(device)).predicted_depth.float()

    def postprocess(self, predicted, shapes: list[tuple[int, int]], names: list[str] | None = None) -> list:
        """Each frame's normalised RID map (a float32 tensor on the model's device) at its image
        size ``shapes[i]`` from a :meth:`predict` batch, upsampled (bicubic); a constant one
        is an InputError naming its frame (``names``)."""
        import torch
        import torch.nn.functional as F

        resized = [
            F.interpolate(p[None, None], size=tuple(shape), mode="bicubic", align_corners=False)[0, 0]
            for p, shape in zip(predicted, shapes)
        ]
        extremes = torch.stack([torch.stack(r.aminmax()) for r in resized]).tolist()  # one sync per batch
        names = names or ["DPT output"] * len(shapes)
        return [normalise_rid(r, low, high, name) for r, (low, high), name in zip(resized, extremes, names)]

    def box_rids(self, predicted, shapes: list[tuple[int, int]], boxes: list[np.ndarray], names=None) -> list:
        """Each frame's box RIDs (float32): the medians of its :meth:`postprocess` map on its device."""
        return medians_in_boxes(self.postprocess(predicted, shapes, names), boxes)

    def rid_maps(self, images: list[np.ndarray], names: list[str] | None = None) -> list[np.ndarray]:
        """Per-frame normalised RID maps, each at its image's resolution (``names``: the frames, for errors)."""
        maps = self.postprocess(self.predict(self.preprocess(images)), [i.shape[:2] for i in images], names)
        return [rid_map.cpu().numpy() for rid_map in maps]

    def rid_map(self, ann, row: int) -> np.ndarray:
        return self.rid_maps([load_rgb(ann, row)], [frame_source_name(ann, row)])[0]

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        """Box RIDs per row; frames without boxes need neither their image nor the model."""
        ptr = ann.frames.box_ptr
        rows = np.asarray(rows)
        out = [np.empty(0, dtype=np.float32) for _ in rows]
        with_boxes = np.flatnonzero(ptr[rows + 1] > ptr[rows])
        frames = frame_images(ann.root, [frame_key(ann, rows[i]) for i in with_boxes])  # one pass per video
        for start in range(0, len(with_boxes), self.batch_size):
            chunk = with_boxes[start : start + self.batch_size]
            images = list(islice(frames, len(chunk)))
            boxes = [ann.boxes.box[ptr[rows[i]] : ptr[rows[i] + 1]] for i in chunk]
            names = [frame_source_name(ann, rows[i]) for i in chunk]
            values = self.box_rids(self.predict(self.preprocess(images)), [i.shape[:2] for i in images], boxes, names)
            for i, v in zip(chunk, values):
                out[i] = v
        return out


class EstimatedDepth(PerFrameBackend):
    """The exact mini-ROAD maps turned into a monocular estimate (:func:`simulate_estimate`),
    seeded per (seed, video, frame), then normalised like every backend."""

    name = "estimated"

    def __init__(self, seed: int = 0, scale: float = ERROR_SCALE):
        self.seed, self.scale = int(seed), float(scale)
        self.exact = FileDepth()
        self.cache_tag = self.tag(self.seed, self.scale)

    @staticmethod
    def tag(seed: int, scale: float = ERROR_SCALE) -> str:  # all an estimate depends on but the maps
        return f"estimated-v1/seed{int(seed)}/k{float(scale):.6g}"

    def rid_map(self, ann, row: int) -> np.ndarray:
        rng = frame_rng(self.seed, ann.videos[int(ann.frames.video[row])], int(ann.frames.frame[row]))
        where = f"{self.exact.depth_path(ann, row)} ({_frame_label(ann, row)}, estimated)"
        return normalise_rid(simulate_estimate(self.exact.rid_map(ann, row), rng, self.scale), where=where)


def dataset_seed(ann) -> int:
    """The mini-ROAD build's seed (its MINI_ROAD.json), else 0."""
    try:
        return int(json.loads((ann.root / MINI_ROAD_META).read_text())["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def is_mini_road(root: Path) -> bool:
    """Whether ``root`` is a mini-ROAD build (it holds ``MINI_ROAD.json``)."""
    return (Path(root) / MINI_ROAD_META).is_file()


def mini_road_backend(name: str) -> str:
    """The backend ``name`` stands for on mini-ROAD, without reading the build: ``auto`` is
    ``estimated`` there (its exact maps with DPT's error simulated); other names as given."""
    return "estimated" if name == "auto" else name


def resolve_backend(name: str, ann, dpt_weights: str | None = None) -> str:
    """The backend ``auto`` stands for on ``ann.root``: ``estimated`` on mini-ROAD, else
    ``files`` where ``<root>/depth`` holds the user's maps, else ``dpt`` with weights, else
    ``ground``. Other names are returned as given; ``estimated`` (simulated DPT error on
    exact maps) anywhere but on mini-ROAD, or an unknown name, is an InputError."""
    root = Path(ann.root)
    if name == "auto":
        if is_mini_road(root):
            return mini_road_backend(name)
        return "files" if (root / DEPTH_MAPS).is_dir() else ("dpt" if dpt_weights else "ground")
    if name == "estimated" and not is_mini_road(root):
        raise InputError(
            f"{root}: depth backend 'estimated' simulates DPT's error on mini-ROAD's exact depth and is for "
            f"mini-ROAD only (no {MINI_ROAD_META} here); choose files (maps under depth/), dpt or ground"
        )
    if name not in BACKENDS:
        raise InputError(f"unknown depth backend {name!r} (choose from auto, {', '.join(BACKENDS)})")
    return name


def resolved_backend_tag(name: str, seed: int, precision: str = "32") -> str:
    """The cache tag of backend ``name`` (not ``auto``) on the dataset of ``seed`` (DPT's at
    ``precision``, :func:`precision_tag`): what a dataset cache key should hold besides the
    inputs' digests."""
    if name == "estimated":
        return EstimatedDepth.tag(seed)
    if name == "dpt":
        return precision_tag(check_precision(precision))
    return FileDepth.cache_tag if name == "files" else name


def backend_tag(name: str, ann, dpt_weights: str | None = None, precision: str = "32") -> str:
    """:func:`resolved_backend_tag` of the backend ``name`` resolves to, without building it
    (only ``ann.root`` is read)."""
    return resolved_backend_tag(resolve_backend(name, ann, dpt_weights), dataset_seed(ann), precision)


def make_backend(
    name: str,
    ann,
    dpt_weights: str | None = None,
    *,
    precision: str = "32",
    device: str = "auto",
    batch_size: int = 4,
    digests: DigestIndex | None = None,
):
    """Build a backend by name (see :func:`resolve_backend` for ``auto``); ``estimated`` is
    seeded with the dataset's seed; ``dpt`` runs at ``precision`` on ``device`` (``auto``:
    CUDA where present) in batches of ``batch_size``, its weights digested through the cache's
    ``digests`` (None: hashed again)."""
    name = resolve_backend(name, ann, dpt_weights)
    if name == "files":
        return FileDepth()
    if name == "estimated":
        if not (ann.root / DEPTH_MAPS).is_dir():
            raise InputError(f"{ann.root / DEPTH_MAPS}: depth backend 'estimated' needs the exact RID maps (mini-ROAD)")
        return EstimatedDepth(seed=dataset_seed(ann))
    if name == "ground":
        return GroundDepth()
    if not dpt_weights:
        raise InputError("depth backend 'dpt' needs dpt_weights: a local folder with Intel/dpt-large weights")
    return DptDepth(dpt_weights, batch_size=batch_size, device=device, precision=precision, digests=digests)
