"""mini-ROAD (sglib.synth) on the smoke profile: schema, determinism, files, depth, classes, causality.

The paper-profile check of ROAD's class shares is marked slow; run it by hand with
``pytest -m slow tests/test_synth.py``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from sglib.synth import build as synth
from sglib.data.depth import FileDepth
from sglib.data.rids import box_rids
from sglib.core.errors import InputError
from sglib.core.proximity import proximity_from_rid
from sglib.data.road import load_annotations
from sglib.data.windows import make_windows, summarize

AGENTS = ["Ped", "Car", "Cyc", "Mobike", "MedVeh", "LarVeh", "Bus", "EmVeh", "TL", "OthTL"]
ACTIONS = [
    "Red",
    "Amber",
    "Green",
    "MovAway",
    "MovTow",
    "Mov",
    "Brake",
    "Stop",
    "IncatLft",
    "IncatRht",
    "HazLit",
    "TurLft",
    "TurRht",
    "Ovtak",
    "Wait2X",
    "XingFmLft",
    "XingFmRht",
    "Xing",
    "PushObj",
]
LOCS = [
    "VehLane",
    "OutgoLane",
    "OutgoCycLane",
    "IncomLane",
    "IncomCycLane",
    "Pav",
    "LftPav",
    "RhtPav",
    "Jun",
    "xing",
    "BusStop",
    "parking",
]
AV = ["AV-Stop", "AV-Mov", "AV-TurRht", "AV-TurLft", "AV-MovRht", "AV-MovLft", "AV-Ovtak"]
TOP_KEYS = {
    "label_types",
    "agent_labels",
    "all_agent_labels",
    "action_labels",
    "all_action_labels",
    "loc_labels",
    "all_loc_labels",
    "duplex_labels",
    "all_duplex_labels",
    "triplet_labels",
    "all_triplet_labels",
    "av_action_labels",
    "all_av_action_labels",
    "all_input_labels",
    "duplex_childs",
    "triplet_childs",
    "db",
}
VIDEO_KEYS = {
    "split_ids",
    "numf",
    "frames",
    "frame_labels",
    "agent_tubes",
    "action_tubes",
    "loc_tubes",
    "duplex_tubes",
    "triplet_tubes",
    "av_action_tubes",
}
BOX_KEYS = {"box", "agent_ids", "action_ids", "loc_ids", "duplex_ids", "triplet_ids", "tube_uid"}
STOP, MOV = 0, 1


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return synth.generate(tmp_path_factory.mktemp("smoke") / "mini-road", profile="smoke", seed=0)


@pytest.fixture(scope="module")
def data(root) -> dict:
    return json.loads((root / synth.ANNOTATION_FILE).read_text())


@pytest.fixture(scope="module")
def ann(root):
    return load_annotations(root)


def annotated_frames(data):
    for video, entry in data["db"].items():
        for key, frame in entry["frames"].items():
            if frame["annotated"]:
                yield video, key, frame


# --- schema ------------------------------------------------------------------------------


def test_schema_keys(data):
    assert set(data) == TOP_KEYS
    assert data["label_types"] == ["agent", "action", "loc", "duplex", "triplet"]
    for entry in data["db"].values():
        assert set(entry) == VIDEO_KEYS
        assert list(entry["frames"]) == [str(f) for f in range(1, entry["numf"] + 1)]
        assert len(entry["frame_labels"]) == entry["numf"]
    for _, key, frame in annotated_frames(data):
        assert frame["rgb_image_id"] == frame["input_image_id"] == int(key)
        assert (frame["width"], frame["height"]) == (320, 240)
        for box in frame.get("annos", {}).values():
            assert set(box) == BOX_KEYS and len(box["agent_ids"]) == 1


def test_label_lists_follow_road(data):
    assert data["agent_labels"] == AGENTS and data["action_labels"] == ACTIONS
    assert data["loc_labels"] == LOCS and data["av_action_labels"] == AV
    assert (
        data["all_agent_labels"][4] == "SmalVeh"
        and data["all_agent_labels"][:4] + data["all_agent_labels"][5:] == AGENTS
    )
    full = data["all_action_labels"]
    assert len(full) == 22 and [a for a in full if a not in ACTIONS] == ["Rev", "MovRht", "MovLft"]
    assert data["all_loc_labels"][:12] == LOCS and len(data["all_loc_labels"]) > 12
    assert data["all_av_action_labels"][:7] == AV
    for kind, parts in (("duplex", (AGENTS, ACTIONS)), ("triplet", (AGENTS, ACTIONS, LOCS))):
        for name, child in zip(data[f"{kind}_labels"], data[f"{kind}_childs"]):
            assert name.split("-") == [lst[i] for lst, i in zip(parts, child)]


def test_ids_boxes_and_tubes_are_consistent(data):
    sizes = {t: len(data[f"all_{t}_labels"]) for t in ("agent", "action", "loc", "duplex", "triplet")}
    used = {t: set() for t in sizes}
    over = 0
    for video, key, frame in annotated_frames(data):
        assert 0 <= frame["av_action_ids"][0] < len(data["all_av_action_labels"])
        for box_id, box in frame.get("annos", {}).items():
            x0, y0, x1, y1 = box["box"]
            assert 0 <= x0 < x1 <= 1.01 and 0 <= y0 < y1 <= 1.01
            over += max(box["box"]) > 1.0
            for t in sizes:
                assert all(0 <= i < sizes[t] for i in box[f"{t}_ids"])
                used[t].update(box[f"{t}_ids"])
            tube = data["db"][video]["agent_tubes"][box["tube_uid"]]
            assert tube["annos"][key] == box_id and tube["label_id"] == box["agent_ids"][0]
    assert over > 0  # a few boxes reach past the edge, as in ROAD
    dropped = {
        t: {i for i, n in enumerate(data[f"all_{t}_labels"]) if n not in data[f"{t}_labels"]}
        for t in ("agent", "action", "loc")
    }
    assert dropped["action"] & used["action"], "ids that drop out of the reduced lists occur"
    assert not dropped["agent"] & used["agent"]  # SmalVeh is never used


def test_annotation_gaps_and_frames_without_agents(data):
    frames = [f for e in data["db"].values() for f in e["frames"].values()]
    unannotated = sum(not f["annotated"] for f in frames)
    assert 0 < unannotated < 0.1 * len(frames)
    assert any(f["annotated"] and "annos" not in f for f in frames)


def test_splits_are_road_style(data):
    splits = [entry["split_ids"] for entry in data["db"].values()]
    for ids in splits:
        assert [s.split("_")[1] for s in ids] == ["1", "2", "3"]
        assert all(s.split("_")[0] in ("train", "val") for s in ids)
    for k in (1, 2, 3):
        assert 0 < sum(f"val_{k}" in ids for ids in splits) < len(splits)


# --- determinism and the API ----------------------------------------------------------------


def test_ensure_dataset_caches_the_same_bytes(root, cache):
    cached = synth.ensure_dataset(cache, "smoke", 0)
    assert cached == cache.root / "mini-road" / f"smoke-seed0-v{synth.GENERATOR_VERSION}"
    assert (cached / synth.ANNOTATION_FILE).read_bytes() == (root / synth.ANNOTATION_FILE).read_bytes()
    stamp = (cached / synth.META_FILE).stat().st_mtime_ns
    assert synth.ensure_dataset(cache, "smoke", 0) == cached
    assert (cached / synth.META_FILE).stat().st_mtime_ns == stamp  # not rebuilt
    assert [p.name for p in cached.parent.iterdir()] == [cached.name]  # no temporary folder left


def test_another_seed_gives_another_dataset(root, tmp_path):
    other = synth.generate(tmp_path / "seed1", profile="smoke", seed=1)
    assert (other / synth.ANNOTATION_FILE).read_bytes() != (root / synth.ANNOTATION_FILE).read_bytes()


def test_bad_arguments_raise_input_error(tmp_path, cache):
    with pytest.raises(InputError, match="profile"):
        synth.generate(tmp_path / "x", profile="huge")
    with pytest.raises(InputError, match="seed"):
        synth.ensure_dataset(cache, "smoke", seed=-1)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(InputError, match="empty"):
        synth.generate(tmp_path / "full", profile="smoke")


def test_metadata(root):
    meta = json.loads((root / synth.META_FILE).read_text())
    assert (meta["profile"], meta["seed"], meta["version"]) == ("smoke", 0, synth.GENERATOR_VERSION)
    assert meta["build_seconds"] > 0
    assert meta["counts"]["annotated_frames"] == sum(meta["counts"]["ego_frames"].values())


# --- files ------------------------------------------------------------------------------------


def test_images_and_depth_exist_exactly_for_kept_frames(root, data):
    for video, entry in data["db"].items():
        kept = [f"{f:05d}" for f in range(1, entry["numf"] + 1, 5)]
        assert sorted(p.name for p in (root / "rgb-images" / video).iterdir()) == [k + ".jpg" for k in kept]
        assert sorted(p.name for p in (root / "depth" / video).iterdir()) == [k + ".png" for k in kept]


def test_depth_is_normalised_rid(root):
    pngs = sorted((root / "depth").glob("*/*.png"))
    image = cv2.imread(str(next((root / "rgb-images").glob("*/00001.jpg"))))
    assert image.shape == (240, 320, 3)
    for path in pngs[::7]:
        rid = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert rid.dtype == np.uint16 and rid.shape == (240, 320)
        assert rid.max() == 65535  # each frame normalised: its nearest point has RID 1
        assert (rid[0] == 0).any() and rid[-1].min() > 0  # sky far away, road near


def test_box_proximity_spreads_over_the_three_classes(ann):
    rid = box_rids(ann, np.unique(make_windows(ann).rows), FileDepth())
    proximity = proximity_from_rid(rid[~np.isnan(rid)])
    visible, near, collision = np.bincount(proximity, minlength=3) / len(proximity)
    assert visible > 0.5 and visible > near > 0.05 and 0.02 < collision < near


# --- classes -----------------------------------------------------------------------------------


def test_every_agent_and_ego_class_appears(data, ann):
    agents = {
        data["all_agent_labels"][b["agent_ids"][0]]
        for _, _, f in annotated_frames(data)
        for b in f.get("annos", {}).values()
    }
    assert agents == set(AGENTS)
    ego = {data["all_av_action_labels"][f["av_action_ids"][0]] for _, _, f in annotated_frames(data)}
    assert ego == set(AV)
    samples = summarize(ann, make_windows(ann, downsample=5, seq_len=5))["label_counts"]
    assert all(samples[name] > 0 for name in AV), samples


def test_reads_cleanly_through_road(ann):
    assert ann.skipped_boxes == 0
    assert len(ann.videos) == synth.PROFILES["smoke"].videos
    assert ann.dropped_ids["agent"] == [4]
    windows = make_windows(ann)
    assert 150 < len(windows) < 600  # a few hundred samples


# --- causality --------------------------------------------------------------------------------


def _frames_with(ann, mask: np.ndarray) -> np.ndarray:
    """Per FrameTable row: some box of the frame satisfies ``mask`` (over BoxTable rows)."""
    n = len(ann.frames.frame)
    out = np.zeros(n, bool)
    out[np.repeat(np.arange(n), np.diff(ann.frames.box_ptr))[mask]] = True
    return out


def _seen_before(ann, cue: np.ndarray, frames: int) -> np.ndarray:
    """Per frame row: the cue was in one of the ``frames`` frames before it (same video)."""
    counts = np.concatenate([[0], np.cumsum(cue)])
    rows = np.arange(len(cue))
    first = np.maximum(rows - frames, np.searchsorted(ann.frames.video, ann.frames.video, side="left"))
    return counts[rows] - counts[first] > 0


def _box(ann, kind: str, names: list[str]) -> np.ndarray:
    table = getattr(ann.boxes, kind)
    return table[:, [ann.labels[kind].index(n) for n in names]].any(axis=1)


def test_stops_are_caused_by_the_scene(ann):
    """A red/amber light, a braking or stopped lead vehicle or people on a zebra precede AV-Stop.

    Compared with AV-Mov frames that are not the approach to a stop (no stop in the next 6 s).
    """
    vehicle = _box(ann, "agent", ["Car", "MedVeh", "LarVeh", "Bus", "Mobike", "EmVeh", "Cyc"])
    cue = (
        (_box(ann, "agent", ["TL"]) & _box(ann, "action", ["Red", "Amber"]))
        | (vehicle & _box(ann, "action", ["Brake", "Stop"]) & _box(ann, "loc", ["VehLane"]))
        | (_box(ann, "action", ["XingFmLft", "XingFmRht"]) & _box(ann, "loc", ["xing"]))
    )
    before = _seen_before(ann, _frames_with(ann, cue), frames=36)
    ego = ann.frames.ego_action
    stops = np.concatenate([[0], np.cumsum(ego == STOP)])
    rows = np.arange(len(ego))
    stop_ahead = stops[np.minimum(rows + 73, len(ego))] - stops[rows + 1] > 0
    stop_rate, mov_rate = before[ego == STOP].mean(), before[(ego == MOV) & ~stop_ahead].mean()
    assert stop_rate > 0.3 and stop_rate > 2 * mov_rate, (stop_rate, mov_rate)
    previous = np.concatenate([[-1], ego[:-1]])
    onsets = (ego == STOP) & (previous == MOV)
    assert before[onsets].mean() > 2 * mov_rate


def test_going_round_is_caused_by_a_stopped_vehicle_ahead(ann):
    """Every AV-MovRht / AV-MovLft manoeuvre follows a hazard-lit or stopped vehicle ahead."""
    vehicle = _box(ann, "agent", ["Car", "MedVeh", "LarVeh", "Bus"])
    cue = vehicle & (
        _box(ann, "action", ["HazLit"]) | (_box(ann, "action", ["Stop"]) & _box(ann, "loc", ["VehLane", "BusStop"]))
    )
    before = _seen_before(ann, _frames_with(ann, cue), frames=5 * 12)
    ego = ann.frames.ego_action
    previous = np.concatenate([[-1], ego[:-1]])
    first_moves = np.flatnonzero(np.isin(ego, [4, 5]) & (previous == MOV))
    assert len(first_moves) and before[first_moves].mean() > 0.7
    assert before[ego == MOV].mean() < 0.4


# --- the paper profile (slow, by hand) ------------------------------------------------------------

ROAD_TRAINVAL = dict(zip(AV, (24511, 69427, 3102, 3349, 390, 495, 506)))


@pytest.mark.slow
def test_paper_profile_matches_road_class_shares(tmp_path):
    start = time.perf_counter()
    root = synth.generate(tmp_path / "paper", profile="paper", seed=0)
    seconds = time.perf_counter() - start
    ann = load_annotations(root)
    summary = summarize(ann, make_windows(ann, downsample=5, seq_len=5))
    total = sum(ROAD_TRAINVAL.values())
    report = {
        "build_seconds": round(seconds, 1),
        "annotated_frames": summary["annotated_frames"],
        "boxes": summary["boxes"],
        "samples": summary["samples"],
    }
    for what in ("frame_label_counts", "label_counts"):
        counts = summary[what]
        n = sum(counts.values())
        report[what] = {
            name: (counts[name], round(counts[name] / n / (ROAD_TRAINVAL[name] / total) - 1, 3)) for name in AV
        }
    print(json.dumps(report, indent=1))
    assert seconds < 120
    assert 90_000 < summary["annotated_frames"] < 110_000 and 3_500 < summary["samples"] < 5_000
    assert all(abs(rel) <= 0.3 for _, rel in report["frame_label_counts"].values())
    assert all(count > 0 and abs(rel) <= 0.3 for count, rel in report["label_counts"].values())


def _bus_ahead(gap: float):
    """A 60 s world with a bus standing ``gap`` m ahead of the ego over frames 100-104."""
    from sglib.synth.camera import BODY
    from sglib.synth.params import FPS
    from sglib.synth.world import Track, World

    world = World(np.random.default_rng(0), 60 * FPS, [{"kind": "lead", "stop": 150}], 9.0).simulate()
    ahead = world.s[100:105] + gap + BODY["Bus"][1] / 2
    world.tracks.append(Track("Bus", 100, ahead, world.lat[100:105].astype(float)))
    return world


def test_an_agent_filling_the_whole_image_is_not_annotated_and_the_depth_map_keeps_the_road(monkeypatch):
    from sglib.synth import camera
    from sglib.synth.render import render_frame

    near, far = _bus_ahead(1.5), _bus_ahead(2.0)
    bus = len(near.tracks) - 1
    seen_far = camera.observe(far)
    assert (seen_far.track == bus).sum() == 5  # 2 m ahead it is a box inside the image
    with monkeypatch.context() as patch:  # the rule, and nothing else, drops the bus 1.5 m ahead
        patch.setattr(camera, "_fills_view", lambda box: np.zeros(len(box), dtype=bool))
        filling = camera.observe(near)
    assert (filling.box[filling.track == bus] == [0, 0, camera.WIDTH, camera.HEIGHT]).all()
    seen = camera.observe(near)
    assert not (seen.track == bus).any()
    _, rid = render_frame(near, seen, np.flatnonzero(seen.frame == 102), 102)
    assert rid.min() < rid.max()
