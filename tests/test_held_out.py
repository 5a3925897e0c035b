"""Held-out predictions on mini-ROAD's test split (sglib.runs.reports.held_out), on the smoke profile."""

from __future__ import annotations

import numpy as np
import pytest

from sglib import session
from sglib.analysis.test_counts import window_counts
from sglib.runs.reports import held_out
from sglib.runs.store.results import PREDICTIONS, TEST_PREDICTIONS, save_arrays
from sglib.runs.studies import plan
from sglib.synth.test_split import split_folder


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    folder = tmp_path_factory.mktemp("held-out")
    with pytest.MonkeyPatch.context() as patch:
        for variable, name in (("SGLIB_RESULTS", "results"), ("SGLIB_FIGURES", "figures"), ("SGLIB_BUILD", "build")):
            patch.setenv(variable, str(folder / name))
        config, store = session.setup("smoke")
        plan.train_studies(store, config, ["seeds", "ssl_map"], workers=1)
        yield config, store


def test_every_run_predicts_the_test_split_once_and_is_kept_by_its_identity(trained):
    config, store = trained
    both = held_out.STUDIES
    runs = {run for level in held_out.runs_by_level(config, both).values() for run in level}
    assert not held_out.is_cached(store, config, both) and held_out.models_read(store, config, both) == runs
    headline = held_out.test_predictions(store, config)
    assert set(headline) == {0} and held_out.is_cached(store, config)
    assert not held_out.is_cached(store, config, both), "the SSL map's level-1 runs are not predicted yet"
    by_level = held_out.test_predictions(store, config, both)
    assert set(by_level) == {0, 1}, "the smoke SSL map's levels"
    assert held_out.is_cached(store, config, both) and not held_out.models_read(store, config, both)
    saved = store.load_arrays(by_level[1][0], TEST_PREDICTIONS)
    assert len(saved["index"]) == window_counts(split_folder(store.cache, "smoke", 0, 1))["all"]["windows"]
    assert sorted(saved["parts"].tolist()) == ["test_dense", "test_like_training"]
    assert np.array_equal(saved["y_pred"], saved["probs"].argmax(1))
    # a run whose validation predictions change (a retrain on another kernel) predicts the test split again
    run = by_level[0][0]
    validation = store.load_arrays(run, PREDICTIONS)
    validation["y_pred"] = (validation["y_pred"] + 1) % 7
    save_arrays(store.run_dir(run) / PREDICTIONS, **validation)
    assert held_out.models_read(store, config, both) == {run}


def test_the_headline_on_the_test_split_reads_saved_predictions_only(trained):
    config, store = trained
    held_out.test_predictions(store, config, held_out.STUDIES)
    h = held_out.test_headline(store, config)
    assert set(h.references) == {"majority", "continue", "boosted_tree", "boosted_tree_weighted"}
    assert h.validation_windows == sum(part["windows"] for part in h.parts.values())
    continued = h.references["continue"]
    assert continued["transition"][0, -1] == 0.0, "copying the current action never gets a transition right"
    rows = held_out.test_ssl_map(store, config)
    assert {r.level for r in rows} == {0, 1}


def test_counterfactual_scenes_hold_every_seed_and_explainer_to_the_world(trained):
    from sglib.analysis.families import FAMILIES
    from sglib.runs.reports import counterfactual_scenes as cs

    config, store = trained
    assert not cs.is_cached(store, config)
    report = cs.counterfactual_scenes(store, config)
    assert cs.is_cached(store, config) and cs.counterfactual_scenes(store, config) == report
    kinds = {r["kind"] for r in report["models"]}
    assert kinds == {"causes", "decoys", "background"}
    for r in report["models"]:
        if r["kind"] != "causes" and r["scope_type"] == "all":
            assert all(n == 0 for n in r["n_changed"]), "removing a decoy or a background agent changes nothing"
    assert {r["explainer"] for r in report["explainers"]} == set(cs.EXPLAINERS)
    compared = cs.counterfactual_comparisons(report)
    assert set(compared) == {f for f in FAMILIES if f.startswith("counterfactual_")}
    sensitivity, _ = compared["counterfactual_sensitivity"]
    assert {(a, b) for a, b, _ in sensitivity} == set(FAMILIES["counterfactual_sensitivity"].pairs)
    specificity, cells = compared["counterfactual_specificity"]
    assert len(specificity) == len(cells) * len(FAMILIES["counterfactual_specificity"].pairs) == 6, "per kind"
    model, cells = compared["counterfactual_explainers_model"]
    assert {cell for _, _, cell in model} == set(cells) and len(cells) == 3


def test_a_refusal_of_another_key_is_forgotten_and_the_seconds_are_kept_per_studies(trained):
    """A refusal the data or code since fixed leaves refused.json; each studies' seconds keep their own entry."""
    import json

    config, store = trained
    folder = store.root / held_out.TEST_SPLIT_DIR
    current = {"key": held_out._references_key(store, config, 0), "error": "still refused"}
    (folder / held_out.REFUSED).write_text(json.dumps({"0": current, "2": {"key": "old", "error": "fixed since"}}))
    recorded = json.loads((folder / "seconds.json").read_text())
    (folder / "seconds.json").write_text(json.dumps({**recorded, "0": 99.0}))  # by level only: an older format
    held_out.test_predictions(store, config)
    assert json.loads((folder / "seconds.json").read_text()) == recorded
    assert json.loads((folder / held_out.REFUSED).read_text()) == {"0": current}
    (folder / held_out.REFUSED).write_text(json.dumps({"2": {"key": "old", "error": "fixed since"}}))
    held_out.test_predictions(store, config, held_out.STUDIES, force=True)
    held_out.test_predictions(store, config, force=True)
    assert not (folder / held_out.REFUSED).exists()
    seconds = json.loads((folder / "seconds.json").read_text())
    assert {"seeds/0", "seeds+ssl_map/0", "seeds+ssl_map/1"} <= set(seconds)
