"""The commands that read or reproduce results: ``sglib reproduce``, ``sglib status``, ``sglib verify``
and ``sglib retrieve``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sglib import options
from sglib.core.errors import InputError
from sglib.options import count, index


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
    config = options.config_from_args(args)  # checks the depth and trainer options, reads SGLIB_DPT_WEIGHTS/_PRECISION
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
        parents=[options.shared("profile", "road-root", "depth", "trainer")],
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


def _cmd_retrieve(args: argparse.Namespace) -> int:
    """The k training scenes nearest to one validation sequence (sglib.runs.reports.similar_scenes.retrieve)."""
    from sglib.runs.reports.similar_scenes import METRIC, query_scene, retrieve
    from sglib.runs.store.results import run_names

    config = options.config_from_args(args)
    store = options.store_for(config)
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
        parents=[options.shared("profile", "road-root", profile_default=None)],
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

    config = options.config_from_args(args)
    store = options.store_for(config, args.results)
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
        parents=[options.shared("profile", "road-root", "depth")],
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
    from sglib.core.cache import Cache
    from sglib.verify import verify

    return verify(
        cache=Cache.from_environment(),
        committed=Path(args.committed) if args.committed else None,
        config=options.config_from_args(args),
        exact=args.exact,
        json_path=Path(args.json) if args.json else None,
    )


def _add_verify_command(commands) -> None:
    parser = commands.add_parser(
        "verify",
        help="retrain the five paper runs and compare their F1 and predictions with the committed ones",
        parents=[options.shared("profile", "road-root", "depth", "trainer")],
    )
    parser.add_argument("--committed", metavar="DIR", help="folder to compare with (default: paper_results/)")
    parser.add_argument(
        "--exact",
        action="store_true",
        help="byte identity of every compared file (predictions.npz, F1 table) decides the exit status",
    )
    parser.add_argument("--json", metavar="PATH", help="also write the per-run rows and both CPU kinds to PATH")
    parser.set_defaults(func=_cmd_verify)


#: This group's parser builders, in the order ``sglib --help`` lists them.
ADD = (
    _add_reproduce_command,
    _add_retrieve_command,
    _add_status_command,
    _add_verify_command,
)
