"""mini-ROAD's ground-truth causes (sglib.synth.causes): hand-built episodes, the smoke sidecar, the reader.

Hand-built worlds hold one episode each, so the agents that cause it are known without the
recorder: the lights at its stop line, the vehicle standing ahead of the ego, the zebra's
pedestrians, the obstacle beside the ego's lane, the slow vehicle ahead.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sglib.core.errors import InputError
from sglib.synth import build as synth
from sglib.synth.camera import observe
from sglib.synth import vocab as V
from sglib.synth.causes import ACTION, CAUSES_FILE, CAUSES_VERSION, frame_causes, load_causes, window_causes
from sglib.synth.params import FPS, LEAD_AGENTS, MOV, MOVLFT, MOVRHT, OVTAK, STOP, TURLFT, TURRHT
from sglib.synth.world import World

VEHICLES = {"Car", "MedVeh", "LarVeh", "Bus", "Mobike", "Cyc", "EmVeh"}


def one_episode(episode: dict, seed: int = 0, minutes: float = 1.0):
    """(world, {frame: set of visible tracks}, {frame: set of cause tracks}) of a one-episode video."""
    world = World(np.random.default_rng(seed), int(minutes * 60 * FPS), [episode], 9.0).simulate()
    obs = observe(world)
    causes = frame_causes(world, obs, np.ones(world.n, bool))
    visible = {t: set() for t in range(world.n)}
    for track, frame in zip(obs.track.tolist(), obs.frame.tolist()):
        visible[frame].add(track)
    as_tracks = {t: {int(b[1:]) for b in causes[str(t + 1)]["causes"]} for t in range(world.n)}
    return world, visible, as_tracks


def span(world: World, labels) -> tuple[int, int]:
    """First frame and end of the ego's frames with one of ``labels``."""
    on = np.flatnonzero(np.isin(world.label, labels))
    return int(on[0]), int(on[-1]) + 1


def caused_tracks(causes: dict) -> set[int]:
    return set().union(*causes.values())


# --- hand-built episodes ---------------------------------------------------------------------


def test_stop_at_a_light_is_caused_by_its_lights_and_the_lead():
    world, visible, causes = one_episode({"kind": "junction", "stop": 120, "cause": "light"}, seed=0)
    t_s, t_go = span(world, [STOP])
    s_ego = world.s[t_s]
    lights = {i for i, tr in enumerate(world.tracks) if tr.agent == "TL" and s_ego <= tr.s0 <= s_ego + 3.0}
    leads = {
        i
        for i, tr in enumerate(world.tracks)
        if tr.agent in LEAD_AGENTS and np.isnan(tr.s0) and np.all(tr.d == 0.0) and tr.t0 <= t_s < tr.t1
    }
    assert lights and len(leads) == 1  # seed 0 queues a lead at the light
    for t in range(t_s - 2 * FPS, t_go):  # the approach and the stop: exactly what is visible of them
        assert causes[t] == visible[t] & (lights | leads), t
    assert any(causes[t] & lights for t in range(t_s - 2 * FPS, t_s))  # the light is seen before braking ends
    assert any(causes[t] & leads for t in range(t_s, t_go))
    assert not any(causes[t] for t in range(t_go, world.n))  # cruising after it: no cause
    first = min(world.tracks[i].t0 for i in lights | leads)
    assert not any(causes[t] for t in range(first))


@pytest.mark.parametrize(
    "episode, labels, check",
    [
        ({"kind": "lead", "stop": 150}, [STOP], lambda tr: tr.agent in LEAD_AGENTS and np.all(tr.d == 0.0)),
        ({"kind": "ped", "stop": 100}, [STOP], lambda tr: tr.agent == "Ped" and tr.cross == "XingFm"),
        (
            {"kind": "bypass", "first": "R", "len1": 30, "len2": 30},
            [MOVRHT, MOVLFT],
            lambda tr: tr.agent in VEHICLES and tr.d[0] < 0,
        ),
        (
            {"kind": "bypass", "first": "L", "len1": 30, "len2": 30},
            [MOVRHT, MOVLFT],
            lambda tr: tr.agent in VEHICLES and tr.d[0] > 0,
        ),
        ({"kind": "overtake", "len": 80}, [OVTAK], lambda tr: tr.agent in VEHICLES and np.all(np.abs(tr.d) < 1.0)),
        (
            {"kind": "junction", "turn": "L", "turn_len": 80, "stop": 0, "cause": None},
            [TURLFT],
            lambda tr: not np.isnan(tr.s0) or np.all(tr.d == 0.0),
        ),  # junction agents, an indicating lead
        (
            {"kind": "junction", "turn": "R", "turn_len": 80, "stop": 60, "cause": "yield"},
            [STOP, TURRHT],
            lambda tr: True,
        ),
    ],
    ids=["lead", "ped", "bypass-R", "bypass-L", "overtake", "turn", "yield-turn"],
)
def test_each_episode_has_its_causes_before_and_during_the_action(episode, labels, check):
    world, visible, causes = one_episode(episode, seed=1)
    t0, t1 = span(world, labels)
    caused = caused_tracks(causes)
    assert caused and all(check(world.tracks[i]) for i in caused), [world.tracks[i].agent for i in caused]
    if episode["kind"] in ("lead", "bypass", "overtake"):
        assert len(caused) == 1
    assert all(causes[t] <= visible[t] for t in causes)
    assert any(causes[t] for t in range(t0 - 2 * FPS, t0))  # visible before the action starts
    assert not any(causes[t] for t in range(t1, world.n))


@pytest.mark.parametrize(
    "episode, action",
    [
        ({"kind": "lead", "stop": 150}, "AV-Stop"),
        ({"kind": "overtake", "len": 80}, "AV-Ovtak"),
        ({"kind": "junction", "turn": "L", "turn_len": 80, "stop": 0, "cause": None}, "AV-TurLft"),
    ],
    ids=["lead", "overtake", "turn"],
)
def test_each_cue_frame_names_the_action_it_ends_with(episode, action):
    world = World(np.random.default_rng(1), 60 * FPS, [episode], 9.0).simulate()
    entries = frame_causes(world, observe(world), np.ones(world.n, bool))
    owned = np.zeros(world.n, bool)
    for start, end, _ in world.cues:
        owned[max(start, 0) : max(end, 0)] = True
    assert [ACTION in entries[str(t + 1)] for t in range(world.n)] == owned.tolist()
    named = {e[ACTION] for e in entries.values() if e["causes"]}
    assert action in named, named
    for t, entry in ((int(k) - 1, e) for k, e in entries.items() if ACTION in e):
        ends = [end for start, end, _ in world.cues if start <= t < end]
        assert entry[ACTION] in {V.AV_ACTION_LABELS[world.label[min(e, world.n) - 1]] for e in ends}


def test_an_uncaused_stop_has_no_causes():
    world, _, causes = one_episode({"kind": "none", "stop": 120})
    assert (world.label == STOP).any() and not caused_tracks(causes)
    assert world.cues == [(span(world, [STOP])[0], span(world, [STOP])[1], [])]


def test_recording_off_records_nothing():
    world = World(np.random.default_rng(0), 60 * FPS, [{"kind": "ped", "stop": 100}], 9.0, record=False).simulate()
    assert world.cues == [] and world.decoy_tracks == []


# --- the smoke sidecar -------------------------------------------------------------------------


@pytest.fixture(scope="session")
def smoke(tmp_path_factory) -> Path:
    return synth.generate(tmp_path_factory.mktemp("causes") / "on", profile="smoke", seed=0)


@pytest.fixture(scope="session")
def smoke_off(tmp_path_factory) -> Path:
    return synth.generate(tmp_path_factory.mktemp("causes") / "off", profile="smoke", seed=0, causes=False)


@pytest.fixture(scope="session")
def road(smoke) -> dict:
    return json.loads((smoke / synth.ANNOTATION_FILE).read_text())


def test_sidecar_covers_every_annotated_frame_with_boxes_of_that_frame(smoke, road):
    causes = load_causes(smoke)
    assert set(causes) == set(road["db"])
    n_caused = n_decoy = 0
    for video, entry in road["db"].items():
        annotated = {k for k, f in entry["frames"].items() if f["annotated"]}
        assert set(causes[video]) == annotated
        for key in annotated:
            boxes = set(entry["frames"][key].get("annos", {}))
            c, d = causes[video][key]["causes"], causes[video][key]["decoys"]
            assert set(c) <= boxes and set(d) <= boxes, (video, key)
            assert not set(c) & set(d) and len(set(c)) == len(c) and len(set(d)) == len(d)
            n_caused += bool(c)
            n_decoy += bool(d)
    frames = sum(len(v) for v in causes.values())
    assert 0.2 * frames < n_caused < 0.8 * frames and 0.05 * frames < n_decoy < 0.5 * frames


def test_stops_have_causes_more_often_than_cruising(smoke, road):
    causes = load_causes(smoke)
    share = {STOP: [], MOV: []}
    for video, entry in road["db"].items():
        for key, entry_c in causes[video].items():
            ego = entry["frames"][key]["av_action_ids"][0]
            if ego in share:
                share[ego].append(bool(entry_c["causes"]))
    assert np.mean(share[STOP]) > 0.5 and np.mean(share[STOP]) > 1.5 * np.mean(share[MOV])


def test_sidecar_changes_no_other_file(smoke, smoke_off):
    assert (smoke / synth.ANNOTATION_FILE).read_bytes() == (smoke_off / synth.ANNOTATION_FILE).read_bytes()
    assert not (smoke_off / CAUSES_FILE).exists() and load_causes(smoke_off) is None
    files = sorted(p.relative_to(smoke) for p in smoke.rglob("*") if p.is_file())
    assert files == sorted(
        [p.relative_to(smoke_off) for p in smoke_off.rglob("*") if p.is_file()] + [Path(CAUSES_FILE)]
    )
    for rel in files[::40]:
        if rel.name not in (CAUSES_FILE, synth.META_FILE):
            assert (smoke / rel).read_bytes() == (smoke_off / rel).read_bytes(), rel
    meta_on, meta_off = (json.loads((r / synth.META_FILE).read_text()) for r in (smoke, smoke_off))
    assert (
        meta_on.pop("causes") == CAUSES_FILE
        and meta_on.pop("causes_version") == CAUSES_VERSION
        and "causes" not in meta_off
    )
    assert {k: v for k, v in meta_on.items() if k != "build_seconds"} == {
        k: v for k, v in meta_off.items() if k != "build_seconds"
    }


def test_ensure_dataset_adds_the_sidecar_to_an_older_build(smoke, smoke_off, cache):
    old = synth.mini_road_folder(cache, "smoke", 0)
    old.mkdir(parents=True)
    for name in (synth.ANNOTATION_FILE, synth.META_FILE):  # a build from before the sidecar
        shutil.copy(smoke_off / name, old / name)
    before = (old / synth.ANNOTATION_FILE).read_bytes()
    assert synth.ensure_dataset(cache, "smoke", 0) == old
    assert (old / CAUSES_FILE).read_bytes() == (smoke / CAUSES_FILE).read_bytes()
    assert (old / synth.ANNOTATION_FILE).read_bytes() == before
    assert json.loads((old / synth.META_FILE).read_text())["causes"] == CAUSES_FILE
    assert sorted(p.name for p in old.iterdir()) == sorted([CAUSES_FILE, synth.ANNOTATION_FILE, synth.META_FILE])


def test_ensure_dataset_rewrites_a_sidecar_of_another_version(smoke, cache):
    old = synth.mini_road_folder(cache, "smoke", 0)
    old.mkdir(parents=True)
    for name in (synth.ANNOTATION_FILE, CAUSES_FILE):
        shutil.copy(smoke / name, old / name)
    meta = json.loads((smoke / synth.META_FILE).read_text())
    meta["causes_version"] = CAUSES_VERSION - 1
    (old / synth.META_FILE).write_text(json.dumps(meta))
    stale = {
        v: {k: {"causes": e["causes"], "decoys": e["decoys"]} for k, e in f.items()}
        for v, f in load_causes(smoke).items()
    }
    (old / CAUSES_FILE).write_text(json.dumps(stale))  # a version-1 sidecar: no actions
    assert synth.ensure_dataset(cache, "smoke", 0) == old
    assert (old / CAUSES_FILE).read_bytes() == (smoke / CAUSES_FILE).read_bytes()
    assert json.loads((old / synth.META_FILE).read_text())["causes_version"] == CAUSES_VERSION


def test_adding_the_sidecar_refuses_a_build_of_another_generator(smoke_off, cache):
    old = synth.mini_road_folder(cache, "smoke", 0)
    old.mkdir(parents=True)
    meta = json.loads((smoke_off / synth.META_FILE).read_text())
    next(iter(meta["per_video"].values()))["boxes"] += 1
    (old / synth.META_FILE).write_text(json.dumps(meta))
    with pytest.raises(InputError, match="delete the folder"):
        synth.ensure_dataset(cache, "smoke", 0)
    assert not (old / CAUSES_FILE).exists()


# --- the reader ----------------------------------------------------------------------------------


def test_window_causes_is_the_union_over_its_frames(smoke):
    causes = load_causes(smoke)
    video = next(iter(causes))
    frames = [k for k, e in causes[video].items() if e["causes"]][:1]
    frames += [str(int(frames[0]) + 5 * k) for k in range(1, 5)]
    union = window_causes(causes, video, frames + [10**6])  # an absent frame adds nothing
    want = {kind: {b for f in frames for b in causes[video].get(f, {kind: []})[kind]} for kind in ("causes", "decoys")}
    assert {kind: set(ids) for kind, ids in union.items()} == want
    assert union["causes"] and len(union["causes"]) == len(set(union["causes"]))
    assert window_causes(causes, video, []) == {"causes": [], "decoys": []}
    action = causes[video][frames[0]][ACTION]
    only = window_causes(causes, video, frames, action=action)
    assert set(only["causes"]) == {
        b for f in frames if causes[video].get(f, {}).get(ACTION) == action for b in causes[video][f]["causes"]
    }
    assert set(only["decoys"]) == want["decoys"]
    assert window_causes(causes, video, frames, action="no such action")["causes"] == []
    with pytest.raises(InputError, match="no video"):
        window_causes(causes, "nope", frames)


@pytest.mark.parametrize(
    "text, message",
    [
        ("{not json", "not a readable JSON"),
        ("[]", "expected an object"),
        ('{"v": []}', "expected an object of frames"),
        ('{"v": {"x": {"causes": [], "decoys": []}}}', "frame keys"),
        ('{"v": {"1": {"causes": []}}}', "the keys .causes. and .decoys."),
        ('{"v": {"1": {"causes": [3], "decoys": []}}}', "lists of box ids"),
        ('{"v": {"1": {"causes": ["b1"], "decoys": ["b1"]}}}', "both a cause and a decoy"),
        ('{"v": {"1": {"causes": [], "decoys": [], "action": 3}}}', "an action name"),
        ('{"v": {"1": {"causes": [], "decoys": [], "why": "x"}}}', "optionally 'action'"),
    ],
)
def test_load_causes_rejects_malformed_files(tmp_path, text, message):
    (tmp_path / CAUSES_FILE).write_text(text)
    with pytest.raises(InputError, match=message) as info:
        load_causes(tmp_path)
    assert CAUSES_FILE in str(info.value) and "\n" not in str(info.value)


def test_load_causes_is_none_without_a_sidecar(tmp_path):
    assert load_causes(tmp_path) is None
    (tmp_path / CAUSES_FILE).write_text('{"v": {"1": {"causes": ["b2"], "decoys": []}}}')
    assert load_causes(tmp_path) == {"v": {"1": {"causes": ["b2"], "decoys": []}}}
