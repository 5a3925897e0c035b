"""Batches of windows for training and evaluation, and the Lightning ``DataModule`` that
serves them (paper, Downstream Learning Task: "class weighting is applied when sampling
batches during training to account for class imbalance").
"""

from __future__ import annotations

import numpy as np
import pytorch_lightning as pl
import torch
from torch.utils.data import DataLoader, RandomSampler, Subset, WeightedRandomSampler


def class_weights(labels: np.ndarray, num_classes: int) -> np.ndarray:
    """Per-sample weight = 1 / frequency of its class in ``labels``."""
    counts = np.bincount(labels, minlength=num_classes).astype(np.float64)
    return 1.0 / counts[labels]


def train_loader(dataset, indices: np.ndarray, batch_size: int, *, seed: int, weighted: bool) -> DataLoader:
    """Training batches: class-weighted draws with replacement, or a seeded shuffle."""
    subset = Subset(dataset, np.asarray(indices).tolist())
    generator = torch.Generator().manual_seed(int(seed))
    if weighted:
        labels = dataset.labels[indices].numpy()
        weights = torch.as_tensor(class_weights(labels, len(dataset.class_names)), dtype=torch.double)
        sampler = WeightedRandomSampler(weights, num_samples=len(indices), replacement=True, generator=generator)
    else:
        sampler = RandomSampler(subset, generator=generator)
    return DataLoader(
        subset, batch_size=batch_size, sampler=sampler, collate_fn=dataset.collate, drop_last=len(indices) > batch_size
    )


def eval_loader(dataset, indices: np.ndarray, batch_size: int) -> DataLoader:
    """Batches in index order, for validation and prediction."""
    return DataLoader(
        Subset(dataset, np.asarray(indices).tolist()), batch_size=batch_size, shuffle=False, collate_fn=dataset.collate
    )


class WindowDataModule(pl.LightningDataModule):
    """The train / validation windows of one run: ``trainer.fit(module, datamodule=...)``.

    ``weighted`` draws training batches with class weights (the downstream protocol);
    pretraining uses a seeded shuffle (``weighted=False``).
    """

    def __init__(self, dataset, train: np.ndarray, val: np.ndarray, batch_size: int, *, seed: int, weighted: bool):
        super().__init__()
        self.dataset, self.train, self.val = dataset, np.asarray(train), np.asarray(val)
        self.batch_size, self.seed, self.weighted = batch_size, seed, weighted

    def train_dataloader(self) -> DataLoader:
        return train_loader(self.dataset, self.train, self.batch_size, seed=self.seed, weighted=self.weighted)

    def val_dataloader(self) -> DataLoader:
        return eval_loader(self.dataset, self.val, self.batch_size)
