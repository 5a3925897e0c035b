"""The ``estimated`` depth backend's error model: what DPT-Large would output for a frame of
known true relative inverse depth (mini-ROAD's exact maps), calibrated to DPT-Large's
published zero-shot error (Ranftl et al. 2021), and the MiDaS alignment that scores it.
"""

from __future__ import annotations

import zlib

import numpy as np

from sglib.data.rids import median_in_boxes

#: Ranftl et al. 2021, "Vision Transformers for Dense Prediction" (ICCV), Table 1, zero-shot
#: transfer: DPT-Large on KITTI, 8.46 % of pixels with delta = max(d/d*, d*/d) > 1.25 after
#: least-squares scale-and-shift alignment in inverse depth (the MiDaS protocol of Ranftl et
#: al. 2020, TPAMI), ground truth capped at 80 m.
DPT_KITTI_DELTA = 0.0846
DELTA_THRESHOLD = 1.25
#: mini-ROAD's camera sees the ground at its bottom row 2.16 m ahead, so RID = 2.16 m / z
#: (sglib.synth.camera.GROUND_MAX_INVD; a test checks it; not imported, to load without synth).
MINI_ROAD_NEAREST_M = 1.0 / ((240 - 0.5 - 0.42 * 240) / (200.0 * 1.5))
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


def align_scale_shift(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Least-squares ``(s, t)`` minimising ``sum (s * estimate + t - truth)^2`` (MiDaS's alignment)."""
    design = np.stack([np.ravel(estimate), np.ones(np.size(estimate))], axis=1).astype(np.float64)
    (s, t), *_ = np.linalg.lstsq(design, np.ravel(truth).astype(np.float64), rcond=None)
    return float(s), float(t)


def alignment_errors(
    estimate: np.ndarray, truth: np.ndarray, boxes: np.ndarray | None = None, floor: float = EVAL_MIN_RID
) -> tuple[np.ndarray, np.ndarray]:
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
