"""The paper's per-class F1 table (Table "Per-class and weighted F1 scores") and its
published values, written as paper_results/table_f1.{csv,md,tex}; the studies' tables over
seeds (:func:`write_seed_table`)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from sglib.core import paths
from sglib.core.atomic import write_json, write_text
from sglib.core.config import F1_COLUMNS as COLUMNS, MODE_TITLES, MODES
from sglib.core.stats import CONFIDENCE, ci_table
from sglib.runs.store.results import ResultsStore


#: What a table or figure of one seed per cell says of itself (docs/statistics.md).
ONE_SEED = "one seed per cell: not evidence"


def caption(store: ResultsStore, title: str) -> str:
    """The caption of a table of ``store``'s runs: ``title``, naming the store's depth note
    (a flat-ground fallback, :func:`sglib.runs.store.results.depth_note`) where it has one."""
    return f"{title} [{store.depth_note}]" if store.depth_note else title


#: Published values of Kochakarn et al. (ICRA 2023), Table "Per-class and weighted F1
#: scores for the action prediction task", measured on real ROAD. Reference data only.
PAPER_F1 = {
    "Baseline (No Aug.)": (0.571, 0.668, 0.036, 0.03, 0.012, 0.011, 0.038, 0.524),
    "Baseline (Aug.)": (0.771, 0.459, 0.257, 0.255, 0.137, 0.065, 0.306, 0.518),
    "URL": (0.860, 0.734, 0.255, 0.354, 0.045, 0.048, 0.152, 0.728),
    "PF": (0.919, 0.894, 0.589, 0.485, 0.520, 0.605, 0.708, 0.874),
}


def table_rows(store: ResultsStore, runs: dict[str, str]) -> list[tuple[str, tuple[float | None, ...]]]:
    """(row title, per-class F1 + weighted F1) for each mode in the paper's row order; a
    class with no validation sample has no F1 (None, shown as n/a)."""
    rows = []
    for mode in MODES:
        metrics = store.load_metrics(runs[mode])
        f1 = tuple(v if n else None for v, n in zip(metrics["f1"], metrics["support"]))
        rows.append((MODE_TITLES[mode], f1 + (metrics["weighted_f1"],)))
    return rows


def _cell(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def _csv(rows) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["source", "method", *COLUMNS])
    for source, body in rows:
        for title, values in body:
            writer.writerow([source, title, *("" if v is None else f"{v:.3f}" for v in values)])
    return out.getvalue()


def _markdown(title: str, body) -> str:
    lines = [f"**{title}**", "", "| | " + " | ".join(COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    lines += [f"| {name} | " + " | ".join(_cell(v) for v in values) + " |" for name, values in body]
    return "\n".join(lines) + "\n"


def _latex(body, caption: str) -> str:
    head = " & ".join(COLUMNS[:-1]) + " & " + COLUMNS[-1]
    lines = [
        r"\begin{tabular}{l|c|c|c|c|c|c|c||c}",
        f" & {head} \\\\ \\hline",
        *(f"{name} & " + " & ".join(_cell(v) for v in values) + r" \\" for name, values in body),
        r"\end{tabular}",
    ]
    return f"% {caption}\n" + "\n".join(lines) + "\n"


def write_f1_table(store: ResultsStore, runs: dict[str, str], dataset_label: str, stem: str = "table_f1_seed0") -> dict[str, str]:
    """The five runs of one seed in the paper's layout, beside the paper's published values
    (what ``sglib verify`` retrains and compares); returns the markdown text."""
    ours = table_rows(store, runs)
    paper = list(PAPER_F1.items())
    ours_title = caption(store, f"sglib on {dataset_label} (validation split)")
    paper_title = "Published in the paper (real ROAD), for reference"
    folder = store.root
    markdown = _markdown(ours_title, ours) + "\n" + _markdown(paper_title, paper)
    write_text(folder / f"{stem}.csv", _csv([(ours_title, ours), (paper_title, paper)]))
    write_text(folder / f"{stem}.md", markdown)
    write_text(folder / f"{stem}.tex", _latex(ours, ours_title) + "\n" + _latex(paper, paper_title))
    return {"markdown": markdown, "ours": ours, "paper": paper}


def mean_std(per_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample standard deviation (ddof = 1) over axis 0; std is NaN for one seed."""
    per_seed = np.asarray(per_seed, dtype=np.float64)
    std = per_seed.std(axis=0, ddof=1) if len(per_seed) > 1 else np.full(per_seed.shape[1:], np.nan)
    return per_seed.mean(axis=0), std


def _fmt(mean: float, std: float) -> str:
    if np.isnan(mean):
        return "n/a"
    return f"{mean:.3f}" if np.isnan(std) else f"{mean:.3f} ± {std:.3f}"


def _num(value: float) -> str:
    return "" if np.isnan(value) else f"{value:.4f}"


def write_seed_table(store: ResultsStore, table) -> str:
    """Write a study's table (:class:`sglib.runs.studies.designs.SeedTable`) as
    paper_results/<stem>.{csv,md}; ``rows`` are (key values, (seeds, columns) array).

    The CSV has the key columns, ``seeds``, then ``<column>`` (mean), ``<column> std`` and
    ``<column> seed<k>`` (each seed's value, for up to the table's most seeds); the markdown
    shows ``mean ± std``. Returns the markdown.
    """
    stem, title, keys, columns, rows, notes = table
    title = caption(store, title)
    seeds = max(len(per_seed) for _, per_seed in rows)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*keys, "seeds", *(name for c in columns for name in (c, f"{c} std", *(f"{c} seed{k}" for k in range(seeds))))])
    lines = [f"**{title}**", "", "| " + " | ".join((*keys, *columns)) + " |", "|---" * (len(keys) + len(columns)) + "|"]
    for key_values, per_seed in rows:
        mean, std = mean_std(per_seed)
        padded = np.full((seeds, len(columns)), np.nan)
        padded[: len(per_seed)] = per_seed
        writer.writerow([*key_values, len(per_seed), *(v for j, (m, s) in enumerate(zip(mean, std))
                                                       for v in (_num(m), _num(s), *map(_num, padded[:, j])))])
        lines.append("| " + " | ".join((*map(str, key_values), *(_fmt(m, s) for m, s in zip(mean, std)))) + " |")
    lines += ["", f"Validation split; {f'mean ± sample std over {seeds} seeds' if seeds > 1 else f'{ONE_SEED}'}.", *notes]
    markdown = "\n".join(lines) + "\n"
    folder = store.root
    write_text(folder / f"{stem}.csv", out.getvalue())
    write_text(folder / f"{stem}.md", markdown)
    return markdown


#: Titles of the reference predictors (sglib.analysis.reference) in the headline tables.
REFERENCE_TITLES = {"majority": "majority class (reference)",
                    "continue": "continue the current action (oracle reference: reads the ego's current label)",
                    "boosted_tree": "gradient-boosted trees on per-frame label counts (reference)",
                    "boosted_tree_weighted": "the same trees, class-weighted as the methods' sampling (reference)"}
SUBSET_TITLES = {"all": "all windows", "transition": "transition windows", "steady": "steady windows"}


#: What ``make noise-floor`` records: the paper's runs retrained on another kernel dispatch
#: against the committed ones (``sglib verify --json``), the noise floor of the decision rule.
NOISE_FLOOR_FILE = paths.REPO_ROOT / "benchmarks" / "noise_floor.json"


def measured_noise_floor(path: Path = NOISE_FLOOR_FILE) -> float:
    """The decision rule's noise floor (:func:`sglib.analysis.evidence.noise_floor`) from the
    weighted-F1 deltas in ``path``; its minimum while none is recorded."""
    from sglib.analysis.evidence import noise_floor

    try:
        runs = json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError):
        return noise_floor([])
    return noise_floor([r["difference"] for r in runs])


def headline_findings(h: dict, floor: float | None = None) -> list[dict]:
    """The headline's declared families (:data:`sglib.analysis.families.FAMILIES`: ``headline``,
    ``headline_transitions``, ``paper_pairs``, ``references``, ``references_transitions``), each
    adjusted and decided by :func:`sglib.analysis.families.decide` (``floor``:
    :func:`measured_noise_floor`); rows of :func:`sglib.analysis.evidence.findings_markdown`."""
    from sglib.analysis.families import decide

    floor = measured_noise_floor() if floor is None else floor
    rows = decide("paper_pairs", h["pairs"], floor)
    for suffix, subset in (("", "all"), ("_transitions", "transition")):
        rows += decide(f"headline{suffix}", {("pf", m, ""): d[subset] for m, d in h["paired"].items()}, floor)
        rows += decide(f"references{suffix}", {(m, r, ""): d[subset] for m, refs in h["against_references"].items()
                                               for r, d in refs.items()}, floor)
    return rows


def _number(p: float, spec: str = ".3f") -> str:
    """A number of the comparison table (``n/a`` for NaN)."""
    return "n/a" if p != p else f"{p:{spec}}"


def comparisons_markdown(rows: list[dict]) -> str:
    """The comparison table of decided rows (:func:`sglib.analysis.families.decide`): per
    comparison its family, n (seeds), mean difference, family-adjusted interval at its Holm
    confidence, adjusted p, P(improvement) with its bootstrap interval, floor, margin and verdict
    (docs/statistics.md, "The decision rule")."""
    lines = ["| family | comparison | windows | n | difference | adjusted interval (confidence) | adjusted p | "
             "P(improvement) | floor | margin | verdict |", "|---" * 11 + "|"]
    for r in rows:
        c = r["comparison"]
        improvement = interval_text(c["probability_of_improvement"], c["probability_of_improvement_ci"])
        lo, hi = c["adjusted_ci"]
        adjusted = "[no interval]" if lo != lo or hi != hi else f"[{lo:+.3f}, {hi:+.3f}]"
        lines.append(f"| {r['family']} | {r['name_a']} - {r['name_b']} | {r['where']} | {c['n']} | "
                     f"{_number(c['difference'], '+.3f')} | "
                     f"{adjusted} ({100 * c['adjusted_confidence']:.1f} %, m = {c['family_size']}) | "
                     f"{_number(c['p_adjusted'])} | {improvement} | {r['floor']:.3f} | {r['margin']:.3f} | "
                     f"**{r['verdict']}** |")
    return "\n".join(lines)


def decision_notes(rows: list[dict]) -> list[str]:
    """What a table says under it about its comparisons: the comparison table and the findings
    (every comparison whose verdict is not inconclusive), both from the same decided rows."""
    from sglib.analysis.evidence import findings_markdown

    stated = [r for r in rows if r["verdict"] != "inconclusive"]
    return ["", "The declared comparisons, adjusted by Holm within each family (docs/statistics.md):", "",
            comparisons_markdown(rows), "", "What the decision rule finds:", "",
            findings_markdown(stated) if stated else "- nothing: every comparison is inconclusive."]


def write_headline_tables(store: ResultsStore, h: dict, dataset_label: str, floor: float | None = None) -> str:
    """The headline table (:func:`sglib.runs.studies.headline.headline`) as paper_results/table_f1.{csv,md,tex}
    (per-class and weighted F1, mean ± std over seeds, with each seed's values in the CSV,
    the stability column and the reference predictors, PF against each method and the declared
    comparisons with their verdicts under it (:func:`decision_notes`), the paper's values after it) and table_f1_transitions.{csv,md}; returns the markdown."""
    from sglib.runs.studies.headline import STABILITY_EPOCHS  # here, not at the top: they import torch (0.14 -> 2 s to import this module)
    from sglib.runs.studies.designs import SeedTable

    methods, seeds = h["methods"], h["seeds"]
    stability = f"stability (last {STABILITY_EPOCHS} epochs)"
    rows = [((MODE_TITLES[m],), np.column_stack([methods[m]["rows"]["all"], methods[m]["stability"]])) for m in MODES if m in methods]
    rows += [((REFERENCE_TITLES[name],), np.column_stack([r["all"], [np.nan]])) for name, r in h["references"].items()]
    n = methods["pf"]["n"] if "pf" in methods else next(iter(methods.values()))["n"]
    notes = [f"Last epoch of every run (no model selection on validation); {h['validation_windows']} validation windows, "
             f"{n['transition']} of them transitions. Stability: max - min of the validation weighted F1 over a run's last "
             f"{STABILITY_EPOCHS} epochs, mean over seeds. References: one fit on the training windows of the "
             "same split, the value of every seed (docs/statistics.md, References and chance).",
             "", f"PF minus each method, weighted F1, seed by seed: each seed's difference, the mean [95% t-interval over "
             f"{seeds} seeds] and P(PF > method) over seed pairs (docs/statistics.md):", ""]
    notes += [f"- PF - {MODE_TITLES[m]}, {SUBSET_TITLES[s]}: {_per_seed(d)}; {interval_text(d['difference'], d['ci'], signed=True)}; "
              f"P(improvement) {d['probability_of_improvement']:.2f}" for m, paired in h["paired"].items() for s, d in paired.items()]
    notes += decision_notes(headline_findings(h, floor))
    title = f"sglib on {dataset_label} (validation split), mean ± std over {seeds} seeds"
    markdown = write_seed_table(store, SeedTable("table_f1", title, ("method",), (*COLUMNS, stability), rows, tuple(notes)))
    paper = list(PAPER_F1.items())
    paper_markdown = _markdown("Published in the paper (real ROAD), for reference", paper)
    folder = store.root
    write_text(folder / "table_f1.md", markdown + "\n" + paper_markdown)
    means = [(MODE_TITLES[m], tuple(None if np.isnan(v) else float(v) for v in methods[m]["rows"]["all"].mean(0))) for m in MODES if m in methods]
    write_text(folder / "table_f1.tex", _latex(means, caption(store, title)) + "\n" + _latex(paper, "Published in the paper (real ROAD)"))
    transitions = [((SUBSET_TITLES[s], MODE_TITLES[m]), methods[m]["rows"][s]) for s in ("transition", "steady", "all") for m in MODES if m in methods]
    transitions += [((SUBSET_TITLES[s], REFERENCE_TITLES[name]), r[s]) for s in ("transition", "steady", "all") for name, r in h["references"].items()]
    counts = ", ".join(f"{SUBSET_TITLES[s]}: {n[s]}" for s in ("transition", "steady", "all"))
    write_seed_table(store, SeedTable("table_f1_transitions", "Per-class and weighted F1 on transition and steady windows",
                               ("windows", "method"), COLUMNS, transitions,
                               (f"Transition: the label (next frame's ego action) differs from the ego action of the window's last frame. Windows: {counts}.",)))
    return markdown + "\n" + paper_markdown


def write_proximity_confusion(store: ResultsStore, counts, frames: int):
    """Box counts, exact proximity (rows) against estimated proximity (columns)
    (:func:`sglib.data.rids.proximity_confusion`), as paper_results/table_proximity_confusion.{csv,md};
    returns the table as a DataFrame with the row shares."""
    import pandas as pd

    from sglib.core.proximity import PROXIMITY_CLASSES

    counts = np.asarray(counts, dtype=np.int64)
    table = pd.DataFrame(counts, index=[f"exact {p}" for p in PROXIMITY_CLASSES], columns=[f"estimated {p}" for p in PROXIMITY_CLASSES])
    agreement = np.trace(counts) / max(counts.sum(), 1)
    shares = counts / np.maximum(counts.sum(1, keepdims=True), 1)
    lines = [f"**{caption(store, 'Proximity of every box: exact depth (rows) against the estimated backend (columns)')}**", "",
             "| | " + " | ".join(table.columns) + " | share kept |", "|---" * (len(table.columns) + 2) + "|"]
    lines += [f"| {name} | " + " | ".join(f"{v:,}" for v in row) + f" | {shares[i, i]:.3f} |" for i, (name, row) in enumerate(zip(table.index, counts))]
    lines += ["", f"{counts.sum():,} boxes of {frames:,} window frames; agreement {agreement:.3f}."]
    folder = store.root
    write_text(folder / "table_proximity_confusion.csv", table.to_csv())
    write_text(folder / "table_proximity_confusion.md", "\n".join(lines) + "\n")
    return table.assign(**{"share kept": np.diag(shares)})


def interval_text(value, ci, signed: bool = False) -> str:
    """``0.123 [0.100, 0.150]``: a value and its interval as the notebooks print them (three
    decimals; ``signed``: with a sign). A missing value (None or NaN) gives ``n/a``, a missing
    bound (an interval that could not be computed, saved as None or NaN) ``[no interval]``."""
    def missing(x) -> bool:
        return x is None or x != x

    spec = "+.3f" if signed else ".3f"
    if missing(value):
        return "n/a"
    if ci is None or any(missing(b) for b in ci):
        return f"{value:{spec}} [no interval]"
    return f"{value:{spec}} [{ci[0]:{spec}}, {ci[1]:{spec}}]"


def _per_seed(d: dict) -> str:
    return ", ".join(f"{x:+.3f}" for x in d["differences"])


def ssl_map_cell(row: dict) -> str:
    """The cell of an SSL-map row as its comparisons name it (the declared grid's cell)."""
    return f"at level {row['level']}, label fraction {row['fraction']:g}, {row['sampling']} sampling"


def ssl_map_findings(rows: list[dict], floor: float | None = None) -> list[dict]:
    """The SSL map's declared families (``ssl_map``, ``ssl_map_transitions``) over the cells of
    the study's grid, decided as :func:`headline_findings`."""
    from sglib.analysis.families import decide

    floor = measured_noise_floor() if floor is None else floor
    cells = [ssl_map_cell(r) for r in rows]
    families = (("ssl_map", "all"), ("ssl_map_transitions", "transition"))
    return [row for family, subset in families
            for row in decide(family, {("pf", "baseline_no_aug", c): r[f"comparison_{subset}"]
                                       for c, r in zip(cells, rows)}, floor, cells=cells)]


def write_ssl_map_table(store: ResultsStore, rows: list[dict], floor: float | None = None, stem: str = "table_ssl_map") -> str:
    """Where SSL helps (:func:`sglib.runs.studies.ssl_map.differences`) as <stem>.csv (values
    with interval bounds and each seed's difference) and .md, with the decision rule's
    comparisons and findings (:func:`decision_notes` of :func:`ssl_map_findings`; noise floor
    ``floor``, default :func:`measured_noise_floor`); returns the markdown."""
    plain = ("level", "fraction", "sampling", "seeds", "n_all", "n_transition", "pf_all", "baseline_all",
             "pf_transition", "baseline_transition", "p_improvement_all", "p_improvement_transition")
    csv_rows = [{**r, "seeds_diff_all": " ".join(f"{x:.4f}" for x in r["diff_all_per_seed"])} for r in rows]
    csv_text = ci_table(csv_rows, (*plain, "seeds_diff_all"), ("diff_all", "diff_transition"))
    lines = [f"**{caption(store, 'Where SSL helps: PF minus Baseline (No Aug.) weighted F1, seed by seed [95 % t-interval over seeds]')}**", "",
             "| level | label fraction | sampling | seeds | PF / baseline, all windows | PF - baseline, all windows | per seed | "
             "P(PF > baseline) | transition windows (n) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        d = r["comparison_all"]
        lines.append(f"| {r['level']} | {r['fraction']:g} | {r['sampling']} | {r['seeds']} | {r['pf_all']:.3f} / {r['baseline_all']:.3f} | "
                     f"{interval_text(d['difference'], d['ci'], signed=True)} | {_per_seed(d)} | {d['probability_of_improvement']:.2f} | "
                     f"{interval_text(r['comparison_transition']['difference'], r['comparison_transition']['ci'], signed=True)} ({r['n_transition']}) |")
    lines += ["", "Validation split; each seed trains both methods on the same split, the interval is over the per-seed "
              "differences (unadjusted here; adjusted below, docs/statistics.md).",
              *decision_notes(ssl_map_findings(rows, floor))]
    markdown = "\n".join(lines) + "\n"
    folder = store.root
    write_text(folder / f"{stem}.csv", csv_text)
    write_text(folder / f"{stem}.md", markdown)
    return markdown


def count_text(per_seed) -> str:
    """A window count over seeds: ``395`` when every seed has it, else ``min-max``."""
    lo, hi = min(per_seed, default=0), max(per_seed, default=0)
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def _seed_values(values) -> str:
    return " ".join("n/a" if v is None or v != v else f"{v:.4f}" for v in values)


#: The window counts of a ground-truth cell as the tables name them (sglib.analysis.groundtruth.COUNTS).
TRUTH_COUNTS = {"windows_with_cause": "with causes", "windows_scored": "AUROC scored", "windows_undefined": "AUROC undefined",
                "windows_with_decoy": "with decoys", "windows_other_action": "causes of another action only"}


def _seed_rows(rows: list[dict], measures, counts) -> list[dict]:
    """CSV rows of a report over seeds: counts as :func:`count_text`, each measure's per-seed values."""
    return [{**r, **{n: count_text(r[n]) for n in counts}, **{f"{m}_per_seed": _seed_values(r[f"{m}_per_seed"]) for m in measures}}
            for r in rows]


def _truth_markdown(report: dict, floor: float) -> str:
    """groundtruth.md: each target's all-window cells (seed-level intervals, per-seed values,
    window counts) and the decision rule's findings."""
    from sglib.analysis.families import EXPLAINER_TITLES
    from sglib.runs.reports.explanation_truth import TARGETS

    lines = [f"**Explainers against the recorded causes: mean over {report['seeds']} seeds "
             f"[95 % t-interval over seeds], all validation windows**", ""]
    for target, title in TARGETS.items():
        rows = [r for r in report["groundtruth"] if r["target"] == target and r["class"] == "all"]
        lines += [f"Causes of {title}:", "", "| method | explainer | seeds | AUROC | AUROC per seed | precision@1 | decoy first | "
                  f"chance precision | windows ({'; '.join(TRUTH_COUNTS.values())}) |", "|---|---|---|---|---|---|---|---|---|"]
        lines += [f"| {r['method']} | {EXPLAINER_TITLES.get(r['explainer'], r['explainer'])} | {r['seeds']} | "
                  f"{interval_text(r['auroc'], r['auroc_ci'])} | {_seed_values(r['auroc_per_seed'])} | "
                  f"{interval_text(r['precision@1'], r['precision@1_ci'])} | {interval_text(r['decoy_first'], r['decoy_first_ci'])} | "
                  f"{interval_text(r['chance_precision'], r['chance_precision_ci'])} | {'; '.join(count_text(r[n]) for n in TRUTH_COUNTS)} |" for r in rows]
        lines.append("")
    lines += ["A window's counts are per seed (a range where the seeds differ). Every seed explains its own model; seed i "
              "of two methods was trained with the same seed, and the comparisons are over the per-seed differences "
              "(docs/statistics.md).", *decision_notes(explanation_findings(report, floor))]
    return "\n".join(lines) + "\n"


def explanation_findings(report: dict, floor: float | None = None) -> list[dict]:
    """The declared explainer families (``explainers_chance``, ``explainers_paper``) of an
    explanation report (:func:`sglib.runs.reports.explanation_truth.explainer_comparisons`),
    decided as :func:`headline_findings`; none without recorded causes."""
    from sglib.analysis.families import decide
    from sglib.runs.reports.explanation_truth import explainer_comparisons

    floor = measured_noise_floor() if floor is None else floor
    return [row for family, compared in explainer_comparisons(report).items()
            for row in decide(family, compared, floor)]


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
        for name, plain, with_ci in (("fidelity", ("method", "kind", "k", "measure", "sequences", "removed_salient", "removed_random"),
                                      ("salient", "random", "gap")),
                                     ("contrastivity", ("method", "profile", "sequences", "empty_profiles"), ("between", "within", "excess"))):
            write_text(folder / f"{name}.csv", ci_table(report[name], plain, with_ci))
        return ""
    for name, keys, measures, counts in (("groundtruth", ("target", "method", "explainer", "class"), (*METRICS, "chance_precision"), TRUTH_COUNTS),
                                         ("faithfulness", ("method", "explainer", "class"), MEASURES, ("windows",))):
        if report[name]:
            write_text(folder / f"{name}.csv", ci_table(_seed_rows(report[name], measures, counts),
                                                        (*keys, "seeds", *counts, *(f"{m}_per_seed" for m in measures)), measures))
    if not report["groundtruth"]:
        return ""
    markdown = _truth_markdown(report, measured_noise_floor() if floor is None else floor)
    write_text(folder / "groundtruth.md", markdown)
    return markdown


def write_retrieval_table(store: ResultsStore, rows: list[dict], ks, *, n_boot: int, seed: int) -> None:
    """Retrieval scores (:func:`sglib.runs.reports.similar_scenes.retrieval_table`) as the
    store's explanations/retrieval.{csv,json}."""
    from sglib.analysis.retrieval import METRIC

    folder = store.explanations_dir
    write_text(folder / "retrieval.csv", ci_table(rows, ("method", "variant", "metric", "queries"),
                                                  (*(f"p@{k}" for k in ks), "mAP", "macro_mAP", "chance")))
    write_json(folder / "retrieval.json", {"ks": list(ks), "metric": METRIC, "bootstrap": n_boot, "seed": seed,
                                           "confidence": CONFIDENCE, "rows": rows})


def write_sweep_table(store: ResultsStore, study) -> Path:
    """A sweep's trials (:func:`sglib.runs.execution.sweep.sweep_history`) as the store's
    sweeps/<study>.csv (scalar columns) and .json (all), written atomically."""
    from sglib.runs.execution.sweep import sweep_history

    table = sweep_history(study)
    base = store.sweeps_dir / study.study_name
    scalars = table.drop(columns=["val_loss_per_epoch"], errors="ignore")
    write_text(base.with_suffix(".csv"), scalars.to_csv(index=False))
    write_text(base.with_suffix(".json"), table.to_json(orient="records", indent=2) + "\n")
    return base.with_suffix(".csv")
