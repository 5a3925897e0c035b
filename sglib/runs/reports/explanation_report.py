"""Explanation metrics of saved runs (fidelity and contrastivity, :mod:`sglib.analysis.occlusion`)
over their validation sequences, cached in the store's explanations/ (``fidelity.json`` last,
as the cache marker; per-sequence arrays and the D matrices in ``fidelity.npz``), recomputed
only when a run's identity (:meth:`ResultsStore.run_identity`: its cache key and its
predictions' digest, so a retrain that changes the model's outputs) or a parameter changes,
or with ``force``.
"""

from __future__ import annotations

import numpy as np

from sglib.analysis.occlusion import (
    CHUNK,
    DRAWS,
    OCCLUDED_AGENTS,
    MAX_PROB_DIFFERENCE,
    ATTENTION_PROFILES,
    FORMAT,
    contrastivity,
    fidelity_rows,
    run_occlusions,
)
from sglib.core.config import MODE_TITLES, MODES, Config, stable_hash
from sglib.core.errors import InputError
from sglib.core.proximity import PROXIMITY_CLASSES
from sglib.core.stats import BOOTSTRAP, CONFIDENCE
from sglib.data.dataset import load_sequences
from sglib.runs.store.results import PREDICTIONS, ResultsStore, run_names, save_arrays

REPORT = "fidelity"  # explanations/fidelity.json and .npz


def _cells(dataset) -> list[str]:
    return [f"{a}/{p}" for a in dataset.ann.labels["agent"] for p in PROXIMITY_CLASSES]


def _num_agent_classes(dataset) -> int:
    names = dataset.store.feature_names
    count = sum(n.startswith("agent:") for n in names)
    if names[:count] != [f"agent:{a}" for a in dataset.ann.labels["agent"]]:
        raise InputError("node features do not start with the agent classes; rebuild the graph cache")
    return count


def _params(config: Config, ks, draws: int, n_boot: int) -> dict:
    return {"ks": list(ks), "draws": draws, "bootstrap": n_boot, "confidence": CONFIDENCE, "seed": config.seed}


def report_key(
    store: ResultsStore,
    config: Config,
    runs: dict[str, str],
    ks=OCCLUDED_AGENTS,
    draws: int = DRAWS,
    n_boot: int = BOOTSTRAP,
) -> str:
    """The report's cache key: each method's run identity and the parameters (no model is loaded)."""
    return stable_hash(
        {
            "runs": {m: store.run_identity(runs[m]) for m in MODES if m in runs},
            "params": _params(config, ks, draws, n_boot),
            "format": FORMAT,
        }
    )


def is_cached(store: ResultsStore, config: Config) -> bool:
    """Whether notebook 09's report (the seed-0 run of each method) is cached under its current key."""
    try:
        key = report_key(store, config, run_names(config))
    except InputError:  # a run is missing: it is trained first, and the report computed again
        return False
    return store.cached_report(REPORT, key, f"{REPORT}.npz") is not None


def models_read(store: ResultsStore, config: Config) -> set[str]:
    """The runs whose models the report loads when it is computed again (all of them: ``store`` is not read)."""
    return {name for mode, name in run_names(config).items() if mode in MODES}


def explanation_report(
    store: ResultsStore,
    config: Config,
    runs: dict[str, str],
    *,
    ks=OCCLUDED_AGENTS,
    draws: int = DRAWS,
    n_boot: int = BOOTSTRAP,
    force: bool = False,
) -> dict:
    """Fidelity and contrastivity of PF, URL and both baselines (those of :data:`MODES` in
    ``runs``) on their validation sequences; cached in ``store``'s explanations/ (``fidelity.json``
    and ``.npz``; its tables: :func:`sglib.report.explanation_tables.write_explanation_tables`). The
    dataset is loaded only when the report is computed."""
    modes = [m for m in MODES if m in runs]
    params = _params(config, ks, draws, n_boot)
    key = report_key(store, config, runs, ks, draws, n_boot)
    if not force and (cached := store.cached_report(REPORT, key, f"{REPORT}.npz")):
        return cached
    dataset = load_sequences(config, store.cache)
    num_classes, num_agents = len(dataset.class_names), _num_agent_classes(dataset)
    report = {
        "key": key,
        "params": params,
        "runs": {m: runs[m] for m in modes},
        "classes": dataset.class_names,
        "cells": _cells(dataset),
        "fidelity": [],
        "contrastivity": [],
        "checks": {},
    }
    arrays = {}
    for mode in modes:
        run = runs[mode]
        saved = store.load_arrays(run, PREDICTIONS)
        index = saved["index"]
        if not np.array_equal(dataset.labels[index].numpy(), saved["y_true"]):
            raise InputError(f"run {run!r}: the dataset changed since training (labels differ from predictions.npz)")
        model = store.load_model(run)
        batches = (dataset.collate(index[i : i + CHUNK]) for i in range(0, len(index), CHUNK))
        outcomes = run_occlusions(model, batches, num_agents, ks=ks, draws=draws, seed=config.seed)
        difference = float(np.abs(outcomes["probs"] - saved["probs"]).max())
        if difference > MAX_PROB_DIFFERENCE:
            raise InputError(
                f"run {run!r}: model.ckpt does not reproduce predictions.npz (probabilities differ by {difference:.2g})"
            )
        report["checks"][mode] = {"max_prob_difference_to_saved": difference}
        for row in fidelity_rows(outcomes, num_classes, ks=ks, n_boot=n_boot, seed=config.seed):
            report["fidelity"].append({"method": MODE_TITLES[mode], "mode": mode, **row})
        for profile in ATTENTION_PROFILES:
            c = contrastivity(
                outcomes[f"profile_{profile}"], outcomes["pred"], num_classes, n_boot=n_boot, seed=config.seed
            )
            arrays[f"{mode}_{profile}_matrix"], arrays[f"{mode}_{profile}_pairs"] = c.pop("matrix"), c.pop("pairs")
            report["contrastivity"].append({"method": MODE_TITLES[mode], "mode": mode, "profile": profile, **c})
        arrays.update({f"{mode}_{name}": value for name, value in outcomes.items()})
    save_arrays(store.explanations_dir / f"{REPORT}.npz", **arrays)
    return store.save_report(REPORT, report)


def contrastivity_matrices(store: ResultsStore, report: dict, profile: str = "kept") -> dict[str, np.ndarray]:
    """The class-pair matrices D of a report, by mode (from ``fidelity.npz``)."""
    with np.load(store.explanations_dir / f"{REPORT}.npz") as data:
        return {m: data[f"{m}_{profile}_matrix"] for m in MODES if m in report["runs"]}
