"""20-d embeddings -> 2-d with UMAP (McInnes et al. 2018), as in the paper's Similar Scene
Retrieval. Computed when the paper's runs save their embeddings and cached with them, so
figure notebooks only plot (UMAP's first fit in a process spends seconds compiling with numba)."""

from __future__ import annotations

import numpy as np


MIN_UMAP_SAMPLES = 16


def umap_2d(train: np.ndarray, val: np.ndarray, seed: int, n_neighbors: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Fit UMAP on the training embeddings, then place the validation ones in the same map.

    Below ``MIN_UMAP_SAMPLES`` training points a neighbour graph is meaningless; the first
    two principal axes of the training set are used instead.
    """
    if len(train) < MIN_UMAP_SAMPLES:
        mean = train.mean(axis=0)
        axes = np.linalg.svd(train - mean, full_matrices=False)[2][:2].T
        axes = np.pad(axes, ((0, 0), (0, 2 - axes.shape[1])))
        return ((train - mean) @ axes).astype(np.float32), ((val - mean) @ axes).astype(np.float32)
    import umap

    reducer = umap.UMAP(n_components=2, n_neighbors=min(n_neighbors, len(train) - 1), random_state=seed)
    train_2d = reducer.fit_transform(train)
    val_2d = reducer.transform(val) if len(val) else np.zeros((0, 2), dtype=np.float32)
    return train_2d.astype(np.float32), np.asarray(val_2d, dtype=np.float32)
