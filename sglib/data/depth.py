"""Box-wise relative inverse depth (RID) and proximity (paper, Data Preprocessing).

A box's RID is the median of the frame's RID map inside the box. Every backend normalises
its frame's inverse depth with ONE rule, :func:`normalise_rid`: per-frame min-max to [0, 1]
(as DPT's output is normalised in the paper). Four backends give it:

- ``files``: the exact RID maps on disk, ``<root>/depth/<video>/NNNNN.png`` as uint16 =
  RID * 65535 (mini-ROAD ships the true RID of every frame the pipeline uses);
- ``estimated``: what a monocular network would output for those exact maps
  (:func:`simulate_estimate`, calibrated to DPT-Large's published zero-shot error);
- ``dpt``: DPT-Large (MiDaS v3, Ranftl et al.) through transformers' ``DPTForDepthEstimation``
  from a local folder holding Intel/dpt-large weights (never downloaded);
- ``ground``: a flat-ground estimate for users without weights: on a flat road seen by a
  level pinhole camera, inverse depth is proportional to the image row below the horizon,
  so a box's RID is ``(ymax - horizon) / (1 - horizon)`` of its bottom edge.

``auto`` picks ``estimated`` where exact maps exist (mini-ROAD: the paper's pipeline
estimates depth), else ``dpt`` with weights, else ``ground``; ``files`` stays selectable as
the exact-depth option. Box RIDs, their pool and cache are :mod:`sglib.data.rids`.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np

from sglib.core.errors import InputError
from sglib.data.rids import map_frame_rids, median_in_boxes

BACKENDS = ("files", "estimated", "ground", "dpt")
DEFAULT_HORIZON = 0.5  # image row of the horizon, as a fraction of the height


def normalise_rid(inverse_depth: np.ndarray, low: float | None = None, high: float | None = None) -> np.ndarray:
    """The normalisation rule of every backend: per-frame min-max of inverse depth to [0, 1].

    ``low`` and ``high`` default to the map's minimum and maximum; a backend that knows its
    frame's extremes without drawing the map (``ground``) passes them. A constant map is 0.
    """
    low = float(np.min(inverse_depth)) if low is None else float(low)
    high = float(np.max(inverse_depth)) if high is None else float(high)
    if high - low < 1e-12:
        return np.zeros_like(inverse_depth, dtype=np.float32)
    shifted = np.subtract(inverse_depth, low, dtype=np.float64)
    return np.divide(shifted, high - low, out=np.empty(shifted.shape, np.float32), casting="unsafe")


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
        return np.repeat(self._normalised(rows)[:, None], width, axis=1)

    def _normalised(self, y: np.ndarray) -> np.ndarray:
        """RID at image rows ``y``: inverse depth ~ max(y - horizon, 0), whose frame minimum
        is 0 (above the horizon) and maximum ``1 - horizon`` (the bottom row)."""
        return normalise_rid(np.clip(np.asarray(y, np.float64) - self.horizon, 0.0, None), 0.0, 1.0 - self.horizon)

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        ptr = ann.frames.box_ptr
        return [np.clip(self._normalised(ann.boxes.box[ptr[r] : ptr[r + 1], 3]), 0.0, 1.0) for r in rows]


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
    cache_tag = "files/minmax"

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
        return normalise_rid(stored.astype(np.float32) / 65535.0)

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        return map_frame_rids(self, ann, rows)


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


#: Ranftl et al. 2021, "Vision Transformers for Dense Prediction" (ICCV), Table 1, zero-shot
#: transfer: DPT-Large on KITTI, 8.46 % of pixels with delta = max(d/d*, d*/d) > 1.25 after
#: least-squares scale-and-shift alignment in inverse depth (the MiDaS protocol of Ranftl et
#: al. 2020, TPAMI), ground truth capped at 80 m.
DPT_KITTI_DELTA = 0.0846
DELTA_THRESHOLD = 1.25
#: mini-ROAD's camera sees the ground at its bottom row 2.16 m ahead, so RID = 2.16 m / z
#: (sglib.synth.camera.GROUND_MAX_INVD; a test checks it; not imported, to load without synth).
MINI_ROAD_NEAREST_M = 1.0 / ((240 - 0.5 - 0.42 * 240) / (200.0 * 1.5))
MINI_ROAD_META = "MINI_ROAD.json"  # sglib.synth.build.META_FILE
#: RID of KITTI's 80 m cap: pixels with a smaller true RID (and the sky) are not scored.
EVAL_MIN_RID = MINI_ROAD_NEAREST_M / 80.0
#: Error scale k, calibrated so that :func:`alignment_errors` finds DPT_KITTI_DELTA of scored
#: pixels off by > 1.25: 8.43 % (mean over the 19,772 window frames with boxes of paper-seed0).
ERROR_SCALE = 0.1022
BLUR_SIGMA = 1.0 / 192  # of the image height: about two output pixels at DPT's 384-pixel input
FIELD_ROWS = 6  # the smooth error fields vary over about 1/6 of the image height


def frame_rng(seed: int, video: str, frame: int) -> np.random.Generator:
    """The generator of one frame's estimate: a function of (seed, video name, frame number) only,
    so a frame gets the same estimate whatever else is processed and in which order."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(video.encode()), int(frame)]))


def smooth_field(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """A zero-mean, unit-variance random field varying over ~1/FIELD_ROWS of the image (bicubic
    upsampling of a coarse grid of normal draws)."""
    import cv2

    height, width = shape
    coarse = rng.standard_normal((FIELD_ROWS + 1, max(1, round(FIELD_ROWS * width / height)) + 1))
    field = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    field -= field.mean()
    field /= max(float(np.sqrt(np.mean(field * field))), 1e-9)  # field.std(), bit for bit
    return field


def simulate_estimate(true_rid: np.ndarray, rng: np.random.Generator, scale: float = ERROR_SCALE) -> np.ndarray:
    """A monocular network's raw output for a frame of true relative inverse depth ``true_rid``.

    In inverse depth (the frame's maximum = 1), with ``k = scale``:

    1. resolution: a Gaussian blur of ``BLUR_SIGMA`` image heights, so small boxes take in
       the background around them (their median moves towards it);
    2. relative error: ``* exp(k * smooth)``, a smooth field, so objects err as a whole
       (DPT's output is smooth: no per-pixel speckle);
    3. absolute error: ``+ k/10 * smooth``, a share of the frame's range, hence large relative
       errors on far (small inverse depth) boxes; negative values clip to 0 (DPT's output is
       non-negative);
    4. affine ambiguity: a random per-frame scale and shift (DPT/MiDaS are trained scale-
       and-shift invariant), which the per-frame min-max normalisation cancels exactly.

    Only k is calibrated (ERROR_SCALE, to DPT_KITTI_DELTA); the split between the parts and
    the blur are modelling assumptions.
    """
    import cv2

    truth = np.asarray(true_rid, dtype=np.float64)
    shape = truth.shape
    blurred = cv2.GaussianBlur(truth, (0, 0), BLUR_SIGMA * shape[0])
    # max(blurred * exp(k * smooth) + k/10 * smooth', 0) * exp(u) + v, in place (same draws, same bits)
    inverse = smooth_field(rng, shape)
    inverse *= scale
    absolute = smooth_field(rng, shape)
    absolute *= scale / 10
    np.exp(inverse, out=inverse)
    inverse *= blurred
    inverse += absolute
    np.maximum(inverse, 0.0, out=inverse)
    inverse *= np.exp(rng.uniform(-3.0, 3.0))
    inverse += rng.uniform(0.0, 10.0)
    return inverse


class EstimatedDepth:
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
        return normalise_rid(simulate_estimate(self.exact.rid_map(ann, row), rng, self.scale))

    def frame_rids(self, ann, rows: np.ndarray) -> list[np.ndarray]:
        return map_frame_rids(self, ann, rows)


def dataset_seed(ann) -> int:
    """The mini-ROAD build's seed (its MINI_ROAD.json), else 0."""
    try:
        return int(json.loads((ann.root / MINI_ROAD_META).read_text())["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def align_scale_shift(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Least-squares ``(s, t)`` minimising ``sum (s * estimate + t - truth)^2`` (MiDaS's alignment)."""
    design = np.stack([np.ravel(estimate), np.ones(np.size(estimate))], axis=1).astype(np.float64)
    (s, t), *_ = np.linalg.lstsq(design, np.ravel(truth).astype(np.float64), rcond=None)
    return float(s), float(t)


def alignment_errors(estimate: np.ndarray, truth: np.ndarray, boxes: np.ndarray | None = None,
                     floor: float = EVAL_MIN_RID) -> tuple[np.ndarray, np.ndarray]:
    """delta > 1.25 flags of the scored pixels (``truth >= floor``) and of each box's median.

    ``estimate`` is aligned to ``truth`` by :func:`align_scale_shift` over the scored pixels;
    aligned values and box medians are clipped below at ``floor`` (the 80 m cap).
    """
    scored = truth >= floor
    s, t = align_scale_shift(estimate[scored], truth[scored])

    def bad(est: np.ndarray, true: np.ndarray) -> np.ndarray:
        est, true = np.maximum(s * est + t, floor), np.maximum(true, floor)
        return np.maximum(est / true, true / est) > DELTA_THRESHOLD

    pixels = bad(estimate[scored], truth[scored])
    boxes = np.zeros((0, 4)) if boxes is None else boxes
    return pixels, bad(median_in_boxes(estimate, boxes), median_in_boxes(truth, boxes))


def resolve_backend(name: str, ann, dpt_weights: str | None = None) -> str:
    """The backend ``auto`` stands for: estimated if ``<root>/depth`` exists, else dpt with
    weights, else ground; other names are returned as given."""
    if name != "auto":
        return name
    return "estimated" if (ann.root / "depth").is_dir() else ("dpt" if dpt_weights else "ground")


def resolved_backend_tag(name: str, seed: int) -> str:
    """The cache tag of backend ``name`` (not ``auto``) on the dataset of ``seed``: what a
    dataset cache key should hold besides the inputs' digests."""
    if name == "estimated":
        return EstimatedDepth.tag(seed)
    return FileDepth.cache_tag if name == "files" else name


def backend_tag(name: str, ann, dpt_weights: str | None = None) -> str:
    """:func:`resolved_backend_tag` of the backend ``name`` resolves to, without building it
    (only ``ann.root`` is read)."""
    return resolved_backend_tag(resolve_backend(name, ann, dpt_weights), dataset_seed(ann))


def make_backend(name: str, ann, dpt_weights: str | None = None):
    """Build a backend by name (see :func:`resolve_backend` for ``auto``); ``estimated`` is
    seeded with the dataset's seed and needs the exact maps under ``<root>/depth``."""
    name = resolve_backend(name, ann, dpt_weights)
    if name == "files":
        return FileDepth()
    if name == "estimated":
        if not (ann.root / "depth").is_dir():
            raise InputError(f"{ann.root / 'depth'}: depth backend 'estimated' needs the exact RID maps (mini-ROAD)")
        return EstimatedDepth(seed=dataset_seed(ann))
    if name == "ground":
        return GroundDepth()
    if name == "dpt":
        if not dpt_weights:
            raise InputError("depth backend 'dpt' needs dpt_weights: a local folder with Intel/dpt-large weights")
        return DptDepth(dpt_weights)
    raise InputError(f"unknown depth backend {name!r} (choose from auto, {', '.join(BACKENDS)})")
