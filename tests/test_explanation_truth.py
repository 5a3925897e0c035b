"""Explainers against ground truth over a saved run (sglib.runs.reports.explanation_truth) on the
hand-written fixture with a hand-written causes.json; without it, only the
ground-truth-free measures."""

from __future__ import annotations

import json

from sglib.runs.execution import experiments
from sglib.runs.reports.explanation_truth import explanation_truth
from sglib.runs.store.results import ResultsStore


def test_report_with_and_without_causes(fixture_workspace, road_copy):
    config, ds = fixture_workspace(downstream={"epochs": 1, "baseline_epochs": 1})
    store = ResultsStore.for_config(config)
    run = experiments.downstream(store, config, ds, "baseline_no_aug")
    explainers = ("sagpool", "nearest", "random")
    plain = explanation_truth(store, config, ds, {"baseline_no_aug": run}, explainers=explainers, n_boot=50)
    assert not plain["ground_truth"] and plain["groundtruth"] == []
    assert {r["explainer"] for r in plain["faithfulness"]} == set(explainers)
    sidecar = {video: {} for video in ds.ann.videos}  # the sidecar covers every video
    frames, boxes = ds.ann.frames, ds.ann.boxes
    for row in range(len(frames)):  # each frame with boxes: its first box a cause, its second a decoy
        ids = boxes.box_id[frames.box_ptr[row]:frames.box_ptr[row + 1]]
        if ids:
            sidecar[ds.ann.videos[frames.video[row]]][str(int(frames.frame[row]))] = {"causes": ids[:1], "decoys": ids[1:2]}
    (road_copy / "causes.json").write_text(json.dumps(sidecar))
    report = explanation_truth(store, config, ds, {"baseline_no_aug": run}, explainers=explainers, n_boot=50)
    assert report["ground_truth"] and report["key"] != plain["key"]  # the sidecar is part of the key
    overall = {r["explainer"]: r for r in report["groundtruth"] if r["class"] == "all"}
    assert set(overall) == set(explainers)
    assert all(r["windows"] >= 1 for r in overall.values())
    assert all(0 <= r["auroc"] <= 1 for r in overall.values() if r["auroc"] is not None)
