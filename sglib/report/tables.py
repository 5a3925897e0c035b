"""The paper's per-class F1 table (Table "Per-class and weighted F1 scores") and its
published values, written as paper_results/table_f1.{csv,md,tex}; the studies' tables over
seeds (:func:`write_seed_table`)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sglib.core.atomic import write_text
from sglib.core.config import F1_COLUMNS as COLUMNS, MODE_TITLES, MODES
from sglib.analysis.evidence import SeedComparison
from sglib.core.stats import ci_table
from sglib.report import findings
from sglib.report.findings import REFERENCE_TITLES
from sglib.report.numbers import MISSING, formatted, interval
from sglib.runs.store.results import ResultsStore

if TYPE_CHECKING:  # the module imports torch
    from sglib.runs.studies.headline import Headline
    from sglib.runs.studies.ssl_map import SslMapCell


#: What a table or figure of one seed per cell says of itself (docs/statistics.md).
ONE_SEED = "one seed per cell: not evidence"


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
    return formatted(value, ".3f")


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


def write_f1_table(
    store: ResultsStore, runs: dict[str, str], dataset_label: str, stem: str = "table_f1_seed0"
) -> dict[str, str]:
    """The five runs of one seed in the paper's layout, beside the paper's published values
    (what ``sglib verify`` retrains and compares); returns the markdown text."""
    ours = table_rows(store, runs)
    paper = list(PAPER_F1.items())
    ours_title = f"sglib on {dataset_label} (validation split)"
    paper_title = "Published in the paper (real ROAD), for reference"
    folder = store.root
    markdown = _markdown(ours_title, ours) + "\n" + _markdown(paper_title, paper)
    store.write_table(folder / f"{stem}.csv", _csv([(ours_title, ours), (paper_title, paper)]))
    markdown = store.write_table(folder / f"{stem}.md", markdown)
    store.write_table(folder / f"{stem}.tex", _latex(ours, ours_title) + "\n" + _latex(paper, paper_title))
    return {"markdown": markdown, "ours": ours, "paper": paper}


def mean_std(per_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample standard deviation (ddof = 1) over axis 0; std is NaN for one seed."""
    per_seed = np.asarray(per_seed, dtype=np.float64)
    std = per_seed.std(axis=0, ddof=1) if len(per_seed) > 1 else np.full(per_seed.shape[1:], np.nan)
    return per_seed.mean(axis=0), std


def _fmt(mean: float, std: float) -> str:
    if np.isnan(mean):
        return MISSING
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
    stem, title, keys, columns, rows, notes, split = table
    seeds = max(len(per_seed) for _, per_seed in rows)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(
        [*keys, "seeds", *(name for c in columns for name in (c, f"{c} std", *(f"{c} seed{k}" for k in range(seeds))))]
    )
    lines = [f"**{title}**", "", "| " + " | ".join((*keys, *columns)) + " |", "|---" * (len(keys) + len(columns)) + "|"]
    for key_values, per_seed in rows:
        mean, std = mean_std(per_seed)
        padded = np.full((seeds, len(columns)), np.nan)
        padded[: len(per_seed)] = per_seed
        writer.writerow(
            [
                *key_values,
                len(per_seed),
                *(v for j, (m, s) in enumerate(zip(mean, std)) for v in (_num(m), _num(s), *map(_num, padded[:, j]))),
            ]
        )
        lines.append("| " + " | ".join((*map(str, key_values), *(_fmt(m, s) for m, s in zip(mean, std)))) + " |")
    lines += [
        "",
        f"{split}; {f'mean ± sample std over {seeds} seeds' if seeds > 1 else f'{ONE_SEED}'}.",
        *notes,
    ]
    markdown = "\n".join(lines) + "\n"
    folder = store.root
    store.write_table(folder / f"{stem}.csv", out.getvalue())
    return store.write_table(folder / f"{stem}.md", markdown)


SUBSET_TITLES = {"all": "all windows", "transition": "transition windows", "steady": "steady windows"}


def write_headline_tables(store: ResultsStore, h: Headline, dataset_label: str, floor: float | None = None) -> str:
    """The headline table (:class:`sglib.runs.studies.headline.Headline`) as paper_results/table_f1.{csv,md,tex}
    (per-class and weighted F1, mean ± std over seeds, with each seed's values in the CSV,
    the stability column and the reference predictors, PF against each method and the declared
    comparisons with their verdicts under it (:func:`sglib.report.findings.decision_notes`), the
    paper's values after it) and table_f1_transitions.{csv,md}; returns the markdown."""
    from sglib.runs.studies.headline import (
        STABILITY_EPOCHS,
    )  # here, not at the top: they import torch (0.14 -> 2 s to import this module)
    from sglib.runs.studies.designs import SeedTable

    methods, seeds = h.methods, h.seeds
    stability = f"stability (last {STABILITY_EPOCHS} epochs)"
    rows = [
        ((MODE_TITLES[m],), np.column_stack([methods[m].rows["all"], methods[m].stability]))
        for m in MODES
        if m in methods
    ]
    rows += [((REFERENCE_TITLES[name],), np.column_stack([r["all"], [np.nan]])) for name, r in h.references.items()]
    n = h.counts
    notes = [
        f"Last epoch of every run (no model selection on validation); {h.validation_windows} validation windows, "
        f"{n['transition']} of them transitions. Stability: max - min of the validation weighted F1 over a run's last "
        f"{STABILITY_EPOCHS} epochs, mean over seeds. References: one fit on the training windows of the "
        "same split, the value of every seed (docs/statistics.md, References and chance).",
        "",
        f"PF minus each method, weighted F1, seed by seed: each seed's difference, the mean [95% t-interval over "
        f"{seeds} seeds] and P(PF > method) over seed pairs (docs/statistics.md):",
        "",
    ]
    notes += [
        f"- PF - {MODE_TITLES[m]}, {SUBSET_TITLES[s]}: {_per_seed(d)}; "
        f"{interval(d.difference, d.ci, signed=True)}; "
        f"P(improvement) {d.probability_of_improvement:.2f}"
        for m, paired in h.comparisons.paired.items()
        for s, d in paired.items()
    ]
    notes += findings.decision_notes(findings.headline_findings(h.comparisons, floor))
    title = f"sglib on {dataset_label} (validation split), mean ± std over {seeds} seeds"
    markdown = write_seed_table(
        store, SeedTable("table_f1", title, ("method",), (*COLUMNS, stability), rows, tuple(notes))
    )
    paper = list(PAPER_F1.items())
    paper_markdown = _markdown("Published in the paper (real ROAD), for reference", paper)
    folder = store.root
    store.write_table(folder / "table_f1.md", markdown + "\n" + paper_markdown)
    means = [
        (MODE_TITLES[m], tuple(None if np.isnan(v) else float(v) for v in methods[m].rows["all"].mean(0)))
        for m in MODES
        if m in methods
    ]
    store.write_table(
        folder / "table_f1.tex",
        _latex(means, title) + "\n" + _latex(paper, "Published in the paper (real ROAD)"),
    )
    transitions = [
        ((SUBSET_TITLES[s], MODE_TITLES[m]), methods[m].rows[s])
        for s in ("transition", "steady", "all")
        for m in MODES
        if m in methods
    ]
    transitions += [
        ((SUBSET_TITLES[s], REFERENCE_TITLES[name]), r[s])
        for s in ("transition", "steady", "all")
        for name, r in h.references.items()
    ]
    counts = ", ".join(f"{SUBSET_TITLES[s]}: {n[s]}" for s in ("transition", "steady", "all"))
    write_seed_table(
        store,
        SeedTable(
            "table_f1_transitions",
            "Per-class and weighted F1 on transition and steady windows",
            ("windows", "method"),
            COLUMNS,
            transitions,
            (
                "Transition: the label (next frame's ego action) differs from the ego action of the window's last "
                f"frame. Windows: {counts}.",
            ),
        ),
    )
    return markdown + "\n" + paper_markdown


def write_proximity_confusion(store: ResultsStore, counts, frames: int):
    """Box counts, exact proximity (rows) against estimated proximity (columns)
    (:func:`sglib.data.rids.proximity_confusion`), as paper_results/table_proximity_confusion.{csv,md};
    returns the table as a DataFrame with the row shares."""
    import pandas as pd

    from sglib.core.proximity import PROXIMITY_CLASSES

    counts = np.asarray(counts, dtype=np.int64)
    table = pd.DataFrame(
        counts, index=[f"exact {p}" for p in PROXIMITY_CLASSES], columns=[f"estimated {p}" for p in PROXIMITY_CLASSES]
    )
    agreement = np.trace(counts) / max(counts.sum(), 1)
    shares = counts / np.maximum(counts.sum(1, keepdims=True), 1)
    lines = [
        "**Proximity of every box: exact depth (rows) against the estimated backend (columns)**",
        "",
        "| | " + " | ".join(table.columns) + " | share kept |",
        "|---" * (len(table.columns) + 2) + "|",
    ]
    lines += [
        f"| {name} | " + " | ".join(f"{v:,}" for v in row) + f" | {shares[i, i]:.3f} |"
        for i, (name, row) in enumerate(zip(table.index, counts))
    ]
    lines += ["", f"{counts.sum():,} boxes of {frames:,} window frames; agreement {agreement:.3f}."]
    folder = store.root
    store.write_table(folder / "table_proximity_confusion.csv", table.to_csv())
    store.write_table(folder / "table_proximity_confusion.md", "\n".join(lines) + "\n")
    return table.assign(**{"share kept": np.diag(shares)})


def _per_seed(d: SeedComparison) -> str:
    return ", ".join(f"{x:+.3f}" for x in d.differences)


def _ssl_map_columns(cell: SslMapCell) -> dict:
    """The flat columns of ``cell`` in table_ssl_map.csv: per subset its windows, each method's mean, the difference
    with its interval and P(improvement), and each seed's difference on all windows."""
    row = {"level": cell.level, "fraction": cell.fraction, "sampling": cell.sampling, "seeds": cell.seeds}
    for subset, c in cell.comparisons.items():
        row |= {
            f"n_{subset}": cell.windows[subset],
            f"pf_{subset}": c.mean_a,
            f"baseline_{subset}": c.mean_b,
            f"diff_{subset}": c.difference,
            f"diff_{subset}_ci": c.ci,
            f"p_improvement_{subset}": c.probability_of_improvement,
        }
    return row | {"seeds_diff_all": " ".join(f"{x:.4f}" for x in cell.comparisons["all"].differences)}


SSL_MAP_TITLE = "Where SSL helps: PF minus Baseline (No Aug.) weighted F1, seed by seed [95 % t-interval over seeds]"


def write_ssl_map_table(
    store: ResultsStore,
    rows: list[SslMapCell],
    floor: float | None = None,
    stem: str = "table_ssl_map",
    split: str = "validation",
    notes: tuple[str, ...] = (),
) -> str:
    """Where SSL helps (:func:`sglib.runs.studies.ssl_map.differences`) as <stem>.csv (values
    with interval bounds and each seed's difference) and .md, with the decision rule's
    comparisons and findings (:func:`sglib.report.findings.decision_notes` of :func:`ssl_map_findings`; noise floor
    ``floor``, default :func:`measured_noise_floor`); returns the markdown."""
    plain = (
        "level",
        "fraction",
        "sampling",
        "seeds",
        "n_all",
        "n_transition",
        "pf_all",
        "baseline_all",
        "pf_transition",
        "baseline_transition",
        "p_improvement_all",
        "p_improvement_transition",
    )
    csv_text = ci_table(
        [_ssl_map_columns(r) for r in rows], (*plain, "seeds_diff_all"), ("diff_all", "diff_transition")
    )
    lines = [
        f"**{SSL_MAP_TITLE}**",
        "",
        "| level | label fraction | sampling | seeds | PF / baseline, all windows | PF - baseline, all windows "
        "| per seed | "
        "P(PF > baseline) | transition windows (n) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        d, t = r.comparisons["all"], r.comparisons["transition"]
        lines.append(
            f"| {r.level} | {r.fraction:g} | {r.sampling} | {r.seeds} | {d.mean_a:.3f} / {d.mean_b:.3f} | "
            f"{interval(d.difference, d.ci, signed=True)} | {_per_seed(d)} | {d.probability_of_improvement:.2f} | "
            f"{interval(t.difference, t.ci, signed=True)} ({r.windows['transition']}) |"
        )
    lines += [
        "",
        f"{split.capitalize()} split; each seed trains both methods on the same split, the interval is over the "
        "per-seed differences (unadjusted here; adjusted below, docs/statistics.md).",
        *notes,
        *findings.decision_notes(findings.ssl_map_findings(rows, floor, split)),
    ]
    markdown = "\n".join(lines) + "\n"
    folder = store.root
    store.write_table(folder / f"{stem}.csv", csv_text)
    return store.write_table(folder / f"{stem}.md", markdown)


def write_sweep_table(store: ResultsStore, study) -> Path:
    """A sweep's trials (:func:`sglib.runs.execution.sweep.sweep_history`) as the store's
    sweeps/<study>.csv (scalar columns) and .json (all), written atomically."""
    from sglib.runs.execution.sweep import sweep_history

    table = sweep_history(study)
    base = store.sweeps_dir / study.study_name
    scalars = table.drop(columns=["val_loss_per_epoch"], errors="ignore")
    store.write_table(base.with_suffix(".csv"), scalars.to_csv(index=False))
    write_text(base.with_suffix(".json"), table.to_json(orient="records", indent=2) + "\n")
    return base.with_suffix(".csv")
