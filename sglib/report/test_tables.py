"""The headline on mini-ROAD's test split (docs/statistics.md, "The test split").

:func:`write_test_tables` writes paper_results/table_f1_test.{csv,md}: every method over seeds and the
reference predictors, per class and weighted, on all, transition and steady windows of the test split,
with each part's weighted F1 and the declared headline families decided on it, from
:func:`sglib.runs.reports.held_out.test_headline`. The SSL map on the test split is
:func:`sglib.report.tables.write_ssl_map_table` of :func:`sglib.runs.reports.held_out.test_ssl_map`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sglib.core.config import F1_COLUMNS as COLUMNS, MODE_TITLES, MODES
from sglib.report import findings
from sglib.report.findings import REFERENCE_TITLES
from sglib.report.tables import SUBSET_TITLES, write_seed_table
from sglib.runs.store.results import ResultsStore

if TYPE_CHECKING:  # the module imports torch
    from sglib.runs.studies.headline import Headline

SPLIT = "Test split (videos no training or validation window comes from)"


def _part_line(part: str, values: dict) -> str:
    methods = "; ".join(f"{MODE_TITLES[m]} {np.mean(values[m]):.3f}" for m in MODES if m in values)
    references = "; ".join(
        f"{REFERENCE_TITLES[r].split(' (')[0]} {values[r][0]:.3f}" for r in REFERENCE_TITLES if r in values
    )
    return f"- {part} ({values['windows']} windows): {methods}; {references}."


def write_test_tables(store: ResultsStore, h: Headline, floor: float | None = None) -> str:
    """Write the test split's headline table (module docstring); returns its markdown."""
    from sglib.runs.studies.designs import SeedTable

    methods, n = h.methods, h.counts
    rows = [
        ((SUBSET_TITLES[s], MODE_TITLES[m]), methods[m].rows[s])
        for s in ("all", "transition", "steady")
        for m in MODES
        if m in methods
    ]
    rows += [
        ((SUBSET_TITLES[s], REFERENCE_TITLES[name]), r[s])
        for s in ("all", "transition", "steady")
        for name, r in h.references.items()
    ]
    counts = ", ".join(f"{SUBSET_TITLES[s]}: {n[s]}" for s in ("transition", "steady", "all"))
    notes = (
        f"Last epoch of every run, mean ± std over {h.seeds} seeds; windows: {counts}. References: fitted once on "
        "the training windows of the validation split's training part (docs/statistics.md, References and chance).",
        "",
        "Weighted F1 by part of the test split (docs/mini_road.md, The test split), mean over seeds:",
        "",
        *(_part_line(part, values) for part, values in h.parts.items()),
        *findings.decision_notes(findings.headline_findings(h.comparisons, floor, split="test")),
    )
    title = "Per-class and weighted F1 on the test split, all, transition and steady windows"
    markdown = write_seed_table(
        store, SeedTable("table_f1_test", title, ("windows", "method"), COLUMNS, rows, notes, SPLIT)
    )
    return markdown
