"""The ``sglib`` command line: argparse subcommands, one small function each.

To add a command, write ``_cmd_<group>_<name>(args) -> int`` and register it in
:func:`build_parser` (keep heavy imports inside the command so ``sglib --help`` stays fast).
Bad input raises :class:`~sglib.core.errors.InputError`; :func:`main` prints it on one line
to stderr and returns 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from sglib import __version__
from sglib.core.errors import InputError


def _cmd_data_summary(args: argparse.Namespace) -> int:
    """Counts of a ROAD annotation file and its sample windows (sglib.data.road.summarize)."""
    from sglib.data import road

    ann = road.load_annotations(args.road_root, skip_bad_boxes=args.skip_bad_boxes)
    windows = road.make_windows(ann, downsample=args.downsample, seq_len=args.seq_len, stride=args.stride)
    summary = road.summarize(ann, windows)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for key, value in summary.items():
            print(f"{key}: {json.dumps(value)}")
    return 0


def _add_data_commands(commands) -> None:
    data = commands.add_parser("data", help="inspect a ROAD dataset")
    data_commands = data.add_subparsers(dest="data_command", required=True, metavar="COMMAND")
    summary = data_commands.add_parser(
        "summary", help="frames, boxes, samples and label counts of a ROAD annotation file")
    summary.add_argument("--road-root", required=True, metavar="DIR",
                         help="ROAD root folder (holding road_trainval_v1.0.json) or the JSON file itself")
    summary.add_argument("--downsample", type=int, default=5, metavar="D", help="keep every d-th frame (default 5)")
    summary.add_argument("--seq-len", type=int, default=5, metavar="N", help="frames per sample window (default 5)")
    summary.add_argument("--stride", type=int, default=None, metavar="S",
                         help="kept frames between window starts (default: seq-len, no overlap)")
    summary.add_argument("--skip-bad-boxes", action="store_true",
                         help="skip and count malformed boxes instead of failing")
    summary.add_argument("--json", action="store_true", help="print one JSON object")
    summary.set_defaults(func=_cmd_data_summary)
    build = data_commands.add_parser("build", help="generate the embedded synthetic dataset (mini-ROAD) into the cache")
    build.add_argument("--profile", choices=("paper", "smoke"), default="paper")
    build.add_argument("--seed", type=int, default=0)
    build.set_defaults(func=_cmd_data_build)


def _cmd_data_build(args: argparse.Namespace) -> int:
    """Build (or find cached) mini-ROAD and print its root folder."""
    from sglib.synth import ensure_dataset

    print(ensure_dataset(args.profile, args.seed))
    return 0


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
    try:
        reproduce.run(args.profile, only=args.only, start_from=args.start_from, road_root=args.road_root,
                      force=args.force, extra=extra, cell_timeout=args.cell_timeout)
    except reproduce.NotebookFailed as failure:
        print(f"sglib: {failure}", file=sys.stderr)
        return 1
    return 0


def _add_reproduce_command(commands) -> None:
    parser = commands.add_parser("reproduce", help="regenerate every table and figure (papermill over notebooks/)")
    parser.add_argument("--profile", choices=("paper", "smoke"), default="paper")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these notebooks (name or number, e.g. 07_umap or 07)")
    parser.add_argument("--from", dest="start_from", metavar="NAME", help="run from this notebook on")
    parser.add_argument("--road-root", metavar="DIR", help="run on the real ROAD dataset in DIR instead of mini-ROAD")
    parser.add_argument("--force", action="store_true", help="retrain even when cached results exist")
    parser.add_argument("-p", "--parameter", action="append", default=[], metavar="NAME=VALUE",
                        help="extra notebook parameter (JSON value); unknown names are rejected")
    parser.add_argument("--cell-timeout", type=int, default=3600, metavar="SECONDS", help="per-cell execution timeout")
    parser.set_defaults(func=_cmd_reproduce)


#: Commands whose modules import Lightning (seconds): registered only when asked for,
#: so ``sglib --help`` and ``sglib data ...`` stay fast.
_HEAVY_COMMANDS = {
    "train": ("sglib.learn.distributed", "train models (one device or several with Lightning DDP)"),
    "sweep": ("sglib.learn.sweep", "Optuna sweep of the pretraining hyperparameters"),
    "retrieve": ("sglib.analysis.retrieval", "training scenes nearest to a validation sequence in the embedding"),
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sglib",
        description="Explainable action prediction through self-supervision on scene graphs.")
    parser.add_argument("--version", action="version", version=f"sglib {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_data_commands(commands)
    _add_reproduce_command(commands)
    for name, (module, help_text) in _HEAVY_COMMANDS.items():
        if argv and argv[0] == name:
            importlib.import_module(module).register_cli(commands)
        else:
            commands.add_parser(name, help=help_text)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one sglib command; returns the exit status (2 for bad input or usage)."""
    try:
        argv = sys.argv[1:] if argv is None else argv
        args = build_parser(argv).parse_args(argv)
    except SystemExit as exit_request:  # --help, --version, usage errors
        return exit_request.code if isinstance(exit_request.code, int) else 0
    try:
        return args.func(args)
    except InputError as error:
        print(f"sglib: error: {error}", file=sys.stderr)
        return 2
