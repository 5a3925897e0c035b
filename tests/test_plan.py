"""Planning every run of the notebooks (sglib.runs.studies.plan), the runner's order and what it
retrains (sglib.runs.execution.runner), and mini-ROAD's recipe keys (sglib.data.dataset)."""

from __future__ import annotations

import pytest

from sglib import reproduce
from sglib.core.config import profile_config
from sglib.core.errors import InputError
from sglib.data import dataset
from sglib.runs.studies import ablations, designs, plan
from sglib.runs.execution import runner
from sglib.runs.execution.runner import Job, jobs_to_train, priorities
from sglib.runs.store.results import ResultsStore
from sglib.synth import mini_road_folder


def test_planned_jobs_name_each_run_once():
    config = profile_config("paper")
    jobs = plan.planned_jobs(config)
    names = [j.name for j in jobs]
    assert len(names) == len(set(names))
    by_name = {j.name: j for j in jobs}
    assert by_name["pretrain"].config == config and by_name["pf"].pretrained == "pretrain"
    assert by_name["sweep"].mode == "sweep"
    assert by_name["ablation-conv-rgat-pf"].pretrained == "ablation-conv-rgat-pretrain"
    assert by_name["sslmap-level2-pretrain"].config.data.synth_level == 2
    # the union of the studies: every run a study plans is in the plan
    for planner in (
        ablations.plan,
        designs.plan_label_efficiency,
        designs.plan_seeds,
        designs.plan_video_split,
    ):
        runs = designs.PlannedRuns()
        planner(config, runs)
        assert set(runs.jobs) <= set(by_name)
    only_05 = {j.name for j in plan.planned_jobs(config, ["seeds"])}
    seeds = designs.study_sizes(config)["seeds"]
    assert seeds == 5 and only_05 == {
        f"{m}{'-seed%d' % s if s else ''}"
        for m in ("pretrain", "baseline_no_aug", "baseline_aug", "url", "pf")
        for s in range(seeds)
    }
    on_road = plan.planned_jobs(profile_config("paper", data={"road_root": "/somewhere"}))
    assert not any(j.name.startswith("sslmap-") for j in on_road)
    assert reproduce.studies_of(["05", "13", "06"]) == ["seeds", "video_split"]  # the notebooks' studies, each once
    with pytest.raises(InputError, match="unknown study sed"):
        plan.planned_jobs(config, ["sed"])


def test_priorities_put_the_longest_chain_first():
    config = profile_config("paper")
    long = config.override(pretrain={"epochs": 4 * config.pretrain.epochs})
    jobs = [
        Job("baseline_no_aug", config, "b"),
        Job("pretrain", config, "p"),
        Job("pf", config, "f", "p"),
        Job("pretrain", long, "lp"),
        Job("url", config, "u", "p"),
    ]
    order = sorted(jobs, key=lambda j: -priorities(jobs)[j.name])
    assert [j.name for j in order][:2] == ["lp", "p"]  # the long pretraining, then the main one (it has two dependents)
    p = priorities(jobs)
    assert p["p"] == runner.estimated_seconds(jobs[1]) + max(
        runner.estimated_seconds(jobs[2]), runner.estimated_seconds(jobs[4])
    )


def test_jobs_to_train_follow_their_pretraining(fixture_workspace, cache):
    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    store = ResultsStore.for_config(config, cache)
    jobs = [
        Job("pretrain", config, "pretrain"),
        Job("pf", config, "pf", "pretrain"),
        Job("baseline_no_aug", config, "baseline_no_aug"),
    ]

    def names(todo):
        return sorted(j.name for j in todo)

    assert names(jobs_to_train(store, jobs)) == ["baseline_no_aug", "pf", "pretrain"]  # nothing cached yet
    runner.run_jobs(store, jobs, workers=1)
    assert jobs_to_train(store, jobs) == []
    assert names(jobs_to_train(store, jobs, force=True)) == ["baseline_no_aug", "pf", "pretrain"]
    other = config.override(pretrain={"epochs": 2})  # a new pretraining key: its PF retrains too
    changed = [Job("pretrain", other, "pretrain"), jobs[1], jobs[2]]
    assert names(jobs_to_train(store, changed)) == ["pf", "pretrain"]


def test_mini_road_runs_are_keyed_by_recipe_without_generating(cache, monkeypatch):
    config = profile_config("paper")
    inputs = dataset.data_inputs(config, cache)
    assert not mini_road_folder(cache, "paper", 0, 0).exists()  # nothing was generated to key it
    assert inputs["annotations"]["mini_road"]["profile"] == "paper"
    assert inputs["depth"] == {"backend": "estimated", "tag": "estimated-v1/seed0/k0.1022"}
    keys = {
        dataset.data_inputs(c, cache)["dataset"]
        for c in (
            config,
            config.override(data={"synth_level": 1}),
            config.override(data={"synth_seed": 1}),
            config.override(data={"depth_backend": "files"}),
        )
    }
    assert len(keys) == 4
    monkeypatch.setattr(dataset, "code_fingerprint", lambda kind: "another generator")
    assert dataset.data_inputs(config, cache)["dataset"] != inputs["dataset"]  # a generator change makes its runs stale
