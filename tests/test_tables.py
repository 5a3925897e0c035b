"""The one-seed F1 table: the paper's layout, our rows beside the published values, n/a for a
class without validation samples."""

from __future__ import annotations

import csv

from sglib.report import tables
from sglib.report.numbers import interval
from sglib.core.atomic import write_json
from sglib.core.config import MODE_TITLES, MODES
from sglib.runs.store.results import ResultsStore


def _fake_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path))
    runs = {}
    for i, mode in enumerate(MODES):
        f1 = [0.5 + 0.05 * i, 0.6, 0.1, 0.2, 0.3, 0.4, 0.0]
        write_json(
            tmp_path / mode / "metrics.json",
            {
                "f1": f1,
                "support": [10, 20, 1, 1, 1, 1, 0],
                "weighted_f1": 0.55 + 0.01 * i,
                "majority_baseline_weighted_f1": 0.4,
            },
        )
        runs[mode] = mode
    return runs


def test_f1_table_layout_and_reference_values(tmp_path, monkeypatch):
    runs = _fake_runs(tmp_path, monkeypatch)
    store = ResultsStore(tmp_path, tmp_path / "figures")
    out = tables.write_f1_table(store, runs, dataset_label="test data")
    rows = list(csv.DictReader(open(tmp_path / "table_f1_seed0.csv")))
    ours = [r for r in rows if r["source"].startswith("sglib")]
    paper = [r for r in rows if r["source"].startswith("Published")]
    assert [r["method"] for r in ours] == [MODE_TITLES[m] for m in MODES] == [r["method"] for r in paper]
    assert list(rows[0])[2:] == list(tables.COLUMNS)
    assert ours[3]["Stop"] == "0.650" and ours[3]["Weighted Avg."] == "0.580"
    assert ours[0]["Ovtak"] == "", "a class without validation samples has no F1"
    assert "n/a" in out["markdown"] and "n/a" in (tmp_path / "table_f1_seed0.tex").read_text()
    assert paper[3]["Weighted Avg."] == "0.874" and paper[0]["Stop"] == "0.571"
    assert "sglib on test data" in (tmp_path / "table_f1_seed0.md").read_text()


def test_interval_formats_values_and_missing_intervals():
    assert interval(0.1234, [0.1, 0.15]) == "0.123 [0.100, 0.150]"
    assert interval(0.05, (-0.01, 0.1), signed=True) == "+0.050 [-0.010, +0.100]"
    assert interval(0.05, [None, None]) == "0.050 [no interval]"
    assert interval(0.05, [float("nan"), 0.1]) == "0.050 [no interval]"
    assert interval(None, [0.0, 1.0]) == "n/a"
    assert interval(float("nan"), None) == "n/a"
