"""Lightning modules, data loaders and the trainer (paper, Experimental Setup).

- :class:`ContrastivePretraining`: Eq. 1, encoder f_theta + projection p_phi trained with
  InfoNCE on two augmented views of every sequence.
- :class:`ActionPrediction`: Eq. 2, encoder + downstream decoder q_psi trained with
  cross-entropy on the next-frame ego action, in four modes: ``pf`` (fine-tune the
  pretrained encoder), ``url`` (freeze it), ``baseline_no_aug`` and ``baseline_aug``
  (the same architecture from scratch; Aug. applies the SSL augmentations).
- Training batches are drawn with class weights (inverse class frequency), as the
  paper's normalising sampling technique.
"""

from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path

import numpy as np
import pytorch_lightning as pl
import torch
import torch.nn.functional as F
from pytorch_lightning.callbacks import ModelCheckpoint
from pytorch_lightning.loggers import CSVLogger

from sglib.data.augment import augment
from sglib.data.batch import SequenceBatch
from torch.utils.data import DataLoader

from sglib.data.datamodule import eval_loader
from sglib.core.config import MODES, Config, ModelConfig, TrainerConfig
from sglib.learn.losses import info_nce
from sglib.learn.metrics import f1_scores
from sglib.models import ActionDecoder, ProjectionHead, SceneGraphEncoder

_VALIDATION_STREAM = 1 << 40  # generator offset so validation views never share draws with training


def make_encoder(in_channels: int, num_relations: int, m: ModelConfig) -> SceneGraphEncoder:
    """The encoder f_theta of Encoder Architecture, sized by a model config."""
    return SceneGraphEncoder(
        in_channels,
        hidden_channels=m.hidden_channels,
        embedding_size=m.embedding_size,
        num_relations=num_relations,
        num_layers=m.num_layers,
        pool_ratio=m.pool_ratio,
        conv=m.conv,
        pooling=m.pooling,
        temporal=m.temporal,
        dropout=m.dropout,
    )


def gather_rows(z: torch.Tensor) -> torch.Tensor:
    """Rows of ``z`` from every process of a DDP run, in rank order; ``z`` itself otherwise.

    Gradients flow back to each process's own rows (each process computes the same loss,
    so DDP's gradient average equals the one-process gradient of the global batch).
    """
    if (
        not (torch.distributed.is_available() and torch.distributed.is_initialized())
        or torch.distributed.get_world_size() == 1
    ):
        return z
    from torch.distributed._functional_collectives import all_gather_single

    return all_gather_single(z.contiguous(), 0, torch.distributed.group.WORLD)


def adam(params, lr: float, weight_decay: float) -> torch.optim.Adam:
    """The optimiser of both training stages (paper, Experimental Setup: Adam). ``foreach``: one
    pass of each update over all tensors, with the same arithmetic as the per-tensor loop that
    is torch's default on CPU (bit for bit), in a fraction of the time."""
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, foreach=True)


def _views_generator(seed: int, step: int, rank: int) -> torch.Generator:
    return torch.Generator().manual_seed(int(seed) * 1_000_003 + int(step) * 64 + int(rank))


class _SequenceBatchTransfer:
    """Moves a :class:`SequenceBatch` with its own ``to``, one pass over its fields (Lightning's
    generic collection walk recurses into the dataclass on every step)."""

    def transfer_batch_to_device(self, batch, device, dataloader_idx):
        if isinstance(batch, SequenceBatch):
            return batch.to(device)
        return super().transfer_batch_to_device(batch, device, dataloader_idx)


class _EpochMeans:
    """Epoch means of per-batch values, logged once per epoch.

    The same numbers as ``self.log(..., on_epoch=True)`` in every step (Lightning's mean: a
    float32 sum of value x batch size over the epoch, divided by the number of sequences),
    without its per-call cost: each such call walks Lightning's result collection (~2 ms, about
    a tenth of a downstream run). Under DDP each process's mean is averaged (``sync_dist``),
    the global mean for the equal shards of a distributed sampler.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._epoch_sums: dict[str, tuple[torch.Tensor, int]] = {}

    def add_to_epoch_mean(self, name: str, value: torch.Tensor, batch_size: int) -> None:
        total, count = self._epoch_sums.get(name, (torch.zeros((), dtype=torch.float32), 0))
        self._epoch_sums[name] = (total + value.detach() * batch_size, count + batch_size)

    def log_epoch_means(self, prefix: str) -> None:
        """Log and reset the means whose names start with ``prefix`` (``train_`` or ``val_``)."""
        for name in [n for n in self._epoch_sums if n.startswith(prefix)]:
            total, count = self._epoch_sums.pop(name)
            self.log(name, total / count, prog_bar=name.endswith("_loss"), batch_size=1, sync_dist=True)

    def on_train_epoch_start(self):  # nothing left over from steps that ended no epoch (lr_find)
        self._epoch_sums = {n: v for n, v in self._epoch_sums.items() if not n.startswith("train_")}

    def on_validation_epoch_start(self):
        self._epoch_sums = {n: v for n, v in self._epoch_sums.items() if not n.startswith("val_")}

    def on_train_epoch_end(self):
        self.log_epoch_means("train_")

    def on_validation_epoch_end(self):
        self.log_epoch_means("val_")


class ContrastivePretraining(_SequenceBatchTransfer, _EpochMeans, pl.LightningModule):
    """Eq. 1: argmin over theta, phi of L_con(p_phi(f_theta(G~1)), p_phi(f_theta(G~2)))."""

    def __init__(self, in_channels: int, num_relations: int, model: dict, pretrain: dict, seed: int = 0):
        super().__init__()
        self.save_hyperparameters()
        m = ModelConfig(**model)  # hyperparameters stay plain values (save_hyperparameters); one conversion
        self.encoder = make_encoder(in_channels, num_relations, m)
        self.projection = ProjectionHead(m.embedding_size, m.hidden_channels, m.projection_size)
        self.lr = pretrain["lr"]

    def project_views(self, batch, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """Projections z1, z2 of two augmented views of every sequence in ``batch``."""
        p = self.hparams.pretrain
        views = [
            augment(batch, node_drop=p["node_drop"], proximity_shift=p["proximity_shift"], generator=generator)
            for _ in range(2)
        ]
        z1, z2 = (self.projection(self.encoder(view).context) for view in views)
        return z1, z2

    def contrastive_loss(self, batch, generator: torch.Generator) -> torch.Tensor:
        """InfoNCE over the global batch: under DDP every process gathers all processes'
        projections, so the negatives are those of one device running the whole batch
        (InfoNCE over N is not the mean of InfoNCE over N/2 per process)."""
        z1, z2 = (gather_rows(z) for z in self.project_views(batch, generator))
        return info_nce(z1, z2, tau=self.hparams.pretrain["tau"])

    def training_step(self, batch, batch_idx):
        loss = self.contrastive_loss(batch, _views_generator(self.hparams.seed, self.global_step, self.global_rank))
        self.add_to_epoch_mean("train_loss", loss, batch.num_sequences)
        return loss

    def validation_step(self, batch, batch_idx):
        generator = _views_generator(self.hparams.seed, _VALIDATION_STREAM + batch_idx, self.global_rank)
        self.add_to_epoch_mean("val_loss", self.contrastive_loss(batch, generator), batch.num_sequences)

    def configure_optimizers(self):
        return adam(self.parameters(), self.lr, self.hparams.pretrain["weight_decay"])


class ActionPrediction(_SequenceBatchTransfer, _EpochMeans, pl.LightningModule):
    """Eq. 2: argmin over theta*, psi of L_sup(q_psi(f_theta*(G)), y), cross-entropy."""

    def __init__(
        self,
        in_channels: int,
        num_relations: int,
        num_classes: int,
        model: dict,
        mode: str,
        lr: float,
        weight_decay: float,
        node_drop: float = 0.2,
        proximity_shift: float = 0.2,
        seed: int = 0,
        encoder_lr: float | None = None,
    ):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose from {MODES}")
        self.save_hyperparameters()
        m = ModelConfig(**model)  # hyperparameters stay plain values (save_hyperparameters); one conversion
        self.encoder = make_encoder(in_channels, num_relations, m)
        self.decoder = ActionDecoder(m.embedding_size, num_classes)
        self.lr = lr
        if mode == "url":
            self.encoder.requires_grad_(False).eval()

    def train(self, mode: bool = True):
        """URL keeps the frozen encoder in eval mode too (no dropout, no norm-statistics updates)."""
        super().train(mode)
        if self.hparams.mode == "url":
            self.encoder.eval()
        return self

    def forward(self, batch):
        out = self.encoder(batch)
        return self.decoder(out.context, out.state), out

    def training_step(self, batch, batch_idx):
        if self.hparams.mode == "baseline_aug":
            generator = _views_generator(self.hparams.seed, self.global_step, self.global_rank)
            batch = augment(
                batch,
                node_drop=self.hparams.node_drop,
                proximity_shift=self.hparams.proximity_shift,
                generator=generator,
            )
        logits, _ = self(batch)
        loss = F.cross_entropy(logits, batch.y)
        self.add_to_epoch_mean("train_loss", loss, batch.num_sequences)
        return loss

    def validation_step(self, batch, batch_idx):
        logits, _ = self(batch)
        self.add_to_epoch_mean("val_loss", F.cross_entropy(logits, batch.y), batch.num_sequences)
        self.add_to_epoch_mean("val_acc", (logits.argmax(1) == batch.y).float().mean(), batch.num_sequences)
        self._validation.append((batch.y, logits.argmax(1)))

    def on_validation_epoch_start(self):
        super().on_validation_epoch_start()
        self._validation = []

    def on_validation_epoch_end(self):
        """Weighted F1 of the epoch's validation predictions (the table's metric), logged per
        epoch so that a run's stability over its last epochs can be reported."""
        super().on_validation_epoch_end()
        if self._validation:
            y, pred = (torch.cat(part).cpu().numpy() for part in zip(*self._validation))
            self.log("val_weighted_f1", f1_scores(y, pred, self.hparams.num_classes)["weighted_f1"])

    def configure_optimizers(self):
        """Adam; ``encoder_lr`` (PF) gives the pretrained encoder its own, smaller rate."""
        decoder = list(self.decoder.parameters())
        encoder = [p for p in self.encoder.parameters() if p.requires_grad]
        encoder_lr = self.hparams.encoder_lr or self.lr
        groups = [{"params": decoder, "lr": self.lr}] + ([{"params": encoder, "lr": encoder_lr}] if encoder else [])
        return adam(groups, self.lr, self.hparams.weight_decay)


def device_options(trainer: TrainerConfig) -> dict:
    """The Lightning Trainer arguments that place a run on devices and nodes (DDP and all) at its precision."""
    return {
        "accelerator": trainer.accelerator,
        "devices": trainer.devices,
        "strategy": trainer.strategy,
        "num_nodes": trainer.num_nodes,
        "precision": trainer.precision,
    }


def make_trainer(config: Config, folder: Path, max_epochs: int) -> pl.Trainer:
    """A Lightning trainer: CSV logs and the last checkpoint in ``folder``; a progress bar only in a terminal.

    Deterministic algorithms stay on; only their NaN-filling of fresh allocations is switched off.
    """
    logging.getLogger("pytorch_lightning").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=".*Checkpoint directory.*exists and is not empty.*")
    warnings.filterwarnings("ignore", message=".*LeafSpec.*")
    warnings.filterwarnings("ignore", message=".*does not have many workers.*")
    warnings.filterwarnings("ignore", message=".*overridden `transfer_batch_to_device`.*")  # ours, for SequenceBatch
    warnings.filterwarnings("ignore", message=".*module\\(s\\) in eval mode at the start of training.*")
    trainer = pl.Trainer(
        max_epochs=max_epochs,
        **device_options(config.trainer),
        deterministic=True,
        logger=CSVLogger(folder, name="logs", version=""),
        callbacks=[ModelCheckpoint(dirpath=folder, filename="model", save_top_k=1, enable_version_counter=False)],
        enable_progress_bar=sys.stdout.isatty(),
        enable_model_summary=False,
        log_every_n_steps=1,
        num_sanity_val_steps=0,
    )
    # deterministic=True also makes every torch.empty fill its memory with NaN, a debugging aid
    # (no kernel here reads memory it did not write) that costs ~5% of a pretraining step on CPU.
    torch.utils.deterministic.fill_uninitialized_memory = False
    return trainer


def find_lr(trainer: pl.Trainer, module: pl.LightningModule, train: DataLoader, val: DataLoader) -> float:
    """Lightning's learning-rate finder (the paper tuned lr with ``lr_find``); sets ``module.lr``."""
    from pytorch_lightning.tuner import Tuner

    finder = Tuner(trainer).lr_find(module, train_dataloaders=train, val_dataloaders=val, update_attr=True)
    return float(finder.suggestion())


@torch.no_grad()
def predict(module: pl.LightningModule, dataset, indices: np.ndarray, batch_size: int = 512) -> dict[str, np.ndarray]:
    """Encoder outputs (and class probabilities for :class:`ActionPrediction`) of ``indices``.

    Node-level arrays cover every input node of every frame, in collation order, with
    ``node_ptr`` over the S*T graphs.
    """
    module.eval()
    parts: dict[str, list] = {
        k: [] for k in ("context", "temporal_weights", "node_scores", "kept", "graph_sizes", "probs")
    }
    for batch in eval_loader(dataset, indices, batch_size):
        if isinstance(module, ActionPrediction):
            logits, out = module(batch)
            parts["probs"].append(torch.softmax(logits, 1))
        else:
            out = module.encoder(batch)
        kept = torch.zeros(batch.num_nodes, dtype=torch.bool)
        kept[out.kept] = True
        parts["context"].append(out.context)
        parts["temporal_weights"].append(out.temporal_weights)
        parts["node_scores"].append(out.node_scores)
        parts["kept"].append(kept)
        parts["graph_sizes"].append(torch.bincount(batch.batch, minlength=batch.num_graphs))
    result = {k: torch.cat(v).numpy() for k, v in parts.items() if v}
    result["node_ptr"] = np.concatenate([[0], np.cumsum(result.pop("graph_sizes"))])
    return result
