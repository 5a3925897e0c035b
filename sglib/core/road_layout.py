"""ROAD's folder layout on disk (docs/road_format.md), in one place for the one writer of it
(mini-ROAD, :mod:`sglib.synth`) and its readers (:mod:`sglib.data`): the annotation file, the
frames as JPEGs or videos, and the per-frame depth maps that mini-ROAD adds (and a user may)."""

from __future__ import annotations

from pathlib import Path

ANNOTATION_FILE = "road_trainval_v1.0.json"
IMAGES, VIDEOS, DEPTH_MAPS = "rgb-images", "videos", "depth"


def frame_stem(frame: int) -> str:
    """A frame's file name without suffix: its 1-based number in five digits (``00006``)."""
    return f"{int(frame):05d}"


def frame_image_path(root: Path | str, video: str, frame: int) -> Path:
    """The image of frame ``frame`` (1-based) of ``video``: ``<root>/rgb-images/<video>/NNNNN.jpg``."""
    return Path(root) / IMAGES / video / f"{frame_stem(frame)}.jpg"


def depth_map_path(root: Path | str, video: str, frame: int) -> Path:
    """The depth map (RID as a uint16 PNG) of one frame: ``<root>/depth/<video>/NNNNN.png``."""
    return Path(root) / DEPTH_MAPS / video / f"{frame_stem(frame)}.png"


def video_path(root: Path | str, video: str) -> Path:
    """The video of ``video``, as ROAD ships its frames: ``<root>/videos/<video>.mp4``."""
    return Path(root) / VIDEOS / f"{video}.mp4"
