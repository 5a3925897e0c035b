"""Hyperparameter sweep of pretraining with Optuna (paper, Hyperparameter Tuning).

The paper tuned ``num_layers``, ``pool_ratio``, ``drop_ratio``, learning rate and weight
decay of pretraining in a W&B sweep: Bayesian search, validation loss as the metric,
early termination, 13 runs. Here the search is Optuna's TPE sampler (seeded) and early
termination is its MedianPruner: every epoch a trial reports its validation InfoNCE,
and a trial whose loss is worse than the median of earlier trials at that epoch stops.

Each trial trains into its own run folder, ``<results>/sweeps/<study>/trial-NNN``, so
the main pretraining run is never touched. The study lives in a database: SQLite at
``<results>/sweeps/<study>.db`` by default, or any URL Optuna's RDB storage takes
(several workers can share one, docs/distributed.md). Its table (``<study>.csv`` and
``.json``) is written by :func:`sglib.report.tables.write_sweep_table`, after every trial
when the caller passes it as ``on_trial``. A trial itself trains in
:mod:`sglib.runs.execution.sweep_trial`. Optuna is imported when a study opens, so the
runner can plan a sweep job without it.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Callable

from sglib.core.config import Config, for_profile, stable_hash
from sglib.core.errors import InputError
from sglib.runs.store.results import ResultsStore

if TYPE_CHECKING:
    import optuna
    import pandas as pd

TRIALS = 13  # the paper's number of sweep runs
STARTUP_TRIALS = 5  # random trials before TPE models the search space
PRUNE_AFTER = 3  # trials that finish before the pruner prunes...
PRUNE_WARMUP = 5  # ... and epochs every trial runs before it can be pruned


def suggest(trial: optuna.Trial) -> dict:
    """The trial's config overrides: the five hyperparameters the paper tuned."""
    return overrides(
        {
            "num_layers": trial.suggest_int("num_layers", 1, 4),
            "pool_ratio": trial.suggest_float("pool_ratio", 0.3, 0.9),
            "dropout": trial.suggest_float("dropout", 0.0, 0.5),  # the paper's drop_ratio
            "lr": trial.suggest_float("lr", 1e-4, 1e-2, log=True),
            "weight_decay": trial.suggest_float("weight_decay", 1e-6, 1e-3, log=True),
        }
    )


def overrides(params: dict) -> dict:
    """Sweep parameters (e.g. ``study.best_params``) as ``Config.override`` sections."""
    return {
        "model": {k: params[k] for k in ("num_layers", "pool_ratio", "dropout")},
        "pretrain": {k: params[k] for k in ("lr", "weight_decay")},
    }


def profile_study(config: Config) -> str:
    """The name of the profile's own study (notebook 14's), e.g. ``pretrain-paper``."""
    return f"pretrain-{config.profile}"


def default_storage(store: ResultsStore, study_name: str) -> str:
    return f"sqlite:///{store.sweeps_dir / f'{study_name}.db'}"


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _existing_trials(storage: str, study_name: str) -> int:
    optuna = _optuna()
    try:
        return len(optuna.load_study(study_name=study_name, storage=storage).get_trials(deepcopy=False))
    except KeyError:
        return 0


def _base_key(config: Config, dataset_key: str) -> str:
    """What a stored study was made for: the dataset and every config section but the trainer's."""
    return stable_hash(
        {"dataset": dataset_key, "config": {k: v for k, v in config.to_dict().items() if k != "trainer"}}
    )


def open_study(
    store: ResultsStore,
    config: Config,
    dataset,
    *,
    storage: str | None = None,
    study_name: str | None = None,
    sampler_seed: int = 0,
) -> optuna.Study:
    """Create or load (``load_if_exists``) the sweep study of ``config`` on ``dataset`` (SQLite in ``store`` by
    default).

    The sampler's seed is drawn from ``sampler_seed`` and the number of trials already
    stored, so a resumed sweep does not repeat its first trials; concurrent workers need
    different ``sampler_seed`` values. A study made for other data or settings is refused.
    """
    study_name = study_name or profile_study(config)
    if not re.fullmatch(r"[A-Za-z0-9._-]+", study_name):
        raise InputError(f"study name {study_name!r}: use letters, digits, '.', '_' and '-' only")
    if storage is None:
        storage = default_storage(store, study_name)
        store.sweeps_dir.mkdir(parents=True, exist_ok=True)
    optuna = _optuna()
    seed = int(stable_hash([sampler_seed, _existing_trials(storage, study_name)]), 16) % 2**31
    study = optuna.create_study(
        study_name=study_name,
        storage=storage,
        sampler=optuna.samplers.TPESampler(seed=seed, n_startup_trials=STARTUP_TRIALS),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=PRUNE_AFTER, n_warmup_steps=PRUNE_WARMUP),
        direction="minimize",
        load_if_exists=True,
    )
    base = _base_key(config, dataset.key)
    found = study.user_attrs.get("base_key")
    if found is None:
        study.set_user_attr("base_key", base)
        study.set_user_attr("profile", config.profile)
    elif found != base:
        raise InputError(
            f"study {study_name!r} in {storage} was made for other data or settings; choose another --study-name"
        )
    return study


def sweep_history(study: optuna.Study) -> pd.DataFrame:
    """One row per trial: number, state, value, the five hyperparameters, epochs reported,
    run folder, start and duration; ``val_loss_per_epoch`` holds the reported losses."""
    import pandas as pd

    rows = []
    for t in study.get_trials(deepcopy=False):
        rows.append(
            {
                "number": t.number,
                "state": t.state.name,
                "value": t.value,
                **t.params,
                "epochs": len(t.intermediate_values),
                "run": t.user_attrs.get("run"),
                "datetime_start": t.datetime_start.isoformat() if t.datetime_start else None,
                "duration_s": t.duration.total_seconds() if t.duration else None,
                "val_loss_per_epoch": [t.intermediate_values[e] for e in sorted(t.intermediate_values)],
            }
        )
    return pd.DataFrame(rows)


def run_sweep(
    store: ResultsStore,
    config: Config,
    dataset,
    *,
    trials: int = TRIALS,
    storage: str | None = None,
    study_name: str | None = None,
    timeout: float | None = None,
    sampler_seed: int = 0,
    on_trial: Callable[[optuna.Study], object] | None = None,
) -> optuna.Study:
    """Run ``trials`` more trials (or until ``timeout`` seconds) of the pretraining sweep;
    ``on_trial(study)`` after each trial and at the end (e.g. writing its table)."""
    from sglib.data.dataset import split_indices
    from sglib.runs.execution import sweep_trial  # Lightning, only when trials train (sglib.runs.execution.sweep_trial)

    val = split_indices(config, dataset)[1]
    if len(val) < 2:
        raise InputError(f"the validation split has {len(val)} sequence(s); validation InfoNCE needs at least 2")
    study = open_study(store, config, dataset, storage=storage, study_name=study_name, sampler_seed=sampler_seed)
    try:
        study.optimize(
            lambda trial: sweep_trial.train_trial(store, config.override(**suggest(trial)), dataset, trial),
            n_trials=trials,
            timeout=timeout,
            callbacks=[lambda study, trial: on_trial(study)] if on_trial else [],
            gc_after_trial=True,
        )
    finally:
        if on_trial:
            on_trial(study)
    return study


#: Trials the notebook's sweep holds per profile (the paper ran 13).
PROFILE_TRIALS = {"paper": TRIALS, "smoke": 2}


def _current_study(store: ResultsStore, config: Config, dataset_key: str):
    """The profile's stored study where it was made for this data and these settings, else None."""
    name = profile_study(config)
    if not (store.sweeps_dir / f"{name}.db").is_file():
        return None
    try:
        study = _optuna().load_study(study_name=name, storage=default_storage(store, name))
    except KeyError:
        return None
    return study if study.user_attrs.get("base_key") == _base_key(config, dataset_key) else None


def pending_trials(store: ResultsStore, config: Config, dataset_key: str) -> int:
    """Trials :func:`complete_sweep` would run for ``config`` without ``force`` (all of them
    when the stored study is missing or was made for other data or settings); no training."""
    trials = for_profile(PROFILE_TRIALS, config.profile, "sweep trials")
    study = _current_study(store, config, dataset_key)
    return trials if study is None else max(trials - len(study.get_trials(deepcopy=False)), 0)


def complete_sweep(store: ResultsStore, config: Config, dataset, *, force: bool = False) -> optuna.Study:
    """The profile's sweep in the default storage, running only the trials it still lacks
    (``force``, or a stored study made for other data or settings, deletes it first: it is this
    profile's derived result, rebuilt like a stale run); what notebook 14 calls."""
    name, storage = profile_study(config), default_storage(store, profile_study(config))
    optuna = _optuna()
    stored = optuna.get_all_study_names(storage) if (store.sweeps_dir / f"{name}.db").is_file() else []
    if name in stored and (force or _current_study(store, config, dataset.key) is None):
        optuna.delete_study(study_name=name, storage=storage)
    study = open_study(store, config, dataset, study_name=name)
    missing = for_profile(PROFILE_TRIALS, config.profile, "sweep trials") - len(study.get_trials(deepcopy=False))
    return run_sweep(store, config, dataset, trials=missing, study_name=name) if missing > 0 else study
