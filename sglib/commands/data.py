"""The data commands: ``sglib data summary``, ``sglib data build`` and ``sglib depth`` (the box RIDs of real ROAD)."""

from __future__ import annotations

import argparse
import json

from sglib import options
from sglib.options import count, index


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
        parents=[options.shared("road-root", road_root_required=True)],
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
        parents=[
            options.shared("profile", "road-root", "seed", "depth", "precision", seed_help="mini-ROAD generator seed")
        ],
    )
    build.set_defaults(func=_cmd_data_build)


def _cmd_data_build(args: argparse.Namespace) -> int:
    """--road-root: build (or find cached) its scene graphs, box RIDs from the cache ``sglib depth`` fills
    (DPT's at --precision); else mini-ROAD."""
    from sglib.core.cache import Cache
    from sglib.data import video
    from sglib.data.dataset import dataset_root, load_sequences
    from sglib.learn.depth_engine import require_rids
    from sglib.synth import ensure_dataset

    if not args.road_root:
        print(ensure_dataset(Cache.from_environment(), args.profile, args.seed))
        return 0
    config = options.config_from_args(args, seed=0)
    cache = Cache.from_environment()
    video.frame_source(dataset_root(config.data, cache))  # no frames: one line naming the folder (notebooks draw them)
    require_rids(config, cache)  # DPT's RIDs missing: `sglib depth` first (no silent DPT pass)
    options.store_for(config, cache=cache)  # announces a flat-ground depth
    dataset = load_sequences(config, cache)
    print(
        f"{dataset.ann.root}: {len(dataset)} windows of {dataset.store.num_frames} frame graphs (dataset {dataset.key})"
    )
    return 0


def _cmd_depth(args: argparse.Namespace) -> int:
    """Box RIDs of every window frame into the depth cache (sglib.learn.depth_engine.fill_cache)."""
    from pytorch_lightning.utilities import rank_zero_only

    from sglib.learn.depth_engine import fill_cache

    config = options.config_from_args(args)
    cache = options.store_for(config).cache  # announces a flat-ground depth
    engine = ("device", "devices", "strategy", "num_nodes", "batch_size", "workers", "progress_every")
    engine = {name: getattr(args, name) for name in engine}
    rank_zero_only(print)(fill_cache(config, cache, precision=config.data.dpt_precision, **engine))
    return 0


def _add_depth_command(commands) -> None:
    parser = commands.add_parser(
        "depth",
        help="box RIDs of every window frame (DPT on one or several devices) into the depth cache, resumable",
        parents=[options.shared("profile", "road-root", "depth", "devices", "ddp")],
    )
    parser.add_argument(
        "--device", choices=("auto", "cpu", "cuda"), default="auto", help="where DPT runs (auto: CUDA where present)"
    )
    parser.add_argument("--batch-size", type=count, default=8, metavar="B", help="frames per DPT forward (default 8)")
    parser.add_argument(
        "--workers",
        type=index,
        default=2,
        metavar="N",
        help="DataLoader workers decoding and preprocessing frames (0: in this process; default 2)",
    )
    parser.add_argument(
        "--progress-every", type=float, default=10.0, metavar="S", help="seconds between progress lines (default 10)"
    )
    parser.set_defaults(func=_cmd_depth)


#: This group's parser builders, in the order ``sglib --help`` lists them.
ADD = (
    _add_data_commands,
    _add_depth_command,
)
