"""mini-ROAD's test split (sglib.synth.test_split) and its counts (sglib.analysis.test_counts), on smoke."""

from __future__ import annotations

import filecmp
import json

import numpy as np
import pytest

from sglib.analysis.test_counts import MIN_PER_CLASS, MIN_TRANSITIONS, planned_counts, window_counts
from sglib.analysis.transitions import last_frame_actions, transition_masks
from sglib.core.cache import Cache
from sglib.core.config import profile_config
from sglib.data.dataset import load_sequences
from sglib.data.depth import resolve_backend
from sglib.synth import META_FILE, plan
from sglib.synth.test_split import DENSE, LIKE, ensure_test_split, generate_test_split, plan_test, split_folder


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One cache for the module (the conftest's is per test): the split is built once."""
    return Cache(tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="module")
def folder(cache):
    return ensure_test_split(cache, "smoke", 0)


def _files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("level", [0, 2])
def test_no_video_is_shared_with_the_training_build(level):
    train, test = plan("smoke", 0, level), plan_test("smoke", 0, level)
    assert not {j["video"] for j in train} & {j["video"] for j in test}
    assert len({j["video"] for j in test}) == len(test)
    assert not {j["index"] for j in train} & {j["index"] for j in test}
    assert not {tuple(j["seed"]) for j in train} & {tuple(j["seed"]) for j in test}
    assert {j["split_ids"][1] for j in test} == {LIKE, DENSE} and all(j["split_ids"][0] == "test" for j in test)


def test_the_test_folder_is_a_mini_road_build_and_loads_like_the_training_data(folder, cache):
    assert folder == split_folder(cache, "smoke", 0) and folder.parent == cache.root / "mini-road"
    assert ensure_test_split(cache, "smoke", 0) == folder  # found, not rebuilt
    meta = json.loads((folder / META_FILE).read_text())
    assert meta["seed"] == 0 and meta["split"] == "test" and set(meta["parts"]) == {LIKE, DENSE}
    config = profile_config("smoke").override(data={"road_root": str(folder)})
    dataset = load_sequences(config, cache)
    assert resolve_backend(config.data.depth_backend, dataset.ann) == "estimated"
    assert len(dataset) > 0 and dataset.store.num_frames > 0
    assert (folder / "causes.json").is_file() and (folder / "depth").is_dir() and (folder / "rgb-images").is_dir()


def test_bytes_are_deterministic(folder, tmp_path):
    again = generate_test_split(tmp_path / "again", "smoke", 0)
    names = _files(folder)
    assert names == _files(again)
    for name in names:
        if name != META_FILE:  # only its build seconds differ
            assert filecmp.cmp(folder / name, again / name, shallow=False), name


def test_counts_agree_with_the_datasets_own_windows(folder, cache):
    counts = window_counts(folder)
    dataset = load_sequences(profile_config("smoke").override(data={"road_root": str(folder)}), cache)
    labels = dataset.labels.numpy()
    transition, steady = transition_masks(labels, last_frame_actions(dataset))
    total = counts["all"]
    assert total["windows"] == len(dataset) == counts[LIKE]["windows"] + counts[DENSE]["windows"]
    assert list(total["per_class"].values()) == np.bincount(labels, minlength=7).tolist()
    assert (total["transitions"], total["steady"]) == (int(transition.sum()), int(steady.sum()))
    assert list(total["transitions_per_class"].values()) == np.bincount(labels[transition], minlength=7).tolist()
    assert planned_counts("smoke", 0) == counts  # the annotations without rendering are the same


@pytest.mark.slow
@pytest.mark.parametrize("level", [0, 1, 2])
def test_paper_test_split_holds_enough_transitions_and_windows_per_class(level):
    counts = planned_counts("paper", 0, level)["all"]
    assert counts["transitions"] >= MIN_TRANSITIONS
    assert all(n >= MIN_PER_CLASS for n in counts["per_class"].values() if n), counts
