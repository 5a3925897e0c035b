"""What the ``sglib`` commands share: option types (every count checked where argparse parses
it, so ``--batch-size -5`` or ``0`` is one usage line naming the option instead of a traceback
from the DataLoader or a silent fall-back to the profile's default), the options several
commands take (:func:`shared`), the one config of a command (:func:`config_from_args`) and its
results store (:func:`store_for`)."""

from __future__ import annotations

import argparse

from sglib.core.config import PROFILE_NAMES


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line, ``sglib <command>: error: <what>``
    (as every other bad input of sglib, :func:`sglib.cli.main`); ``--help`` shows the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _integer(text: str, least: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{what}, got {value}")
    return value


def count(text: str) -> int:
    """A positive integer (batch sizes, workers, devices, epochs, timeouts)."""
    return _integer(text, 1, "must be a positive integer")


def index(text: str) -> int:
    """A non-negative integer (seeds, positions)."""
    return _integer(text, 0, "must be a non-negative integer")


def shared(
    *names: str, profile_default: str | None = "paper", road_root_required: bool = False, seed_help: str = "seed"
) -> argparse.ArgumentParser:
    """A parent parser (``parents=[...]``) with the shared options among ``names`` ("profile",
    "road-root", "seed", "depth": --depth-backend and --dpt-weights, "devices": --devices and
    --precision, "precision": --precision only (DPT's, data build), "trainer": --accelerator, --devices and
    --precision, "ddp": --strategy and --num-nodes); ``profile_default`` None
    means SGLIB_PROFILE, else paper."""
    from sglib.data.dpt_settings import PRECISIONS
    from sglib.session import ACCELERATORS, DEPTH_BACKENDS, DPT_PRECISION_VARIABLE, WEIGHTS_VARIABLE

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
    if "trainer" in names:
        parser.add_argument(
            "--precision", choices=PRECISIONS, default="32", help="Lightning's precision names (default 32)"
        )
    elif "devices" in names or "precision" in names:
        parser.add_argument(
            "--precision",
            choices=PRECISIONS,
            help=f"DPT's forward, Lightning's precision names (default: {DPT_PRECISION_VARIABLE}, else 32)",
        )
    if "ddp" in names:
        parser.add_argument(
            "--strategy", choices=("auto", "ddp", "ddp_spawn"), default="auto", help="Lightning strategy (default auto)"
        )
        parser.add_argument("--num-nodes", type=count, default=1, metavar="N", help="nodes (default 1)")
    return parser


def config_from_args(args: argparse.Namespace, **overrides):
    """The one config of a command: its --profile, --road-root, --seed, depth and trainer
    options where it has them (:func:`sglib.session.depth_settings`, :func:`sglib.session.trainer_settings`:
    SGLIB_DPT_WEIGHTS and SGLIB_DPT_PRECISION are read here; --precision without --accelerator is DPT's),
    then ``overrides`` (sections of :meth:`sglib.core.config.Config.override`)."""
    from sglib.core.config import profile_config
    from sglib.session import depth_settings, trainer_settings

    if "seed" in args:
        overrides.setdefault("seed", args.seed)
    data = dict(overrides.get("data", {}))
    if getattr(args, "road_root", None):
        data["road_root"] = args.road_root
    if "depth_backend" in args:
        dpt_precision = args.precision if "precision" in args and "accelerator" not in args else None
        road_root = getattr(args, "road_root", None)
        data.update(depth_settings(args.depth_backend, args.dpt_weights, dpt_precision, road_root=road_root))
    if data:
        overrides["data"] = data
    if "precision" in args and "accelerator" in args:
        overrides["trainer"] = {
            **trainer_settings(args.accelerator, args.devices, args.precision),
            **overrides.get("trainer", {}),
        }
    return profile_config(getattr(args, "profile", None), **overrides)


def store_for(config, results: str | None = None, cache=None):
    """The results store of a command, decided once by the guard (``--results DIR``: that folder),
    with the command's ``cache`` (None: the machine's, :meth:`sglib.core.cache.Cache.from_environment`:
    the command line is an entry point); a flat-ground depth is announced here, once
    (:func:`sglib.session.announce_depth`)."""
    from sglib.core.cache import Cache
    from sglib.runs.store.results import ResultsStore
    from sglib.session import announce_depth

    store = ResultsStore.for_config(config, cache or Cache.from_environment(), results)
    announce_depth(store.depth_note)
    return store
