"""One rounding (issue 35): sglib.report.numbers formats every number a reader sees, and
docs/results.md shows the committed reports' full-precision values through it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sglib.report.numbers import interval, number

REPO = Path(__file__).resolve().parent.parent
EXPLANATIONS = REPO / "paper_results" / "explanations"


@pytest.mark.parametrize(
    "value, shown",
    [
        (0.92053, "0.921"),
        (0.9205, "0.920"),
        (4031, "4031"),
        (np.int64(806), "806"),
        (-0.0123, "-0.012"),
        (float("nan"), "n/a"),
        (None, "n/a"),
        (0.000254, "0.000254"),
        (0.0, "0.000"),
        (1.0, "1.000"),
        (np.float32(0.5), "0.500"),
        (True, "True"),
        ("equivalent", "equivalent"),
    ],
)
def test_number(value, shown):
    assert number(value) == shown


def test_interval():
    assert interval(0.92053, [0.9077, 0.93239]) == "0.921 [0.908, 0.932]"
    assert interval(0.5, None) == interval(0.5, [math.nan, 0.6]) == "0.500 [no interval]"
    assert interval(None, [0.1, 0.2]) == "n/a"
    assert number(-0.01234, 4) == "-0.0123"


def results_rows() -> set[str]:
    return {line for line in (REPO / "docs" / "results.md").read_text().splitlines() if line.startswith("| ")}


def report(name: str, key: str) -> list[dict]:
    path = EXPLANATIONS / f"{name}.json"
    if not path.exists():
        pytest.skip(f"{path.name} not committed")
    return json.loads(path.read_text())[key]


def test_results_page_shows_the_full_precision_retrieval_scores():
    rows = [r for r in report("retrieval", "rows") if r["variant"] == "val->train" and r["metric"] == "cosine"]
    expected = {
        f"| {r['method']} | {number(r['queries'])} | {interval(r['mAP'], r['mAP_ci'])} | "
        f"{interval(r['p@1'], r['p@1_ci'])} | {number(r['chance'])} |"
        for r in rows
    }
    assert rows and expected <= results_rows(), expected - results_rows()


def test_results_page_shows_the_full_precision_ground_truth_scores():
    rows = [r for r in report("groundtruth", "groundtruth") if r["class"] == "all" and r["target"] == "true"]
    shown = results_rows()
    for r in rows:
        cells = " | ".join(interval(r[k], r[f"{k}_ci"]) for k in ("auroc", "precision@1", "decoy_first"))
        line = f"| {r['method']} | {r['explainer']} | {number(r['seeds'])} |"
        assert any(s.startswith(line) and f"| {cells} | {number(r['chance_precision'])} |" in s for s in shown), line


def test_results_page_shows_the_full_precision_fidelity_gaps():
    rows = [r for r in report("fidelity", "fidelity") if r["measure"] == "prob_drop" and r["k"] in (None, 1)]
    shown = results_rows()
    for r in rows:
        tail = f"| {number(r['salient'])} | {number(r['random'])} | {interval(r['gap'], r['gap_ci'])} |"
        assert any(s.startswith(f"| {r['method']} | {r['kind']} |") and s.endswith(tail) for s in shown), tail
