"""Explainers against ground truth over a saved run (sglib.runs.reports.explanation_truth) on the
hand-written fixture with a hand-written causes.json; without it, only the
ground-truth-free measures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sglib.analysis.explainers import explain_windows
from sglib.analysis.groundtruth import node_keys
from sglib.runs.execution import experiments
from sglib.runs.reports.explanation_truth import explanation_truth
from sglib.runs.store.results import ResultsStore

VIDEO_A = "2014-06-25-16-45-34_stereo_centre_02"
#: validation = video A (val_3; train_3 = B and C): its window [1..21] holds the fixture's only agents
#: seen in several per window, A01b1 (proximity class 1), A06b1 (1), A06b2 (2), A11b1 (2),
#: A21b1 (1), A21b2 (0); its window [26..46] has none (tests/fixtures/road_mini/README.md)
VAL_A = {"split": "video", "train_split": "train_3", "val_split": "val_3"}
#: the two nearest agents (class 2) are the causes and the farthest (class 0) a decoy
NEAREST_CAUSES = {"6": {"causes": ["A06b2"], "decoys": []}, "11": {"causes": ["A11b1"], "decoys": []},
                  "21": {"causes": [], "decoys": ["A21b2"]}}
SWAPPED = {frame: {"causes": entry["decoys"], "decoys": entry["causes"]} for frame, entry in NEAREST_CAUSES.items()}
METRIC_NAMES = ("auroc", "precision@1", "precision@3", "decoy_first", "chance_precision")


def mann_whitney(score: np.ndarray, cause: np.ndarray) -> float:
    """AUROC of one window by hand: the share of (cause, other) pairs the cause wins, ties half."""
    diff = score[cause][:, None] - score[~cause][None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def test_report_with_and_without_causes(fixture_workspace, road_copy):
    config, ds = fixture_workspace(data=VAL_A, downstream={"epochs": 1, "baseline_epochs": 1})
    store = ResultsStore.for_config(config)
    run = experiments.downstream(store, config, ds, "baseline_no_aug")
    explainers = ("sagpool", "nearest", "random")
    plain = explanation_truth(store, config, ds, {"baseline_no_aug": run}, explainers=explainers, n_boot=50)
    assert not plain["ground_truth"] and plain["groundtruth"] == []
    assert {r["explainer"] for r in plain["faithfulness"]} == set(explainers)
    index = store.load_arrays(run, "predictions.npz")["index"]
    keys = node_keys(ds, index)
    assert list(keys["box_id"]) == ["A01b1", "A06b1", "A06b2", "A11b1", "A21b1", "A21b2"]
    model = store.load_model(run)
    scores = {m: explain_windows(m, model if m == "sagpool" else None, ds, index, seed=config.seed).score for m in explainers}
    # nearest ranks by proximity class: the right causes score perfectly, the swapped ones as badly as can be
    for entries, nearest in ((NEAREST_CAUSES, (1.0, 1.0, 2 / 3, 0.0, 2 / 6)), (SWAPPED, (0.0, 0.0, 0.0, 1.0, 1 / 6))):
        sidecar = {video: entries if video == VIDEO_A else {} for video in ds.ann.videos}  # it covers every video
        (road_copy / "causes.json").write_text(json.dumps(sidecar))
        report = explanation_truth(store, config, ds, {"baseline_no_aug": run}, explainers=explainers, n_boot=50)
        assert report["ground_truth"] and report["key"] != plain["key"]  # the sidecar is part of the key
        overall = {r["explainer"]: r for r in report["groundtruth"] if r["class"] == "all"}
        assert set(overall) == set(explainers) and all(r["windows"] == 1 for r in overall.values())
        assert [overall["nearest"][m] for m in METRIC_NAMES] == pytest.approx(nearest, abs=1e-9)
        cause = np.isin(keys["box_id"], [b for e in entries.values() for b in e["causes"]])
        for method in explainers:
            assert overall[method]["auroc"] == pytest.approx(mann_whitney(scores[method], cause), abs=1e-6), method
