"""Explainers against ground truth over saved runs (sglib.runs.reports.explanation_truth): on the
hand-written fixture with hand-written causes.json sidecars whose causes drive the window's true
action, another action, or every agent; over two seeds; without a sidecar only the
ground-truth-free measures. Then the seed-level cells and the comparisons the decision rule words,
on hand-made per-seed values whose answer is known."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.stats

from sglib.analysis.evidence import findings_markdown
from sglib.analysis.explainers import explain_windows
from sglib.analysis.families import declared
from sglib.analysis.groundtruth import COUNTS, node_keys
from sglib.report import explanation_tables, findings
from sglib.report.summary import results_summary
from sglib.runs.execution import experiments
from sglib.runs.reports.explanation_truth import (
    EXAMPLE_CLASSES,
    choose_examples,
    explainer_comparisons,
    explanation_truth,
)
from sglib.runs.reports.seed_cells import SeedMeasure, over_seeds
from sglib.runs.store.results import ResultsStore

VIDEO_A = "2014-06-25-16-45-34_stereo_centre_02"
#: validation = video A (val_3; train_3 = B and C): its window [1..21] (label AV-TurRht) holds the
#: fixture's only agents seen in several per window, A01b1 (proximity class 1), A06b1 (1), A06b2 (2),
#: A11b1 (2), A21b1 (1), A21b2 (0); its window [26..46] has none (tests/fixtures/road_mini/README.md)
VAL_A = {"split": "video", "train_split": "train_3", "val_split": "val_3"}
TRUE_ACTION = "AV-TurRht"


def sidecar(causes: dict[str, list[str]], decoys: dict[str, list[str]], action: str | None) -> dict:
    """Per-frame entries of video A: ``causes`` and ``decoys`` by frame key, every frame with causes
    naming ``action`` (None: a frame outside every cue, no action)."""
    frames = {}
    for key in sorted({*causes, *decoys}, key=int):
        entry = {"causes": causes.get(key, []), "decoys": decoys.get(key, [])}
        frames[key] = {**entry, "action": action} if action and entry["causes"] else entry
    return frames


#: the two nearest agents (class 2) are the causes and the farthest (class 0) a decoy
NEAREST = ({"6": ["A06b2"], "11": ["A11b1"]}, {"21": ["A21b2"]})
EVERY_AGENT = ({"1": ["A01b1"], "6": ["A06b1", "A06b2"], "11": ["A11b1"], "21": ["A21b1", "A21b2"]}, {})
METRIC_NAMES = ("auroc", "precision@1", "precision@3", "decoy_first", "chance_precision")


def mann_whitney(score: np.ndarray, cause: np.ndarray) -> float:
    """AUROC of one window by hand: the share of (cause, other) pairs the cause wins, ties half."""
    diff = score[cause][:, None] - score[~cause][None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def test_report_scores_the_causes_of_the_true_action_over_seeds(fixture_workspace, road_copy, cache):
    config, ds = fixture_workspace(data=VAL_A, downstream={"epochs": 1, "baseline_epochs": 1})
    store = ResultsStore.for_config(config, cache)
    runs = tuple(experiments.downstream(store, c, ds, "baseline_no_aug") for c in (config, config.override(seed=1)))
    explainers = ("sagpool", "nearest", "random")
    plain = explanation_truth(store, config, ds, {"baseline_no_aug": runs}, explainers=explainers)
    assert not plain["ground_truth"] and plain["groundtruth"] == [] and plain["seeds"] == 2
    overall = [r for r in plain["faithfulness"] if r["class"] == "all"]
    assert {r["explainer"] for r in overall} == set(explainers) and all(r["windows"] == [2, 2] for r in overall)
    assert findings.explanation_findings(plain, 0.01) == []  # no recorded causes: nothing compared
    index = store.load_arrays(runs[0], "predictions.npz")["index"]
    keys = node_keys(ds, index)
    assert list(keys["box_id"]) == ["A01b1", "A06b1", "A06b2", "A11b1", "A21b1", "A21b2"]
    assert ds.class_names[int(ds.labels[index[0]])] == TRUE_ACTION
    sagpool = [explain_windows("sagpool", store.load_model(r), ds, index).score for r in runs]

    def report_for(causes, decoys, action):
        side = {video: sidecar(causes, decoys, action) if video == VIDEO_A else {} for video in ds.ann.videos}
        (road_copy / "causes.json").write_text(json.dumps(side))
        report = explanation_truth(store, config, ds, {"baseline_no_aug": runs}, explainers=explainers)
        assert report["ground_truth"] and report["key"] != plain["key"]  # the sidecar is part of the key
        return {
            r["explainer"]: r for r in report["groundtruth"] if r["class"] == "all" and r["target"] == "true"
        }, report

    # causes of the true action: nearest ranks by proximity class and scores perfectly, on both seeds alike
    cells, report = report_for(*NEAREST, TRUE_ACTION)
    assert set(cells) == set(explainers)
    for r in cells.values():
        assert [r[n] for n in (*COUNTS, "windows_other_action")] == [[1, 1], [1, 1], [0, 0], [1, 1], [0, 0]]
    nearest = cells["nearest"]
    assert [nearest[m] for m in METRIC_NAMES] == pytest.approx((1.0, 1.0, 2 / 3, 0.0, 2 / 6), abs=1e-9)
    assert nearest["seeds"] == 2 and nearest["auroc_per_seed"] == [1.0, 1.0] and nearest["auroc_ci"] == [1.0, 1.0]
    cause = np.isin(keys["box_id"], ["A06b2", "A11b1"])
    expected = [mann_whitney(s, cause) for s in sagpool]  # each seed explains its own model
    assert cells["sagpool"]["auroc_per_seed"] == pytest.approx(expected, abs=1e-6)
    assert cells["sagpool"]["auroc"] == pytest.approx(np.mean(expected), abs=1e-6)
    assert report["seeds"] == 2 and set(report["runs"]["baseline_no_aug"]) == set(runs)
    per_class = {r["class"]: r["windows_with_cause"] for r in report["groundtruth"] if r["target"] == "true"}
    assert per_class == {
        "all": [1, 1],
        TRUE_ACTION: [1, 1],
        "AV-Mov": [0, 0],
    }  # the AV-Mov window has no causes, counted
    markdown = explanation_tables.write_explanation_tables(store, report, floor=0.01)
    assert "over 2 seeds" in markdown and (store.explanations_dir / "groundtruth.csv").is_file()
    page = results_summary(store.root, store.root / "no-benchmarks")  # docs/results.md reads the true action's cells
    assert "| Baseline (No Aug.) | nearest | 2 | 1 | 1.000 [1.000, 1.000] |" in page

    # the same causes driving another action: no cause of the true action, the window counted apart
    cells, _ = report_for(*NEAREST, "AV-Stop")
    assert all(r[n] == [0, 0] for r in cells.values() for n in COUNTS)
    assert all(r["windows_other_action"] == [1, 1] and r["auroc"] is None and r["seeds"] == 0 for r in cells.values())

    # every agent a cause: a window with causes whose AUROC is undefined, counted and not scored
    cells, _ = report_for(*EVERY_AGENT, TRUE_ACTION)
    for r in cells.values():
        assert r["windows_with_cause"] == [1, 1] and r["windows_scored"] == [0, 0] and r["windows_undefined"] == [1, 1]
        assert r["auroc"] is None and r["precision@1"] == pytest.approx(1.0)

    # a retrain under the same key whose predictions differ (another CPU kind, --force) is not served the old report
    _, before = report_for(*NEAREST, TRUE_ACTION)
    key, identity = store.run_key(runs[0]), store.run_identity(runs[0])
    saved = store.load_arrays(runs[0], "predictions.npz")
    np.savez(store.run_dir(runs[0]) / "predictions.npz", **{**saved, "probs": saved["probs"] * (1 - 1e-6)})
    assert store.run_key(runs[0]) == key and store.run_identity(runs[0]) != identity
    _, after = report_for(*NEAREST, TRUE_ACTION)
    assert after["key"] != before["key"]


def test_over_seeds_is_the_t_interval_of_the_seeds_values_and_counts_missing_seeds():
    per_seed = [
        {"auroc": 0.7, "n": 10},
        {"auroc": 0.8, "n": 12},
        None,
        {"auroc": float("nan"), "n": 3},
        {"auroc": 0.9, "n": 9},
    ]
    cell = over_seeds(per_seed, ("auroc",), ("n",))
    values = np.array([0.7, 0.8, 0.9])
    assert cell["seeds"] == 3 and cell["auroc"] == pytest.approx(0.8) and cell["n"] == [10, 12, 0, 3, 9]
    assert cell["auroc_ci"] == pytest.approx(scipy.stats.t.interval(0.95, 2, loc=0.8, scale=scipy.stats.sem(values)))
    assert np.isnan(cell["auroc_per_seed"][2]) and np.isnan(cell["auroc_per_seed"][3])
    assert SeedMeasure.from_json(cell, "auroc").to_json("auroc") == {k: cell[k] for k in cell if "auroc" in k}
    assert all(np.isnan(over_seeds([{"auroc": 0.7, "n": 1}], ("auroc",), ("n",))["auroc_ci"]))  # one seed: no interval


def _cell(mode: str, explainer: str, values, target: str = "true") -> dict:
    return {
        "target": target,
        "class": "all",
        "mode": mode,
        "explainer": explainer,
        **SeedMeasure(float(np.mean(values)), [float("nan")] * 2, list(values)).to_json("auroc"),
    }


def _report(values: dict) -> dict:
    cells = [_cell(mode, explainer, v) for (mode, explainer), v in values.items()]
    other_target = _cell("pf", "gnnexplainer", [0.99] * 5, target="predicted")  # another target: not compared
    return {
        "runs": {"baseline_no_aug": [], "pf": []},
        "params": {"explainers": list(KNOWN_EXPLAINERS)},
        "groundtruth": cells + [other_target],
    }


KNOWN = {
    ("pf", "sagpool"): [0.90, 0.91, 0.93, 0.92, 0.94],
    ("pf", "gnnexplainer"): [0.60, 0.62, 0.61, 0.63, 0.60],
    ("pf", "nearest"): [0.88, 0.95, 0.87, 0.96, 0.90],
    ("pf", "random"): [0.50, 0.52, 0.49, 0.51, 0.50],
    ("baseline_no_aug", "sagpool"): [0.80, 0.81, 0.83, 0.82, 0.84],
    ("baseline_no_aug", "gnnexplainer"): [0.70, 0.52, 0.75, 0.51, 0.72],
    ("baseline_no_aug", "nearest"): [0.50] * 5,
    ("baseline_no_aug", "random"): [0.50, 0.51, 0.49, 0.50, 0.50],
}
KNOWN_EXPLAINERS = ("sagpool", "gnnexplainer", "nearest", "random")


def test_the_explainer_comparisons_are_the_declared_ones_whatever_their_values():
    compared = explainer_comparisons(_report(KNOWN))
    assert set(compared) == {"explainers_chance", "explainers_paper"}
    for family, pairs in compared.items():
        ran = [k for k in declared(family) if all(tuple(side.split("/")) in KNOWN for side in k[:2])]
        assert list(pairs) == ran
    assert len(compared["explainers_chance"]) == 10 and len(compared["explainers_paper"]) == 4
    pf_baseline = compared["explainers_paper"][("pf/sagpool", "baseline_no_aug/sagpool", "")]
    assert pf_baseline.differences == pytest.approx([0.1] * 5)
    reversed_means = {k: [1 - x for x in v] for k, v in KNOWN.items()}  # every ranking turned over
    reversed_pairs = {f: list(p) for f, p in explainer_comparisons(_report(reversed_means)).items()}
    assert reversed_pairs == {f: list(p) for f, p in compared.items()}


def test_the_rule_words_the_declared_comparisons_adjusted_within_each_family():
    rows = findings.explanation_findings(_report(KNOWN), floor=0.01)
    assert len(rows) == 14 and all(r["metric"] == "AUROC against the causes of the true next action" for r in rows)
    assert {r["comparison"].family_size for r in rows if r["family"] == "explainers_chance"} == {10}
    by_pair = {(r["a"], r["b"]): r for r in rows}
    assert by_pair[("pf/sagpool", "pf/nearest")]["verdict"] == "inconclusive"  # its interval includes 0
    assert by_pair[("pf/sagpool", "pf/gnnexplainer")]["verdict"] == "better"
    assert by_pair[("pf/sagpool", "baseline_no_aug/sagpool")]["verdict"] == "better"  # +0.1 on every seed
    stated = findings_markdown(rows).splitlines()
    assert stated[0].startswith(
        "- SAGPool x attention is better than random in AUROC against the causes of the true "
        "next action on all windows for Baseline (No Aug.)"
    )
    large_floor = findings.explanation_findings(_report(KNOWN), floor=0.5)
    assert all(r["verdict"] != "better" for r in large_floor)


def test_examples_prefer_a_window_with_a_decoy_and_fall_back_to_one_with_a_cause():
    names = list(EXAMPLE_CLASSES)
    probs = np.array([[0.9, 0.1], [0.8, 0.2], [0.3, 0.7], [0.1, 0.9]])
    classes = np.array([0, 0, 1, 1])
    cause = np.array([True, True, False, True])
    decoy = np.array([False, True, False, False])
    assert choose_examples(probs, classes, names, cause, decoy) == [1, 3]
    assert choose_examples(probs, classes, names, cause, np.zeros(4, bool)) == [0, 3]
    assert choose_examples(probs, classes, names, np.zeros(4, bool), decoy) == []


def test_a_fresh_clone_keys_the_mini_road_report_without_the_build(road_copy, tmp_path, cache):
    """On mini-ROAD the causes enter the key through the runs' recipe, not the sidecar's bytes, so an empty cache
    (a fresh clone) keys the committed report as the machine that made it; a ROAD folder's sidecar is digested."""
    from sglib.core.config import profile_config
    from sglib.runs.reports.explanation_truth import _causes_digest

    store = ResultsStore.for_config(profile_config("smoke"), cache, tmp_path / "results", tmp_path / "figures")
    assert _causes_digest(store, profile_config("smoke")) is None and not cache.root.exists()
    on_road = profile_config("smoke", data={"road_root": str(road_copy)})
    assert _causes_digest(store, on_road) is None
    (road_copy / "causes.json").write_text(json.dumps({"A": {}}))
    assert _causes_digest(store, on_road) == cache.digests.file(road_copy / "causes.json")
