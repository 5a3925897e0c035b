"""Box RIDs on the process pool and from the cache (sglib.data.rids): the same, bit for bit,
as computed in one process."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from sglib import synth
from sglib.data import depth, rids
from sglib.data.road import load_annotations


@pytest.fixture(scope="module")
def smoke_ann(tmp_path_factory):
    """The parsed smoke mini-ROAD (with its images and exact depth maps)."""
    return load_annotations(synth.generate(tmp_path_factory.mktemp("smoke") / "mini-road", profile="smoke", seed=0))


def image_rows(ann, count: int = 48) -> np.ndarray:
    """Rows of frames with an image and depth map, spread over the videos, some without boxes."""
    rows = np.flatnonzero((ann.frames.frame - 1) % 5 == 0)
    return rows[np.linspace(0, len(rows) - 1, count).astype(int)]


@pytest.mark.parametrize("name", ["files", "estimated"])
def test_pool_equals_one_process(smoke_ann, name, monkeypatch):
    rows = image_rows(smoke_ann)
    ptr = smoke_ann.frames.box_ptr
    assert (ptr[rows + 1] == ptr[rows]).any() and (ptr[rows + 1] > ptr[rows]).any()
    backend = depth.make_backend(name, smoke_ann)
    monkeypatch.setenv("SGLIB_WORKERS", "1")
    serial = backend.frame_rids(smoke_ann, rows)
    pools = []
    get_context = multiprocessing.get_context
    monkeypatch.setattr(multiprocessing, "get_context", lambda method: pools.append(method) or get_context(method))
    monkeypatch.setenv("SGLIB_WORKERS", "2")
    monkeypatch.setattr(rids, "_ROWS_PER_WORKER", 4)
    pooled = backend.frame_rids(smoke_ann, rows)
    assert pools == ["spawn"]
    assert len(pooled) == len(serial)
    for a, b in zip(serial, pooled):
        assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b)


def test_few_rows_stay_in_one_process(smoke_ann, monkeypatch):
    monkeypatch.setenv("SGLIB_WORKERS", "2")
    monkeypatch.setattr(multiprocessing, "get_context", lambda method: pytest.fail("a pool for 3 rows"))
    assert len(depth.make_backend("files", smoke_ann).frame_rids(smoke_ann, image_rows(smoke_ann, 3))) == 3


def test_proximity_confusion_reuses_the_cached_rids(smoke_ann, cache, monkeypatch):
    rows = image_rows(smoke_ann, 16)
    exact, estimated = depth.make_backend("files", smoke_ann), depth.make_backend("estimated", smoke_ann)
    fresh = rids.proximity_confusion(smoke_ann, rows, exact, estimated)
    assert fresh.sum() == sum(smoke_ann.frames.box_ptr[r + 1] - smoke_ann.frames.box_ptr[r] for r in rows)
    assert not (cache.root / "depth").exists()  # without a cache, nothing is kept
    np.testing.assert_array_equal(rids.proximity_confusion(smoke_ann, rows, exact, estimated, cache), fresh)
    assert (
        rids.rid_cache_dir(smoke_ann, exact, cache).is_dir()
        and rids.rid_cache_dir(smoke_ann, estimated, cache).is_dir()
    )
    assert rids.rid_cache_dir(smoke_ann, exact, cache) != rids.rid_cache_dir(smoke_ann, estimated, cache)
    for backend in (exact, estimated):
        monkeypatch.setattr(backend, "shard_rids", lambda ann, shards: pytest.fail("recomputed cached frames"))
    np.testing.assert_array_equal(rids.proximity_confusion(smoke_ann, rows[::-1], exact, estimated, cache), fresh)


def test_rid_cache_dir_is_the_cache_load_sequences_fills(fixture_workspace, cache, monkeypatch):
    config, ds = fixture_workspace()  # loaded from ``cache``
    backend = depth.make_backend(config.data.depth_backend, ds.ann, config.data.dpt_weights)
    assert rids.rid_cache_dir(ds.ann, backend, cache).is_dir()
    monkeypatch.setattr(backend, "shard_rids", lambda ann, shards: pytest.fail("recomputed cached frames"))
    rid = rids.box_rids(ds.ann, np.unique(ds.windows.rows), backend, rids.rid_cache_dir(ds.ann, backend, cache))
    assert np.isfinite(rid[ds.box_proximity() >= 0]).all()
