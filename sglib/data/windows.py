"""Cut parsed ROAD annotations into the paper's sample windows and split them.

The windows follow the paper's Data Preprocessing: 5-fold downsampling, sequences of n = 5
frames, each labelled with the ego action of the next (kept) frame; pretraining uses an
80/20 split of the samples. The annotations come from :func:`sglib.data.road.load_annotations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sglib.core.errors import InputError
from sglib.data.road import EGO_TYPE, RoadAnnotations

SPLIT_MODES = ("random", "video")


@dataclass
class Windows:
    """Sample windows of T kept frames, each labelled with the next kept frame's ego action."""

    rows: np.ndarray  # int64 (S, T) FrameTable rows of the T frames of each window
    label_row: np.ndarray  # int64 (S,) FrameTable row of the label frame
    label: np.ndarray  # int64 (S,) reduced av_action id of the label frame
    video: np.ndarray  # int32 (S,) index into RoadAnnotations.videos
    downsample: int | None = None  # the make_windows parameters; None for a hand-built Windows
    stride: int | None = None

    def __len__(self) -> int:
        return len(self.label)

    @property
    def seq_len(self) -> int:
        return self.rows.shape[1]


def make_windows(ann: RoadAnnotations, *, downsample: int = 5, seq_len: int = 5, stride: int | None = None) -> Windows:
    """Cut every video into windows (Data Preprocessing: 5x downsampling, n = 5, next-frame label).

    Per video the kept frames are 1, 1+d, 1+2d, ... up to numf. Window k holds kept
    positions k*stride .. k*stride+n-1 and is labelled with the ego action of kept position
    k*stride+n. A window counts only if its n frames are present and annotated and the label
    frame is annotated with an av_action id that maps to av_action_labels.
    """
    stride = seq_len if stride is None else stride
    for name, value in (("downsample", downsample), ("seq_len", seq_len), ("stride", stride)):
        if type(value) is not int or value < 1:
            raise InputError(f"{name} must be a positive integer, got {value!r}")
    frames = ann.frames
    # Row -1 (a kept frame absent from the file) indexes the appended "not annotated" entry.
    annotated = np.append(frames.annotated, False)
    ego = np.append(frames.ego_action, -1)
    video_starts = np.searchsorted(frames.video, np.arange(len(ann.videos) + 1))
    all_rows = [np.zeros((0, seq_len), np.int64)]
    all_label_rows = [np.zeros(0, np.int64)]
    all_videos = [np.zeros(0, np.int32)]
    for video_index, video in enumerate(ann.videos):
        start, stop = video_starts[video_index], video_starts[video_index + 1]
        kept = _kept_rows(frames.frame[start:stop], start, ann.numf[video], downsample)
        first = np.arange(0, len(kept) - seq_len, stride)
        window_rows = kept[first[:, None] + np.arange(seq_len)]
        next_row = kept[first + seq_len]
        valid = annotated[window_rows].all(axis=1) & (ego[next_row] >= 0)
        all_rows.append(window_rows[valid])
        all_label_rows.append(next_row[valid])
        all_videos.append(np.full(int(valid.sum()), video_index, np.int32))
    label_row = np.concatenate(all_label_rows)
    return Windows(
        rows=np.concatenate(all_rows),
        label_row=label_row,
        label=frames.ego_action[label_row],
        video=np.concatenate(all_videos),
        downsample=downsample,
        stride=stride,
    )


def _kept_rows(numbers: np.ndarray, first_row: int, numf: int, downsample: int) -> np.ndarray:
    """FrameTable rows of one video's kept frames 1, 1+d, ... <= numf; -1 where a frame is absent.

    ``numbers`` are the video's frame numbers in row order, starting at row ``first_row``.
    """
    kept = np.arange(1, numf + 1, downsample)
    position = np.searchsorted(numbers, kept)
    present = np.append(numbers, 0)[position] == kept
    return np.where(present, first_row + position, -1).astype(np.int64)


def split_windows(
    ann: RoadAnnotations,
    windows: Windows,
    *,
    mode: str = "random",
    val_fraction: float = 0.2,
    seed: int = 0,
    train_split: str = "train_1",
    val_split: str = "val_1",
) -> tuple[np.ndarray, np.ndarray]:
    """Train and validation window indices, each sorted.

    ``random``: a seeded permutation over samples, the last ``val_fraction`` to validation
    (the paper's 80/20 split, Training and Network Specifications). ``video``: windows of
    videos whose split_ids contain ``train_split`` vs ``val_split`` (ROAD's own splits).
    """
    if mode == "random":
        if not 0.0 < val_fraction < 1.0:
            raise InputError(f"val_fraction must be between 0 and 1, got {val_fraction!r}")
        order = np.random.default_rng(seed).permutation(len(windows))
        n_val = int(round(len(windows) * val_fraction))
        return np.sort(order[n_val:]), np.sort(order[:n_val])
    if mode == "video":
        sides = []
        for split in (train_split, val_split):
            members = [i for i, video in enumerate(ann.videos) if split in ann.split_ids[video]]
            index = np.flatnonzero(np.isin(windows.video, members))
            if len(index) == 0:
                raise InputError(f"{ann.path}: no windows in videos of split {split!r}")
            sides.append(index)
        shared = np.intersect1d(*sides)
        if len(shared):
            video = ann.videos[int(windows.video[shared[0]])]
            raise InputError(f"{ann.path}: video {video} is in both {train_split!r} and {val_split!r}")
        return sides[0], sides[1]
    raise InputError(f"unknown split mode {mode!r}; choose one of {', '.join(SPLIT_MODES)}")


def summarize(ann: RoadAnnotations, windows: Windows) -> dict:
    """Counts of the file and its windows (``sglib data summary``), JSON-serialisable."""
    names = ann.labels[EGO_TYPE]
    annotated_ego = ann.frames.ego_action[ann.frames.ego_action >= 0]
    return {
        "path": str(ann.path),
        "videos": len(ann.videos),
        "frames": len(ann.frames),
        "annotated_frames": int(ann.frames.annotated.sum()),
        "boxes": len(ann.boxes),
        "skipped_boxes": ann.skipped_boxes,
        "dropped_ids": {t: list(ids) for t, ids in ann.dropped_ids.items()},
        "downsample": windows.downsample,
        "seq_len": windows.seq_len,
        "stride": windows.stride,
        "samples": len(windows),
        "label_counts": _counts_by_name(windows.label, names),
        "frame_label_counts": _counts_by_name(annotated_ego, names),
    }


def _counts_by_name(ids: np.ndarray, names: list[str]) -> dict[str, int]:
    counts = np.bincount(ids, minlength=len(names))
    return {name: int(count) for name, count in zip(names, counts)}
