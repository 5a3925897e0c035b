"""The paper's per-class F1 table (Table "Per-class and weighted F1 scores") and its
published values, written as paper_results/table_f1.{csv,md,tex}."""

from __future__ import annotations

import csv
import io

from sglib.core import paths
from sglib.runs import results
from sglib.core.atomic import write_text
from sglib.core.config import MODE_TITLES, MODES

COLUMNS = ("Stop", "Mov", "TurRht", "TurLft", "MovRht", "MovLft", "Ovtak", "Weighted Avg.")

#: Published values of Kochakarn et al. (ICRA 2023), Table "Per-class and weighted F1
#: scores for the action prediction task", measured on real ROAD. Reference data only.
PAPER_F1 = {
    "Baseline (No Aug.)": (0.571, 0.668, 0.036, 0.03, 0.012, 0.011, 0.038, 0.524),
    "Baseline (Aug.)": (0.771, 0.459, 0.257, 0.255, 0.137, 0.065, 0.306, 0.518),
    "URL": (0.860, 0.734, 0.255, 0.354, 0.045, 0.048, 0.152, 0.728),
    "PF": (0.919, 0.894, 0.589, 0.485, 0.520, 0.605, 0.708, 0.874),
}


def table_rows(runs: dict[str, str]) -> list[tuple[str, tuple[float | None, ...]]]:
    """(row title, per-class F1 + weighted F1) for each mode in the paper's row order; a
    class with no validation sample has no F1 (None, shown as n/a)."""
    rows = []
    for mode in MODES:
        metrics = results.load_metrics(runs[mode])
        f1 = tuple(v if n else None for v, n in zip(metrics["f1"], metrics["support"]))
        rows.append((MODE_TITLES[mode], f1 + (metrics["weighted_f1"],)))
    return rows


def _cell(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def weighted_f1_against_majority(runs: dict[str, str]) -> dict[str, float]:
    """Weighted F1 of each method beside the majority-class predictor's (the floor to beat)."""
    out = {MODE_TITLES[m]: round(results.load_metrics(runs[m])["weighted_f1"], 3) for m in MODES}
    out["majority class"] = round(results.load_metrics(runs["pf"])["majority_baseline_weighted_f1"], 3)
    return out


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


def write_f1_table(runs: dict[str, str], dataset_label: str, stem: str = "table_f1") -> dict[str, str]:
    """Write ours beside the paper's published values; returns the markdown text."""
    ours = table_rows(runs)
    paper = list(PAPER_F1.items())
    ours_title = f"sglib on {dataset_label} (validation split)"
    paper_title = "Published in the paper (real ROAD), for reference"
    folder = paths.results_dir()
    markdown = _markdown(ours_title, ours) + "\n" + _markdown(paper_title, paper)
    write_text(folder / f"{stem}.csv", _csv([(ours_title, ours), (paper_title, paper)]))
    write_text(folder / f"{stem}.md", markdown)
    write_text(folder / f"{stem}.tex", _latex(ours, ours_title) + "\n" + _latex(paper, paper_title))
    return {"markdown": markdown, "ours": ours, "paper": paper}
