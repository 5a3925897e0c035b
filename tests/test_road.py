"""sglib.data.road, sglib.data.windows and ``sglib data summary`` on the hand-made fixture
(fixtures/road_mini/README.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sglib.cli import main
from sglib.core.errors import InputError
from sglib.data.road import load_annotations
from sglib.data.windows import make_windows, split_windows, summarize

ROOT = Path(__file__).parent / "fixtures" / "road_mini"
FIXTURE = ROOT / "road_trainval_v1.0.json"
A = "2014-06-25-16-45-34_stereo_centre_02"
B = "2014-11-14-16-34-33_stereo_centre_06"
C = "2015-02-03-08-45-10_stereo_centre_02"
AV_NAMES = ["AV-Stop", "AV-Mov", "AV-TurRht", "AV-TurLft", "AV-MovRht", "AV-MovLft", "AV-Ovtak"]
STOP, MOV, TURRHT, OVTAK = 0, 1, 2, 6


@pytest.fixture(scope="module")
def ann():
    return load_annotations(ROOT)


def row_of(ann, video: str, frame: int) -> int:
    rows = np.flatnonzero((ann.frames.video == ann.videos.index(video)) & (ann.frames.frame == frame))
    assert len(rows) == 1, (video, frame)
    return int(rows[0])


def boxes_of(ann, video: str, frame: int) -> list[str]:
    row = row_of(ann, video, frame)
    return ann.boxes.box_id[ann.frames.box_ptr[row] : ann.frames.box_ptr[row + 1]]


def box_row(ann, box_id: str) -> int:
    return ann.boxes.box_id.index(box_id)


def window_frames(ann, windows) -> list[list[int]]:
    return ann.frames.frame[windows.rows].tolist()


# --- reading -----------------------------------------------------------------------------


def test_accepts_root_folder_or_json_path(ann):
    by_path = load_annotations(FIXTURE)
    assert ann.path == by_path.path == FIXTURE.resolve()
    assert ann.root == FIXTURE.resolve().parent
    assert by_path.boxes.box_id == ann.boxes.box_id


def test_label_lists_and_dropped_ids(ann):
    sizes = {t: len(names) for t, names in ann.labels.items()}
    assert sizes == {"agent": 10, "action": 19, "loc": 12, "av_action": 7}
    full_sizes = {t: len(names) for t, names in ann.all_labels.items()}
    assert full_sizes == {"agent": 11, "action": 22, "loc": 14, "av_action": 8}
    assert ann.labels["av_action"] == AV_NAMES
    assert ann.dropped_ids == {"agent": [4], "action": [6, 14, 15], "loc": [12, 13]}


def test_videos_sorted_with_split_ids_and_numf(ann):
    assert ann.videos == [A, B, C]  # the file lists them C, A, B
    assert ann.split_ids == {
        A: ["train_1", "train_2", "val_3"],
        B: ["train_1", "val_2", "train_3"],
        C: ["val_1", "train_2", "train_3"],
    }
    assert ann.numf == {A: 60, B: 60, C: 55}


def test_frame_table_rows_in_numeric_order(ann):
    frames = ann.frames
    assert len(frames) == 174
    assert frames.video.dtype == np.int32 and frames.frame.dtype == np.int32
    assert frames.annotated.dtype == bool and frames.ego_action.dtype == np.int64
    assert frames.box_ptr.dtype == np.int64 and len(frames.box_ptr) == 175
    assert np.bincount(frames.video).tolist() == [60, 59, 55]
    assert frames.frame[frames.video == 1].tolist() == [n for n in range(1, 61) if n != 16]  # written '1','10',..
    assert int(frames.annotated.sum()) == 167
    not_annotated = frames.frame[(frames.video == 2) & ~frames.annotated].tolist()
    assert not_annotated == [2, 3, 31, 52, 53, 54, 55]


def test_ego_action_is_first_id_that_maps(ann):
    ego = ann.frames.ego_action
    assert ego[row_of(ann, A, 25)] == MOV
    assert ego[row_of(ann, A, 26)] == TURRHT  # av_action_ids [7, 2]; frame_labels says 0, unused
    assert ego[row_of(ann, B, 51)] == -1  # [7] only
    assert ego[row_of(ann, B, 40)] == OVTAK
    assert ego[row_of(ann, C, 31)] == -1  # not annotated
    assert np.all(ego[~ann.frames.annotated] == -1)


def test_annotated_frame_without_av_action_ids_has_no_ego_action(tmp_path):
    data = fixture_data()
    del data["db"][A]["frames"]["26"]["av_action_ids"]
    ann = load_annotations(write_json(tmp_path, data))
    assert ann.frames.ego_action[row_of(ann, A, 26)] == -1
    assert ann.frames.annotated[row_of(ann, A, 26)]
    assert window_frames(ann, make_windows(ann)) == [[26, 31, 36, 41, 46], [1, 6, 11, 16, 21]]


def test_boxes_grouped_by_frame(ann):
    assert ann.boxes.box_id == [
        "A01b1",
        "A06b1",
        "A06b2",
        "A11b1",
        "A21b1",
        "A21b2",
        "B02b1",
        "B06b1",
        "B51b1",
        "C01b1",
        "C26b1",
    ]
    assert boxes_of(ann, A, 6) == ["A06b1", "A06b2"]
    assert boxes_of(ann, A, 16) == [] and ann.frames.annotated[row_of(ann, A, 16)]  # no 'annos' key
    assert boxes_of(ann, C, 31) == []  # annotated 0: its 'annos' box is ignored
    assert ann.frames.box_ptr[-1] == len(ann.boxes) == 11
    assert np.all(np.diff(ann.frames.box_ptr) >= 0)
    assert ann.boxes.tube_uid[box_row(ann, "A06b1")] == "tA-car"


def test_box_coordinates_clamped(ann):
    box = ann.boxes.box
    assert box.dtype == np.float32 and box.shape == (11, 4)
    np.testing.assert_array_equal(box[box_row(ann, "A11b1")], np.float32([0.9, 0.5, 1.0, 1.0]))  # 1.01, 1.005
    np.testing.assert_array_equal(box[box_row(ann, "B06b1")], np.float32([0.05, 0.2, 0.45, 0.8]))
    assert box.min() >= 0 and box.max() <= 1


@pytest.mark.parametrize(
    "box_id, agent, action, loc",
    [
        ("A01b1", [1], [3], [0]),
        ("A06b2", [0], [14, 15], [5, 8]),  # multi-label action and location
        ("A11b1", [6], [7], [3]),  # Bus full 7 -> 6; Stop full 8 -> 7, MovRht dropped
        ("A21b1", [], [], []),  # SmalVeh, Rev, MovLft, TailLocA: all dropped, still a box
        ("A21b2", [8], [0], []),  # TL full 9 -> 8; empty loc_ids
        ("B06b1", [5], [4, 6, 8], [3]),  # LarVeh full 6 -> 5; three actions
        ("C01b1", [7], [10], [1]),  # EmVeh full 8 -> 7; HazLit full 11 -> 10
        ("C26b1", [9], [2], []),
    ],
)
def test_label_ids_mapped_by_name(ann, box_id, agent, action, loc):
    row = box_row(ann, box_id)
    for table, expected, width in (
        (ann.boxes.agent, agent, 10),
        (ann.boxes.action, action, 19),
        (ann.boxes.loc, loc, 12),
    ):
        assert table.dtype == np.uint8 and table.shape == (11, width)
        assert np.flatnonzero(table[row]).tolist() == expected
        assert set(table[row].tolist()) <= {0, 1}


def test_image_path(ann):
    assert ann.image_path(row_of(ann, B, 17)) == FIXTURE.resolve().parent / "rgb-images" / B / "00017.jpg"


# --- windows and splits ------------------------------------------------------------------


def test_default_windows(ann):
    windows = make_windows(ann)
    assert len(windows) == 3 and windows.seq_len == 5 and windows.stride == 5 and windows.downsample == 5
    assert window_frames(ann, windows) == [[1, 6, 11, 16, 21], [26, 31, 36, 41, 46], [1, 6, 11, 16, 21]]
    assert windows.video.tolist() == [0, 0, 2]
    assert windows.label.tolist() == [TURRHT, MOV, STOP]
    assert ann.frames.frame[windows.label_row].tolist() == [26, 51, 26]
    assert windows.rows.dtype == windows.label_row.dtype == windows.label.dtype == np.int64
    assert windows.video.dtype == np.int32


def test_stride_one_windows(ann):
    windows = make_windows(ann, stride=1)
    assert np.bincount(windows.video).tolist() == [7, 2, 1]
    assert window_frames(ann, windows)[7:9] == [[21, 26, 31, 36, 41], [31, 36, 41, 46, 51]]  # B around frame 16
    assert windows.label.tolist() == [TURRHT] * 4 + [MOV] * 3 + [OVTAK] * 2 + [STOP]


def test_absent_frame_breaks_windows_holding_it_and_labelled_by_it(ann):
    windows = make_windows(ann, downsample=1)  # 11 grid windows per A and B, 10 in C
    assert np.bincount(windows.video).tolist() == [11, 8, 7]
    b_windows = window_frames(ann, windows)[11:19]
    assert [w[0] for w in b_windows] == [1, 6, 21, 26, 31, 36, 41, 51]  # no 11 (label 16), 16, 46 (label 51)


def test_windows_other_lengths(ann):
    windows = make_windows(ann, downsample=10, seq_len=2)  # kept 1, 11, ..., 51; C's [21, 31] holds frame 31
    assert window_frames(ann, windows) == [[1, 11], [21, 31], [1, 11], [21, 31], [1, 11]]
    assert ann.frames.frame[windows.label_row].tolist() == [21, 41, 21, 41, 21]
    assert windows.label.tolist() == [MOV, TURRHT, STOP, OVTAK, STOP]
    assert windows.video.tolist() == [0, 0, 1, 1, 2]


@pytest.mark.parametrize("kwargs", [dict(downsample=0), dict(seq_len=0), dict(stride=-1), dict(seq_len=2.5)])
def test_window_parameters_checked(ann, kwargs):
    with pytest.raises(InputError, match="must be a positive integer"):
        make_windows(ann, **kwargs)


def test_random_split_is_seeded_80_20(ann):
    windows = make_windows(ann, downsample=1)
    train, val = split_windows(ann, windows, seed=3)
    assert len(train) == 21 and len(val) == 5
    assert sorted(np.concatenate([train, val]).tolist()) == list(range(26))
    assert train.tolist() == sorted(train.tolist()) and val.tolist() == sorted(val.tolist())
    again = split_windows(ann, windows, seed=3)
    assert train.tolist() == again[0].tolist() and val.tolist() == again[1].tolist()
    assert val.tolist() != split_windows(ann, windows, seed=4)[1].tolist()


def test_video_split_uses_split_ids(ann):
    windows = make_windows(ann)
    train, val = split_windows(ann, windows, mode="video")
    assert train.tolist() == [0, 1] and val.tolist() == [2]
    train, val = split_windows(ann, windows, mode="video", train_split="train_3", val_split="val_3")
    assert train.tolist() == [2] and val.tolist() == [0, 1]


def test_video_split_with_an_empty_side_fails(ann):
    with pytest.raises(InputError, match="no windows in videos of split 'val_2'"):
        split_windows(ann, make_windows(ann), mode="video", train_split="train_2", val_split="val_2")


def test_split_arguments_checked(ann):
    windows = make_windows(ann)
    with pytest.raises(InputError, match="unknown split mode 'by_day'"):
        split_windows(ann, windows, mode="by_day")
    with pytest.raises(InputError, match="val_fraction"):
        split_windows(ann, windows, val_fraction=1.0)


EXPECTED_SUMMARY = {
    "path": str(FIXTURE.resolve()),
    "videos": 3,
    "frames": 174,
    "annotated_frames": 167,
    "boxes": 11,
    "skipped_boxes": 0,
    "dropped_ids": {"agent": [4], "action": [6, 14, 15], "loc": [12, 13]},
    "downsample": 5,
    "seq_len": 5,
    "stride": 5,
    "samples": 3,
    "label_counts": {
        "AV-Stop": 1,
        "AV-Mov": 1,
        "AV-TurRht": 1,
        "AV-TurLft": 0,
        "AV-MovRht": 0,
        "AV-MovLft": 0,
        "AV-Ovtak": 0,
    },
    "frame_label_counts": {
        "AV-Stop": 86,
        "AV-Mov": 40,
        "AV-TurRht": 20,
        "AV-TurLft": 0,
        "AV-MovRht": 0,
        "AV-MovLft": 0,
        "AV-Ovtak": 20,
    },
}


def test_summary(ann):
    summary = summarize(ann, make_windows(ann))
    assert summary == EXPECTED_SUMMARY
    assert list(summary["label_counts"]) == AV_NAMES


# --- bad input ---------------------------------------------------------------------------


def fixture_data() -> dict:
    return json.loads(FIXTURE.read_text())


def write_json(tmp_path: Path, data) -> Path:
    path = tmp_path / "road_trainval_v1.0.json"
    path.write_text(json.dumps(data))
    return path


def edited(edit):
    """A case writer: the fixture with ``edit(data)`` applied."""

    def write(tmp_path: Path) -> Path:
        data = fixture_data()
        edit(data)
        return write_json(tmp_path, data)

    return write


def text_file(content: bytes):
    """A case writer: a file holding ``content``."""

    def write(tmp_path: Path) -> Path:
        path = tmp_path / "road_trainval_v1.0.json"
        path.write_bytes(content)
        return path

    return write


def missing_file(tmp_path: Path) -> Path:
    return tmp_path / "elsewhere" / "road.json"


def root_without_file(tmp_path: Path) -> Path:
    return tmp_path  # load_annotations looks for tmp_path/road_trainval_v1.0.json


def directory_as_file(tmp_path: Path) -> Path:
    (tmp_path / "road_trainval_v1.0.json").mkdir()
    return tmp_path


def delete(*keys):
    """A case writer: the fixture without the entry at the key path ``keys``."""

    def edit(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]

    return edited(edit)


def assign(*keys_and_value):
    """A case writer: the fixture with the entry at the key path set to the last argument."""
    *keys, value = keys_and_value

    def edit(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return edited(edit)


A06B2 = ("db", A, "frames", "6", "annos", "A06b2")  # the Ped box with two actions and two locations
WHERE_A6 = f"video {A}, frame 6, box A06b2"

# (case id, writer, fragments the message must hold besides the file path)
FILE_CASES = [
    ("missing-file", missing_file, ["no such file"]),
    ("missing-in-root", root_without_file, ["road_trainval_v1.0.json: no such file"]),
    ("directory", directory_as_file, ["cannot read"]),
    ("not-json", text_file(b'{"db": {'), ["not JSON", "line 1"]),
    ("not-utf8", text_file(b"\xff\xfe{}"), ["not JSON"]),
    ("top-level-list", text_file(b"[1, 2]"), ["not a ROAD annotation file", "list"]),
    ("no-db", delete("db"), ["'db'"]),
    ("missing-label-list", delete("action_labels"), ["'action_labels'"]),
    ("label-list-not-names", assign("all_loc_labels", "VehLane"), ["'all_loc_labels'"]),
    ("numf-not-int", assign("db", B, "numf", "60"), [f"video {B}", "'numf'"]),
    ("no-split-ids", delete("db", C, "split_ids"), [f"video {C}", "'split_ids'"]),
    ("frame-key-not-number", assign("db", B, "frames", "x7", {"annotated": 0}), [f"video {B}", "'x7'"]),
    ("annotated-missing", delete("db", A, "frames", "5", "annotated"), [f"video {A}, frame 5", "'annotated'"]),
    ("annos-not-object", assign("db", A, "frames", "5", "annos", []), [f"video {A}, frame 5", "'annos'"]),
    (
        "av-action-id-too-large",
        assign("db", A, "frames", "26", "av_action_ids", [8]),
        [f"video {A}, frame 26", "av_action id 8", "0..7"],
    ),
    (
        "av-action-ids-not-list",
        assign("db", A, "frames", "26", "av_action_ids", 2),
        [f"video {A}, frame 26", "'av_action_ids'"],
    ),
]

# (case id, writer, fragments, skippable under skip_bad_boxes)
BOX_CASES = [
    ("xmin-ge-xmax", assign(*A06B2, "box", [0.2, 0.3, 0.1, 0.7]), ["xmin >= xmax"], True),
    ("ymin-ge-ymax", assign(*A06B2, "box", [0.1, 0.7, 0.15, 0.7]), ["ymin >= ymax"], True),
    ("degenerate-after-clamp", assign(*A06B2, "box", [1.005, 0.3, 1.01, 0.7]), ["xmin >= xmax"], True),
    ("value-above-1.01", assign(*A06B2, "box", [0.1, 0.3, 1.02, 0.7]), ["outside [0, 1.01]"], True),
    ("negative-value", assign(*A06B2, "box", [-0.01, 0.3, 0.15, 0.7]), ["outside [0, 1.01]"], True),
    ("three-numbers", assign(*A06B2, "box", [0.1, 0.3, 0.15]), ["not 4 numbers"], True),
    ("text-value", assign(*A06B2, "box", [0.1, "0.3", 0.15, 0.7]), ["not 4 numbers"], True),
    ("no-box", delete(*A06B2, "box"), ["not 4 numbers"], True),
    ("agent-id-too-large", assign(*A06B2, "agent_ids", [11]), ["agent id 11", "0..10"], True),
    ("action-id-negative", assign(*A06B2, "action_ids", [17, -1]), ["action id -1"], True),
    ("loc-id-too-large", assign(*A06B2, "loc_ids", [14]), ["loc id 14", "0..13"], True),
    ("id-is-text", assign(*A06B2, "agent_ids", ["0"]), ["'agent_ids'", "not an integer"], False),
    ("id-is-float", assign(*A06B2, "action_ids", [17.0]), ["'action_ids'", "not an integer"], False),
    ("ids-not-list", assign(*A06B2, "loc_ids", 5), ["'loc_ids'", "not a list"], False),
    ("ids-missing", delete(*A06B2, "agent_ids"), ["'agent_ids'", "missing"], False),
    ("box-not-object", assign(*A06B2, [0.1, 0.3, 0.15, 0.7]), ["not an object"], False),
]

ALL_CASES = [(name, write, fragments) for name, write, fragments in FILE_CASES] + [
    (name, write, [WHERE_A6] + fragments) for name, write, fragments, _ in BOX_CASES
]


def named_file(argument: Path) -> str:
    """The file an error message must name: the argument, or the JSON inside a root folder."""
    path = argument.resolve()
    return str(path if path.suffix == ".json" else path / "road_trainval_v1.0.json")


@pytest.mark.parametrize("write, fragments", [case[1:] for case in ALL_CASES], ids=[case[0] for case in ALL_CASES])
def test_bad_input_raises_one_line_input_error(tmp_path, write, fragments):
    path = write(tmp_path)
    with pytest.raises(InputError) as raised:
        load_annotations(path)
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(named_file(path) + ": ")
    for fragment in fragments:
        assert fragment in message


@pytest.mark.parametrize("write, fragments", [case[1:] for case in ALL_CASES], ids=[case[0] for case in ALL_CASES])
def test_cli_reports_bad_input_on_one_line(tmp_path, capsys, write, fragments):
    path = write(tmp_path)
    assert main(["data", "summary", "--road-root", str(path), "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1
    assert err.startswith(f"sglib: error: {named_file(path)}: ")
    assert all(fragment in err for fragment in fragments)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path):
    path = write_json(tmp_path, fixture_data())
    path.chmod(0)
    with pytest.raises(InputError, match="cannot read"):
        load_annotations(path)


def test_read_failure_is_reported(tmp_path, monkeypatch):
    path = write_json(tmp_path, fixture_data())

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "open", refuse)
    with pytest.raises(InputError, match=r"road_trainval_v1.0.json: cannot read: Permission denied$"):
        load_annotations(path)


SKIPPABLE = [(name, write) for name, write, _, skippable in BOX_CASES if skippable]
NOT_SKIPPABLE = [(name, write) for name, write, _, skippable in BOX_CASES if not skippable]


@pytest.mark.parametrize("write", [w for _, w in SKIPPABLE], ids=[n for n, _ in SKIPPABLE])
def test_skip_bad_boxes_drops_and_counts(tmp_path, write):
    ann = load_annotations(write(tmp_path), skip_bad_boxes=True)
    assert ann.skipped_boxes == 1
    assert len(ann.boxes) == 10 and "A06b2" not in ann.boxes.box_id
    assert boxes_of(ann, A, 6) == ["A06b1"]
    assert ann.boxes.agent.shape == (10, 10)
    assert np.flatnonzero(ann.boxes.action[box_row(ann, "A11b1")]).tolist() == [7]


@pytest.mark.parametrize("write", [w for _, w in NOT_SKIPPABLE], ids=[n for n, _ in NOT_SKIPPABLE])
def test_skip_bad_boxes_still_rejects_malformed_fields(tmp_path, write):
    with pytest.raises(InputError, match="box A06b2"):
        load_annotations(write(tmp_path), skip_bad_boxes=True)


# --- command line ------------------------------------------------------------------------


def test_cli_summary_json(capsys):
    assert main(["data", "summary", "--road-root", str(ROOT), "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert json.loads(out) == EXPECTED_SUMMARY


def test_cli_summary_options(tmp_path, capsys):
    bad = assign(*A06B2, "box", [0.2, 0.3, 0.1, 0.7])(tmp_path)
    argv = [
        "data",
        "summary",
        "--road-root",
        str(bad),
        "--downsample",
        "5",
        "--seq-len",
        "5",
        "--stride",
        "1",
        "--skip-bad-boxes",
        "--json",
    ]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["samples"], summary["stride"], summary["skipped_boxes"], summary["boxes"]) == (10, 1, 1, 10)


def test_cli_summary_text(capsys):
    assert main(["data", "summary", "--road-root", str(FIXTURE)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "samples: 3" in lines and "boxes: 11" in lines


def test_cli_bad_parameter_and_usage(capsys):
    assert main(["data", "summary", "--road-root", str(ROOT), "--downsample", "0"]) == 2
    err = capsys.readouterr().err
    assert err == "sglib data summary: error: argument --downsample: must be a positive integer, got 0\n"
    assert main(["data", "summary"]) == 2  # argparse usage error: --road-root is required
    assert "--road-root" in capsys.readouterr().err


def test_python_dash_m(tmp_path):
    run = [sys.executable, "-m", "sglib", "data", "summary", "--json", "--road-root"]
    repo = Path(__file__).resolve().parents[1]
    done = subprocess.run(run + [str(ROOT)], capture_output=True, text=True, check=False, cwd=repo)
    assert done.returncode == 0 and json.loads(done.stdout)["samples"] == 3
    done = subprocess.run(run + [str(tmp_path / "absent.json")], capture_output=True, text=True, check=False, cwd=repo)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == f"sglib: error: {(tmp_path / 'absent.json').resolve()}: no such file\n"
