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

from sglib.report import tables
from sglib.runs.store import results
from sglib.runs.store.results import ResultsStore
from sglib import cli
from sglib.commands import train as train_commands
from sglib.runs.execution import sweep, sweep_trial
from sglib.core.config import profile_config
from sglib.data.dataset import load_sequences
from sglib.core.errors import InputError

FIXTURE = Path(__file__).parent / "fixtures" / "road_mini"
DONE = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)


@pytest.fixture()
def workspace(fixture_workspace, cache):
    config, dataset = fixture_workspace(data={"stride": 1})  # 10 windows: 8 train, 2 validation
    return config, dataset, ResultsStore.for_config(config, cache)


def _write_table(store):
    """What ``sglib sweep`` passes as ``on_trial``: the study's table after each trial."""
    return lambda study: tables.write_sweep_table(store, study)


def test_sweep_trains_trials_and_resumes(workspace, tmp_path):
    config, dataset, store = workspace
    sweep.run_sweep(store, config, dataset, trials=2, study_name="t", on_trial=_write_table(store))
    db = tmp_path / "results" / "sweeps" / "t.db"
    assert store.sweeps_dir / "t.db" == db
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
        saved = store.load_config(run)
        assert (
            saved["model"]["num_layers"] == trial.params["num_layers"] and saved["pretrain"]["lr"] == trial.params["lr"]
        )
        if trial.state == optuna.trial.TrialState.COMPLETE:
            assert store.load_metrics(run)["final_val_loss"] == trial.value
    assert not (tmp_path / "results" / "pretrain").exists(), "trials must not write the main pretraining run"

    # a rerun on the same database adds trials, with new settings
    again = sweep.run_sweep(
        store, config, dataset, trials=2, storage=f"sqlite:///{db}", study_name="t", on_trial=_write_table(store)
    )
    assert [t.number for t in again.trials] == [0, 1, 2, 3] and all(t.state in DONE for t in again.trials)
    assert again.trials[2].params != again.trials[0].params
    assert len(pd.read_csv(tmp_path / "results" / "sweeps" / "t.csv")) == 4
    history = sweep.sweep_history(again)
    assert history["number"].tolist() == [0, 1, 2, 3] and history["state"].isin(["COMPLETE", "PRUNED"]).all()

    best = config.override(**sweep.overrides(again.best_params))
    assert (
        best.model.num_layers == again.best_params["num_layers"]
        and best.pretrain.weight_decay == again.best_params["weight_decay"]
    )

    with pytest.raises(InputError, match="other data or settings"):
        sweep.open_study(store, config.override(seed=1), dataset, study_name="t")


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
        trainer = SimpleNamespace(
            sanity_checking=False,
            current_epoch=3,
            should_stop=False,
            callback_metrics={"val_loss": torch.tensor(1.5), "train_loss": torch.tensor(2.0)},
        )
        callback.on_validation_end(trainer, None)
        callback.on_train_epoch_end(trainer, None)
        assert trial.reports == [(1.5, 3)]
        assert trainer.should_stop is prune and callback.pruned_at == (3 if prune else None)
        assert callback.history == [{"epoch": 3, "train_loss": 2.0, "val_loss": 1.5}]


def test_sweep_command_and_names(monkeypatch, tmp_path, cache):
    parser = cli.build_parser()
    args = parser.parse_args(
        [
            "sweep",
            "--profile",
            "smoke",
            "--trials",
            "3",
            "--storage",
            "sqlite:///x.db",
            "--study-name",
            "s1",
            "--timeout",
            "60",
        ]
    )
    assert (args.trials, args.storage, args.study_name, args.timeout, args.func) == (
        3,
        "sqlite:///x.db",
        "s1",
        60.0,
        train_commands._cmd_sweep,
    )
    assert parser.parse_args(["sweep"]).trials == 13
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path))
    store = ResultsStore.for_config(profile_config("smoke"), cache)
    assert store.sweeps_dir == tmp_path / "sweeps"
    assert sweep.default_storage(store, "s1") == f"sqlite:///{tmp_path / 'sweeps' / 's1.db'}"
    with pytest.raises(InputError, match="study name"):
        sweep.open_study(store, profile_config("smoke"), SimpleNamespace(key="k"), study_name="../escape")
    assert not store.sweeps_dir.exists()


def test_sweep_needs_two_validation_sequences(tmp_path, cache, monkeypatch):
    root = tmp_path / "road"
    shutil.copytree(FIXTURE, root)
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    config = profile_config("smoke", data={"road_root": str(root)})  # 3 windows: 1 for validation
    store = ResultsStore.for_config(config, cache)
    with pytest.raises(InputError, match="at least 2"):
        sweep.run_sweep(store, config, load_sequences(config, cache), trials=1, study_name="tiny")
    assert not (tmp_path / "results" / "sweeps" / "tiny.db").exists()


def test_a_pruned_trial_stops_early_and_leaves_no_complete_run(workspace, tmp_path, monkeypatch):
    config, dataset, store = workspace
    config = config.override(pretrain={"epochs": 3})
    monkeypatch.setattr(optuna.trial.Trial, "should_prune", lambda trial: trial.number == 1)  # the pruner's verdict
    study = sweep.run_sweep(store, config, dataset, trials=2, study_name="p", on_trial=_write_table(store))
    done, pruned = study.trials
    assert done.state == optuna.trial.TrialState.COMPLETE and len(done.intermediate_values) == 3
    assert pruned.state == optuna.trial.TrialState.PRUNED and len(pruned.intermediate_values) == 1
    assert (store.run_dir(done.user_attrs["run"]) / results.MARKER).is_file()
    assert not (store.run_dir(pruned.user_attrs["run"]) / results.MARKER).exists()
    assert not (store.run_dir(done.user_attrs["run"]) / results.CHECKPOINT).exists(), "a trial keeps no checkpoint"
    sweep_folder = store.run_dir(pruned.user_attrs["run"]).parent
    assert not [p.name for p in sweep_folder.iterdir() if results.STAGING in p.name], (
        "a pruned trial leaves no staging folder"
    )
    assert pd.read_csv(tmp_path / "results" / "sweeps" / "p.csv")["state"].tolist() == ["COMPLETE", "PRUNED"]


def test_complete_sweep_runs_only_missing_trials(workspace):
    config, ds, store = workspace
    assert sweep.pending_trials(store, config, ds.key) == sweep.PROFILE_TRIALS["smoke"]
    study = sweep.complete_sweep(store, config, ds)
    assert len(study.trials) == sweep.PROFILE_TRIALS["smoke"]
    assert sweep.pending_trials(store, config, ds.key) == 0
    first = [t.params for t in study.trials]
    again = sweep.complete_sweep(store, config, ds)
    assert [t.params for t in again.trials] == first, "a complete sweep is a cache hit"
    forced = sweep.complete_sweep(store, config, ds, force=True)
    assert len(forced.trials) == sweep.PROFILE_TRIALS["smoke"]
    other = config.override(pretrain={"weight_decay": config.pretrain.weight_decay * 2})  # other settings
    assert sweep.pending_trials(store, other, ds.key) == sweep.PROFILE_TRIALS["smoke"]
    rebuilt = sweep.complete_sweep(store, other, ds)  # the profile's study is derived: rebuilt, not refused
    assert len(rebuilt.trials) == sweep.PROFILE_TRIALS["smoke"] and sweep.pending_trials(store, other, ds.key) == 0
