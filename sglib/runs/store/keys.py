"""The cache key of a run: what identifies a trained run in the store (content digest of the
dataset, the split, the config sections the run depends on, the seed and the fingerprint of
its code; for PF/URL also the pretraining run's key). Cheap to recompute, so ``sglib
status`` re-checks a saved run without training.
"""

from __future__ import annotations

from dataclasses import asdict

from sglib.core.config import Config, stable_hash


def _split_key(config: Config, dataset_key: str) -> dict:
    d = config.data
    return {"dataset": dataset_key, "split": [d.split, d.val_fraction, d.split_seed, d.train_split, d.val_split]}


def pretrain_key(config: Config, dataset_key: str, code: str) -> str:
    """Cache key of a pretraining run: content digest of the dataset, the config sections
    it depends on, the seed and the fingerprint of its code (all cheap to recompute)."""
    return stable_hash(
        {
            **_split_key(config, dataset_key),
            "model": asdict(config.model),
            "pretrain": asdict(config.pretrain),
            "seed": config.seed,
            "code": code,
        }
    )


def downstream_key(config: Config, dataset_key: str, code: str, mode: str, pretrained_key: str | None) -> str:
    """Cache key of a downstream run; PF/URL also depend on their pretraining run's key."""
    return stable_hash(
        {
            **_split_key(config, dataset_key),
            "model": asdict(config.model),
            "downstream": asdict(config.downstream),
            "augment": [config.pretrain.node_drop, config.pretrain.proximity_shift] if mode == "baseline_aug" else None,
            "mode": mode,
            "pretrained": pretrained_key,
            "seed": config.seed,
            "code": code,
        }
    )
