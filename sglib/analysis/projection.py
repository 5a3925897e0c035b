"""20-d embeddings -> 2-d with UMAP (McInnes et al. 2018), as in the paper's Similar Scene
Retrieval. Computed when the paper's runs save their embeddings and cached with them, so
figure notebooks only plot."""

from __future__ import annotations

import functools
import importlib
import sys
import warnings

import numpy as np


MIN_UMAP_SAMPLES = 16
#: Below this many training points umap-learn finds neighbours from all pairwise distances
#: (its "small data" path) instead of a search index.
EXACT_NEIGHBOURS_BELOW = 4096


def umap_2d(train: np.ndarray, val: np.ndarray, seed: int, n_neighbors: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Fit UMAP on the training embeddings, then place the validation ones in the same map.

    Below ``MIN_UMAP_SAMPLES`` training points a neighbour graph is meaningless; the first
    two principal axes of the training set are used instead. The legacy layout pipeline is
    pinned (``compatibility_layout=True``), so an upgrade of umap-learn does not move the maps.
    """
    if len(train) < MIN_UMAP_SAMPLES:
        mean = train.mean(axis=0)
        axes = np.linalg.svd(train - mean, full_matrices=False)[2][:2].T
        axes = np.pad(axes, ((0, 0), (0, 2 - axes.shape[1])))
        return ((train - mean) @ axes).astype(np.float32), ((val - mean) @ axes).astype(np.float32)
    import umap

    cache_umap_compilation()
    options = dict(
        n_components=2,
        n_neighbors=min(n_neighbors, len(train) - 1),
        random_state=seed,
        n_jobs=1,
        compatibility_layout=True,
    )
    exact = len(train) < EXACT_NEIGHBOURS_BELOW  # umap-learn's small-data path, on distances computed in one numba call
    reducer = umap.UMAP(metric="precomputed" if exact else "euclidean", **options)
    fit_on, place = euclidean_distances(train, val) if exact else (train, val)
    with (
        warnings.catch_warnings()
    ):  # a precomputed metric has no inverse, and the new points' distances are what it expects
        warnings.filterwarnings("ignore", message="using precomputed metric")
        warnings.filterwarnings("ignore", message="Transforming new data with precomputed metric")
        train_2d = reducer.fit_transform(fit_on)
        val_2d = reducer.transform(place) if len(val) else np.zeros((0, 2), dtype=np.float32)
    return train_2d.astype(np.float32), np.asarray(val_2d, dtype=np.float32)


def euclidean_distances(train: np.ndarray, val: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(train x train, val x train) Euclidean distances, bit for bit those umap-learn computes
    itself on its small-data path (its numba metric, looped in numba).

    Given to UMAP as a precomputed metric they give the same map, but placing the validation
    points no longer calls the metric once per pair from Python through scikit-learn (4.5 s
    of an 8.6 s map for the paper's 3,225 x 806 windows)."""
    from umap.distances import euclidean, numba_aware_pairwise_distances

    both = np.ascontiguousarray(np.concatenate([train, val]))
    distances = numba_aware_pairwise_distances(both, metric=euclidean)
    n = len(train)
    return distances[:n, :n], distances[n:, :n]


@functools.cache
def cache_umap_compilation() -> None:
    """Keep umap-learn's numba compilations in numba's on-disk cache (beside its sources).

    umap-learn compiles most of its functions without numba's ``cache=True``, so every new
    process compiled them again: the first map of a process took 22-28 s instead of 4.4 s on
    this machine, once per study worker. With caching enabled on every numba function of
    the loaded umap and pynndescent modules, a later process loads the machine code instead
    (first map 7.4-9 s). The code is the one numba compiled, so the maps do not change.
    Where no cache folder is writable numba refuses the cache and the function stays as it was.
    Once per process (0.1 s).
    """
    from numba.core.registry import CPUDispatcher

    importlib.import_module("umap")  # loads the umap and pynndescent modules

    for name, module in list(sys.modules.items()):
        if name.partition(".")[0] in ("umap", "pynndescent"):
            for value in list(vars(module).values()):
                if isinstance(value, CPUDispatcher):
                    try:
                        value.enable_caching()
                    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
                        pass
