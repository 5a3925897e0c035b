"""The tables of the counterfactual report (notebook 17), written as paper_results/table_counterfactual_*.

``table_counterfactual_models.{csv,md}``: per intervention kind, scope (all, per factual ego class, per
episode type) and method, the sensitivity, ``follows``, ``drops`` and specificity of
:mod:`sglib.analysis.counterfactual_effects` over seeds, with the decided counterfactual model families;
``table_counterfactual_explainers.{csv,md}``: per kind, method and explainer, the agreement with the
model (``effect_rank``) and with the world (``world_auroc``), with the decided explainer families.
"""

from __future__ import annotations

from sglib.analysis.families import EXPLAINER_TITLES
from sglib.core.config import MODE_TITLES
from sglib.core.stats import ci_table
from sglib.report import findings
from sglib.report.explanation_tables import count_text, measure_interval
from sglib.runs.store.results import ResultsStore

MODEL_COLUMNS = ("sensitivity", "follows", "drops", "specificity")
AGREEMENT_COLUMNS = ("effect_rank", "world_auroc")


def _models_markdown(report: dict, rows: list[dict]) -> list[str]:
    lines = [
        f"**Models held to the world: mean over {report['seeds']} seeds [95 % t-interval over seeds], test split**",
        "",
        "| removed | scope | method | sensitivity | follows the world | P(factual) drops | specificity "
        "| changed / unchanged (per seed) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["scope_type"] == "class" or (r["scope_type"] == "episode" and r["kind"] != "causes"):
            continue  # in the CSV
        counts = f"{count_text(r['n_changed'])} / {count_text(r['n_unchanged'])}"
        cells = " | ".join(measure_interval(r, m) for m in MODEL_COLUMNS)
        lines.append(f"| {r['kind']} | {r['scope']} | {MODE_TITLES[r['mode']]} | {cells} | {counts} |")
    return lines


def _explainers_markdown(report: dict, rows: list[dict]) -> list[str]:
    lines = [
        f"**Explainers held to the model and the world: mean over {report['seeds']} seeds [95 % t-interval over "
        f"seeds], the drawn interventions of the test split (at most {report['params']['explained_per_kind']} "
        "per kind)**",
        "",
        "| removed | method | explainer | effect rank (Spearman) | world AUROC | interventions / windows scored |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        counts = f"{count_text(r['n_effect_rank'])} / {count_text(r['n_world_auroc'])}"
        lines.append(
            f"| {r['kind']} | {MODE_TITLES[r['mode']]} | {EXPLAINER_TITLES[r['explainer']]} | "
            f"{measure_interval(r, 'effect_rank')} | {measure_interval(r, 'world_auroc')} | {counts} |"
        )
    return lines


def write_counterfactual_tables(store: ResultsStore, report: dict, floor: float | None = None) -> str:
    """Write both tables (module docstring) with the decision rule's notes; returns their markdown."""
    decided = findings.counterfactual_findings(report, floor)
    models = [dict(r, method=MODE_TITLES[r["mode"]]) for r in report["models"]]
    explainers = [dict(r, method=MODE_TITLES[r["mode"]]) for r in report["explainers"]]
    for rows, counts in ((models, ("n_changed", "n_unchanged")), (explainers, ("n_effect_rank", "n_world_auroc"))):
        for r in rows:
            r.update({n: " ".join(map(str, r[n])) for n in counts})
    store.write_table(
        store.root / "table_counterfactual_models.csv",
        ci_table(models, ("kind", "scope_type", "scope", "method", "seeds", "n_changed", "n_unchanged"), MODEL_COLUMNS),
    )
    store.write_table(
        store.root / "table_counterfactual_explainers.csv",
        ci_table(
            explainers, ("kind", "method", "explainer", "seeds", "n_effect_rank", "n_world_auroc"), AGREEMENT_COLUMNS
        ),
    )
    interventions = "; ".join(
        f"{kind}: " + ", ".join(f"{int(n)} {outcome}" for outcome, n in sorted(counts.items()))
        for kind, counts in report["interventions"].items()
    )
    model_family = [
        r for r in decided if r["family"].startswith(("counterfactual_sensitivity", "counterfactual_specificity"))
    ]
    models_md = "\n".join(
        [
            *_models_markdown(report, report["models"]),
            "",
            f"Interventions: {interventions}.",
            *findings.decision_notes(model_family),
        ]
    )
    explainer_family = [r for r in decided if r not in model_family]
    explainers_md = "\n".join(
        [*_explainers_markdown(report, report["explainers"]), *findings.decision_notes(explainer_family)]
    )
    models_md = store.write_table(store.root / "table_counterfactual_models.md", models_md + "\n")
    return models_md + "\n" + store.write_table(store.root / "table_counterfactual_explainers.md", explainers_md + "\n")
