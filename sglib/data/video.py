"""ROAD's frames where they are: ``rgb-images/<video>/NNNNN.jpg`` or, as ROAD ships them,
``videos/<video>.mp4`` decoded with OpenCV in order, frame ``k`` being the ``k``-th decoded
frame as ROAD's extraction numbers it (docs/road_format.md, "Frames from videos")."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from sglib.core.errors import InputError

IMAGES, VIDEOS = "rgb-images", "videos"


def video_path(root: Path | str, video: str) -> Path:
    """``<root>/videos/<video>.mp4``."""
    return Path(root) / VIDEOS / f"{video}.mp4"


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


def frames_digest(root: Path | str) -> str | None:
    """Content digest of the frames of the ROAD folder ``root`` where :func:`frame_source`
    finds them: each ``rgb-images/<video>/`` tree of JPEGs, or each ``videos/<video>.mp4``
    (each digest computed once per path, size and mtime, :mod:`sglib.core.fingerprint`).
    None where the folder holds neither: DPT's RIDs are a function of these bytes."""
    from sglib.core.fingerprint import file_digest, tree_digest

    try:
        source = frame_source(root)
    except InputError:
        return None
    folder = Path(root) / source
    if source == IMAGES:
        parts = [(p.name, tree_digest(p, "*.jpg")) for p in sorted(folder.iterdir()) if p.is_dir()]
    else:
        parts = [(p.name, file_digest(p)) for p in sorted(folder.glob("*.mp4")) if p.is_file()]
    return hashlib.sha256("".join(f"{name}\0{digest}\n" for name, digest in parts).encode()).hexdigest()
