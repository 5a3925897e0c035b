"""The ``sglib`` command line: argparse subcommands, one small function each.

Every argparse definition lives here. To add a command, write ``_cmd_<group>_<name>(args)
-> int`` and an ``_add_<name>_command(commands)`` listed in :func:`build_parser`; keep heavy
imports inside the command so ``sglib --help`` stays fast. Options several commands take
(--profile, --road-root, --seed) come from :func:`_shared_options`, and every command builds
its config with :func:`_config_from_args`.
Bad input raises :class:`~sglib.core.errors.InputError`; :func:`main` prints it on one line
to stderr and returns 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from sglib import __version__
from sglib.core.config import PROFILE_NAMES
from sglib.core.errors import InputError
from sglib.options import count, index


def _shared_options(
    *names: str, profile_default: str | None = "paper", road_root_required: bool = False, seed_help: str = "seed"
) -> argparse.ArgumentParser:
    """A parent parser (``parents=[...]``) with the shared options among ``names`` ("profile",
    "road-root", "seed", "depth": --depth-backend and --dpt-weights, "devices": --devices and
    --precision, "trainer": --accelerator and those, "ddp": --strategy and --num-nodes); ``profile_default`` None
    means SGLIB_PROFILE, else paper."""
    from sglib.session import ACCELERATORS, DEPTH_BACKENDS, PRECISIONS, WEIGHTS_VARIABLE

    parser = argparse.ArgumentParser(add_help=False)
    if "profile" in names:
        default = "SGLIB_PROFILE, else paper" if profile_default is None else profile_default
        parser.add_argument(
            "--profile", choices=PROFILE_NAMES, default=profile_default, help=f"run profile (default: {default})"
        )
    if "road-root" in names:
        parser.add_argument(
            "--road-root",
            metavar="DIR",
            required=road_root_required,
            help=(
                "ROAD root folder (holding road_trainval_v1.0.json) or the JSON file itself"
                if road_root_required
                else "the real ROAD dataset in DIR (its root folder) instead of mini-ROAD"
            ),
        )
    if "seed" in names:
        parser.add_argument("--seed", type=index, default=0, help=f"{seed_help} (default 0)")
    if "depth" in names:
        parser.add_argument(
            "--depth-backend",
            choices=DEPTH_BACKENDS,
            default="auto",
            help=(
                "depth source: auto (mini-ROAD: estimated; else files where <root>/depth holds maps, dpt with weights, "
                "else the flat-ground fallback), files, estimated (mini-ROAD only), dpt, ground (default auto)"
            ),
        )
        parser.add_argument(
            "--dpt-weights",
            metavar="DIR",
            help=f"local folder of Intel/dpt-large weights (default: {WEIGHTS_VARIABLE})",
        )
    if "trainer" in names:
        parser.add_argument(
            "--accelerator", choices=ACCELERATORS, default="cpu", help="training device kind (default cpu)"
        )
    if "trainer" in names or "devices" in names:
        parser.add_argument(
            "--devices", type=count, default=1, metavar="N", help="devices (processes) per node (default 1)"
        )
        parser.add_argument(
            "--precision", choices=PRECISIONS, default="32", help="Lightning's precision names (default 32)"
        )
    if "ddp" in names:
        parser.add_argument(
            "--strategy", choices=("auto", "ddp", "ddp_spawn"), default="auto", help="Lightning strategy (default auto)"
        )
        parser.add_argument("--num-nodes", type=count, default=1, metavar="N", help="nodes (default 1)")
    return parser


def _config_from_args(args: argparse.Namespace, **overrides):
    """The one config of a command: its --profile, --road-root, --seed, depth and trainer
    options where it has them (:func:`sglib.session.depth_settings`, :func:`sglib.session.trainer_settings`:
    SGLIB_DPT_WEIGHTS is read here), then ``overrides`` (sections of :meth:`sglib.core.config.Config.override`)."""
    from sglib.core.config import profile_config
    from sglib.session import depth_settings, trainer_settings

    if "seed" in args:
        overrides.setdefault("seed", args.seed)
    data = dict(overrides.get("data", {}))
    if getattr(args, "road_root", None):
        data["road_root"] = args.road_root
    if "depth_backend" in args:
        data.update(depth_settings(args.depth_backend, args.dpt_weights))
    if data:
        overrides["data"] = data
    if "precision" in args and "accelerator" in args:
        overrides["trainer"] = {
            **trainer_settings(args.accelerator, args.devices, args.precision),
            **overrides.get("trainer", {}),
        }
    return profile_config(getattr(args, "profile", None), **overrides)


def _store(config, results: str | None = None):
    """The results store of a command, decided once by the guard (``--results DIR``: that folder);
    a flat-ground depth is announced here, once (:func:`sglib.session.announce_depth`)."""
    from sglib.runs.store.results import ResultsStore
    from sglib.session import announce_depth

    store = ResultsStore.for_config(config, results)
    announce_depth(store.depth_note)
    return store


def _cmd_data_summary(args: argparse.Namespace) -> int:
    """Counts of a ROAD annotation file and its sample windows (sglib.data.windows.summarize)."""
    from sglib.data import road
    from sglib.data.windows import make_windows, summarize

    ann = road.load_annotations(args.road_root, skip_bad_boxes=args.skip_bad_boxes)
    windows = make_windows(ann, downsample=args.downsample, seq_len=args.seq_len, stride=args.stride)
    summary = summarize(ann, windows)
    lines = (f"{key}: {json.dumps(value)}" for key, value in summary.items())
    print(json.dumps(summary, indent=2) if args.json else "\n".join(lines))
    return 0


def _add_data_commands(commands) -> None:
    data = commands.add_parser("data", help="inspect a ROAD dataset")
    data_commands = data.add_subparsers(dest="data_command", required=True, metavar="COMMAND")
    summary = data_commands.add_parser(
        "summary",
        help="frames, boxes, samples and label counts of a ROAD annotation file",
        parents=[_shared_options("road-root", road_root_required=True)],
    )
    summary.add_argument("--downsample", type=count, default=5, metavar="D", help="keep every d-th frame (default 5)")
    summary.add_argument("--seq-len", type=count, default=5, metavar="N", help="frames per sample window (default 5)")
    summary.add_argument(
        "--stride",
        type=count,
        default=None,
        metavar="S",
        help="kept frames between window starts (default: seq-len, no overlap)",
    )
    summary.add_argument("--skip-bad-boxes", action="store_true", help="skip and count bad boxes instead of failing")
    summary.add_argument("--json", action="store_true", help="print one JSON object")
    summary.set_defaults(func=_cmd_data_summary)
    build = data_commands.add_parser(
        "build",
        help="build the scene graphs of a ROAD folder into the cache (after sglib depth), or generate mini-ROAD",
        parents=[_shared_options("profile", "road-root", "seed", "depth", seed_help="mini-ROAD generator seed")],
    )
    build.set_defaults(func=_cmd_data_build)


def _cmd_data_build(args: argparse.Namespace) -> int:
    """--road-root: build (or find cached) its scene graphs, box RIDs from the cache ``sglib depth`` fills; else
    mini-ROAD."""
    from sglib.data.dataset import load_sequences
    from sglib.learn.depth_engine import require_rids
    from sglib.synth import ensure_dataset

    if not args.road_root:
        print(ensure_dataset(args.profile, args.seed))
        return 0
    config = _config_from_args(args, seed=0)
    require_rids(config)  # frames only as videos/: `sglib depth` first
    _store(config)  # announces a flat-ground depth
    dataset = load_sequences(config)
    print(
        f"{dataset.ann.root}: {len(dataset)} windows of {dataset.store.num_frames} frame graphs (dataset {dataset.key})"
    )
    return 0


def _cmd_depth(args: argparse.Namespace) -> int:
    """Box RIDs of every window frame into the depth cache (sglib.learn.depth_engine.fill_cache)."""
    from pytorch_lightning.utilities import rank_zero_only

    from sglib.learn.depth_engine import fill_cache

    config = _config_from_args(args)
    _store(config)  # announces a flat-ground depth
    options = ("device", "devices", "strategy", "num_nodes", "batch_size", "precision", "workers", "progress_every")
    rank_zero_only(print)(fill_cache(config, **{name: getattr(args, name) for name in options}))
    return 0


def _add_depth_command(commands) -> None:
    parser = commands.add_parser(
        "depth",
        help="box RIDs of every window frame (DPT on one or several devices) into the depth cache, resumable",
        parents=[_shared_options("profile", "road-root", "depth", "devices", "ddp")],
    )
    parser.add_argument(
        "--device", choices=("auto", "cpu", "cuda"), default="auto", help="where DPT runs (auto: CUDA where present)"
    )
    parser.add_argument("--batch-size", type=count, default=8, metavar="B", help="frames per DPT forward (default 8)")
    parser.add_argument(
        "--workers",
        type=count,
        default=2,
        metavar="N",
        help="DataLoader workers decoding and preprocessing frames (default 2)",
    )
    parser.add_argument(
        "--progress-every", type=float, default=10.0, metavar="S", help="seconds between progress lines (default 10)"
    )
    parser.set_defaults(func=_cmd_depth)


def _parse_assignment(text: str) -> tuple[str, object]:
    name, sep, value = text.partition("=")
    if not sep or not name.isidentifier():
        raise InputError(f"parameter {text!r} is not NAME=VALUE")
    try:
        return name, json.loads(value)
    except ValueError:
        return name, value


def _cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the numbered notebooks in order with papermill (sglib.reproduce)."""
    from sglib import reproduce

    extra = dict(_parse_assignment(p) for p in args.parameter)
    config = _config_from_args(args)  # checks the depth and trainer options, reads SGLIB_DPT_WEIGHTS
    settings = {
        "depth_backend": config.data.depth_backend,
        "dpt_weights": config.data.dpt_weights,
        "accelerator": args.accelerator,
        "devices": args.devices,
        "precision": args.precision,
    }
    try:
        reproduce.run(
            args.profile,
            only=args.only,
            start_from=args.start_from,
            road_root=args.road_root,
            force=args.force,
            extra=extra,
            cell_timeout=args.cell_timeout,
            settings=settings,
        )
    except reproduce.NotebookFailed as failure:
        print(f"sglib: {failure}", file=sys.stderr)
        return 1
    return 0


def _add_reproduce_command(commands) -> None:
    parser = commands.add_parser(
        "reproduce",
        help="regenerate every table and figure (papermill over notebooks/)",
        parents=[_shared_options("profile", "road-root", "depth", "trainer")],
    )
    parser.add_argument(
        "--only", nargs="+", metavar="NAME", help="run only these notebooks (name or number, e.g. 07_umap or 07)"
    )
    parser.add_argument("--from", dest="start_from", metavar="NAME", help="run from this notebook on")
    parser.add_argument("--force", action="store_true", help="retrain even when cached results exist")
    parser.add_argument(
        "-p",
        "--parameter",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra notebook parameter (JSON value); unknown names are rejected",
    )
    parser.add_argument(
        "--cell-timeout", type=count, default=3600, metavar="SECONDS", help="per-cell execution timeout"
    )
    parser.set_defaults(func=_cmd_reproduce)


def _cmd_train_pretrain(args: argparse.Namespace) -> int:
    """Contrastive pretraining (Eq. 1) under the given Lightning strategy; prints the run folder."""
    from pytorch_lightning.utilities import rank_zero_only

    from sglib.data.dataset import load_sequences
    from sglib.learn.distributed import per_process_batch
    from sglib.runs.execution import experiments

    config = per_process_batch(
        _config_from_args(args, trainer={"strategy": args.strategy, "num_nodes": args.num_nodes}), args.batch_size
    )
    store = _store(config)
    name = experiments.pretrain(store, config, load_sequences(config), force=args.force)
    rank_zero_only(print)(store.run_dir(name))
    return 0


def _add_train_command(commands) -> None:
    train = commands.add_parser("train", help="train models (one device or several with Lightning DDP)")
    train_commands = train.add_subparsers(dest="train_command", required=True, metavar="COMMAND")
    pretrain = train_commands.add_parser(
        "pretrain",
        help="contrastive pretraining; several devices / nodes with DDP (docs/distributed.md)",
        parents=[_shared_options("profile", "road-root", "depth", "trainer", "ddp")],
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
    from sglib.report.tables import write_sweep_table
    from sglib.runs.execution.sweep import run_sweep

    config = _config_from_args(args)
    store = _store(config)
    study = run_sweep(
        store,
        config,
        load_sequences(config),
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
            _shared_options(
                "profile", "road-root", "seed", "depth", "trainer", seed_help="training seed of every trial"
            )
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


def _cmd_retrieve(args: argparse.Namespace) -> int:
    """The k training scenes nearest to one validation sequence (sglib.runs.reports.similar_scenes.retrieve)."""
    from sglib.runs.reports.similar_scenes import METRIC, query_scene, retrieve
    from sglib.runs.store.results import run_names

    config = _config_from_args(args)
    store = _store(config)
    run = run_names(config).get(args.run, args.run)
    scenes = retrieve(store, run, args.query, args.k)
    query = query_scene(store, run, args.query)
    if args.figure:
        from sglib.report.figures.explanations import save_retrieval_examples

        save_retrieval_examples(store, run, args.query, args.k, Path(args.figure))
    if args.json:
        print(
            json.dumps(
                {"run": run, "metric": METRIC, "query": query._asdict(), "neighbours": [s._asdict() for s in scenes]},
                indent=2,
            )
        )
    else:
        print(f"query  val #{args.query}: window {query.window}  {query.label}  {query.video}  frames {_frames(query)}")
        for rank, s in enumerate(scenes, 1):
            print(f"{rank:>5}  window {s.window}  d={s.distance:.4f}  {s.label}  {s.video}  frames {_frames(s)}")
    return 0


def _frames(scene) -> str:
    return ",".join(map(str, scene.frames))


def _add_retrieve_command(commands) -> None:
    parser = commands.add_parser(
        "retrieve",
        help="training scenes nearest to a validation sequence in the embedding",
        parents=[_shared_options("profile", "road-root", profile_default=None)],
    )
    parser.add_argument(
        "--run",
        default="pf",
        metavar="RUN",
        help="pf, url, baseline_aug, baseline_no_aug, pretrain, or a run folder name (default pf)",
    )
    parser.add_argument(
        "--query", type=index, required=True, metavar="N", help="position in the run's validation split"
    )
    parser.add_argument("--k", type=count, default=5, metavar="K", help="neighbours to list (default 5)")
    parser.add_argument(
        "--figure", metavar="PATH", help="also draw the query's and the neighbours' last frames to PATH"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=_cmd_retrieve)


def _cmd_status(args: argparse.Namespace) -> int:
    """Every run folder as fresh, stale or missing (sglib.runs.store.status), without training."""
    from sglib.runs.store.status import status
    from sglib.runs.studies.plan import planned_configs

    config = _config_from_args(args)
    store = _store(config, args.results)
    if not args.costs and (args.only or args.workers is not None):
        raise InputError("sglib status: --only and --workers go with --costs")
    if args.costs:
        from sglib import reproduce

        studies = (
            reproduce.studies_of([reproduce.notebook_number(p) for p in reproduce.select(args.only)])
            if args.only
            else None
        )
        return _print_costs(store, config, args.json, studies, args.workers)
    rows = status(store, planned_configs(config), args.profile)
    if args.json:
        print(json.dumps({"results": str(store.root), "runs": rows}, indent=2))
    else:
        for row in rows:
            print(f"{row['state']:<8} {row['run']}" + (f"  ({row['reason']})" if row["reason"] else ""))
    return 0


def _print_costs(store, config, as_json: bool, studies: list[str] | None, workers: int | None) -> int:
    """Recorded training seconds per study of the runs in ``store`` and the least wall time
    their training takes on the pool's workers (sglib.runs.studies.costs.costs_report)."""
    from sglib.runs.studies.costs import costs_lines, costs_report

    report = costs_report(store, config, studies, workers)
    print(json.dumps(report, indent=2) if as_json else "\n".join(costs_lines(report)))
    return 0


def _add_status_command(commands) -> None:
    parser = commands.add_parser(
        "status",
        help="list run folders as fresh, stale or missing, without training",
        parents=[_shared_options("profile", "road-root", "depth")],
    )
    parser.add_argument("--results", metavar="DIR", help="results folder (default: the profile's)")
    parser.add_argument(
        "--costs",
        action="store_true",
        help=(
            "instead: the training seconds the saved runs of each study recorded (what a --force retrain spends where)"
        ),
    )
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="NN",
        help="with --costs: the runs of these notebooks only (name or number, e.g. 05_pf_url_baselines or 05)",
    )
    parser.add_argument(
        "--workers",
        type=count,
        metavar="N",
        help="with --costs: workers of the pool (default: SGLIB_WORKERS, else the cores)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=_cmd_status)


def _cmd_verify(args: argparse.Namespace) -> int:
    """Retrain the paper's five runs into a temporary folder and compare with the committed ones."""
    from sglib.verify import verify

    return verify(
        committed=Path(args.committed) if args.committed else None,
        config=_config_from_args(args),
        exact=args.exact,
        json_path=Path(args.json) if args.json else None,
    )


def _add_verify_command(commands) -> None:
    parser = commands.add_parser(
        "verify",
        help="retrain the five paper runs and compare their F1 and predictions with the committed ones",
        parents=[_shared_options("profile", "road-root", "depth", "trainer")],
    )
    parser.add_argument("--committed", metavar="DIR", help="folder to compare with (default: paper_results/)")
    parser.add_argument(
        "--exact",
        action="store_true",
        help="byte identity of every compared file (predictions.npz, F1 table) decides the exit status",
    )
    parser.add_argument("--json", metavar="PATH", help="also write the per-run rows and both CPU kinds to PATH")
    parser.set_defaults(func=_cmd_verify)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sglib", description="Explainable action prediction through self-supervision on scene graphs."
    )
    parser.add_argument("--version", action="version", version=f"sglib {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (
        _add_data_commands,
        _add_depth_command,
        _add_reproduce_command,
        _add_train_command,
        _add_sweep_command,
        _add_retrieve_command,
        _add_status_command,
        _add_verify_command,
    ):
        add(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one sglib command; returns the exit status (2 for bad input or usage). The one
    place that sets a variable for child processes: SGLIB_RUN_TOKEN, so that the DDP ranks
    Lightning launches stage into the same run folder (:func:`sglib.runs.store.results.default_token`)."""
    os.environ.setdefault("SGLIB_RUN_TOKEN", str(os.getpid()))
    try:
        argv = sys.argv[1:] if argv is None else argv
        args = build_parser().parse_args(argv)
    except SystemExit as exit_request:  # --help, --version, usage errors
        return exit_request.code if isinstance(exit_request.code, int) else 0
    try:
        return args.func(args)
    except InputError as error:
        print(f"sglib: error: {error}", file=sys.stderr)
        return 2
