"""The 2-d maps of the embeddings (sglib.analysis.projection)."""

import numpy as np
import pytest

from sglib.analysis.projection import MIN_UMAP_SAMPLES, cache_umap_compilation, euclidean_distances, umap_2d

umap = pytest.importorskip("umap")


def _embeddings(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 20)).astype(np.float32)


def test_the_precomputed_distances_give_umaps_own_map_bit_for_bit():
    """The map of umap_2d is the one umap-learn makes from the embeddings themselves."""
    train, val = _embeddings(300, 0), _embeddings(70, 1)
    reference = umap.UMAP(n_components=2, n_neighbors=15, random_state=3, n_jobs=1, compatibility_layout=True)
    expected_train = reference.fit_transform(train).astype(np.float32)
    expected_val = np.asarray(reference.transform(val), dtype=np.float32)
    got_train, got_val = umap_2d(train, val, seed=3)
    assert np.array_equal(got_train, expected_train)
    assert np.array_equal(got_val, expected_val)


def test_euclidean_distances_are_the_pairwise_distances():
    train, val = _embeddings(40, 2), _embeddings(9, 3)
    within, across = euclidean_distances(train, val)
    assert within.shape == (40, 40) and across.shape == (9, 40)
    expected = np.sqrt(((val[:, None, :].astype(np.float64) - train[None, :, :]) ** 2).sum(-1))
    assert np.allclose(across, expected, rtol=1e-5, atol=1e-6)
    assert np.array_equal(within, within.T) and not np.diag(within).any()


def test_no_validation_windows_and_small_training_sets():
    train = _embeddings(50, 4)
    got_train, got_val = umap_2d(train, train[:0], seed=0)
    assert got_train.shape == (50, 2) and got_val.shape == (0, 2)
    few = _embeddings(MIN_UMAP_SAMPLES - 1, 5)  # principal axes instead of a neighbour graph
    small_train, small_val = umap_2d(few, few[:3], seed=0)
    assert small_train.shape == (MIN_UMAP_SAMPLES - 1, 2) and np.allclose(small_val, small_train[:3], atol=1e-5)


def test_umaps_numba_functions_keep_their_compilation_on_disk():
    """umap-learn compiles smooth_knn_dist and its layout without numba's cache=True; after
    cache_umap_compilation they have a cache folder, so a new process loads them instead."""
    import umap.layouts
    import umap.umap_

    cache_umap_compilation()
    for function in (umap.umap_.smooth_knn_dist, umap.layouts._nb_optimize_layout_euclidean_single_epoch):
        assert function.stats.cache_path is not None, function
