"""Counterfactual scenes (docs/mini_road.md, "Counterfactual scenes"): sglib.synth.interventions and .counterfactual."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sglib.core.config import profile_config
from sglib.core.errors import InputError
from sglib.data.dataset import load_sequences
from sglib.synth import generate
from sglib.synth.build import plan
from sglib.synth.camera import observe
from sglib.synth.counterfactual import (
    UNDEFINED,
    build_counterfactuals,
    count_interventions,
    load_counterfactuals,
    splice,
    video_interventions,
)
from sglib.synth.interventions import (
    RULES,
    SAME,
    counterfactual_action,
    cue_owner,
    episode_type,
    observe_clip,
    plan_interventions,
)
from sglib.synth.params import FPS, MOV, MOVLFT, MOVRHT, OVTAK, STOP, TURLFT, TURRHT
from sglib.synth.world import World

EPISODES = [
    ({"kind": "junction", "stop": 120, "cause": "light"}, "stop_light", STOP, MOV),
    ({"kind": "junction", "stop": 120, "cause": "yield"}, "stop_yield", STOP, MOV),
    ({"kind": "lead", "stop": 150}, "stop_queue", STOP, MOV),
    ({"kind": "ped", "stop": 150}, "stop_zebra", STOP, MOV),
    ({"kind": "junction", "stop": 120, "cause": "light", "turn": "R", "turn_len": 80}, "stop_before_turn", STOP, None),
    ({"kind": "junction", "turn": "L", "turn_len": 80}, "turn", TURLFT, TURLFT),
    ({"kind": "junction", "turn": "R", "turn_len": 80}, "turn", TURRHT, TURRHT),
    ({"kind": "bypass", "first": "R", "len1": 40, "len2": 40}, "bypass", MOVRHT, MOV),
    ({"kind": "bypass", "first": "L", "len1": 40, "len2": 40}, "bypass", MOVLFT, MOV),
    ({"kind": "overtake", "len": 80}, "overtake", OVTAK, MOV),
]


def one_episode(episode: dict, seed: int = 0) -> World:
    return World(np.random.default_rng(seed), 60 * FPS, [episode], 9.0).simulate()


def owning_cue(world: World, action: int) -> int:
    """The cue whose interval owns the frames of ``action``."""
    owner = cue_owner(world)
    (k,) = np.unique(owner[world.label == action])
    return int(k)


@pytest.mark.parametrize("episode, kind, action, counterfactual", EPISODES)
def test_each_episode_type_has_its_rule(episode, kind, action, counterfactual):
    """Removing all causes: a stop is the cruise, a turn stays the route's turn, a stop before a turn is undefined."""
    world = one_episode(episode)
    owner = cue_owner(world)
    k = owning_cue(world, action)
    assert episode_type(world, world.cues[k]) == kind
    causes = world.cues[k][2]
    assert causes
    start, end, _ = world.cues[k]
    for t in range(start, end):
        want = MOV if world.label[t] == MOV else counterfactual
        assert counterfactual_action(world, owner, t, causes) == want
        some = causes[:-1] if len(causes) > 1 else []
        partial = world.label[t] if not some or want == world.label[t] else None
        assert counterfactual_action(world, owner, t, some) == partial
        assert counterfactual_action(world, owner, t, world.decoy_tracks) == world.label[t]
    assert RULES[kind] == (SAME if counterfactual == action else counterfactual)


class _Dropped(list):
    """A list that keeps nothing: the world's agent placements, skipped."""

    def append(self, item) -> None:
        pass


@pytest.mark.parametrize("episode", [e for e, *_ in EPISODES])
def test_the_ego_script_is_written_before_any_agent(episode):
    """The world's action and path do not read its agents: without any of them they are the same."""
    world = one_episode(episode)
    bare = World(np.random.default_rng(0), 60 * FPS, [episode], 9.0)
    bare.placements, bare._background = _Dropped(), lambda: None
    bare.simulate()
    assert not bare.tracks
    assert np.array_equal(bare.label, world.label) and np.array_equal(bare.s, world.s)


def test_the_script_without_the_cause_is_the_rule():
    """A junction the plan gives no cause has no stop; a turn without a stop is still the turn (cues of the road)."""
    assert not (one_episode({"kind": "junction", "stop": 0, "cause": None}).label != MOV).any()
    turn = one_episode({"kind": "junction", "turn": "L", "turn_len": 80, "stop": 0, "cause": None})
    assert (turn.label == TURLFT).sum() == 80 and not (turn.label == STOP).any()


@pytest.fixture(scope="module")
def smoke_videos():
    return [video_interventions(job) for job in plan("smoke", 0, 0)]


def test_decoys_and_background_change_nothing_and_causes_follow_the_rule(smoke_videos):
    kinds = set()
    for (world, *_), ivs in smoke_videos:
        for iv in ivs:
            kinds.add(iv.kind)
            assert iv.removed and iv.removed_boxes > 0
            if iv.kind != "causes":
                assert iv.action == iv.factual
                continue
            rule = RULES[iv.episode]
            want = MOV if iv.factual == MOV else (iv.factual if rule == SAME else rule)
            assert iv.action == want
    assert kinds == {"causes", "decoys", "background"}
    changed = [iv for _, ivs in smoke_videos for iv in ivs if iv.kind == "causes" and iv.action != iv.factual]
    assert {iv.episode for iv in changed} >= {"stop_zebra", "bypass", "overtake"}


def test_a_clip_without_removals_is_what_the_camera_sees(smoke_videos):
    (world, obs, *_), _ = smoke_videos[0]
    for lo in (0, 300, 1000):
        clip = observe_clip(world, lo, lo + 25)
        inside = (obs.frame >= lo) & (obs.frame < lo + 25)
        for name in ("track", "frame", "box", "z", "actions", "locs", "rid"):
            assert np.array_equal(getattr(clip, name), getattr(obs, name)[inside])


def test_removed_boxes_are_gone_and_what_they_hid_appears(smoke_videos):
    revealed = 0
    for (world, obs, _, _, _), ivs in smoke_videos:
        job = {"level": 0}
        for iv in ivs:
            cf = splice(world, obs, [iv], job)
            lo, hi = iv.frames[0], iv.label_frame
            before = {(t, i) for t, i in zip(obs.frame.tolist(), obs.track.tolist()) if lo <= t < hi}
            after = {(t, i) for t, i in zip(cf.frame.tolist(), cf.track.tolist()) if lo <= t < hi}
            assert not {i for _, i in after} & set(iv.removed)
            assert {(t, i) for t, i in before if i not in iv.removed} <= after  # nothing is hidden by a removal
            revealed += len(after - before)
            outside = (obs.frame < lo) | (obs.frame >= hi)
            assert np.array_equal(cf.box[(cf.frame < lo) | (cf.frame >= hi)], obs.box[outside])
    assert revealed > 0


def test_hidden_cues_stay_hidden_at_higher_levels():
    job = plan("smoke", 0, 2)[1]
    (world, obs, *_), ivs = video_interventions(job)
    full = observe(world)
    hidden = set(full.track.tolist()) - set(obs.track.tolist())
    assert hidden
    iv = next(iv for iv in ivs if iv.kind == "background")
    assert not hidden & set(splice(world, obs, [iv], job).track.tolist())


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    out = tmp_path_factory.mktemp("cf")
    factual = generate(out / "factual", profile="smoke", seed=0)
    return factual, build_counterfactuals("smoke", 0, 0, out / "cf", videos=[1], kinds=("causes", "decoys"))


def test_the_folder_loads_through_the_pipeline(folders, cache):
    """Outside the intervened windows the graphs are the factual build's; inside every one differs."""
    factual, cf = folders
    base = profile_config("smoke")
    f = load_sequences(base.override(data={"road_root": str(factual)}), cache)
    c = load_sequences(base.override(data={"road_root": str(cf["causes"])}), cache)

    def key(ds, i):
        return ds.ann.videos[int(ds.windows.video[i])], tuple(int(ds.ann.frames.frame[r]) for r in ds.windows.rows[i])

    index = {key(f, i): i for i in range(len(f))}
    entries = load_counterfactuals(cf["causes"])["windows"]
    intervened = {(e["video"], tuple(map(int, e["frames"]))) for e in entries}
    assert len(c) > len(intervened) > 0
    for i in range(len(c)):
        a, b = f.window(index[key(c, i)]), c.window(i)
        same = a.x.shape == b.x.shape and torch.equal(a.x, b.x) and torch.equal(a.proximity, b.proximity)
        assert int(a.y) == int(b.y)
        assert same != (key(c, i) in intervened)
    assert {e["action"] for e in entries} - {UNDEFINED} <= set(c.class_names)


def test_same_inputs_give_the_same_bytes(folders, tmp_path):
    _, cf = folders
    again = build_counterfactuals("smoke", 0, 0, tmp_path / "again", videos=[1], kinds=("decoys",))["decoys"]
    files = sorted(p.relative_to(cf["decoys"]) for p in cf["decoys"].rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    assert all((cf["decoys"] / p).read_bytes() == (again / p).read_bytes() for p in files)


def test_bad_requests_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="kinds"):
        build_counterfactuals("smoke", 0, 0, tmp_path / "x", kinds=("agents",))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("")
    with pytest.raises(InputError, match="not empty"):
        build_counterfactuals("smoke", 0, 0, tmp_path / "full")
    (world, obs, _, annotated, _), _ = video_interventions(plan("smoke", 0, 0)[0])
    with pytest.raises(InputError, match="overlap"):
        plan_interventions(world, obs, annotated, stride=2)


def test_the_test_split_holds_its_interventions_on_its_own_videos(tmp_path):
    """``split="test"`` intervenes on the test split's part drawn like training, never on a training video."""
    from sglib.synth.test_split import LIKE, plan_test

    folders = build_counterfactuals("smoke", 0, 0, tmp_path / "cf", kinds=("decoys",), split="test")
    names = {e["video"] for e in load_counterfactuals(folders["decoys"])["windows"]}
    test_videos = {job["video"] for job in plan_test("smoke", 0, 0) if LIKE in job["split_ids"]}
    assert names and names <= test_videos and not names & {job["video"] for job in plan("smoke", 0, 0)}
    with pytest.raises(InputError, match="unknown split"):
        count_interventions("smoke", 0, 0, split="validation")


@pytest.mark.parametrize("level", [0, 1, 2])
def test_the_paper_test_split_has_500_interventions_of_each_kind(level):
    """Issue 33: at least 500 interventions of each kind per level on the paper profile's test split, each
    with the world's counterfactual action (simulated, not rendered: seconds per level)."""
    counts = count_interventions("paper", 0, level, split="test")
    for kind in ("causes", "decoys", "background"):
        assert counts[kind]["interventions"] >= 500, (kind, counts[kind])
    assert counts["causes"]["outcome"].get("changed", 0) > 0
