"""Recorded training seconds per study (sglib.runs.studies.costs, ``sglib status --costs``)."""

from __future__ import annotations

import json

from sglib import cli
from sglib.core.config import profile_config
from sglib.runs.studies import plan, designs
from sglib.runs.studies.costs import least_training_seconds, recorded_runs, study_costs
from sglib.runs.store.results import ResultsStore


def _save_run(results, name: str, seconds: float) -> None:
    (results / name).mkdir(parents=True)
    (results / name / "metrics.json").write_text(json.dumps({"seconds": seconds}))


def test_costs_sum_the_saved_runs_of_each_study_once(tmp_path, cache, capsys):
    results = tmp_path / "results"
    _save_run(results, "pretrain", 70.0)  # planned by the pretraining, the seeds and the ablations
    _save_run(results, "pf", 20.0)
    _save_run(results, "ablation-conv-rgcn-pf", 5.5)
    (results / "ablation-conv-rgat-pf").mkdir()  # started, never finished: no metrics.json
    (results / "sweeps").mkdir()
    (results / "sweeps" / "pretrain-paper.json").write_text(json.dumps([{"duration_s": 3.0}, {"duration_s": None}]))

    config = profile_config("paper")
    store = ResultsStore(results, tmp_path / "figures", cache)
    rows = {row["study"]: row for row in study_costs(recorded_runs(store, config))}
    assert list(rows) == list(plan.planners())
    assert rows["pretrain"] == {"study": "pretrain", "runs": 1, "saved": 1, "seconds": 70.0}
    seeds = designs.PlannedRuns()
    designs.plan_seeds(config, seeds)
    assert rows["seeds"] == {"study": "seeds", "runs": len(seeds.jobs) - 1, "saved": 1, "seconds": 20.0}
    assert rows["ablations"]["saved"] == 1 and rows["ablations"]["seconds"] == 5.5
    assert rows["sweep"] == {"study": "sweep", "runs": 1, "saved": 1, "seconds": 3.0}
    assert rows["ssl_map"]["saved"] == 0
    assert sum(row["runs"] for row in rows.values()) == len(plan.planned_jobs(config))

    assert cli.main(["status", "--costs", "--json", "--results", str(results)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["seconds"] == 98.5 and printed["studies"] == list(rows.values())
    on_road = study_costs(recorded_runs(store, profile_config("paper", data={"road_root": str(tmp_path)})))
    assert "ssl_map" not in {row["study"] for row in on_road}


def test_least_training_time_is_the_larger_of_the_shared_out_work_and_the_longest_chain(tmp_path, cache, capsys):
    results = tmp_path / "results"
    _save_run(results, "pretrain", 70.0)
    _save_run(results, "pf", 20.0)  # fine-tunes the pretraining: starts after it
    _save_run(results, "url", 10.0)
    _save_run(results, "baseline_aug", 50.0)  # independent
    config = profile_config("paper")
    store = ResultsStore(results, tmp_path / "figures", cache)

    assert (
        least_training_seconds(recorded_runs(store, config, ["seeds"]), workers=1) == 150.0
    )  # all of it, one after another
    assert (
        least_training_seconds(recorded_runs(store, config, ["seeds"]), workers=2) == 90.0
    )  # pretrain then pf, beside the rest
    assert least_training_seconds(recorded_runs(store, config, ["seeds"]), workers=8) == 90.0
    assert (
        least_training_seconds(recorded_runs(store, config, ["label_efficiency"]), workers=1) == 100.0
    )  # full labels: the main runs; the rest unsaved

    assert (
        cli.main(
            [
                "status",
                "--costs",
                "--json",
                "--results",
                str(results),
                "--only",
                "05_pf_url_baselines",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert [row["study"] for row in printed["studies"]] == ["seeds"]
    assert printed["seconds"] == 150.0 and printed["workers"] == 1 and printed["least_wall_seconds"] == 150.0
    assert cli.main(["status", "--costs", "--results", str(results), "--only", "99"]) == 2
    assert "unknown notebook '99'" in capsys.readouterr().err
    assert cli.main(["status", "--results", str(results), "--only", "05"]) == 2
    assert "--only and --workers go with --costs" in capsys.readouterr().err
    assert cli.main(["status", "--costs", "--results", str(results), "--workers", "0"]) == 2
    assert "argument --workers: must be a positive integer, got 0" in capsys.readouterr().err
