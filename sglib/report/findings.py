"""The declared comparisons as a reader sees them (docs/statistics.md): each study's families
decided by :func:`sglib.analysis.families.decide` (the headline, the SSL map, the explainers, the
embeddings), those a results store alone decides (:func:`decided_rows`, the ledger's),
the table of verdicts under a study's table and the findings the decision rule states. The
tables themselves are :mod:`sglib.report.tables`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sglib.core import paths
from sglib.core.config import Config
from sglib.report.numbers import formatted, interval
from sglib.runs.store.results import EMBEDDINGS, ResultsStore

if TYPE_CHECKING:  # the module imports torch
    from sglib.runs.studies.headline import Comparisons
    from sglib.runs.studies.ssl_map import SslMapCell

#: Titles of the reference predictors (sglib.analysis.reference) in the headline tables.
REFERENCE_TITLES = {
    "majority": "majority class (reference)",
    "continue": "continue the current action (oracle reference: reads the ego's current label)",
    "boosted_tree": "gradient-boosted trees on per-frame label counts (reference)",
    "boosted_tree_weighted": "the same trees, class-weighted as the methods' sampling (reference)",
}


#: What ``make noise-floor`` records: the paper's runs retrained on another kernel dispatch
#: against the committed ones (``sglib verify --json``), the noise floor of the decision rule.
NOISE_FLOOR_FILE = paths.REPO_ROOT / "benchmarks" / "noise_floor.json"
#: The floor per metric (benchmarks/noise_floor_metrics.py): the headline's runs of two CPU kinds.
NOISE_FLOOR_METRICS_FILE = paths.REPO_ROOT / "benchmarks" / "noise_floor_metrics.json"
#: The measured floor a declared (metric, windows) uses; any other reuses the weighted-F1 floor.
FLOOR_OF = {("weighted_f1", "transition"): "transition_f1", ("auroc", "all"): "auroc"}


def measured_noise_floor(
    metric: str = "weighted_f1", path: Path = NOISE_FLOOR_FILE, metrics_path: Path = NOISE_FLOOR_METRICS_FILE
) -> float:
    """The decision rule's noise floor of ``metric`` (``weighted_f1``, ``transition_f1``, ``auroc``): the
    floor measured for it in ``metrics_path``, else :func:`sglib.analysis.evidence.noise_floor` of the
    weighted-F1 deltas in ``path``; its minimum while none is recorded."""
    from sglib.analysis.evidence import noise_floor

    try:
        return float(json.loads(metrics_path.read_text())["metrics"][metric]["floor"])
    except (OSError, ValueError, KeyError):
        pass
    try:
        runs = json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError):
        return noise_floor([])
    return noise_floor([r["difference"] for r in runs])


def family_floor(family: str, floor: float | None) -> float:
    """``floor`` where given, else the measured floor of the family's metric (:data:`FLOOR_OF`)."""
    from sglib.analysis.families import FAMILIES

    spec = FAMILIES[family]
    return measured_noise_floor(FLOOR_OF.get((spec.metric, spec.subset), "weighted_f1")) if floor is None else floor


def headline_findings(h: Comparisons, floor: float | None = None, split: str = "validation") -> list[dict]:
    """The headline's comparisons ``h`` in its declared families (:data:`sglib.analysis.families.FAMILIES`:
    ``headline``, ``headline_transitions``, ``paper_pairs``, ``references``, ``references_transitions``) on
    ``split``, each adjusted and decided by :func:`sglib.analysis.families.decide` (``floor``:
    :func:`measured_noise_floor`); rows of :func:`sglib.analysis.evidence.findings_markdown`."""
    from sglib.analysis.families import decide

    rows = decide("paper_pairs", h.pairs, family_floor("paper_pairs", floor), split=split)
    for suffix, subset in (("", "all"), ("_transitions", "transition")):
        paired = {("pf", m, ""): d[subset] for m, d in h.paired.items()}
        rows += decide(f"headline{suffix}", paired, family_floor(f"headline{suffix}", floor), split=split)
        rows += decide(
            f"references{suffix}",
            {(m, r, ""): d[subset] for m, refs in h.against_references.items() for r, d in refs.items()},
            family_floor(f"references{suffix}", floor),
            split=split,
        )
    return rows


def comparisons_markdown(rows: list[dict]) -> str:
    """The comparison table of decided rows (:func:`sglib.analysis.families.decide`): per
    comparison its family, n (seeds), mean difference, family-adjusted interval at its Holm
    confidence, adjusted p, P(improvement) with its bootstrap interval, floor, margin and verdict
    (docs/statistics.md, "The decision rule")."""
    lines = [
        "| family | comparison | windows | n | difference | adjusted interval (confidence) | adjusted p | "
        "P(improvement) | floor | margin | verdict |",
        "|---" * 11 + "|",
    ]
    for r in rows:
        c = r["comparison"]
        improvement = interval(c.probability_of_improvement, c.probability_of_improvement_ci)
        lo, hi = c.adjusted_ci
        adjusted = "[no interval]" if lo != lo or hi != hi else f"[{lo:+.3f}, {hi:+.3f}]"
        lines.append(
            f"| {r['family']} | {r['name_a']} - {r['name_b']} | {r['where']} | {c.n} | "
            f"{formatted(c.difference, '+.3f')} | "
            f"{adjusted} ({100 * c.adjusted_confidence:.1f} %, m = {c.family_size}) | "
            f"{formatted(c.p_adjusted, '.3f')} | {improvement} | {r['floor']:.3f} | {r['margin']:.3f} | "
            f"**{r['verdict']}** |"
        )
    return "\n".join(lines)


def decision_notes(rows: list[dict]) -> list[str]:
    """What a table says under it about its comparisons: the comparison table and the findings
    (every comparison whose verdict is not inconclusive), both from the same decided rows."""
    from sglib.analysis.evidence import findings_markdown

    stated = [r for r in rows if r["verdict"] != "inconclusive"]
    return [
        "",
        "The declared comparisons, adjusted by Holm within each family (docs/statistics.md):",
        "",
        comparisons_markdown(rows),
        "",
        "What the decision rule finds:",
        "",
        findings_markdown(stated) if stated else "- nothing: every comparison is inconclusive.",
    ]


def ssl_map_cell(row: SslMapCell) -> str:
    """The cell of an SSL-map row as its comparisons name it (the declared grid's cell)."""
    return f"at level {row.level}, label fraction {row.fraction:g}, {row.sampling} sampling"


def ssl_map_findings(rows: list[SslMapCell], floor: float | None = None, split: str = "validation") -> list[dict]:
    """The SSL map's declared families (``ssl_map``, ``ssl_map_transitions``) over the cells of
    the study's grid on ``split``, decided as :func:`headline_findings`."""
    from sglib.analysis.families import decide

    cells = [ssl_map_cell(r) for r in rows]
    families = (("ssl_map", "all"), ("ssl_map_transitions", "transition"))
    return [
        row
        for family, subset in families
        for row in decide(
            family,
            {("pf", "baseline_no_aug", c): r.comparisons[subset] for c, r in zip(cells, rows)},
            family_floor(family, floor),
            cells=cells,
            split=split,
        )
    ]


def explanation_findings(report: dict, floor: float | None = None) -> list[dict]:
    """The declared explainer families (``explainers_chance``, ``explainers_paper``) of an
    explanation report (:func:`sglib.runs.reports.explanation_truth.explainer_comparisons`),
    decided as :func:`headline_findings`; none without recorded causes."""
    from sglib.analysis.families import decide
    from sglib.runs.reports.explanation_truth import explainer_comparisons

    return [
        row
        for family, compared in explainer_comparisons(report).items()
        for row in decide(family, compared, family_floor(family, floor))
    ]


def counterfactual_findings(report: dict, floor: float | None = None) -> list[dict]:
    """The declared counterfactual families of a counterfactual report
    (:func:`sglib.runs.reports.counterfactual_scenes.counterfactual_comparisons`), decided as
    :func:`headline_findings` on the test split they are drawn from."""
    from sglib.analysis.families import decide
    from sglib.runs.reports.counterfactual_scenes import counterfactual_comparisons

    return [
        row
        for family, (compared, cells) in counterfactual_comparisons(report).items()
        for row in decide(family, compared, family_floor(family, floor), cells=cells, split="test")
    ]


def embedding_findings(store, runs: dict[str, tuple[str, ...]], floor: float | None = None) -> list[dict]:
    """The declared family ``embedding_neighbours`` over the methods' seed runs in ``runs``
    (:func:`sglib.runs.reports.similar_scenes.neighbour_comparisons`), decided as
    :func:`headline_findings`."""
    from sglib.analysis.families import decide
    from sglib.runs.reports.similar_scenes import neighbour_comparisons

    compared = neighbour_comparisons(store, runs)
    return decide("embedding_neighbours", compared, family_floor("embedding_neighbours", floor)) if compared else []


def saved_references(results: Path) -> dict:
    """{reference: {subset: (1, 1) weighted F1}} of the reference predictors as table_f1.csv
    (all windows) and table_f1_transitions.csv (transition windows) hold them, at their four
    decimals; empty where the headline table was not written."""

    def weighted(name: str, keep) -> dict:
        path = results / name
        rows = list(csv.DictReader(path.read_text().splitlines())) if path.is_file() else []
        return {r["method"]: float(r["Weighted Avg."]) for r in rows if keep(r) and r["Weighted Avg."]}

    subsets = {
        "all": weighted("table_f1.csv", lambda r: True),
        "transition": weighted("table_f1_transitions.csv", lambda r: r["windows"] == "transition windows"),
    }
    return {
        name: {s: np.array([[v[title]]]) for s, v in subsets.items()}
        for name, title in REFERENCE_TITLES.items()
        if all(title in v for v in subsets.values())
    }


def saved_explanations(store: ResultsStore) -> dict | None:
    """The store's explanation report (explanations/groundtruth.json) where it has recorded causes."""
    path = store.explanations_dir / "groundtruth.json"
    report = json.loads(path.read_text()) if path.is_file() else None
    return report if report and report.get("ground_truth") else None


def decided_rows(store: ResultsStore, config: Config, floor: float | None = None) -> list[dict]:
    """The decided rows of the headline, paper-pair, reference and explainer families, from the
    store alone (the module docstring); the methods are the seeds study's runs the store holds."""
    from sglib.runs.reports.explanation_truth import seed_runs
    from sglib.runs.studies.headline import comparisons, method_scores

    runs = {m: r for m, r in seed_runs(config).items() if all(store.has_run(x) for x in r)}
    rows = []
    if runs:
        classes = store.load_metrics(next(iter(runs.values()))[0])["classes"]
        rows += headline_findings(
            comparisons(method_scores(store, runs, len(classes)), saved_references(store.root)), floor
        )
        embedded = {m: r for m, r in runs.items() if all((store.run_dir(x) / EMBEDDINGS).is_file() for x in r)}
        rows += embedding_findings(store, embedded, floor)
    report = saved_explanations(store)
    rows += explanation_findings(report, floor) if report else []
    return rows + held_out_findings(store, config, runs, floor)


def held_out_findings(store: ResultsStore, config: Config, runs: dict, floor: float | None = None) -> list[dict]:
    """The headline families on the test split and the counterfactual families, where the store holds
    their predictions and report."""
    from sglib.runs.reports import held_out
    from sglib.runs.store.results import TEST_PREDICTIONS

    rows = []
    level = config.data.synth_level
    tested = runs and all((store.run_dir(x) / TEST_PREDICTIONS).is_file() for r in runs.values() for x in r)
    if tested and held_out.references_path(store, level).is_file():
        rows += headline_findings(held_out.test_headline(store, config).comparisons, floor, split="test")
    path = store.explanations_dir / "counterfactual.json"
    return rows + (counterfactual_findings(json.loads(path.read_text()), floor) if path.is_file() else [])
