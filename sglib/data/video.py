"""ROAD's frames where they are: ``rgb-images/<video>/NNNNN.jpg`` or, as ROAD ships them,
``videos/<video>.mp4`` decoded with OpenCV in order, frame ``k`` being the ``k``-th decoded
frame as ROAD's extraction numbers it (docs/road_format.md, "Frames from videos")."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from sglib.core.errors import InputError
from sglib.core.fingerprint import DigestIndex
from sglib.core.road_layout import IMAGES, VIDEOS, frame_image_path, video_path


def frame_source(root: Path | str) -> str:
    """Where the frames of the ROAD folder ``root`` are: :data:`IMAGES` (preferred) or
    :data:`VIDEOS`; a folder with neither is an InputError naming it."""
    for source in (IMAGES, VIDEOS):
        if (Path(root) / source).is_dir():
            return source
    raise InputError(
        f"{root}: no frames here: neither {IMAGES}/<video>/NNNNN.jpg nor {VIDEOS}/<video>.mp4 "
        "(ROAD's release ships videos/)"
    )


def read_jpeg(path: Path) -> np.ndarray:
    """The RGB image of the JPEG ``path``, checked before decoding: a missing or truncated
    file (no end-of-image marker) or one OpenCV cannot decode is an InputError naming it."""
    import cv2

    try:
        data = Path(path).read_bytes()
    except OSError as error:
        raise InputError(f"{path}: cannot read this frame ({error.strerror})") from None
    if not data.rstrip(b"\0").endswith(b"\xff\xd9"):
        raise InputError(f"{path}: truncated JPEG (no end-of-image marker): extract this frame again")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: not a JPEG OpenCV can decode")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_frames(path: Path, frames: Iterable[int]) -> Iterator[tuple[int, np.ndarray]]:
    """``(frame, RGB image)`` for the increasing 1-based ``frames`` of the video ``path``, in
    one pass from its start (frames between them are grabbed, not converted); a missing or
    unreadable video, or one that ends before a frame, is an InputError naming it."""
    import cv2

    capture = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not capture.isOpened():
        raise InputError(f"{path}: missing or unreadable video")
    decoded = 0  # frames decoded so far: the next one is frame decoded + 1
    try:
        for frame in frames:
            if frame <= decoded:
                raise ValueError(f"frames must increase, got {frame} after {decoded}")
            while decoded < frame - 1 and capture.grab():
                decoded += 1
            ok, image = capture.read() if decoded == frame - 1 else (False, None)
            if not ok:
                raise InputError(f"{path}: the video ends after frame {decoded}, before frame {frame}")
            decoded += 1
            yield frame, cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    finally:
        capture.release()


def _read_from(root: Path | str) -> str:
    """:func:`frame_source`, or :data:`IMAGES` where the folder holds neither (each missing JPEG named)."""
    return VIDEOS if not (Path(root) / IMAGES).is_dir() and (Path(root) / VIDEOS).is_dir() else IMAGES


def frame_name(root: Path | str, video: str, frame: int) -> str:
    """Where frame ``frame`` of ``video`` is read from, for errors: its JPEG, or its video and number."""
    if _read_from(root) == IMAGES:
        return str(frame_image_path(root, video, frame))
    return f"{video_path(root, video)} frame {int(frame)}"


def frame_images(root: Path | str, frames: Iterable[tuple[str, int]]) -> Iterator[np.ndarray]:
    """The RGB image of each ``(video, 1-based frame)`` of the ROAD folder ``root`` in turn,
    wherever :func:`frame_source` finds the frames: ``rgb-images/`` JPEGs (:func:`read_jpeg`; also
    where neither folder is), else ``videos/<video>.mp4`` decoded in one pass per run of
    increasing frames of one video (:func:`read_frames`). Lazy (nothing read before the first
    image), nothing cached on disk: a figure's handful of frames or a whole serial DPT pass."""
    wanted = list(frames)
    if not wanted:
        return
    if _read_from(root) == IMAGES:
        for name, frame in wanted:
            yield read_jpeg(frame_image_path(root, name, frame))
        return
    start = 0
    for end in range(1, len(wanted) + 1):
        if end == len(wanted) or wanted[end][0] != wanted[start][0] or wanted[end][1] <= wanted[end - 1][1]:
            run = [int(frame) for _, frame in wanted[start:end]]
            yield from (image for _, image in read_frames(video_path(root, wanted[start][0]), run))
            start = end


def frame_image(root: Path | str, video: str, frame: int) -> np.ndarray | None:
    """The RGB image of one frame (:func:`frame_images`), None where it cannot be read: what a
    figure draws (grey where the frame is absent)."""
    try:
        return next(frame_images(root, [(video, int(frame))]))
    except InputError:
        return None


def frames_digest(root: Path | str, digests: DigestIndex) -> str | None:
    """Content digest of the frames of the ROAD folder ``root`` where :func:`frame_source`
    finds them: each ``rgb-images/<video>/`` tree of JPEGs, or each ``videos/<video>.mp4``
    (each from the cache's ``digests``). None where the folder holds neither: DPT's RIDs are a
    function of these bytes."""
    try:
        source = frame_source(root)
    except InputError:
        return None
    folder = Path(root) / source
    if source == IMAGES:
        parts = [(p.name, digests.tree(p, "*.jpg")) for p in sorted(folder.iterdir()) if p.is_dir()]
    else:
        parts = [(p.name, digests.file(p)) for p in sorted(folder.glob("*.mp4")) if p.is_file()]
    return hashlib.sha256("".join(f"{name}\0{digest}\n" for name, digest in parts).encode()).hexdigest()
