"""mini-ROAD difficulty levels (sglib.synth.difficulty) on the smoke profile."""

from __future__ import annotations

import filecmp
import json

import numpy as np
import pytest

from sglib import synth
from sglib.core.config import DataConfig
from sglib.core.errors import InputError
from sglib.data.dataset import dataset_location
from sglib.data.road import load_annotations
from sglib.synth.build import GENERATOR_VERSION, plan
from sglib.synth.difficulty import shift_boundaries


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("levels")
    default = synth.generate(tmp / "default", profile="smoke", seed=0)
    levels = {level: synth.generate(tmp / f"level{level}", profile="smoke", seed=0, level=level) for level in (0, 2)}
    return default, levels


def _files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def test_level0_is_byte_identical_to_the_default_build(builds):
    default, levels = builds
    level0 = levels[0]
    names = _files(default)
    assert names == _files(level0)
    for name in names:
        if name == synth.META_FILE:
            continue  # only its build seconds differ
        assert filecmp.cmp(default / name, level0 / name, shallow=False), name
    meta0, meta = (json.loads((r / synth.META_FILE).read_text()) for r in (level0, default))
    assert "level" not in meta0 and meta0["counts"] == meta["counts"]
    assert plan("smoke", 0, 0) == plan("smoke", 0)


def _causes(root):
    frames = [f for video in json.loads((root / "causes.json").read_text()).values() for f in video.values()]
    return sum(len(f["causes"]) for f in frames), sum(len(f["decoys"]) for f in frames)


def test_level2_has_more_decoys_fewer_cues_shifted_boundaries_same_schema(builds):
    _, levels = builds
    (cues0, decoys0), (cues2, decoys2) = _causes(levels[0]), _causes(levels[2])
    assert decoys2 > decoys0 and cues2 < cues0
    ann0, ann2 = load_annotations(levels[0]), load_annotations(levels[2])  # same reader, same schema
    assert ann0.videos == ann2.videos
    assert np.array_equal(ann0.frames.frame, ann2.frames.frame)  # the same annotated frames
    ego0, ego2 = np.asarray(ann0.frames.ego_action), np.asarray(ann2.frames.ego_action)
    changed = ego0 != ego2
    assert changed.any() and changed.mean() < 0.1
    # every changed frame lies within a few frames of a level-0 boundary
    cuts = np.flatnonzero(ego0[1:] != ego0[:-1]) + 1
    rows = np.flatnonzero(changed)
    assert (np.abs(rows[:, None] - cuts[None, :]).min(axis=1) <= 16).all()
    meta = json.loads((levels[2] / synth.META_FILE).read_text())
    assert (
        meta["level"] == 2
        and meta["counts"]["annotated_frames"]
        == json.loads((levels[0] / synth.META_FILE).read_text())["counts"]["annotated_frames"]
    )


def test_shift_boundaries_moves_each_boundary_within_its_limits():
    labels = np.array([1] * 30 + [0] * 30 + [2] * 30)
    out = shift_boundaries(labels, 2, np.random.default_rng(0))
    assert out.shape == labels.shape and set(np.unique(out)) == {0, 1, 2}
    assert np.flatnonzero(out != labels).size <= 2 * 10  # at most a third of each 30-frame run per boundary
    assert np.array_equal(shift_boundaries(labels, 0, np.random.default_rng(0)), labels)


def test_cache_folder_names_and_config(cache):
    assert synth.mini_road_folder(cache, "smoke", 3) == cache.root / "mini-road" / f"smoke-seed3-v{GENERATOR_VERSION}"
    assert synth.mini_road_folder(cache, "smoke", 3, 2).name == f"smoke-seed3-level2-v{GENERATOR_VERSION}"
    assert (
        dataset_location(DataConfig(synth_profile="smoke", synth_level=1), cache).name
        == f"smoke-seed0-level1-v{GENERATOR_VERSION}"
    )
    assert DataConfig().synth_level == 0
    for bad in (3, -1, 1.0):
        with pytest.raises(InputError):
            synth.mini_road_folder(cache, "smoke", 0, bad)
