"""The training commands: ``sglib train pretrain`` (one device or several with DDP) and ``sglib sweep``."""

from __future__ import annotations

import argparse
import json

from sglib import options
from sglib.options import count, index


def _cmd_train_pretrain(args: argparse.Namespace) -> int:
    """Contrastive pretraining (Eq. 1) under the given Lightning strategy; prints the run folder."""
    from pytorch_lightning.utilities import rank_zero_only

    from sglib.data.dataset import load_sequences
    from sglib.learn.depth_engine import require_rids
    from sglib.learn.distributed import per_process_batch
    from sglib.runs.execution import experiments

    config = per_process_batch(
        options.config_from_args(args, trainer={"strategy": args.strategy, "num_nodes": args.num_nodes}),
        args.batch_size,
    )
    store = options.store_for(config)
    require_rids(config, store.cache)  # DPT's RIDs come from `sglib depth`, never from a silent pass here
    dataset = load_sequences(config, store.cache)
    name = experiments.pretrain(store, config, dataset, force=args.force)
    rank_zero_only(print)(store.run_dir(name))
    return 0


def _add_train_command(commands) -> None:
    train = commands.add_parser("train", help="train models (one device or several with Lightning DDP)")
    train_commands = train.add_subparsers(dest="train_command", required=True, metavar="COMMAND")
    pretrain = train_commands.add_parser(
        "pretrain",
        help="contrastive pretraining; several devices / nodes with DDP (docs/distributed.md)",
        parents=[options.shared("profile", "road-root", "depth", "trainer", "ddp")],
    )
    pretrain.add_argument(
        "--batch-size",
        type=count,
        metavar="B",
        help="global batch, split evenly over devices x nodes (default: the profile's, 256 in paper)",
    )
    pretrain.add_argument("--force", action="store_true", help="retrain even when a cached run exists")
    pretrain.set_defaults(func=_cmd_train_pretrain)


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Optuna sweep of the pretraining hyperparameters; prints the best trial."""
    import optuna

    from sglib.data.dataset import load_sequences
    from sglib.learn.depth_engine import require_rids
    from sglib.report.tables import write_sweep_table
    from sglib.runs.execution.sweep import run_sweep

    config = options.config_from_args(args)
    store = options.store_for(config)
    require_rids(config, store.cache)
    study = run_sweep(
        store,
        config,
        load_sequences(config, store.cache),
        trials=args.trials,
        storage=args.storage,
        study_name=args.study_name,
        timeout=args.timeout,
        sampler_seed=args.sampler_seed,
        on_trial=lambda s: write_sweep_table(store, s),
    )
    finished = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    print(f"{len(study.trials)} trials ({len(finished)} complete); table: {store.sweeps_dir / study.study_name}.csv")
    if finished:
        best = study.best_trial
        print(f"best: trial {best.number}, val_loss {best.value:.4f}, run {best.user_attrs.get('run')}")
        print(json.dumps(best.params, indent=2, sort_keys=True))
    return 0


def _add_sweep_command(commands) -> None:
    trials = 13  # the paper's 13 sweep runs (Hyperparameter Tuning); sglib.runs.execution.sweep imports Optuna
    parser = commands.add_parser(
        "sweep",
        help="Optuna sweep of the pretraining hyperparameters (paper, Hyperparameter Tuning)",
        parents=[
            options.shared("profile", "road-root", "seed", "depth", "trainer", seed_help="training seed of every trial")
        ],
    )
    parser.add_argument(
        "--trials",
        type=count,
        default=trials,
        metavar="N",
        help=f"trials to add to the study (default {trials}, as the paper)",
    )
    parser.add_argument(
        "--storage",
        metavar="URL",
        help="Optuna database URL shared by workers (default: sqlite under <results>/sweeps/)",
    )
    parser.add_argument("--study-name", metavar="NAME", help="study name (default pretrain-<profile>)")
    parser.add_argument("--timeout", type=float, metavar="S", help="stop starting trials after S seconds")
    parser.add_argument(
        "--sampler-seed",
        type=index,
        default=0,
        metavar="S",
        help="TPE sampler seed; give each concurrent worker its own (default 0)",
    )
    parser.set_defaults(func=_cmd_sweep)


#: This group's parser builders, in the order ``sglib --help`` lists them.
ADD = (
    _add_train_command,
    _add_sweep_command,
)
