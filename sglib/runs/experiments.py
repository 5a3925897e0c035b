"""The paper's experiments as cached runs (paper, Experimental Setup and Results).

:func:`pretrain` trains f_theta with contrastive learning; :func:`downstream` trains one
of PF, URL, Baseline (No Aug.) and Baseline (Aug.); :func:`paper_runs` runs all five. A run
trains only when its cache key (dataset, split, the config sections it depends on, seed,
and for PF/URL the pretraining run) misses; the training is :mod:`sglib.runs.fit`, imported
on the first miss, so that reading cached runs does not import Lightning.
"""

from __future__ import annotations

from dataclasses import asdict

from sglib.core.config import MODES, Config, stable_hash
from sglib.core.fingerprint import code_fingerprint
from sglib.data.dataset import SequenceDataset
from sglib.runs import results


def _split_key(config: Config, dataset_key: str) -> dict:
    d = config.data
    return {"dataset": dataset_key, "split": [d.split, d.val_fraction, d.split_seed, d.train_split, d.val_split]}


def pretrain_key(config: Config, dataset_key: str, code: str) -> str:
    """Cache key of a pretraining run: content digest of the dataset, the config sections
    it depends on, the seed and the fingerprint of its code (all cheap to recompute)."""
    return stable_hash({**_split_key(config, dataset_key), "model": asdict(config.model), "pretrain": asdict(config.pretrain),
                        "seed": config.seed, "code": code})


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


def has_umap_map(mode: str, name: str, config: Config) -> bool:
    """Whether a downstream run gets a 2-d UMAP map: the paper's runs under their own names
    (those :func:`sglib.runs.results.run_names` gives, of any seed), which the UMAP figure
    draws. Study runs keep the 20-d embeddings only: a UMAP map costs ~4.4 s a run (and the
    first in a process ~13 s more of numba compilation), ~7 worker-minutes over every study."""
    return name == results.run_name(mode, config)


def pretrain(config: Config, dataset: SequenceDataset, *, force: bool = False, name: str | None = None) -> str:
    """Contrastive pretraining on the training split (Eq. 1); returns the run name."""
    name = name or results.run_name("pretrain", config)
    code = code_fingerprint("pretrain")
    key = pretrain_key(config, dataset.key, code)
    if not force and results.is_complete(name, key, config):
        return name
    from sglib.runs import fit  # Lightning, on the first cache miss (sglib.runs.fit)

    fit.pretrain(config, dataset, name, key, code)
    return name


def downstream(
    config: Config,
    dataset: SequenceDataset,
    mode: str,
    *,
    pretrained: str | None = None,
    force: bool = False,
    name: str | None = None,
) -> str:
    """Train the action predictor in ``mode`` (Eq. 2) and evaluate it on the validation split."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {MODES}")
    if (mode in ("pf", "url")) != (pretrained is not None):
        raise ValueError(f"mode {mode!r} {'needs' if mode in ('pf', 'url') else 'takes no'} pretrained run")
    name = name or results.run_name(mode, config)
    pretrained_key = results.load_config(pretrained, config)["key"] if pretrained else None
    code = code_fingerprint("downstream")
    key = downstream_key(config, dataset.key, code, mode, pretrained_key)
    if not force and results.is_complete(name, key, config):
        return name
    from sglib.runs import fit  # Lightning, on the first cache miss (sglib.runs.fit)

    fit.downstream(config, dataset, mode, name, key, code, pretrained=pretrained, pretrained_key=pretrained_key,
                   with_map=has_umap_map(mode, name, config))
    return name


def paper_runs(config: Config, dataset: SequenceDataset, *, force: bool = False) -> dict[str, str]:
    """Pretraining, then Baseline (No Aug.), Baseline (Aug.), URL and PF; cached."""
    names = {"pretrain": pretrain(config, dataset, force=force)}
    for mode in MODES:
        names[mode] = downstream(config, dataset, mode, pretrained=names["pretrain"] if mode in ("pf", "url") else None, force=force)
    return names
