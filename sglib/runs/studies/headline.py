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

from dataclasses import dataclass

import numpy as np

from sglib.analysis.evidence import SeedComparison, seed_comparison
from sglib.analysis.families import FAMILIES
from sglib.analysis.reference import PREDICTORS, reference_scores
from sglib.analysis.transitions import transition_scores
from sglib.core.config import MODES, Config
from sglib.runs.store.results import PREDICTIONS, ResultsStore
from sglib.runs.studies.references import validation_references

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


@dataclass(frozen=True)
class MethodScores:
    """One method's seeds: its runs, per subset of :data:`SUBSETS` the per-seed F1 rows ((seeds, classes + 1):
    per-class F1, then weighted F1), the subset's windows and each run's :func:`stability`."""

    runs: tuple[str, ...]
    rows: dict[str, np.ndarray]
    n: dict[str, int]
    stability: np.ndarray

    def weighted(self, subset: str) -> np.ndarray:
        """The per-seed weighted F1 on ``subset``."""
        return self.rows[subset][:, -1]


@dataclass(frozen=True)
class Comparisons:
    """The seed-by-seed comparisons of the declared headline families, each a
    :func:`~sglib.analysis.evidence.seed_comparison`: ``paired`` {mode: {subset: PF against the mode}} on
    :data:`COMPARED`, ``pairs`` (the ``paper_pairs`` family: {(a, b, ""): on all windows}) and
    ``against_references`` (:func:`against_references`)."""

    paired: dict[str, dict[str, SeedComparison]]
    pairs: dict[tuple[str, str, str], SeedComparison]
    against_references: dict[str, dict[str, dict[str, SeedComparison]]]


@dataclass(frozen=True)
class Headline:
    """Everything the headline tables show: the methods' scores, the references' ((1, classes + 1) rows per
    subset), their comparisons, seeds per method, the windows scored, the class names and, on the test
    split (:func:`sglib.runs.reports.held_out.test_headline`), ``parts``: per part, each method's and
    reference's per-seed weighted F1 and the part's windows."""

    methods: dict[str, MethodScores]
    references: dict[str, dict[str, np.ndarray]]
    comparisons: Comparisons
    seeds: int
    validation_windows: int
    classes: list[str]
    parts: dict[str, dict] | None = None

    @property
    def counts(self) -> dict[str, int]:
        """Windows per subset (PF's, else the first method's: every method is scored on the same windows)."""
        return self.methods.get("pf", next(iter(self.methods.values()))).n


def method_scores(
    store: ResultsStore, runs: dict, num_classes: int, val=None, file: str = PREDICTIONS
) -> dict[str, MethodScores]:
    """Per method (``runs``: mode -> its runs, one per seed) its :class:`MethodScores` from the runs'
    predictions ``file`` alone (labels, predictions and the ego action of each window's last frame; the
    validation split's, or ``test_predictions.npz``): no dataset is loaded. ``val``: the
    validation windows every run must have been validated on."""
    methods = {}
    for mode in (m for m in MODES if m in runs):
        saved = [store.load_arrays(run, file) for run in runs[mode]]
        for run, p in zip(runs[mode], saved):
            if val is not None and not np.array_equal(p["index"], val):
                raise ValueError(f"run {run!r} was validated on other windows than the split of its config")
        per_seed = [transition_scores(p["y_true"], p["y_pred"], p["last_action"], num_classes) for p in saved]
        methods[mode] = MethodScores(
            runs=tuple(runs[mode]),
            rows={s: np.array([scores_row(scores[s]) for scores in per_seed]) for s in SUBSETS},
            n={s: per_seed[0][s]["n"] for s in SUBSETS},
            stability=np.array([stability(store, run) for run in runs[mode]]),
        )
    return methods


def comparisons(methods: dict[str, MethodScores], references: dict) -> Comparisons:
    """The seed-by-seed comparisons of the declared headline families (:class:`Comparisons`)."""
    paired = {
        mode: {s: seed_comparison(methods["pf"].weighted(s), methods[mode].weighted(s)) for s in COMPARED}
        for mode in MODES
        if mode != "pf" and mode in methods and "pf" in methods
    }
    pairs = {
        (a, b, ""): seed_comparison(methods[a].weighted("all"), methods[b].weighted("all"))
        for a, b in FAMILIES["paper_pairs"].pairs
        if a in methods and b in methods
    }
    return Comparisons(paired, pairs, against_references(methods, references))


def headline(store: ResultsStore, config: Config, cells: list) -> Headline:
    """The headline on the validation split; ``cells`` are the seeds table's cells (one per
    mode, its runs one per seed). The reference predictors' predictions come from the store
    (:func:`sglib.runs.studies.references.validation_references`), so no dataset is loaded
    where they are current."""
    saved = validation_references(store, config)
    classes = store.load_metrics(cells[0].runs[0])["classes"]
    methods = method_scores(store, {c.labels["mode"]: c.runs for c in cells}, len(classes), saved["index"])
    predictions = {name: saved[name] for name in PREDICTORS}
    references = {
        name: {s: np.array([scores_row(scores[s])]) for s in SUBSETS}
        for name, scores in reference_scores(predictions, saved["y_true"], saved["last_action"], len(classes)).items()
    }
    return Headline(
        methods=methods,
        references=references,
        comparisons=comparisons(methods, references),
        seeds=len(cells[0].runs),
        validation_windows=int(len(saved["index"])),
        classes=classes,
    )


def against_references(methods: dict[str, MethodScores], references: dict) -> dict:
    """{mode: {reference: {subset: seed_comparison}}}: each method's per-seed weighted F1 against
    the reference's, which is the same for every seed (a deterministic fit: docs/statistics.md,
    "References and chance"), on each of :data:`COMPARED`."""
    return {
        mode: {
            name: {s: seed_comparison(m.weighted(s), np.repeat(ref[s][0, -1], len(m.weighted(s)))) for s in COMPARED}
            for name, ref in references.items()
        }
        for mode, m in methods.items()
    }
