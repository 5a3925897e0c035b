"""``sglib depth``: the box RIDs of every window frame through DPT at ROAD's scale (paper,
Data Preprocessing), on one device or several with Lightning's ``Trainer.predict``.

- **What is missing.** The frames with boxes are cut into shards
  (:func:`sglib.data.rids.plan_shards`, a function of the frames only, so every process of a
  run plans the same); shard ``i`` belongs to process ``i mod W``, which skips it where the
  RID cache (:func:`sglib.data.rids.rid_cache_dir`) holds all its frames: a rerun after an
  interruption computes only the missing shards.
- **Loaders.** One item of :class:`ShardBatches` is one batch of one shard: its JPEGs decoded
  and DPT's preprocessing done in a DataLoader worker (``workers``), the batches exactly those
  of :meth:`sglib.data.depth.DptDepth.frame_rids`, so the RIDs are the same.
- **Devices.** Under DDP every process takes whole shards, round-robin (:func:`shards_of`);
  :class:`DepthModule` runs the model on its device, :class:`ShardWriter` (a
  ``BasePredictionWriter``) writes each shard atomically once its last batch is in, and
  :class:`Progress` prints frames/s and the time left.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytorch_lightning as pl
from torch.utils.data import DataLoader, Dataset

from sglib.core.config import Config, TrainerConfig
from sglib.data import depth, rids
from sglib.data.depth import load_rgb
from sglib.learn.modules import device_options


class ShardBatches(Dataset):
    """Batches of ``batch_size`` frames of the given shards; item ``i`` is the ``i``-th batch,
    decoded and preprocessed (``pixel_values``) with its rows, image sizes and boxes."""

    def __init__(self, ann, shards: list[tuple[int, np.ndarray]], processor, batch_size: int):
        self.ann = ann
        self.processor = processor
        self.items = [(index, rows[start : start + batch_size], start + batch_size >= len(rows))
                      for index, rows in shards for start in range(0, len(rows), batch_size)]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict:
        shard, rows, last = self.items[i]
        ptr = self.ann.frames.box_ptr
        images = [load_rgb(self.ann, int(r)) for r in rows]
        return {"pixel_values": self.processor(images=images, return_tensors="pt")["pixel_values"],
                "shard": shard, "last": last, "rows": rows, "shapes": [image.shape[:2] for image in images],
                "boxes": [self.ann.boxes.box[ptr[r] : ptr[r + 1]] for r in rows]}


class ShardData(pl.LightningDataModule):
    """The predict loader of one process: the shards it was dealt (:func:`shards_of`)."""

    def __init__(self, ann, shards: list[tuple[int, np.ndarray]], processor, batch_size: int, workers: int):
        super().__init__()
        self.ann, self.shards, self.processor, self.batch_size, self.workers = ann, shards, processor, batch_size, workers

    def predict_dataloader(self) -> DataLoader:
        """Workers forked on Linux (they decode on the CPU only; a process started by spawn, as
        ``ddp_spawn`` ranks are, would otherwise spawn its workers, seconds of imports each)."""
        fork = "fork" if self.workers and sys.platform.startswith("linux") else None
        return DataLoader(ShardBatches(self.ann, self.shards, self.processor, self.batch_size), batch_size=None,
                          num_workers=self.workers, prefetch_factor=4 if self.workers else None, multiprocessing_context=fork)


class DepthModule(pl.LightningModule):
    """DPT's forward and post-processing of a :class:`~sglib.data.depth.DptDepth` backend on
    this process's device; ``predict_step`` returns the box RIDs of each frame of the batch."""

    def __init__(self, backend):
        super().__init__()
        self.backend = backend
        self.model = backend.model  # registered, so Lightning moves it to the device

    def on_predict_start(self) -> None:
        self.backend.device = str(self.device)

    def predict_step(self, batch: dict, batch_idx: int) -> list[np.ndarray]:
        predicted = self.backend.predict(batch["pixel_values"])
        return [rids.median_in_boxes(self.backend.postprocess(p, shape), boxes)
                for p, shape, boxes in zip(predicted, batch["shapes"], batch["boxes"])]


class ShardWriter(pl.callbacks.BasePredictionWriter):
    """Each shard's RIDs into the cache folder (:func:`sglib.data.rids.write_shard`) once its
    last batch is predicted; a shard cut short by an interruption is never written."""

    def __init__(self, folder: Path, ann, shards: dict[int, np.ndarray], tag: str):
        super().__init__(write_interval="batch")
        self.folder, self.ann, self.shards, self.tag = folder, ann, shards, tag
        self.pending: dict[int, list[np.ndarray]] = {}
        self.written: list[Path] = []

    def write_on_batch_end(self, trainer, pl_module, prediction, batch_indices, batch, batch_idx, dataloader_idx=0):
        values = self.pending.setdefault(batch["shard"], [])
        values.extend(prediction)
        if batch["last"]:
            shard = batch["shard"]
            self.written.append(rids.write_shard(self.folder, self.ann, self.shards[shard], self.pending.pop(shard), self.tag))


class Progress(pl.Callback):
    """One line on stderr every ``every`` seconds (and at the end) from the first process: its
    frames done, frames/s and the time its share has left."""

    def __init__(self, every: float = 10.0, stream=None):
        self.every, self.stream = every, stream or sys.stderr

    def on_predict_start(self, trainer, pl_module):
        loader = trainer.predict_dataloaders
        self.total = sum(len(rows) for _, rows, _ in loader.dataset.items)
        self.done, self.started, self.last = 0, time.perf_counter(), 0.0

    def on_predict_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        self.done += len(batch["rows"])
        now = time.perf_counter() - self.started
        if trainer.is_global_zero and (now - self.last >= self.every or self.done == self.total):
            self.last = now
            rate = self.done / now if now > 0 else 0.0
            left = (self.total - self.done) / rate if rate else 0.0
            print(f"sglib depth: {self.done}/{self.total} frames of this process, {rate:.1f} frames/s, about {left:.0f} s left",
                  file=self.stream, flush=True)


def shards_of(ann, rows: np.ndarray, folder: Path, tag: str, rank: int, world: int) -> list[tuple[int, np.ndarray]]:
    """The shards (index, rows) of the frame ``rows`` with boxes that process ``rank`` of
    ``world`` computes: those of index ``rank mod world`` that ``folder`` does not hold in full."""
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    ptr = ann.frames.box_ptr
    shards = rids.plan_shards(ann, rows[ptr[rows + 1] > ptr[rows]])
    _, done = rids.read_shards(folder, ann, tag)
    return [(i, shards[i]) for i in range(rank, len(shards), world) if not done[shards[i]].all()]


class _Plan(pl.Callback):
    """Deals this process its shards once the processes are up (rank and world size known)."""

    def __init__(self, data: ShardData, writer: ShardWriter, rows: np.ndarray, folder: Path, tag: str):
        self.data, self.writer, self.rows, self.folder, self.tag = data, writer, rows, folder, tag

    def setup(self, trainer, pl_module, stage):
        self.data.shards = shards_of(self.data.ann, self.rows, self.folder, self.tag, trainer.global_rank, trainer.world_size)
        self.writer.shards = dict(self.data.shards)


def predict_rids(ann, rows: np.ndarray, backend, folder: Path, trainer: TrainerConfig, *, workers: int = 2,
                 progress_every: float = 10.0) -> dict:
    """Fill the RID cache ``folder`` of a DPT ``backend`` for the frame ``rows``: the missing
    shards through ``Trainer.predict`` on the devices of ``trainer`` (the forward's precision is
    the backend's). Returns the frames and shards this process computed and its seconds."""
    started = time.perf_counter()
    tag = rids.backend_tag(backend)
    data = ShardData(ann, [], backend.processor, backend.batch_size, workers)
    writer = ShardWriter(folder, ann, {}, tag)
    runner = pl.Trainer(**{**device_options(trainer), "precision": "32-true"}, logger=False, enable_progress_bar=False,
                        enable_model_summary=False, enable_checkpointing=False, use_distributed_sampler=False,
                        callbacks=[_Plan(data, writer, rows, folder, tag), writer, Progress(progress_every)])
    with warnings.catch_warnings():  # batches carry their rows: the writer needs no sampler indices
        warnings.filterwarnings("ignore", message=".*Couldn't infer the batch indices.*")
        warnings.filterwarnings("ignore", message=".*Total length of `DataLoader` across ranks is zero.*")
        runner.predict(DepthModule(backend), datamodule=data, return_predictions=False)
    return {"frames": int(sum(len(s) for _, s in data.shards)), "shards": len(writer.written), "seconds": time.perf_counter() - started}


def fill_cache(config: Config, *, device: str = "auto", devices: int = 1, strategy: str = "auto", num_nodes: int = 1,
               batch_size: int = 8, precision: str = "32", workers: int = 2, progress_every: float = 10.0) -> str:
    """``sglib depth``: the box RIDs of every window frame of ``config``'s dataset into its depth
    cache (the one :func:`sglib.data.dataset.load_sequences` reads); DPT through
    :func:`predict_rids` on ``devices`` x ``num_nodes`` processes of ``device``, any other
    backend in this process (:func:`sglib.data.rids.box_rids`). Returns one line to print."""
    from sglib.data.dataset import load_annotations
    from sglib.data.windows import make_windows

    d = config.data
    accelerator = "gpu" if depth.torch_device(device) == "cuda" else "cpu"
    ann, _ = load_annotations(d)
    rows = np.unique(make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride).rows)
    backend = depth.make_backend(d.depth_backend, ann, d.dpt_weights, precision=precision, device="cpu",
                                 batch_size=batch_size)  # Lightning moves DPT to each process's device
    folder = rids.rid_cache_dir(ann, backend)
    if backend.name != "dpt":
        rids.box_rids(ann, rows, backend, folder)
        return f"{folder}: box RIDs of {len(rows)} window frames ({backend.name})"
    trainer = TrainerConfig(accelerator=accelerator, devices=devices, strategy=strategy, num_nodes=num_nodes)
    done = predict_rids(ann, rows, backend, folder, trainer, workers=workers, progress_every=progress_every)
    return (f"{folder}: {done['frames']} frame(s) in {done['shards']} shard(s) computed by this process "
            f"in {done['seconds']:.1f} s")
