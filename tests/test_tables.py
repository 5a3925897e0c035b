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


def test_f1_table_layout_and_reference_values(tmp_path, cache, monkeypatch):
    runs = _fake_runs(tmp_path, monkeypatch)
    store = ResultsStore(tmp_path, tmp_path / "figures", cache)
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


def test_every_table_of_a_run_with_a_depth_note_carries_it(tmp_path, cache, monkeypatch):
    """One rule, in the one writer (ResultsStore.write_table): on real ROAD (a depth note) every
    markdown and LaTeX table opens with the note and every CSV row holds it in a last ``depth``
    column; on the canonical run (no note) the tables are as before."""
    import numpy as np

    from sglib.report.explanation_tables import write_retrieval_table
    from sglib.runs.studies.designs import SeedTable

    runs = _fake_runs(tmp_path, monkeypatch)
    note = "depth: DPT, weights 0123456789ab"
    for folder, depth in ((tmp_path / "road", note), (tmp_path / "mini", None)):
        store = ResultsStore(folder, folder / "figures", cache, depth_note=depth)
        folder.mkdir()
        for mode in runs:
            (folder / mode).symlink_to(tmp_path / mode)
        shown = tables.write_f1_table(store, runs, dataset_label="ROAD")["markdown"]
        shown += tables.write_seed_table(
            store, SeedTable("t", "A study", ("method",), ("F1",), [(("PF",), np.ones((2, 1)))], ())
        )
        tables.write_proximity_confusion(store, np.eye(3, dtype=int), frames=3)
        row = {"method": "PF", "variant": "v", "metric": "cosine", "queries": 1, "p@1": 1.0, "mAP": 1.0}
        write_retrieval_table(store, [{**row, "macro_mAP": 1.0, "chance": 0.5}], (1,), n_boot=1, seed=0)
        written = sorted(p for p in folder.rglob("*") if p.suffix in (".md", ".csv", ".tex"))
        assert {p.name for p in written} >= {"table_f1_seed0.csv", "t.csv", "table_proximity_confusion.csv"}
        assert {p.name for p in written} >= {"retrieval.csv", "t.md", "table_proximity_confusion.md"}
        for path in written:
            text = path.read_text()
            if path.suffix == ".csv":
                rows = list(csv.DictReader(text.splitlines()))
                assert rows and all(r.get("depth") == depth for r in rows), path.name
            else:
                opening = {".md": f"*{note}*\n\n", ".tex": f"% {note}\n"}[path.suffix]
                assert text.startswith(opening) == (depth is not None) and text.count(note) <= 1, path.name
        assert shown.count(note) == (2 if depth else 0)  # what a notebook shows names it too, once per table
