"""Read and validate a ROAD annotation file into :class:`RoadAnnotations`.

The file format is described in docs/road_format.md: per video a ``numf``, a
``split_ids`` list and a ``frames`` dict keyed by frame number strings; annotated frames
carry ``av_action_ids`` (the ego action) and ``annos`` (boxes with ids into the FULL label
lists, mapped to the reduced lists by name). Cutting the frames into sample windows is
:mod:`sglib.data.windows`.
"""

from __future__ import annotations

import json
import reprlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sglib.core.errors import InputError
from sglib.core.road_layout import ANNOTATION_FILE, frame_image_path

LABEL_TYPES = ("agent", "action", "loc")
EGO_TYPE = "av_action"
#: Box coordinates are normalised to [0, 1]; values up to this bound occur and are clamped.
BOX_VALUE_MAX = 1.01

_NUMBER_TYPES = (int, float)


@dataclass
class FrameTable:
    """One row per frame entry in the file; videos in sorted order, frames in numeric order."""

    video: np.ndarray  # int32 index into RoadAnnotations.videos
    frame: np.ndarray  # int32 frame number (1-based)
    annotated: np.ndarray  # bool, annotated > 0
    ego_action: np.ndarray  # int64 reduced av_action id, -1 if none maps or not annotated
    box_ptr: np.ndarray  # int64 CSR pointer (n_frames + 1) into BoxTable rows

    def __len__(self) -> int:
        return len(self.frame)


@dataclass
class BoxTable:
    """One row per box of an annotated frame, grouped by frame row (see FrameTable.box_ptr)."""

    box: np.ndarray  # float32 (M, 4) xmin, ymin, xmax, ymax clamped to [0, 1]
    agent: np.ndarray  # uint8 (M, len(agent_labels)) multi-hot over the reduced list
    action: np.ndarray  # uint8 (M, len(action_labels))
    loc: np.ndarray  # uint8 (M, len(loc_labels))
    box_id: list[str]
    tube_uid: list[str]

    def __len__(self) -> int:
        return len(self.box)


@dataclass
class RoadAnnotations:
    """A parsed and validated ROAD annotation file."""

    path: Path  # the JSON file
    root: Path  # its folder; rgb-images/ lives here
    labels: dict[str, list[str]]  # reduced lists: 'agent', 'action', 'loc', 'av_action'
    all_labels: dict[str, list[str]]  # full lists, same keys
    videos: list[str]  # sorted
    split_ids: dict[str, list[str]]  # video -> split names
    numf: dict[str, int]
    frames: FrameTable
    boxes: BoxTable
    dropped_ids: dict[str, list[int]]  # per LABEL_TYPES: full-list ids absent from the reduced list
    skipped_boxes: int  # bad boxes skipped under skip_bad_boxes=True

    def image_path(self, row: int) -> Path:
        """The :func:`frame_image_path` of FrameTable row ``row``."""
        return frame_image_path(self.root, self.videos[int(self.frames.video[row])], self.frames.frame[row])


class _Problem(Exception):
    """A defect found while parsing; the caller adds where it sits and raises InputError."""

    def __init__(self, reason: str, *, skippable: bool = False):
        super().__init__(reason)
        self.skippable = skippable  # a bad box that skip_bad_boxes may drop


def load_annotations(path_or_root, *, skip_bad_boxes: bool = False) -> RoadAnnotations:
    """Read a ROAD annotation JSON, given the file or the root folder holding it.

    Every defect raises :class:`InputError` naming the file (and video, frame and box);
    with ``skip_bad_boxes`` boxes with bad geometry or out-of-range ids are dropped and
    counted in ``skipped_boxes`` instead.
    """
    path = _annotation_file(path_or_root)
    data = _read_json(path)
    try:
        return _parse(path, data, skip_bad_boxes)
    except _Problem as problem:
        raise InputError(f"{path}: {problem}") from None


def _annotation_file(path_or_root) -> Path:
    path = Path(path_or_root).expanduser()
    if path.is_dir() and not path.name.endswith(".json"):
        path = path / ANNOTATION_FILE
    return path.resolve()


def _read_json(path: Path):
    if not path.exists():
        raise InputError(f"{path}: no such file")
    try:
        with path.open(encoding="utf-8") as handle:
            return json.load(handle)
    except OSError as error:
        raise InputError(f"{path}: cannot read: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        raise InputError(f"{path}: not JSON: not UTF-8 text ({error.reason} at byte {error.start})") from None
    except json.JSONDecodeError as error:
        raise InputError(f"{path}: not JSON: {error.msg} at line {error.lineno} column {error.colno}") from None


def _parse(path: Path, data, skip_bad_boxes: bool) -> RoadAnnotations:
    if not isinstance(data, dict):
        raise _Problem(f"not a ROAD annotation file: the top level is a {_json_type(data)}, not an object")
    labels, all_labels = {}, {}
    for label_type in LABEL_TYPES + (EGO_TYPE,):
        labels[label_type] = _label_list(data, f"{label_type}_labels")
        all_labels[label_type] = _label_list(data, f"all_{label_type}_labels")
    db = data.get("db")
    if not isinstance(db, dict):
        raise _Problem("not a ROAD annotation file: 'db' is missing or not an object")
    lookups = {t: _reduced_id_lookup(all_labels[t], labels[t]) for t in labels}
    parsed = _parse_videos(db, lookups, {t: len(labels[t]) for t in LABEL_TYPES}, skip_bad_boxes)
    return RoadAnnotations(
        path=path,
        root=path.parent,
        labels=labels,
        all_labels=all_labels,
        dropped_ids={t: [i for i, r in enumerate(lookups[t]) if r < 0] for t in LABEL_TYPES},
        **parsed,
    )


def _label_list(data: dict, key: str) -> list[str]:
    names = data.get(key)
    if not isinstance(names, list) or not all(isinstance(name, str) for name in names):
        raise _Problem(f"not a ROAD annotation file: '{key}' is missing or not a list of names")
    return names


def _reduced_id_lookup(all_names: list[str], names: list[str]) -> list[int]:
    """Full-list id -> reduced-list id, by name (docs/road_format.md); -1 where the name was dropped."""
    index = {name: i for i, name in reversed(list(enumerate(names)))}  # first index, as list.index
    return [index.get(name, -1) for name in all_names]


def _parse_videos(db: dict, lookups: dict[str, list[int]], sizes: dict[str, int], skip_bad_boxes: bool) -> dict:
    """The one pass over every frame and box of every video, filling flat Python lists."""
    videos = sorted(db)
    split_ids, numf = {}, {}
    frame_video, frame_number, frame_annotated, frame_ego, box_ptr = [], [], [], [], [0]
    coords, box_ids, tube_uids = [], [], []
    hot = {t: [] for t in LABEL_TYPES}  # flat positions box_row * n_classes + class
    box_lookups = [(f"{t}_ids", lookups[t], sizes[t], hot[t]) for t in LABEL_TYPES]
    ego_lookup = lookups[EGO_TYPE]
    skipped = 0
    for video_index, video in enumerate(videos):
        entry = db[video]
        split_ids[video], numf[video], frames = _video_fields(video, entry)
        for number, key in sorted((_frame_number(video, key), key) for key in frames):
            frame = frames[key]
            where = f"video {video}, frame {key}"
            if not isinstance(frame, dict):
                raise _Problem(f"{where}: the frame entry is not an object")
            annotated = frame.get("annotated")
            if type(annotated) is not int:
                raise _Problem(f"{where}: 'annotated' is missing or not an integer")
            frame_video.append(video_index)
            frame_number.append(number)
            frame_annotated.append(annotated > 0)
            if annotated <= 0:
                frame_ego.append(-1)
                box_ptr.append(len(coords))
                continue
            try:
                frame_ego.append(_ego_action(frame.get("av_action_ids", []), ego_lookup))
            except _Problem as problem:
                raise _Problem(f"{where}: {problem}") from None
            annos = frame.get("annos", {})  # an annotated frame without 'annos' has no agents
            if not isinstance(annos, dict):
                raise _Problem(f"{where}: 'annos' is not an object")
            for box_id, anno in annos.items():
                try:
                    box, mapped = _parse_box(anno, box_lookups)
                except _Problem as problem:
                    if skip_bad_boxes and problem.skippable:
                        skipped += 1
                        continue
                    raise _Problem(f"{where}, box {box_id}: {problem}") from None
                row = len(coords)
                coords.append(box)
                for (_, _, n_classes, positions), classes in zip(box_lookups, mapped):
                    for class_id in classes:
                        positions.append(row * n_classes + class_id)
                box_ids.append(box_id)
                tube_uids.append(str(anno.get("tube_uid", "")))
            box_ptr.append(len(coords))
    n_boxes = len(coords)
    frames_table = FrameTable(
        video=np.array(frame_video, dtype=np.int32),
        frame=np.array(frame_number, dtype=np.int32),
        annotated=np.array(frame_annotated, dtype=bool),
        ego_action=np.array(frame_ego, dtype=np.int64),
        box_ptr=np.array(box_ptr, dtype=np.int64),
    )
    boxes_table = BoxTable(
        box=np.array(coords, dtype=np.float32).reshape(n_boxes, 4),
        **{t: _multi_hot(hot[t], n_boxes, sizes[t]) for t in LABEL_TYPES},
        box_id=box_ids,
        tube_uid=tube_uids,
    )
    return dict(
        videos=videos, split_ids=split_ids, numf=numf, frames=frames_table, boxes=boxes_table, skipped_boxes=skipped
    )


def _video_fields(video: str, entry) -> tuple[list[str], int, dict]:
    if not isinstance(entry, dict):
        raise _Problem(f"video {video}: the entry is not an object")
    split = entry.get("split_ids")
    if not isinstance(split, list) or not all(isinstance(name, str) for name in split):
        raise _Problem(f"video {video}: 'split_ids' is missing or not a list of names")
    numf = entry.get("numf")
    if type(numf) is not int or numf < 0:
        raise _Problem(f"video {video}: 'numf' is missing or not a non-negative integer")
    frames = entry.get("frames")
    if not isinstance(frames, dict):
        raise _Problem(f"video {video}: 'frames' is missing or not an object")
    return split, numf, frames


def _frame_number(video: str, key: str) -> int:
    number = int(key) if key.isdecimal() and key.isascii() else 0
    if number < 1 or str(number) != key:
        raise _Problem(f"video {video}: frame key {key!r} is not a frame number (1, 2, ...)")
    return number


def _ego_action(ids, lookup: list[int]) -> int:
    """The first av_action id that maps by name to av_action_labels, or -1 (none, or no ids)."""
    if type(ids) is not list:
        raise _Problem("'av_action_ids' is not a list")
    ego = -1
    for i in ids:
        if type(i) is not int:
            raise _Problem(f"'av_action_ids' holds {reprlib.repr(i)}, not an integer id")
        if not 0 <= i < len(lookup):
            raise _Problem(f"av_action id {i} is outside all_av_action_labels (0..{len(lookup) - 1})")
        if ego < 0:
            ego = lookup[i]
    return ego


def _parse_box(anno, box_lookups) -> tuple[list[float], list[list[int]]]:
    """Validate one box; return clamped coordinates and the reduced ids of each label type."""
    if not isinstance(anno, dict):
        raise _Problem("the box entry is not an object")
    values = anno.get("box")
    if type(values) is not list or len(values) != 4:
        raise _Problem(f"'box' is {reprlib.repr(values)}, not 4 numbers", skippable=True)
    xmin, ymin, xmax, ymax = values
    if not (
        type(xmin) in _NUMBER_TYPES
        and type(ymin) in _NUMBER_TYPES
        and type(xmax) in _NUMBER_TYPES
        and type(ymax) in _NUMBER_TYPES
    ):
        raise _Problem(f"'box' is {reprlib.repr(values)}, not 4 numbers", skippable=True)
    if not (
        0.0 <= xmin <= BOX_VALUE_MAX
        and 0.0 <= ymin <= BOX_VALUE_MAX
        and 0.0 <= xmax <= BOX_VALUE_MAX
        and 0.0 <= ymax <= BOX_VALUE_MAX
    ):
        raise _Problem(f"box {values} has a value outside [0, {BOX_VALUE_MAX}]", skippable=True)
    box = [
        xmin if xmin < 1.0 else 1.0,
        ymin if ymin < 1.0 else 1.0,
        xmax if xmax < 1.0 else 1.0,
        ymax if ymax < 1.0 else 1.0,
    ]
    if box[0] >= box[2]:
        raise _Problem(f"box {values} has xmin >= xmax (after clamping to 1)", skippable=True)
    if box[1] >= box[3]:
        raise _Problem(f"box {values} has ymin >= ymax (after clamping to 1)", skippable=True)
    mapped = []
    for key, lookup, _, _ in box_lookups:
        ids = anno.get(key)
        if type(ids) is not list:
            raise _Problem(f"'{key}' is missing or not a list")
        classes = []
        for i in ids:
            if type(i) is not int:
                raise _Problem(f"'{key}' holds {reprlib.repr(i)}, not an integer id")
            if not 0 <= i < len(lookup):
                label_type = key[: -len("_ids")]
                raise _Problem(
                    f"{label_type} id {i} is outside all_{label_type}_labels (0..{len(lookup) - 1})", skippable=True
                )
            if lookup[i] >= 0:
                classes.append(lookup[i])
        mapped.append(classes)
    return box, mapped


def _multi_hot(positions: list[int], n_rows: int, n_classes: int) -> np.ndarray:
    hot = np.zeros(n_rows * n_classes, dtype=np.uint8)
    hot[np.array(positions, dtype=np.int64)] = 1
    return hot.reshape(n_rows, n_classes)


def _json_type(value) -> str:
    return {list: "list", str: "string", bool: "boolean", type(None): "null"}.get(type(value), "number")
