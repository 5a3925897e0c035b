"""The tables of the explanation and retrieval reports (notebooks 09, 10 and 15), written into
the store's explanations/: fidelity and contrastivity, the explainers against mini-ROAD's
recorded causes with the decided comparisons under them, and the retrieval scores."""

from __future__ import annotations

from sglib.core.atomic import write_json
from sglib.core.stats import CONFIDENCE, ci_table
from sglib.report import findings
from sglib.report.numbers import formatted, interval
from sglib.runs.reports.seed_cells import SeedMeasure
from sglib.runs.store.results import ResultsStore


def count_text(per_seed) -> str:
    """A window count over seeds: ``395`` when every seed has it, else ``min-max``."""
    lo, hi = min(per_seed, default=0), max(per_seed, default=0)
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def _seed_values(values) -> str:
    return " ".join(formatted(v, ".4f") for v in values)


def measure_interval(row: dict, name: str) -> str:
    """Measure ``name`` of a report row over seeds (:class:`~sglib.runs.reports.seed_cells.SeedMeasure`):
    its mean [t-interval]."""
    m = SeedMeasure.from_json(row, name)
    return interval(m.mean, m.ci)


#: The window counts of a ground-truth cell as the tables name them (sglib.analysis.groundtruth.COUNTS).
TRUTH_COUNTS = {
    "windows_with_cause": "with causes",
    "windows_scored": "AUROC scored",
    "windows_undefined": "AUROC undefined",
    "windows_with_decoy": "with decoys",
    "windows_other_action": "causes of another action only",
}


def _seed_rows(rows: list[dict], measures, counts) -> list[dict]:
    """CSV rows of a report over seeds: counts as :func:`count_text`, each measure's per-seed values."""
    return [
        {
            **r,
            **{n: count_text(r[n]) for n in counts},
            **{f"{m}_per_seed": _seed_values(SeedMeasure.from_json(r, m).per_seed) for m in measures},
        }
        for r in rows
    ]


def _truth_markdown(report: dict, floor: float | None) -> str:
    """groundtruth.md: each target's all-window cells (seed-level intervals, per-seed values,
    window counts) and the decision rule's findings."""
    from sglib.analysis.families import EXPLAINER_TITLES
    from sglib.runs.reports.explanation_truth import TARGETS

    lines = [
        f"**Explainers against the recorded causes: mean over {report['seeds']} seeds "
        f"[95 % t-interval over seeds], all validation windows**",
        "",
    ]
    for target, title in TARGETS.items():
        rows = [r for r in report["groundtruth"] if r["target"] == target and r["class"] == "all"]
        lines += [
            f"Causes of {title}:",
            "",
            "| method | explainer | seeds | AUROC | AUROC per seed | precision@1 | decoy first | "
            f"chance precision | windows ({'; '.join(TRUTH_COUNTS.values())}) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['method']} | {EXPLAINER_TITLES.get(r['explainer'], r['explainer'])} | {r['seeds']} | "
            f"{measure_interval(r, 'auroc')} | {_seed_values(SeedMeasure.from_json(r, 'auroc').per_seed)} | "
            f"{measure_interval(r, 'precision@1')} | {measure_interval(r, 'decoy_first')} | "
            f"{measure_interval(r, 'chance_precision')} | "
            f"{'; '.join(count_text(r[n]) for n in TRUTH_COUNTS)} |"
            for r in rows
        ]
        lines.append("")
    lines += [
        "A window's counts are per seed (a range where the seeds differ). Every seed explains its own model; seed i "
        "of two methods was trained with the same seed, and the comparisons are over the per-seed differences "
        "(docs/statistics.md).",
        *findings.decision_notes(findings.explanation_findings(report, floor)),
    ]
    return "\n".join(lines) + "\n"


def write_explanation_tables(store: ResultsStore, report: dict, floor: float | None = None) -> str:
    """The tables of an explanation report in the store's explanations/: fidelity.csv and
    contrastivity.csv (:func:`sglib.runs.reports.explanation_report.explanation_report`; returns
    ""), or groundtruth.csv, faithfulness.csv and groundtruth.md
    (:func:`sglib.runs.reports.explanation_truth.explanation_truth`: cells over seeds with their
    per-seed values and window counts; returns groundtruth.md, with the decision rule's findings
    under noise floor ``floor``)."""
    from sglib.analysis.faithfulness import MEASURES
    from sglib.analysis.groundtruth import METRICS

    folder = store.explanations_dir
    if "fidelity" in report:
        for name, plain, with_ci in (
            (
                "fidelity",
                ("method", "kind", "k", "measure", "sequences", "removed_salient", "removed_random"),
                ("salient", "random", "gap"),
            ),
            ("contrastivity", ("method", "profile", "sequences", "empty_profiles"), ("between", "within", "excess")),
        ):
            store.write_table(folder / f"{name}.csv", ci_table(report[name], plain, with_ci))
        return ""
    for name, keys, measures, counts in (
        ("groundtruth", ("target", "method", "explainer", "class"), (*METRICS, "chance_precision"), TRUTH_COUNTS),
        ("faithfulness", ("method", "explainer", "class"), MEASURES, ("windows",)),
    ):
        if report[name]:
            store.write_table(
                folder / f"{name}.csv",
                ci_table(
                    _seed_rows(report[name], measures, counts),
                    (*keys, "seeds", *counts, *(f"{m}_per_seed" for m in measures)),
                    measures,
                ),
            )
    if not report["groundtruth"]:
        return ""
    markdown = _truth_markdown(report, floor)
    return store.write_table(folder / "groundtruth.md", markdown)


def write_retrieval_table(store: ResultsStore, rows: list[dict], ks, *, n_boot: int, seed: int) -> None:
    """Retrieval scores (:func:`sglib.runs.reports.similar_scenes.retrieval_table`) as the
    store's explanations/retrieval.{csv,json}."""
    from sglib.analysis.retrieval import METRIC

    folder = store.explanations_dir
    store.write_table(
        folder / "retrieval.csv",
        ci_table(
            rows, ("method", "variant", "metric", "queries"), (*(f"p@{k}" for k in ks), "mAP", "macro_mAP", "chance")
        ),
    )
    write_json(
        folder / "retrieval.json",
        {"ks": list(ks), "metric": METRIC, "bootstrap": n_boot, "seed": seed, "confidence": CONFIDENCE, "rows": rows},
    )
