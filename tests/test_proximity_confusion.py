"""sglib.runs.reports.proximity_confusion: notebook 01's exact-against-estimated counts, kept as a result."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_array_equal

from sglib.core.config import profile_config
from sglib.data import depth, rids
from sglib.data.dataset import load_sequences
from sglib.runs.reports import proximity_confusion
from sglib.runs.store import results
from sglib.runs.store.results import ResultsStore


def test_the_counts_are_counted_once_kept_and_counted_again_when_stale(tmp_path, cache, monkeypatch):
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    config = profile_config("smoke")  # the embedded mini-ROAD: exact maps beside the estimate
    store = ResultsStore.for_config(config, cache)
    assert not proximity_confusion.is_cached(store, config)
    assert proximity_confusion.models_read(store, config) == frozenset()
    counts, frames = proximity_confusion.proximity_confusion(store, config)

    ds = load_sequences(config, cache)
    rows = np.unique(ds.windows.rows)
    exact, estimated = depth.make_backend("files", ds.ann), depth.make_backend("estimated", ds.ann)
    assert_array_equal(counts, rids.proximity_confusion(ds.ann, rows, exact, estimated))  # no cache: every map read
    assert frames == len(rows) and counts.sum() > 0

    saved = store.root / results.PROXIMITY_CONFUSION
    counted = saved.stat().st_mtime_ns
    assert proximity_confusion.is_cached(store, config)
    again, again_frames = proximity_confusion.proximity_confusion(store, config)
    assert saved.stat().st_mtime_ns == counted and again_frames == frames
    assert_array_equal(again, counts)

    results.save_arrays(saved, counts=np.zeros((3, 3), dtype=np.int64), frames=np.array(0), key=np.array("another"))
    assert not proximity_confusion.is_cached(store, config)
    recounted, _ = proximity_confusion.proximity_confusion(store, config)
    assert_array_equal(recounted, counts)
    assert results.saved_key(saved) == proximity_confusion.confusion_key(store, config)


def test_real_road_has_no_counts_and_nothing_is_loaded(road_copy, tmp_path, cache, monkeypatch):
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    config = profile_config("smoke", data={"road_root": str(road_copy)})
    store = ResultsStore.for_config(config, cache)
    assert not proximity_confusion.has_exact_maps(config)
    assert proximity_confusion.is_cached(store, config)  # nothing to hold
    assert proximity_confusion.proximity_confusion(store, config) is None
    assert not (store.root / results.PROXIMITY_CONFUSION).exists() and not any(cache.root.glob("*/*"))
