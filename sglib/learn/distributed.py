"""Pretraining and depth estimation on several devices with Lightning DDP (docs/distributed.md).

The paper pretrains with batch 256 (Experimental Setup); under DDP that batch is the
*global* one: each of the W processes draws ``batch / W`` sequences (Lightning's
DistributedSampler shards the training split), augments them from its own generator
stream, and :meth:`sglib.learn.modules.ContrastivePretraining.contrastive_loss` gathers every
process's projections, so each process computes InfoNCE over the whole global batch and
DDP's averaged gradient is the one-device gradient of that batch.

- :func:`pretrain_config`: a profile's config with trainer options and the per-process batch
  (:func:`per_process_batch`).
- :func:`record_steps`: a few pretraining steps under any strategy, recording each rank's
  initial and final parameters, its batches, losses and synchronised gradients.
- :class:`FrameImages` + :class:`DepthPredictor`: box RIDs (paper, Data Preprocessing) through
  Lightning's predict loop, so frames spread over devices; :func:`predict_frame_rids` runs it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytorch_lightning as pl
import torch
from torch.utils.data import DataLoader, Dataset

from sglib.core.atomic import atomic_path
from sglib.core.config import Config, TrainerConfig, profile_config
from sglib.data.depth import load_rgb
from sglib.data.rids import median_in_boxes
from sglib.core.errors import InputError
from sglib.learn.modules import device_options


def world_size(trainer: TrainerConfig) -> int:
    """Processes of a run: devices per node x nodes (``devices`` must be a count)."""
    if not isinstance(trainer.devices, int) or trainer.devices < 1 or trainer.num_nodes < 1:
        raise InputError(f"devices and num_nodes must be positive counts, got {trainer.devices!r} and {trainer.num_nodes!r}")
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
        raise InputError(f"global batch {total} does not split evenly over {processes} processes; pass a batch size divisible by {processes}")
    return config.override(pretrain={"batch_size": total // processes})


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
        self.record = {"rank": trainer.global_rank, "initial": self._parameters(pl_module), "indices": [], "losses": [], "grads": []}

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
    module = ContrastivePretraining(dataset.num_features, dataset.store.num_relations, asdict(config.model), asdict(config.pretrain), config.seed)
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


class FrameImages(Dataset):
    """The frames (FrameTable rows) that hold boxes, with their RGB image and boxes."""

    def __init__(self, ann, rows: np.ndarray):
        ptr = ann.frames.box_ptr
        rows = np.asarray(rows, dtype=np.int64)
        self.ann = ann
        self.rows = rows[ptr[rows + 1] > ptr[rows]]

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> dict:
        row = int(self.rows[i])
        ptr = self.ann.frames.box_ptr
        return {"row": row, "image": load_rgb(self.ann, row), "boxes": self.ann.boxes.box[ptr[row] : ptr[row + 1]]}

    @staticmethod
    def collate(items: list[dict]) -> list[dict]:
        return items  # images differ in size: the backend batches them itself


class DepthPredictor(pl.LightningModule):
    """Box RIDs of a batch of :class:`FrameImages` from a backend's ``rid_maps(images)``
    (e.g. :class:`sglib.data.depth.DptDepth`); ``predict_step`` returns ``(row, rids)`` pairs.

    A backend whose ``model`` is a torch module has it registered here, so Lightning moves
    it to each process's device; the backend's ``device`` attribute follows.
    """

    def __init__(self, backend):
        super().__init__()
        self.backend = backend
        if isinstance(getattr(backend, "model", None), torch.nn.Module):
            self.model = backend.model

    def on_predict_start(self):
        if hasattr(self.backend, "device"):
            self.backend.device = self.device

    def predict_step(self, batch: list[dict], batch_idx: int) -> list[tuple[int, np.ndarray]]:
        maps = self.backend.rid_maps([item["image"] for item in batch])
        return [(item["row"], median_in_boxes(rid_map, item["boxes"])) for item, rid_map in zip(batch, maps)]


class _RankWriter(pl.callbacks.BasePredictionWriter):
    """Each rank's ``(row, rids)`` pairs to ``folder/rank<r>.npz``, then a barrier."""

    def __init__(self, folder: Path):
        super().__init__(write_interval="epoch")
        self.folder = folder

    def write_on_epoch_end(self, trainer, pl_module, predictions, batch_indices):
        pairs = [pair for batch in predictions for pair in batch]
        rids = [r for _, r in pairs]
        with atomic_path(self.folder / f"rank{trainer.global_rank}.npz") as tmp:
            with open(tmp, "wb") as handle:
                np.savez(
                    handle,
                    rows=np.array([row for row, _ in pairs], dtype=np.int64),
                    counts=np.array([len(r) for r in rids], dtype=np.int64),
                    rids=np.concatenate(rids).astype(np.float32) if rids else np.empty(0, np.float32),
                )
        trainer.strategy.barrier()


def predict_frame_rids(
    ann, rows: np.ndarray, backend, trainer: TrainerConfig, folder: str | Path, batch_size: int = 4
) -> list[np.ndarray]:
    """Box RIDs per row of ``rows`` (as ``backend.frame_rids``) with frames spread over the
    devices of ``trainer``; ``folder`` (visible to every node) holds the ranks' parts
    until they are merged. Frames without boxes need neither image nor model; fewer
    frames than processes are computed by each process itself."""
    folder = Path(folder)
    frames = FrameImages(ann, rows)
    runner = pl.Trainer(
        **device_options(trainer),
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[_RankWriter(folder)],
    )
    out = {int(r): np.empty(0, dtype=np.float32) for r in rows}
    if len(frames) < runner.world_size:  # Lightning's predict sampler needs a frame per process
        if len(frames):
            out.update(DepthPredictor(backend).predict_step([frames[i] for i in range(len(frames))], 0))
        return [out[int(r)] for r in rows]
    loader = DataLoader(frames, batch_size=batch_size, shuffle=False, collate_fn=FrameImages.collate)
    runner.predict(DepthPredictor(backend), loader, return_predictions=False)
    for rank in range(runner.world_size):
        with np.load(folder / f"rank{rank}.npz") as part:
            out.update(zip(part["rows"].tolist(), np.split(part["rids"], np.cumsum(part["counts"])[:-1])))
    runner.strategy.barrier()
    if runner.is_global_zero:
        shutil.rmtree(folder, ignore_errors=True)
    return [out[int(r)] for r in rows]
