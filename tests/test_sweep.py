"""The pretraining sweep (paper, Hyperparameter Tuning) on the hand-written ROAD fixture."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import optuna
import pandas as pd
import pytest
import torch

from sglib.core import paths
from sglib.runs.store import results
from sglib import cli
from sglib.runs.execution import sweep, sweep_trial
from sglib.core.config import profile_config
from sglib.data.dataset import load_sequences
from sglib.core.errors import InputError

FIXTURE = Path(__file__).parent / "fixtures" / "road_mini"
DONE = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)


@pytest.fixture()
def workspace(fixture_workspace):
    return fixture_workspace(data={"stride": 1})  # 10 windows: 8 train, 2 validation


def test_sweep_trains_trials_and_resumes(workspace, tmp_path):
    config, dataset = workspace
    sweep.run_sweep(config, dataset, trials=2, study_name="t")
    db = tmp_path / "results" / "sweeps" / "t.db"
    assert db.is_file()
    stored = optuna.load_study(study_name="t", storage=f"sqlite:///{db}")
    assert len(stored.trials) == 2 and all(t.state in DONE for t in stored.trials)

    table = pd.read_csv(tmp_path / "results" / "sweeps" / "t.csv")
    assert table["number"].tolist() == [0, 1]
    assert {"state", "value", "num_layers", "pool_ratio", "dropout", "lr", "weight_decay", "run"} <= set(table.columns)
    records = json.loads((tmp_path / "results" / "sweeps" / "t.json").read_text())
    assert len(records[0]["val_loss_per_epoch"]) == config.pretrain.epochs

    for trial in stored.trials:  # each trial its own run, with the sampled settings
        run = trial.user_attrs["run"]
        assert run == f"sweeps/t/trial-{trial.number:03d}"
        saved = results.load_config(run)
        assert saved["model"]["num_layers"] == trial.params["num_layers"] and saved["pretrain"]["lr"] == trial.params["lr"]
        if trial.state == optuna.trial.TrialState.COMPLETE:
            assert results.load_metrics(run)["final_val_loss"] == trial.value
    assert not (tmp_path / "results" / "pretrain").exists(), "trials must not write the main pretraining run"

    # a rerun on the same database adds trials, with new settings
    again = sweep.run_sweep(config, dataset, trials=2, storage=f"sqlite:///{db}", study_name="t")
    assert [t.number for t in again.trials] == [0, 1, 2, 3] and all(t.state in DONE for t in again.trials)
    assert again.trials[2].params != again.trials[0].params
    assert len(pd.read_csv(tmp_path / "results" / "sweeps" / "t.csv")) == 4
    history = sweep.sweep_history(again)
    assert history["number"].tolist() == [0, 1, 2, 3] and history["state"].isin(["COMPLETE", "PRUNED"]).all()

    best = config.override(**sweep.overrides(again.best_params))
    assert best.model.num_layers == again.best_params["num_layers"] and best.pretrain.weight_decay == again.best_params["weight_decay"]

    with pytest.raises(InputError, match="other data or settings"):
        sweep.open_study(config.override(seed=1), dataset, study_name="t")


def test_pruning_callback_reports_and_stops():
    class Trial:
        def __init__(self, prune):
            self.reports, self.prune = [], prune

        def report(self, value, step):
            self.reports.append((value, step))

        def should_prune(self):
            return self.prune

    for prune in (False, True):
        trial = Trial(prune)
        callback = sweep_trial.ValLossPruning(trial)
        trainer = SimpleNamespace(sanity_checking=False, current_epoch=3, should_stop=False,
                                  callback_metrics={"val_loss": torch.tensor(1.5), "train_loss": torch.tensor(2.0)})
        callback.on_validation_end(trainer, None)
        callback.on_train_epoch_end(trainer, None)
        assert trial.reports == [(1.5, 3)]
        assert trainer.should_stop is prune and callback.pruned_at == (3 if prune else None)
        assert callback.history == [{"epoch": 3, "train_loss": 2.0, "val_loss": 1.5}]


def test_sweep_command_and_names(monkeypatch, tmp_path):
    parser = cli.build_parser()
    args = parser.parse_args(["sweep", "--profile", "smoke", "--trials", "3", "--storage", "sqlite:///x.db",
                              "--study-name", "s1", "--timeout", "60"])
    assert (args.trials, args.storage, args.study_name, args.timeout, args.func) == (3, "sqlite:///x.db", "s1", 60.0, cli._cmd_sweep)
    assert parser.parse_args(["sweep"]).trials == 13
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path))
    assert sweep.default_storage("s1") == f"sqlite:///{paths.results_dir() / 'sweeps' / 's1.db'}"
    with pytest.raises(InputError, match="study name"):
        sweep.open_study(profile_config("smoke"), SimpleNamespace(key="k"), study_name="../escape")


def test_sweep_needs_two_validation_sequences(tmp_path, monkeypatch):
    root = tmp_path / "road"
    shutil.copytree(FIXTURE, root)
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    config = profile_config("smoke", data={"road_root": str(root)})  # 3 windows: 1 for validation
    with pytest.raises(InputError, match="at least 2"):
        sweep.run_sweep(config, load_sequences(config), trials=1, study_name="tiny")
    assert not (tmp_path / "results" / "sweeps" / "tiny.db").exists()


def test_a_pruned_trial_stops_early_and_leaves_no_complete_run(workspace, tmp_path, monkeypatch):
    config, dataset = workspace
    config = config.override(pretrain={"epochs": 3})
    monkeypatch.setattr(optuna.trial.Trial, "should_prune", lambda trial: trial.number == 1)  # the pruner's verdict
    study = sweep.run_sweep(config, dataset, trials=2, study_name="p")
    done, pruned = study.trials
    assert done.state == optuna.trial.TrialState.COMPLETE and len(done.intermediate_values) == 3
    assert pruned.state == optuna.trial.TrialState.PRUNED and len(pruned.intermediate_values) == 1
    assert (results.run_dir(done.user_attrs["run"]) / results.MARKER).is_file()
    assert not (results.run_dir(pruned.user_attrs["run"]) / results.MARKER).exists()
    sweep_folder = results.run_dir(pruned.user_attrs["run"]).parent
    assert not [p.name for p in sweep_folder.iterdir() if results.STAGING in p.name], "a pruned trial leaves no staging folder"
    assert pd.read_csv(tmp_path / "results" / "sweeps" / "p.csv")["state"].tolist() == ["COMPLETE", "PRUNED"]


def test_complete_sweep_runs_only_missing_trials(workspace):
    config, ds = workspace
    study = sweep.complete_sweep(config, ds)
    assert len(study.trials) == sweep.PROFILE_TRIALS["smoke"]
    first = [t.params for t in study.trials]
    again = sweep.complete_sweep(config, ds)
    assert [t.params for t in again.trials] == first, "a complete sweep is a cache hit"
    forced = sweep.complete_sweep(config, ds, force=True)
    assert len(forced.trials) == sweep.PROFILE_TRIALS["smoke"]
