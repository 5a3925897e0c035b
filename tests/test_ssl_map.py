"""The map of where SSL helps (sglib.runs.studies.ssl_map): its grid, reuse of main runs, table, differences."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from sglib.core.config import profile_config
from sglib.core.errors import InputError
from sglib.learn.metrics import f1_scores
from sglib.runs.execution import experiments
from sglib.runs.execution.runner import run_jobs
from sglib.report import tables
from sglib.runs.store import results
from sglib.runs.store.results import ResultsStore
from sglib.runs.studies import ssl_map
from sglib.runs.studies.designs import PlannedRuns

ONE_LEVEL = {"levels": (0,), "fractions": (0.25, 1.0), "seeds": {0: 1}, "samplings": ("weighted", "plain")}


def test_grid_run_names_reuse_main_and_label_runs():
    config = profile_config("smoke")
    sizes = {"levels": (0, 1), "fractions": (0.25, 1.0), "seeds": {0: 2, 1: 1}, "samplings": ("weighted", "plain")}
    runner = PlannedRuns()
    cells = ssl_map.plan(config, runner, sizes=sizes)
    names = {(c.labels["level"], c.labels["fraction"], c.labels["sampling"], c.labels["mode"]): c.runs for c in cells}
    assert names == {
        (0, 0.25, "weighted", "baseline_no_aug"): ("labels-0.25-baseline_no_aug", "labels-0.25-baseline_no_aug-seed1"),
        (0, 0.25, "weighted", "pf"): ("labels-0.25-pf", "labels-0.25-pf-seed1"),
        (0, 1.0, "weighted", "baseline_no_aug"): ("baseline_no_aug", "baseline_no_aug-seed1"),
        (0, 1.0, "weighted", "pf"): ("pf", "pf-seed1"),
        (0, 1.0, "plain", "baseline_no_aug"): (
            "sslmap-level0-plain-baseline_no_aug",
            "sslmap-level0-plain-baseline_no_aug-seed1",
        ),
        (0, 1.0, "plain", "pf"): ("sslmap-level0-plain-pf", "sslmap-level0-plain-pf-seed1"),
        (1, 0.25, "weighted", "baseline_no_aug"): ("sslmap-level1-labels-0.25-baseline_no_aug",),
        (1, 0.25, "weighted", "pf"): ("sslmap-level1-labels-0.25-pf",),
        (1, 1.0, "weighted", "baseline_no_aug"): ("sslmap-level1-labels-1.00-baseline_no_aug",),
        (1, 1.0, "weighted", "pf"): ("sslmap-level1-labels-1.00-pf",),
        (1, 1.0, "plain", "baseline_no_aug"): ("sslmap-level1-plain-baseline_no_aug",),
        (1, 1.0, "plain", "pf"): ("sslmap-level1-plain-pf",),
    }
    jobs0 = jobs1 = runner.jobs  # one pool for every level
    assert set(jobs0) >= {"pretrain", "pretrain-seed1"} and "sslmap-level1-pretrain" in jobs1
    assert (
        jobs0["pf-seed1"].pretrained == "pretrain-seed1"
        and jobs1["sslmap-level1-plain-pf"].pretrained == "sslmap-level1-pretrain"
    )
    assert jobs0["pf"].config == config  # the main run's config exactly: it never retrains
    assert jobs1["sslmap-level1-pretrain"].config.data.synth_level == 1
    plain = jobs1["sslmap-level1-plain-baseline_no_aug"].config.downstream
    assert not plain.class_weighted_sampling and plain.label_fraction == 1.0
    assert jobs1["sslmap-level1-labels-0.25-pf"].config.downstream.label_fraction == 0.25


def test_levels_need_mini_road():
    config = profile_config("smoke", data={"road_root": "/somewhere"})
    with pytest.raises(InputError):
        ssl_map.plan(
            config,
            PlannedRuns(),
            sizes={"levels": (0, 1), "fractions": (1.0,), "seeds": {0: 1, 1: 1}, "samplings": ("weighted",)},
        )


def test_cell_differences_hand_made():
    # 8 windows, 2 classes; last frame actions make windows 0, 1 and 5 transitions
    y = np.array([0, 0, 1, 1, 0, 1, 0, 1])
    last = np.array([1, 1, 1, 1, 0, 0, 0, 1])
    pf = {"index": np.arange(8), "y_true": y, "y_pred": y.copy()}  # perfect
    base = {"index": np.arange(8), "y_true": y, "y_pred": np.array([1, 1, 1, 1, 0, 0, 0, 1])}  # carries `last` forward
    d, windows = ssl_map.cell_differences([pf], [base], last, 2)
    expected_all = 1.0 - f1_scores(y, base["y_pred"], 2)["weighted_f1"]
    assert d["all"].difference == pytest.approx(expected_all) and windows == {"all": 8, "transition": 3}
    assert d["all"].n == 1  # one seed
    assert d["transition"].difference == pytest.approx(1.0)  # the baseline misses every transition
    assert np.isnan(d["all"].ci).all()  # one seed: no interval over seeds
    # two seeds: the per-seed differences, their mean and the t-interval over them
    d2, _ = ssl_map.cell_differences([pf, pf], [base, pf], last, 2)
    assert d2["all"].differences == pytest.approx([expected_all, 0.0]) and d2["all"].n == 2
    assert d2["all"].difference == pytest.approx(expected_all / 2)
    half = expected_all / 2 * 12.706204736174707  # t_{0.975, 1} x the standard error of two values a apart (a / 2)
    assert d2["all"].ci == (pytest.approx(expected_all / 2 - half), pytest.approx(expected_all / 2 + half))
    assert d2["all"].probability_of_improvement == pytest.approx(
        0.75
    )  # PF 1.0 twice against (w < 1, 1.0): wins 2 pairs, ties 2
    with pytest.raises(ValueError):
        ssl_map.cell_differences([pf], [{**base, "index": np.arange(1, 9)}], last, 2)


def test_study_reuses_main_runs_and_writes_table(fixture_workspace, cache, tmp_path):
    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    store = ResultsStore.for_config(config, cache)
    folder = store.root
    assert folder == tmp_path / "results"
    pretrained = experiments.pretrain(store, config, ds)
    for mode in ssl_map.SSL_MAP_MODES:
        experiments.downstream(store, config, ds, mode, pretrained=pretrained if mode == "pf" else None)
    stamps = {
        p: p.stat().st_mtime_ns
        for p in (
            folder / "pf" / "model.ckpt",
            folder / "baseline_no_aug" / "model.ckpt",
            folder / "pretrain" / "model.ckpt",
        )
    }
    runner = PlannedRuns()
    ssl_map.plan(config, runner, ONE_LEVEL)
    run_jobs(store, list(runner.jobs.values()), workers=1)
    study = ssl_map.ssl_map(store, config, sizes=ONE_LEVEL)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert [(r.level, r.fraction, r.sampling) for r in study["rows"]] == [
        (0, 0.25, "weighted"),
        (0, 1.0, "weighted"),
        (0, 1.0, "plain"),
    ]
    main = study["rows"][1]
    assert main.pf_runs == ("pf",) and main.baseline_runs == ("baseline_no_aug",)
    assert main.comparisons["all"].mean_a == pytest.approx(store.load_metrics("pf")["weighted_f1"])
    assert main.comparisons["all"].difference == pytest.approx(
        main.comparisons["all"].mean_a - main.comparisons["all"].mean_b
    )
    assert not store.load_config("sslmap-level0-plain-pf")["downstream"]["class_weighted_sampling"]
    assert not (folder / "sslmap-level0-plain-pf" / results.CHECKPOINT).exists()  # a study run keeps no checkpoint
    again = ssl_map.differences(store, study["cells"])  # from the saved predictions alone, no training
    np.testing.assert_equal(
        [(r.pf_runs, r.windows, r.comparisons["all"].difference, r.comparisons["all"].ci) for r in again],
        [(r.pf_runs, r.windows, r.comparisons["all"].difference, r.comparisons["all"].ci) for r in study["rows"]],
    )  # NaN equals NaN
    markdown = tables.write_ssl_map_table(store, study["rows"])
    assert markdown.count("**inconclusive**") == 6  # each cell on all and on transition windows, one seed: no interval
    assert markdown.count("| ssl_map | PF - Baseline (No Aug.) | on all windows at level 0, ") == 3
    assert "| 1 | " in markdown and "- nothing: every comparison is inconclusive." in markdown  # n counts seeds
    assert markdown.count("\n| 0 |") == 3
    with open(folder / "table_ssl_map.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3
    assert list(rows[0])[:4] == ["level", "fraction", "sampling", "seeds"]
    assert {"diff_all", "diff_all_lo", "diff_all_hi", "diff_transition", "diff_transition_lo"} <= set(rows[0])


def test_the_paper_map_has_no_plain_sampling_cells_and_smoke_keeps_them():
    samplings = {
        p: {c.labels["sampling"] for c in ssl_map.plan(profile_config(p), PlannedRuns())} for p in ("paper", "smoke")
    }
    assert samplings == {"paper": {"weighted"}, "smoke": {"weighted", "plain"}}
