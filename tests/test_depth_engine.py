"""``sglib depth`` (sglib.learn.depth_engine): a tiny random DPT through Lightning's predict loop
on road_mini with generated frames; the RIDs of DptDepth.frame_rids, resumable shards, content
provenance, and ``sglib data build`` reading what it wrote (two processes equal to one:
tests/test_ddp.py, in its launch of two ranks)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from sglib import cli
from sglib.core.config import profile_config
from sglib.data import depth, rids
from sglib.data.dataset import load_annotations
from sglib.data.depth import DptDepth
from sglib.data.windows import make_windows
from test_depth import offline, save_tiny_dpt, tiny_dpt, write_jpg  # noqa: F401 (fixtures)

HEIGHT, WIDTH = 24, 32  # small frames: the pipeline does not depend on the size


@pytest.fixture
def road(road_copy, tmp_path, monkeypatch):
    """road_mini with a JPEG for every window frame, and a cache in tmp_path."""
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SGLIB_DPT_WEIGHTS", raising=False)
    config = profile_config("smoke", data={"road_root": str(road_copy)})
    ann, _ = load_annotations(config.data)
    rows = np.unique(make_windows(ann).rows)
    for i, r in enumerate(rows):
        write_jpg(ann.image_path(r), HEIGHT, WIDTH, seed=i)
    return road_copy, ann, rows


def depth_args(root, weights, *extra, device: str = "cpu") -> list[str]:
    """``sglib depth`` on ``root`` with DPT ``weights`` (None: from SGLIB_DPT_WEIGHTS)."""
    given = ["--dpt-weights", str(weights)] if weights else []
    return ["depth", "--profile", "smoke", "--road-root", str(root), *given, "--device", device, "--batch-size", "2",
            "--workers", "0", *extra]


def cached(ann, weights) -> tuple[np.ndarray, np.ndarray]:
    backend = DptDepth(weights)
    return rids.read_shards(rids.rid_cache_dir(ann, backend), ann, rids.backend_tag(backend))


def with_boxes(ann, rows) -> np.ndarray:
    ptr = ann.frames.box_ptr
    return rows[ptr[rows + 1] > ptr[rows]]


def test_sglib_depth_gives_the_rids_of_dpt_frame_rids(road, tiny_dpt, offline, capsys, monkeypatch):
    root, ann, rows = road
    assert cli.main(depth_args(root, tiny_dpt, "--workers", "2")) == 0
    assert "frame(s) in" in capsys.readouterr().out
    rid, done = cached(ann, tiny_dpt)
    frames = with_boxes(ann, rows)
    assert done[frames].all() and not done[np.setdiff1d(rows, frames)].any()
    ptr = ann.frames.box_ptr
    reference = DptDepth(tiny_dpt, batch_size=2)
    for shard in rids.plan_shards(ann, frames):  # the same batches as the engine's
        for r, values in zip(shard, reference.frame_rids(ann, shard)):
            np.testing.assert_array_equal(rid[ptr[r] : ptr[r + 1]], values)

    # the dataset build reads the shards instead of running DPT
    monkeypatch.setattr(DptDepth, "shard_rids", lambda self, ann, shards: pytest.fail("DPT ran again"))
    assert cli.main(["data", "build", "--profile", "smoke", "--road-root", str(root), "--dpt-weights", str(tiny_dpt)]) == 0
    assert "windows of" in capsys.readouterr().out


def test_interrupted_then_rerun_computes_only_the_missing_shards(road, tiny_dpt, tmp_path, offline, monkeypatch):
    root, ann, rows = road
    monkeypatch.setattr(rids, "SHARD_FRAMES", 3)
    shards = rids.plan_shards(ann, with_boxes(ann, rows))
    assert len(shards) >= 3
    forward = DptDepth.predict
    calls = []

    def breaks_in_the_second_shard(self, pixel_values):
        calls.append(len(pixel_values))
        if len(calls) == 3:  # shards of 3 frames in batches of 2: batch 3 is in shard 2
            raise RuntimeError("power cut")
        return forward(self, pixel_values)

    with monkeypatch.context() as patch:
        patch.setattr(DptDepth, "predict", breaks_in_the_second_shard)
        with pytest.raises(RuntimeError, match="power cut"):
            cli.main(depth_args(root, tiny_dpt))
    _, done = cached(ann, tiny_dpt)
    assert done.sum() == len(shards[0]) and done[shards[0]].all()  # the first shard survived, nothing else

    counted = []
    monkeypatch.setattr(DptDepth, "predict", lambda self, x: counted.append(len(x)) or forward(self, x))
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    assert sum(counted) == sum(len(s) for s in shards[1:])  # only the missing shards
    resumed = cached(ann, tiny_dpt)
    counted.clear()
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "uninterrupted"))
    assert cli.main(depth_args(root, tiny_dpt)) == 0
    whole = cached(ann, tiny_dpt)
    np.testing.assert_array_equal(resumed[0], whole[0])
    np.testing.assert_array_equal(resumed[1], whole[1])


def test_weights_replaced_recompute_and_moved_weights_reuse(road, tmp_path, offline, monkeypatch):
    root, ann, rows = road
    weights = save_tiny_dpt(tmp_path / "weights", seed=0)
    assert cli.main(depth_args(root, weights)) == 0
    first = cached(ann, weights)[0]
    counted = []
    forward = DptDepth.predict
    monkeypatch.setattr(DptDepth, "predict", lambda self, x: counted.append(len(x)) or forward(self, x))
    moved = tmp_path / "moved"
    weights.rename(moved)
    monkeypatch.setenv("SGLIB_DPT_WEIGHTS", str(moved))  # read by the CLI's config builder
    assert cli.main(depth_args(root, None)) == 0
    assert counted == []  # same content elsewhere: reused
    shutil.rmtree(moved)
    save_tiny_dpt(moved, seed=1)
    assert cli.main(depth_args(root, moved)) == 0
    assert sum(counted) == len(with_boxes(ann, rows))  # other weights under the same path: recomputed
    assert not np.allclose(np.nan_to_num(cached(ann, moved)[0]), np.nan_to_num(first))


def test_other_backends_fill_the_same_cache(road, capsys):
    root, ann, rows = road
    assert cli.main(["depth", "--profile", "smoke", "--road-root", str(root), "--device", "cpu"]) == 0
    out = capsys.readouterr()
    assert "(ground)" in out.out and "FLAT-GROUND" in out.err  # no weights, no maps: the fallback, announced
    backend = depth.GroundDepth()
    rid, done = rids.read_shards(rids.rid_cache_dir(ann, backend), ann, "ground")
    assert done[with_boxes(ann, rows)].all()
    np.testing.assert_array_equal(rid, rids.box_rids(ann, rows, backend))


def test_depth_cuda_without_a_gpu_is_one_line(road, tiny_dpt, offline, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present")
    root, _, _ = road
    assert cli.main(depth_args(root, tiny_dpt, device="cuda")) == 2
    err = capsys.readouterr().err
    assert "no CUDA GPU" in err and len(err.strip().splitlines()) == 1
