"""The headline comparison (paper, Table "Per-class and weighted F1 scores"), seeds first.

From the main runs trained on several seeds (:func:`sglib.runs.studies.designs.seeds_table`): per
method and seed the per-class and weighted F1 of the last epoch (no model selection on
validation), the stability of each run (the spread, max - min, of its validation weighted F1
over its last :data:`STABILITY_EPOCHS` epochs), F1 on *transition* and *steady* windows
(:mod:`sglib.analysis.transitions`), the reference predictors on the same split
(:mod:`sglib.analysis.reference`), PF against each other method and every method against
every reference, seed by seed: the per-seed weighted F1 differences, their t-interval and the
probability of improvement (:func:`sglib.analysis.evidence.seed_comparison`), which
:func:`sglib.report.findings.headline_findings` adjusts within the declared families
(:mod:`sglib.analysis.families`; docs/statistics.md).
"""

from __future__ import annotations

import numpy as np

from sglib.analysis.evidence import seed_comparison
from sglib.analysis.families import FAMILIES
from sglib.analysis.reference import reference_scores
from sglib.analysis.transitions import transition_scores
from sglib.core.config import MODES, Config
from sglib.data.dataset import SequenceDataset, split_indices
from sglib.runs.store.results import PREDICTIONS, ResultsStore

STABILITY_EPOCHS = 5
SUBSETS = ("all", "transition", "steady")
COMPARED = ("all", "transition")  # the subsets PF is compared on, seed by seed


def stability(store: ResultsStore, run: str, epochs: int = STABILITY_EPOCHS) -> float:
    """max - min of the run's validation weighted F1 over its last ``epochs`` epochs (NaN if
    the run logged none)."""
    values = [e["val_weighted_f1"] for e in store.load_metrics(run)["history"] if "val_weighted_f1" in e][-epochs:]
    return float(np.ptp(values)) if values else float("nan")


def scores_row(scores: dict) -> list[float]:
    """Per-class F1 (NaN without validation windows) and weighted F1."""
    f1 = np.where(np.asarray(scores["support"]) > 0, scores["f1"], np.nan)
    return [*f1, scores["weighted_f1"]]


def method_scores(store: ResultsStore, runs: dict, num_classes: int, val=None, file: str = PREDICTIONS) -> dict:
    """Per method (``runs``: mode -> its runs, one per seed) the per-seed F1 rows on every subset
    of :data:`SUBSETS`, the window counts and each run's stability, from the runs' predictions
    ``file`` alone (labels, predictions and the ego action of each window's last frame; the
    validation split's, or ``test_predictions.npz``): no dataset is loaded. ``val``: the
    validation windows every run must have been validated on."""
    methods = {}
    for mode in (m for m in MODES if m in runs):
        saved = [store.load_arrays(run, file) for run in runs[mode]]
        for run, p in zip(runs[mode], saved):
            if val is not None and not np.array_equal(p["index"], val):
                raise ValueError(f"run {run!r} was validated on other windows than the split of its config")
        per_seed = [transition_scores(p["y_true"], p["y_pred"], p["last_action"], num_classes) for p in saved]
        methods[mode] = {
            "runs": list(runs[mode]),
            "rows": {s: np.array([scores_row(scores[s]) for scores in per_seed]) for s in SUBSETS},
            "n": {s: per_seed[0][s]["n"] for s in SUBSETS},
            "stability": np.array([stability(store, run) for run in runs[mode]]),
        }
    return methods


def _weighted(methods: dict, mode: str, subset: str) -> np.ndarray:
    return methods[mode]["rows"][subset][:, -1]


def comparisons(methods: dict, references: dict) -> dict:
    """The seed-by-seed comparisons of the declared headline families: ``paired`` (PF against each
    other method on :data:`COMPARED`), ``pairs`` (the ``paper_pairs`` family: (a, b, "") ->
    comparison on all windows) and ``against_references`` (:func:`against_references`)."""
    paired = {
        mode: {s: seed_comparison(_weighted(methods, "pf", s), _weighted(methods, mode, s)) for s in COMPARED}
        for mode in MODES
        if mode != "pf" and mode in methods and "pf" in methods
    }
    pairs = {
        (a, b, ""): seed_comparison(_weighted(methods, a, "all"), _weighted(methods, b, "all"))
        for a, b in FAMILIES["paper_pairs"].pairs
        if a in methods and b in methods
    }
    return {"paired": paired, "pairs": pairs, "against_references": against_references(methods, references)}


def headline(store: ResultsStore, config: Config, dataset: SequenceDataset, cells: list) -> dict:
    """Everything the headline tables show; ``cells`` are the seeds table's cells (one per
    mode, its runs one per seed)."""
    train, val = split_indices(config, dataset)
    methods = method_scores(store, {c.labels["mode"]: c.runs for c in cells}, len(dataset.class_names), val)
    references = {
        name: {s: np.array([scores_row(scores[s])]) for s in SUBSETS}
        for name, scores in reference_scores(dataset, train, val, config.seed).items()
    }
    return {
        "methods": methods,
        "references": references,
        **comparisons(methods, references),
        "seeds": len(cells[0].runs),
        "validation_windows": int(len(val)),
        "classes": dataset.class_names,
    }


def against_references(methods: dict, references: dict) -> dict:
    """{mode: {reference: {subset: seed_comparison}}}: each method's per-seed weighted F1 against
    the reference's, which is the same for every seed (a deterministic fit: docs/statistics.md,
    "References and chance"), on each of :data:`COMPARED`."""
    return {
        mode: {
            name: {
                s: seed_comparison(m["rows"][s][:, -1], np.repeat(ref[s][0, -1], len(m["rows"][s]))) for s in COMPARED
            }
            for name, ref in references.items()
        }
        for mode, m in methods.items()
    }
