"""``sglib depth``: the box RIDs of every window frame through DPT at ROAD's scale (paper,
Data Preprocessing), on one device or several with Lightning's ``Trainer.predict``.

- **What is missing.** The frames with boxes are cut into shards
  (:func:`sglib.data.rids.plan_shards`, a function of the frames only, so every process of a
  run plans the same); shard ``i`` belongs to process ``i mod W``, which skips it where the
  RID cache (:func:`sglib.data.rids.rid_cache_dir`) holds all its frames: a rerun after an
  interruption computes only the missing shards.
- **Loaders.** One item of :class:`ShardBatches` is one batch of one shard: its JPEGs decoded
  and DPT's preprocessing done in a DataLoader worker (``workers``), the batches exactly those
  of :meth:`sglib.data.depth.DptDepth.frame_rids`, so the RIDs are the same. Without
  ``rgb-images/``, :class:`VideoBatches` gives the same batches from ``videos/``, each video
  decoded once, in order, by one worker (their decoding, :func:`sglib.data.video.read_jpeg` and
  ``read_frames``). A frame that fails is one error line naming it.
- **No silent pass elsewhere.** :func:`require_rids` stops every other command on a real ROAD
  folder whose DPT RIDs are not all cached, naming the ``sglib depth`` command to run.
- **Devices.** Under DDP every process takes whole shards, round-robin (:func:`shards_of`);
  :class:`DepthModule` runs the model on its device, :class:`ShardWriter` (a
  ``BasePredictionWriter``) writes each shard atomically once its last batch is in, and
  :class:`Progress` prints frames/s and the time left.
"""

from __future__ import annotations

import logging
import sys
import time
import warnings
from contextlib import contextmanager
from itertools import islice
from pathlib import Path
from types import SimpleNamespace
from typing import Iterator

import numpy as np
import pytorch_lightning as pl
from torch.utils.data import DataLoader, Dataset, IterableDataset, get_worker_info

from sglib.core.cache import Cache
from sglib.core.config import Config, TrainerConfig
from sglib.core.errors import InputError
from sglib.data import depth, dpt_settings, rids, video
from sglib.data.video import read_jpeg
from sglib.learn.cuda import no_cuda_hint
from sglib.learn.modules import device_options


class _Batches:
    """Batches of ``batch_size`` frames of the given shards: ``items[i]`` is (shard, rows,
    last); :meth:`batch` decodes and preprocesses one (``pixel_values``) with its rows, image
    sizes and boxes."""

    def __init__(self, ann, shards: list[tuple[int, np.ndarray]], processor, batch_size: int):
        self.ann = ann
        self.processor = processor
        self.items = [
            (index, rows[start : start + batch_size], start + batch_size >= len(rows))
            for index, rows in shards
            for start in range(0, len(rows), batch_size)
        ]

    def batch(self, i: int, names: list[str], frames: Iterator[np.ndarray]) -> dict:
        """Item ``i`` from the RGB images ``frames`` of its frames ``names``; a failure is
        ``{"error": line}`` naming the frame, for :class:`DepthModule` to raise in the main
        process (a worker's exception would come back as its whole traceback on one line)."""
        shard, rows, last = self.items[i]
        ptr = self.ann.frames.box_ptr
        images = []
        try:
            images.extend(frames)
            pixel_values = self.processor(images=images, return_tensors="pt")["pixel_values"]
        except InputError as error:
            return {"error": str(error)}
        except Exception as error:
            name = names[len(images)] if len(images) < len(names) else f"{names[0]} to {names[-1]}"
            return {"error": f"{name}: {type(error).__name__}: {(str(error).splitlines() or [''])[0]}"}
        return {
            "pixel_values": pixel_values,
            "shard": shard,
            "last": last,
            "rows": rows,
            "names": names,
            "shapes": [image.shape[:2] for image in images],
            "boxes": [self.ann.boxes.box[ptr[r] : ptr[r + 1]] for r in rows],
        }


class ShardBatches(_Batches, Dataset):
    """The batches of frames under ``rgb-images/``, in any order (:func:`read_jpeg`)."""

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict:
        paths = [self.ann.image_path(int(r)) for r in self.items[i][1]]
        return self.batch(i, [str(path) for path in paths], (read_jpeg(path) for path in paths))


class VideoBatches(_Batches, IterableDataset):
    """The batches of frames of ``videos/<video>.mp4``, each video decoded once in order
    (:func:`sglib.data.video.read_frames`) by one loader worker (videos dealt round-robin)."""

    def __iter__(self) -> Iterator[dict]:
        worker = get_worker_info()
        frames = self.ann.frames
        videos = sorted({int(frames.video[rows[0]]) for _, rows, _ in self.items})
        for v in videos[worker.id :: worker.num_workers] if worker else videos:
            mine = [i for i, (_, rows, _) in enumerate(self.items) if frames.video[rows[0]] == v]
            path = video.video_path(self.ann.root, self.ann.videos[v])
            decoded = video.read_frames(path, (int(frames.frame[r]) for i in mine for r in self.items[i][1]))
            for i in mine:
                rows = self.items[i][1]
                names = [f"{path} frame {int(frames.frame[r])}" for r in rows]
                batch = self.batch(i, names, (image for _, image in islice(decoded, len(rows))))
                yield batch
                if "error" in batch:
                    return


class ShardData(pl.LightningDataModule):
    """The predict loader of one process: the shards it was dealt (:func:`shards_of`), from
    ``rgb-images/`` or, without it, ``videos/`` (:func:`sglib.data.video.frame_source`)."""

    def __init__(self, ann, shards: list[tuple[int, np.ndarray]], processor, batch_size: int, workers: int):
        super().__init__()
        self.ann, self.shards, self.processor, self.batch_size, self.workers = (
            ann,
            shards,
            processor,
            batch_size,
            workers,
        )
        self.batches = VideoBatches if video.frame_source(ann.root) == video.VIDEOS else ShardBatches

    def predict_dataloader(self) -> DataLoader:
        """Workers forked on Linux (they decode on the CPU only; a process started by spawn, as
        ``ddp_spawn`` ranks are, would otherwise spawn its workers, seconds of imports each)."""
        fork = "fork" if self.workers and sys.platform.startswith("linux") else None
        return DataLoader(
            self.batches(self.ann, self.shards, self.processor, self.batch_size),
            batch_size=None,
            num_workers=self.workers,
            prefetch_factor=4 if self.workers else None,
            multiprocessing_context=fork,
        )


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
        if "error" in batch:
            raise InputError(batch["error"])
        predicted = self.backend.predict(batch["pixel_values"])
        return self.backend.box_rids(predicted, batch["shapes"], batch["boxes"], batch["names"])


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
            self.written.append(
                rids.write_shard(self.folder, self.ann, self.shards[shard], self.pending.pop(shard), self.tag)
            )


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
            print(
                f"sglib depth: {self.done}/{self.total} frames of this process, "
                f"{rate:.1f} frames/s, about {left:.0f} s left",
                file=self.stream,
                flush=True,
            )


def plan(ann, rows: np.ndarray, folder: Path, tag: str) -> tuple[list[np.ndarray], list[bool]]:
    """The shards of the frame ``rows`` with boxes, and whether ``folder`` holds each in full."""
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    ptr = ann.frames.box_ptr
    shards = rids.plan_shards(ann, rows[ptr[rows + 1] > ptr[rows]])
    _, done = rids.read_shards(folder, ann, tag)
    return shards, [bool(done[shard].all()) for shard in shards]


def shards_of(ann, rows: np.ndarray, folder: Path, tag: str, rank: int, world: int) -> list[tuple[int, np.ndarray]]:
    """The shards (index, rows) of the frame ``rows`` with boxes that process ``rank`` of
    ``world`` computes: those of index ``rank mod world`` that ``folder`` does not hold in full."""
    shards, full = plan(ann, rows, folder, tag)
    return [(i, shards[i]) for i in range(rank, len(shards), world) if not full[i]]


class _Plan(pl.Callback):
    """Deals this process its shards once the processes are up (rank and world size known)."""

    def __init__(self, data: ShardData, writer: ShardWriter, rows: np.ndarray, folder: Path, tag: str):
        self.data, self.writer, self.rows, self.folder, self.tag = data, writer, rows, folder, tag

    def setup(self, trainer, pl_module, stage):
        self.data.shards = shards_of(
            self.data.ann, self.rows, self.folder, self.tag, trainer.global_rank, trainer.world_size
        )
        self.writer.shards = dict(self.data.shards)


def predict_rids(
    ann,
    rows: np.ndarray,
    backend,
    folder: Path,
    trainer: TrainerConfig,
    *,
    workers: int = 2,
    progress_every: float = 10.0,
) -> dict:
    """Fill the RID cache ``folder`` of a DPT ``backend`` for the frame ``rows``: the missing
    shards through ``Trainer.predict`` on the devices of ``trainer`` (the forward's precision is
    the backend's). Returns the frames and shards this process computed and its seconds."""
    started = time.perf_counter()
    tag = rids.cache_tag(backend)
    data = ShardData(ann, [], backend.processor, backend.batch_size, workers)
    writer = ShardWriter(folder, ann, {}, tag)
    with warnings.catch_warnings(), _quiet("pytorch_lightning"):  # its device lines and tip
        warnings.filterwarnings("ignore", message=".*Couldn't infer the batch indices.*")  # batches carry their rows
        warnings.filterwarnings("ignore", message=".*Total length of `DataLoader` across ranks is zero.*")
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")  # Lightning's own use of torch's pytree
        runner = pl.Trainer(
            **{**device_options(trainer), "precision": "32-true"},
            logger=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            enable_checkpointing=False,
            use_distributed_sampler=False,
            callbacks=[_Plan(data, writer, rows, folder, tag), writer, Progress(progress_every)],
        )
        runner.predict(DepthModule(backend), datamodule=data, return_predictions=False)
    frames = int(sum(len(shard) for _, shard in data.shards))
    return {"frames": frames, "shards": len(writer.written), "seconds": time.perf_counter() - started}


@contextmanager
def _quiet(name: str, level: int = logging.WARNING):
    """The logger ``name`` at ``level`` or above only, for the block."""
    logger = logging.getLogger(name)
    before = logger.level
    logger.setLevel(max(level, before))
    try:
        yield
    finally:
        logger.setLevel(before)


def window_frames(config: Config, cache: Cache, **options) -> tuple:
    """The annotations of ``config``'s dataset, its window frame rows, its depth backend (built
    with ``options``) and that backend's RID folder in ``cache``. A real ROAD folder (not mini-ROAD)
    without frames is an InputError naming it (:func:`sglib.data.video.frame_source`)."""
    from sglib.data.dataset import load_annotations
    from sglib.data.windows import make_windows

    d = config.data
    ann, _ = load_annotations(d, cache)
    if not depth.is_mini_road(ann.root):
        video.frame_source(ann.root)
    rows = np.unique(make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride).rows)
    with _quiet("transformers", logging.ERROR):  # its note that DPT's processor is the PIL one
        from transformers.utils import logging as transformers_logging

        bar = transformers_logging.is_progress_bar_enabled()
        transformers_logging.disable_progress_bar()  # "Loading weights"
        try:
            options = {"precision": d.dpt_precision, "digests": cache.digests, **options}
            backend = depth.make_backend(d.depth_backend, ann, d.dpt_weights, **options)
        finally:
            if bar:
                transformers_logging.enable_progress_bar()
    return ann, rows, backend, rids.rid_cache_dir(ann, backend, cache)


def require_rids(config: Config, cache: Cache) -> None:
    """Before any command loads a real ROAD folder (``data build``, ``train pretrain``, ``sweep``,
    ``reproduce``, ``verify``), no silent DPT pass: with the ``dpt`` backend, a folder without
    frames is an InputError naming it, and one whose DPT box RIDs (at ``data.dpt_precision``) the
    ``cache`` lacks for some window frame is an InputError naming the ``sglib depth`` command that
    computes them (on its devices, with progress, resumably); other backends read no frame and go on."""
    from sglib.data.dataset import dataset_root

    root = dataset_root(config.data, cache)
    if depth.is_mini_road(root):
        return
    d = config.data
    if depth.resolve_backend(d.depth_backend, SimpleNamespace(root=root), d.dpt_weights) != "dpt":
        return
    video.frame_source(root)
    ann, rows, backend, folder = window_frames(config, cache, device="cpu")
    if not all(plan(ann, rows, folder, rids.cache_tag(backend))[1]):
        options = "".join(
            f" {flag} {value}"
            for flag, value, default in (
                ("--profile", config.profile, "paper"),
                ("--depth-backend", d.depth_backend, "auto"),
                ("--dpt-weights", d.dpt_weights, None),
                ("--precision", d.dpt_precision, "32"),
            )
            if value != default
        )
        raise InputError(
            f"{root}: DPT box RIDs ({rids.cache_tag(backend)}) not cached for every window frame: "
            f"run `sglib depth --road-root {root}{options}` first"
        )


def fill_cache(
    config: Config,
    cache: Cache,
    *,
    device: str = "auto",
    devices: int = 1,
    strategy: str = "auto",
    num_nodes: int = 1,
    batch_size: int = 8,
    precision: str = "32",
    workers: int = 2,
    progress_every: float = 10.0,
) -> str:
    """``sglib depth``: the box RIDs of every window frame of ``config``'s dataset into its RID
    folder in ``cache`` (the one :func:`sglib.data.dataset.load_sequences` reads); DPT through
    :func:`predict_rids` on ``devices`` x ``num_nodes`` processes of ``device``, any other
    backend in this process (:func:`sglib.data.rids.box_rids`). Returns one line to print:
    what was computed and reused, and the seconds."""
    import torch

    started = time.perf_counter()
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError(f"device cuda asked for, but torch finds no CUDA GPU on this machine: {no_cuda_hint()}")
    accelerator = "gpu" if dpt_settings.torch_device(device) == "cuda" else "cpu"
    options = {"precision": precision, "device": "cpu", "batch_size": batch_size}  # Lightning moves DPT to each device
    ann, rows, backend, folder = window_frames(config, cache, **options)
    shards, full = plan(ann, rows, folder, rids.cache_tag(backend))
    reused = f"{sum(len(s) for s, f in zip(shards, full) if f)} frame(s) in {sum(full)} shard(s) reused"
    if all(full):
        return f"{folder}: nothing to compute ({backend.name}), {reused}, {time.perf_counter() - started:.1f} s"
    if backend.name != "dpt":
        rids.box_rids(ann, rows, backend, folder)
        computed = f"{sum(len(s) for s, f in zip(shards, full) if not f)} frame(s) computed ({backend.name})"
    else:
        trainer = TrainerConfig(accelerator=accelerator, devices=devices, strategy=strategy, num_nodes=num_nodes)
        done = predict_rids(ann, rows, backend, folder, trainer, workers=workers, progress_every=progress_every)
        computed = f"{done['frames']} frame(s) in {done['shards']} shard(s) computed by this process"
    return f"{folder}: {computed}, {reused}, {time.perf_counter() - started:.1f} s"
