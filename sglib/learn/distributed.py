"""Pretraining on several devices with Lightning DDP (docs/distributed.md; depth on several
devices: :mod:`sglib.learn.depth_engine`).

The paper pretrains with batch 256 (Experimental Setup); under DDP that batch is the
*global* one: each of the W processes draws ``batch / W`` sequences (Lightning's
DistributedSampler shards the training split), augments them from its own generator
stream, and :meth:`sglib.learn.modules.ContrastivePretraining.contrastive_loss` gathers every
process's projections, so each process computes InfoNCE over the whole global batch and
DDP's averaged gradient is the one-device gradient of that batch.

- :func:`pretrain_config`: a profile's config with trainer options and the per-process batch
  (:func:`per_process_batch`).
- :func:`check_rank_batches`: a training split too small for every process to draw a batch
  is an error before training starts.
- :func:`record_steps`: a few pretraining steps under any strategy, recording each rank's
  initial and final parameters, its batches, losses and synchronised gradients.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytorch_lightning as pl
import torch

from sglib.core.atomic import atomic_path
from sglib.core.config import Config, TrainerConfig, profile_config
from sglib.core.errors import InputError
from sglib.learn.modules import device_options


def world_size(trainer: TrainerConfig) -> int:
    """Processes of a run: devices per node x nodes (``devices`` must be a count)."""
    if not isinstance(trainer.devices, int) or trainer.devices < 1 or trainer.num_nodes < 1:
        raise InputError(
            f"devices and num_nodes must be positive counts, got {trainer.devices!r} and {trainer.num_nodes!r}"
        )
    return trainer.devices * trainer.num_nodes


def pretrain_config(
    profile: str | None = None,
    *,
    road_root: str | None = None,
    batch_size: int | None = None,
    **trainer,
) -> Config:
    """The config of ``profile`` with trainer overrides (accelerator, devices, strategy,
    num_nodes) and the per-process batch that keeps the global batch at ``batch_size``
    (default: the profile's pretraining batch, 256 in ``paper``)."""
    config = profile_config(profile, trainer=trainer)
    if road_root:
        config = config.override(data={"road_root": road_root})
    return per_process_batch(config, batch_size)


def per_process_batch(config: Config, batch_size: int | None = None) -> Config:
    """``config`` with the per-process pretraining batch that keeps the global batch at
    ``batch_size`` (default: the config's) over its devices x nodes."""
    total = batch_size or config.pretrain.batch_size
    processes = world_size(config.trainer)
    if total % processes:
        raise InputError(
            f"global batch {total} does not split evenly over {processes} processes; "
            f"pass a batch size divisible by {processes}"
        )
    return config.override(pretrain={"batch_size": total // processes})


def check_rank_batches(config: Config, dataset) -> None:
    """Before a pretraining under ``config.trainer``: each of its processes draws an equal share
    of the training split (Lightning's DistributedSampler) and drops its last incomplete batch
    where the split holds more than one batch (:func:`sglib.data.datamodule.train_loader`), so
    a share smaller than the per-process batch would train on nothing: an InputError."""
    from sglib.data.dataset import split_indices

    processes, batch = world_size(config.trainer), config.pretrain.batch_size
    train = len(split_indices(config, dataset)[0])
    share = -(-train // processes)
    if train > batch and share < batch:
        raise InputError(
            f"{train} training sequences give each of {processes} processes {share}, fewer than its "
            f"batch of {batch}: every process would train on nothing; pass a global batch of at most "
            f"{share * processes} (--batch-size) or use fewer processes"
        )


class StepRecorder(pl.Callback):
    """Each rank's parameters before training and after it, and per optimizer step its
    batch (window ids), loss and gradients after DDP's all-reduce, saved to
    ``folder/rank<r>.pt``."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    @staticmethod
    def _parameters(module: pl.LightningModule) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().clone() for k, v in module.named_parameters()}

    def on_train_start(self, trainer, pl_module):
        self.record = {
            "rank": trainer.global_rank,
            "initial": self._parameters(pl_module),
            "indices": [],
            "losses": [],
            "grads": [],
        }

    def on_before_optimizer_step(self, trainer, pl_module, optimizer):
        grads = {k: v.grad.detach().cpu().clone() for k, v in pl_module.named_parameters() if v.grad is not None}
        self.record["grads"].append(grads)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.record["indices"].append(batch.index.tolist())
        self.record["losses"].append(float(outputs["loss"]))

    def on_train_end(self, trainer, pl_module):
        self.record["final"] = self._parameters(pl_module)
        with atomic_path(self.folder / f"rank{trainer.global_rank}.pt") as tmp:
            torch.save(self.record, tmp)


def record_steps(config: Config, dataset, indices: np.ndarray, steps: int, folder: str | Path) -> list[dict]:
    """Run ``steps`` pretraining steps on windows ``indices`` under ``config.trainer``
    (per-process batch ``config.pretrain.batch_size``) and return every rank's
    :class:`StepRecorder` record, in rank order.

    Made to check a DDP setup: the ranks must end with identical parameters, and the
    losses and gradients must equal one process's on the concatenated rank batches.
    """
    from dataclasses import asdict

    from sglib.data.datamodule import train_loader
    from sglib.learn.modules import ContrastivePretraining

    folder = Path(folder)
    pl.seed_everything(config.seed, workers=True, verbose=False)
    module = ContrastivePretraining(
        dataset.num_features, dataset.store.num_relations, asdict(config.model), asdict(config.pretrain), config.seed
    )
    trainer = pl.Trainer(
        max_steps=steps,
        **device_options(config.trainer),
        deterministic=True,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        callbacks=[StepRecorder(folder)],
    )
    trainer.fit(module, train_loader(dataset, indices, config.pretrain.batch_size, seed=config.seed, weighted=False))
    trainer.strategy.barrier()
    return [torch.load(folder / f"rank{r}.pt", weights_only=True) for r in range(trainer.world_size)]
