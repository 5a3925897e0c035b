"""One trial of the pretraining sweep (:mod:`sglib.runs.execution.sweep`): Eq. 1 trained with Lightning,
reporting each epoch's validation InfoNCE to Optuna's pruner.

A module of its own because Lightning takes ~5 s to import: :func:`sglib.runs.execution.sweep.run_sweep`
imports it when trials train, so reading a finished study (notebook 14, ``sglib status``)
does not.
"""

from __future__ import annotations

import shutil
import time

import optuna
import pytorch_lightning as pl

from sglib.core.config import Config, stable_hash
from sglib.runs.execution.fit import pretraining_setup
from sglib.runs.store.results import ResultsStore


def trial_run_name(study_name: str, number: int) -> str:
    return f"sweeps/{study_name}/trial-{number:03d}"


class ValLossPruning(pl.Callback):
    """Report each epoch's ``val_loss`` to the trial; stop training when the pruner says so."""

    def __init__(self, trial: optuna.Trial):
        self.trial = trial
        self.pruned_at: int | None = None
        self.history: list[dict] = []

    def on_validation_end(self, trainer, pl_module):
        value = trainer.callback_metrics.get("val_loss")
        if trainer.sanity_checking or value is None:
            return
        self.trial.report(float(value), trainer.current_epoch)
        if self.trial.should_prune():
            self.pruned_at = trainer.current_epoch
            trainer.should_stop = True

    def on_train_epoch_end(self, trainer, pl_module):
        metrics = trainer.callback_metrics
        self.history.append(
            {
                "epoch": trainer.current_epoch,
                **{k: float(metrics[k]) for k in ("train_loss", "val_loss") if k in metrics},
            }
        )


def train_trial(store: ResultsStore, config: Config, dataset, trial: optuna.Trial) -> float:
    """Pretrain (Eq. 1) with ``config`` into the trial's run folder in ``store``; the last
    epoch's validation loss, or :class:`optuna.TrialPruned` when the pruner stopped it."""
    name = trial_run_name(trial.study.study_name, trial.number)
    trial.set_user_attr("run", name)
    key = stable_hash({"dataset": dataset.key, "config": config.to_dict()})
    module, trainer, data = pretraining_setup(config, dataset, store.staging_dir(name))  # checks before writing
    folder = store.start_run(name, key, {**config.to_dict(), "study": trial.study.study_name, "trial": trial.number})
    pruning = ValLossPruning(trial)
    trainer.callbacks.append(pruning)
    started = time.perf_counter()
    trainer.fit(module, datamodule=data)
    if pruning.pruned_at is not None:  # a pruned trial keeps no run folder: its staging folder goes
        shutil.rmtree(folder, ignore_errors=True)
        raise optuna.TrialPruned(f"val_loss above the median at epoch {pruning.pruned_at}")
    value = pruning.history[-1]["val_loss"]
    metrics = {
        "kind": "sweep_trial",
        "study": trial.study.study_name,
        "trial": trial.number,
        "params": trial.params,
        "final_val_loss": value,
        "seconds": time.perf_counter() - started,
        "history": pruning.history,
    }
    store.finish_run(folder, metrics, config.seed)
    return value
