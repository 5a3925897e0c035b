"""The ``sglib`` command line: the subcommands of :mod:`sglib.commands`, one small function each.

To add a command, write ``_cmd_<group>_<name>(args) -> int`` and an ``_add_<name>_command(commands)``
in its group's module and list it in that module's ``ADD``; keep heavy imports inside the command
so ``sglib --help`` stays fast. Options several commands take (--profile, --road-root, --seed) come
from :func:`sglib.options.shared`, and every command builds its config with
:func:`sglib.options.config_from_args`.
Bad input raises :class:`~sglib.core.errors.InputError`; :func:`main` prints it on one line
to stderr and returns 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from sglib import __version__
from sglib.commands import data, results, train
from sglib.core.errors import InputError
from sglib.options import OneLineParser


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="sglib", description="Explainable action prediction through self-supervision on scene graphs."
    )
    parser.add_argument("--version", action="version", version=f"sglib {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (*data.ADD, *results.ADD[:1], *train.ADD, *results.ADD[1:]):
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
