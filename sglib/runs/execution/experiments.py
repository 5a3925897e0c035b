"""The paper's experiments as cached runs (paper, Experimental Setup and Results).

:func:`pretrain` trains f_theta with contrastive learning; :func:`downstream` trains one
of PF, URL, Baseline (No Aug.) and Baseline (Aug.); :func:`paper_runs` runs all five. A run
trains only when its cache key (dataset, split, the config sections it depends on, seed,
and for PF/URL the pretraining run) misses; the training is :mod:`sglib.runs.execution.fit`, imported
on the first miss, so that reading cached runs does not import Lightning.
"""

from __future__ import annotations


from sglib.core.config import MODES, Config
from sglib.core.fingerprint import code_fingerprint
from sglib.data.dataset import SequenceDataset
from sglib.runs.store.results import ResultsStore, run_name
from sglib.runs.store.keys import downstream_key, pretrain_key


#: The methods that start from a pretrained encoder (paper, Experimental Setup): PF fine-tunes it, URL freezes it.
PRETRAINED_MODES = ("pf", "url")


def needs_pretraining(mode: str) -> bool:
    """Whether a downstream run of ``mode`` starts from a pretraining run."""
    return mode in PRETRAINED_MODES


def has_umap_map(mode: str, name: str, config: Config) -> bool:
    """Whether a downstream run gets a 2-d UMAP map: the paper's runs under their own names
    (those :func:`sglib.runs.store.results.run_names` gives, of any seed), which the UMAP figure
    draws. Study runs keep the 20-d embeddings only: a UMAP map costs ~4.4 s a run (and the
    first in a process ~13 s more of numba compilation), ~7 worker-minutes over every study."""
    return name == run_name(mode, config)


def pretrain(
    store: ResultsStore, config: Config, dataset: SequenceDataset, *, force: bool = False, name: str | None = None
) -> str:
    """Contrastive pretraining on the training split (Eq. 1) into ``store``; returns the run name."""
    name = name or run_name("pretrain", config)
    code = code_fingerprint("pretrain")
    key = pretrain_key(config, dataset.key, code)
    if not force and store.is_complete(name, key):
        return name
    from sglib.runs.execution import fit  # Lightning, on the first cache miss (sglib.runs.execution.fit)

    fit.pretrain(store, config, dataset, name, key, code)
    return name


def downstream(
    store: ResultsStore,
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
    if needs_pretraining(mode) != (pretrained is not None):
        raise ValueError(f"mode {mode!r} {'needs' if needs_pretraining(mode) else 'takes no'} pretrained run")
    name = name or run_name(mode, config)
    pretrained_key = store.load_config(pretrained)["key"] if pretrained else None
    code = code_fingerprint("downstream")
    key = downstream_key(config, dataset.key, code, mode, pretrained_key)
    if not force and store.is_complete(name, key):
        return name
    from sglib.runs.execution import fit  # Lightning, on the first cache miss (sglib.runs.execution.fit)

    fit.downstream(
        store,
        config,
        dataset,
        mode,
        name,
        key,
        code,
        pretrained=pretrained,
        pretrained_key=pretrained_key,
        with_map=has_umap_map(mode, name, config),
    )
    return name


def paper_runs(store: ResultsStore, config: Config, dataset: SequenceDataset, *, force: bool = False) -> dict[str, str]:
    """Pretraining, then Baseline (No Aug.), Baseline (Aug.), URL and PF; cached."""
    names = {"pretrain": pretrain(store, config, dataset, force=force)}
    for mode in MODES:
        names[mode] = downstream(
            store, config, dataset, mode, pretrained=names["pretrain"] if needs_pretraining(mode) else None, force=force
        )
    return names
