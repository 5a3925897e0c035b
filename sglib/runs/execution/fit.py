"""Training one run with Lightning into its staging folder (paper, Experimental Setup):
what :func:`sglib.runs.execution.experiments.pretrain` and :func:`~sglib.runs.execution.experiments.downstream`
do when their cache key misses.

It is a module of its own because Lightning takes ~5 s to import: the experiments module
imports this one on its first cache miss, so a notebook, ``sglib status`` or ``sglib
reproduce`` that finds every run cached starts without Lightning.
"""

from __future__ import annotations

import csv
import time
from dataclasses import asdict

import numpy as np
import pytorch_lightning as pl
import torch

from sglib.analysis.projection import umap_2d
from sglib.analysis.transitions import last_frame_actions
from sglib.core.config import Config
from sglib.core.errors import InputError
from sglib.data.datamodule import WindowDataModule
from sglib.data.dataset import SequenceDataset, data_inputs, split_indices, subsample_labels
from sglib.data.graphs import gather_ranges
from sglib.learn.distributed import check_rank_batches
from sglib.learn.metrics import confusion_matrix, f1_scores, majority_baseline, normalised_confusion
from sglib.learn.modules import ActionPrediction, ContrastivePretraining, find_lr, make_trainer, predict
from sglib.runs.execution import progress
from sglib.runs.store.results import ATTENTION, EMBEDDINGS, PREDICTIONS, ResultsStore, save_arrays


def prepare_process(config: Config) -> None:
    """Seed every generator (Lightning's ``seed_everything``) and set the torch threads of a fit."""
    pl.seed_everything(config.seed, workers=True, verbose=False)
    torch.set_num_threads(config.trainer.num_threads)


def _epoch_history(folder) -> list[dict]:
    path = folder / "logs" / "metrics.csv"
    if not path.is_file():
        return []
    by_epoch: dict[int, dict] = {}
    with open(path) as handle:
        for row in csv.DictReader(handle):
            entry = by_epoch.setdefault(int(row["epoch"]), {"epoch": int(row["epoch"])})
            entry.update({k: float(v) for k, v in row.items() if v not in ("", None) and k not in ("epoch", "step")})
    return [by_epoch[e] for e in sorted(by_epoch)]


def _embeddings(module, dataset, train, val, seed: int, with_map: bool) -> tuple[dict[str, np.ndarray], dict]:
    """The 20-d embeddings of both splits, with labels and videos; ``with_map`` adds their
    2-d UMAP (``train_umap``, ``val_umap``: what the UMAP figure draws)."""
    train_out, val_out = predict(module, dataset, train), predict(module, dataset, val)
    arrays = {}
    for part, index, out in (("train", train, train_out), ("val", val, val_out)):
        arrays.update(
            {
                f"{part}_index": index,
                f"{part}_embedding": out["context"],
                f"{part}_label": dataset.labels[index].numpy(),
                f"{part}_video": dataset.windows.video[index],
            }
        )
    if with_map:
        arrays["train_umap"], arrays["val_umap"] = umap_2d(train_out["context"], val_out["context"], seed)
    return arrays, val_out


def _fit(trainer: pl.Trainer, module, data, message: str) -> float | None:
    """``trainer.fit`` after a progress line; its seconds, or None on a DDP rank other than 0 (which writes nothing)."""
    progress.report(message)
    started = time.perf_counter()
    trainer.fit(module, datamodule=data)
    return time.perf_counter() - started if trainer.is_global_zero else None


def pretraining_setup(
    config: Config, dataset: SequenceDataset, folder
) -> tuple[ContrastivePretraining, pl.Trainer, WindowDataModule]:
    """The module, trainer (writing into ``folder``) and data of a contrastive pretraining
    (Eq. 1; paper, Training and Network Specifications) on the training split, seeded."""
    check_rank_batches(config, dataset)  # every pretraining, the notebooks' and the sweep's too
    train, val = split_indices(config, dataset)
    prepare_process(config)
    p = config.pretrain
    module = ContrastivePretraining(
        dataset.num_features, dataset.store.num_relations, asdict(config.model), asdict(p), config.seed
    )
    data = WindowDataModule(dataset, train, val, p.batch_size, seed=config.seed, weighted=False)
    return module, make_trainer(config, folder, p.epochs), data


def pretrain(store: ResultsStore, config: Config, dataset: SequenceDataset, name: str, key: str, code: str) -> None:
    """Contrastive pretraining (Eq. 1) on the training split, saved in ``store`` as run ``name`` under ``key``."""
    folder = store.staging_dir(name)
    inputs = {
        "dataset": dataset.key,
        "data": data_inputs(config, store.cache),
        "code": code,
        "seed": config.seed,
        "kind": "pretrain",
    }
    module, trainer, data = pretraining_setup(config, dataset, folder)
    train, val = data.train, data.val
    p = config.pretrain
    if trainer.is_global_zero:  # under DDP only rank 0 writes the run folder
        store.start_run(name, key, config.to_dict(), inputs)
    started = time.perf_counter()
    seconds = _fit(trainer, module, data, f"training {name} (pretrain, {p.epochs} epochs) ...")
    if seconds is None:
        return
    embeddings, _ = _embeddings(
        module, dataset, train, val, config.seed, with_map=False
    )  # no figure maps a pretraining
    save_arrays(folder / EMBEDDINGS, **embeddings)
    history = _epoch_history(folder)
    metrics = {
        "kind": "pretrain",
        "epochs": p.epochs,
        "train_sequences": int(len(train)),
        "val_sequences": int(len(val)),
        "seconds": seconds,
        "sequences_per_second": p.epochs * len(train) / seconds,
        "final_train_loss": history[-1].get("train_loss") if history else None,
        "final_val_loss": history[-1].get("val_loss") if history else None,
        "history": history,
    }
    store.finish_run(folder, metrics, config.seed)
    progress.report(f"finished {name} in {time.perf_counter() - started:.1f} s")


def downstream(
    store: ResultsStore,
    config: Config,
    dataset: SequenceDataset,
    mode: str,
    name: str,
    key: str,
    code: str,
    *,
    pretrained: str | None,
    pretrained_key: str | None,
    with_map: bool,
) -> None:
    """The action predictor in ``mode`` (Eq. 2), evaluated on the validation split, saved as run
    ``name`` under ``key``; ``with_map`` adds the 2-d UMAP of its embeddings."""
    d = config.downstream
    baseline = mode.startswith("baseline")
    epochs, lr, wd = (
        (d.baseline_epochs, d.baseline_lr, d.baseline_weight_decay) if baseline else (d.epochs, d.lr, d.weight_decay)
    )
    train, val = split_indices(config, dataset)
    train = subsample_labels(dataset.labels.numpy(), train, d.label_fraction, config.seed)
    folder = store.staging_dir(name)
    inputs = {
        "dataset": dataset.key,
        "data": data_inputs(config, store.cache),
        "code": code,
        "seed": config.seed,
        "kind": "downstream",
        "pretrained_key": pretrained_key,
    }
    prepare_process(config)
    module = ActionPrediction(
        dataset.num_features,
        dataset.store.num_relations,
        len(dataset.class_names),
        asdict(config.model),
        mode,
        lr,
        wd,
        config.pretrain.node_drop,
        config.pretrain.proximity_shift,
        config.seed,
        encoder_lr=d.encoder_lr if mode == "pf" else None,
    )
    if pretrained:
        checkpoint = store.checkpoint(pretrained)
        if checkpoint is None:
            raise InputError(
                f"{store.run_dir(pretrained)}: no checkpoint to fine-tune from; "
                f"retrain {pretrained!r} (sglib reproduce --force)"
            )
        source = ContrastivePretraining.load_from_checkpoint(checkpoint, map_location="cpu")
        module.encoder.load_state_dict(source.encoder.state_dict())
    trainer = make_trainer(config, folder, epochs)
    if trainer.is_global_zero:  # under DDP only rank 0 writes the run folder
        store.start_run(name, key, {**config.to_dict(), "mode": mode, "pretrained": pretrained}, inputs)
    data = WindowDataModule(dataset, train, val, d.batch_size, seed=config.seed, weighted=d.class_weighted_sampling)
    if d.find_lr:
        lr = find_lr(
            make_trainer(config, folder / "lr_find", epochs), module, data.train_dataloader(), data.val_dataloader()
        )
    started = time.perf_counter()
    seconds = _fit(trainer, module, data, f"training {name} ({mode}, {epochs} epochs) ...")
    if seconds is None:
        return

    embeddings, val_out = _embeddings(module, dataset, train, val, config.seed, with_map=with_map)
    y_true = dataset.labels[val].numpy()
    y_pred = val_out["probs"].argmax(1)
    num_classes = len(dataset.class_names)
    scores = f1_scores(y_true, y_pred, num_classes)
    counts = confusion_matrix(y_true, y_pred, num_classes)
    save_arrays(
        folder / PREDICTIONS,
        index=val,
        y_true=y_true,
        y_pred=y_pred,
        probs=val_out["probs"],
        last_action=last_frame_actions(dataset, val),
    )  # what transition scores need, without the dataset
    save_arrays(folder / EMBEDDINGS, **embeddings)
    save_arrays(folder / ATTENTION, **_attention_arrays(dataset, val, val_out))
    metrics = {
        "kind": "downstream",
        "mode": mode,
        "classes": dataset.class_names,
        **scores,
        "confusion": counts.tolist(),
        "confusion_normalised": normalised_confusion(counts).tolist(),
        "train_sequences": int(len(train)),
        "val_sequences": int(len(val)),
        "majority_baseline_weighted_f1": majority_baseline(dataset.labels[train].numpy(), y_true, num_classes)[
            "weighted_f1"
        ],
        "epochs": epochs,
        "lr": lr,
        "encoder_lr": d.encoder_lr if mode == "pf" else (None if mode == "url" else lr),
        "weight_decay": wd,
        "seconds": seconds,
        "history": _epoch_history(folder),
    }
    store.finish_run(folder, metrics, config.seed)
    progress.report(f"finished {name} in {time.perf_counter() - started:.1f} s")


def _attention_arrays(dataset: SequenceDataset, val: np.ndarray, out: dict) -> dict[str, np.ndarray]:
    """Spatial and temporal attention of every validation sequence, with what a figure needs
    to draw it without the annotations: each node's box, agent class and hazard lights, each frame's
    video and frame number."""
    ann, store = dataset.ann, dataset.store
    graphs = dataset.frames[val].reshape(-1)
    nodes = gather_ranges(store.node_ptr[graphs], store.node_ptr[graphs + 1] - store.node_ptr[graphs])
    box_row = store.box_row[nodes].numpy()
    has_box = box_row >= 0
    boxes = np.zeros((len(box_row), 4), dtype=np.float32)
    boxes[has_box] = ann.boxes.box[box_row[has_box]]
    agent = np.full(len(box_row), -1, dtype=np.int64)
    agent[has_box] = ann.boxes.agent[box_row[has_box]].argmax(1)
    hazard = np.zeros(len(box_row), dtype=bool)
    if "HazLit" in ann.labels["action"]:
        hazard[has_box] = ann.boxes.action[box_row[has_box], ann.labels["action"].index("HazLit")] > 0
    rows = dataset.windows.rows[val]
    return {
        "index": val,
        "temporal_weights": out["temporal_weights"],
        "node_scores": out["node_scores"],
        "kept": out["kept"],
        "node_ptr": out["node_ptr"],
        "node_box": boxes,
        "node_agent": agent,
        "node_hazard": hazard,
        "node_proximity": store.proximity[nodes].numpy(),
        "frame_video": ann.frames.video[rows],
        "frame_number": ann.frames.frame[rows],
        "video_names": np.array(ann.videos),
        "agent_names": np.array(ann.labels["agent"]),
    }
