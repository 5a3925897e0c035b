"""The command line's shared options (one parent parser), its one config builder and figure saving."""

import argparse

import matplotlib

matplotlib.use("agg")
import matplotlib.pyplot as plt
import pytest

from sglib import cli, options
from sglib.core.errors import InputError
from sglib.report import figures

#: The shared options each subcommand takes, and the least argv it needs besides them.
DEPTH, TRAINER, DDP = (
    {"--depth-backend", "--dpt-weights"},
    {"--accelerator", "--devices", "--precision"},
    {"--strategy", "--num-nodes"},
)
SHARED = {
    ("data", "summary"): ({"--road-root"}, ["--road-root", "/data/road"]),
    ("data", "build"): ({"--profile", "--road-root", "--seed", *DEPTH, "--precision"}, []),
    ("depth",): ({"--profile", "--road-root", *DEPTH, "--devices", "--precision", *DDP}, []),
    ("reproduce",): ({"--profile", "--road-root", *DEPTH, *TRAINER}, []),
    ("train", "pretrain"): ({"--profile", "--road-root", *DEPTH, *TRAINER, *DDP}, []),
    ("sweep",): ({"--profile", "--road-root", "--seed", *DEPTH, *TRAINER}, []),
    ("retrieve",): ({"--profile", "--road-root"}, ["--query", "0"]),
    ("status",): ({"--profile", "--road-root", *DEPTH}, []),
    ("verify",): ({"--profile", "--road-root", *DEPTH, *TRAINER}, []),
}
GIVEN = {
    "--profile": ("profile", "smoke"),
    "--road-root": ("road_root", "/data/road"),
    "--seed": ("seed", "3"),
    "--depth-backend": ("depth_backend", "ground"),
    "--dpt-weights": ("dpt_weights", "/weights"),
    "--accelerator": ("accelerator", "auto"),
    "--devices": ("devices", "2"),
    "--precision": ("precision", "bf16-mixed"),
    "--strategy": ("strategy", "ddp"),
    "--num-nodes": ("num_nodes", "2"),
}


def _leaves(parser, prefix=()):
    """(command words, parser) of every subcommand."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    if sub is None:
        yield prefix, parser
        return
    for name, child in sub.choices.items():
        yield from _leaves(child, (*prefix, name))


def test_every_subcommand_takes_the_shared_options_from_the_parent():
    taken, helps = {}, {}
    for words, parser in _leaves(cli.build_parser()):
        actions = {a.option_strings[0]: a for a in parser._actions if a.option_strings and a.option_strings[0] in GIVEN}
        if actions:
            taken[words] = set(actions)
        for flag, action in actions.items():
            helps.setdefault((flag, action.required, action.default), set()).add(action.help)
    assert taken == {words: flags for words, (flags, _) in SHARED.items()}
    # one definition each: the same help wherever the option has the same default
    assert all(len(texts) == 1 for key, texts in helps.items() if key[0] != "--seed"), helps
    parser = cli.build_parser()
    for words, (flags, argv) in SHARED.items():
        defaults = vars(parser.parse_args([*words, *argv]))
        assert defaults.get("profile", "none") == (
            "none" if "--profile" not in flags else None if words == ("retrieve",) else "paper"
        )
        assert defaults.get("seed", 0) == 0
        given = vars(parser.parse_args([*words, *argv, *(x for f in sorted(flags) for x in (f, GIVEN[f][1]))]))
        assert {GIVEN[f][0]: str(given[GIVEN[f][0]]) for f in flags} == {GIVEN[f][0]: GIVEN[f][1] for f in flags}


def test_one_config_builder(monkeypatch, cache):
    parser = cli.build_parser()
    config = options.config_from_args(
        parser.parse_args(["sweep", "--profile", "smoke", "--road-root", "/r", "--seed", "3"])
    )
    assert (config.profile, config.data.road_root, config.seed) == ("smoke", "/r", 3)
    monkeypatch.setenv("SGLIB_PROFILE", "smoke")
    assert options.config_from_args(parser.parse_args(["retrieve", "--query", "0"])).profile == "smoke"  # as before
    assert (
        options.config_from_args(parser.parse_args(["status"])).profile == "paper"
    )  # --profile defaults to paper here
    seen = {}
    monkeypatch.setattr(
        "sglib.verify.verify", lambda committed, config, **options: seen.update(config=config, **options) or 0
    )
    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))
    assert cli.main(["verify", "--profile", "smoke", "--road-root", "/r"]) == 0
    assert seen["cache"].root == cache.root  # the command line passes the environment's cache down
    assert (seen["config"].profile, seen["config"].data.road_root) == ("smoke", "/r")
    assert seen["exact"] is False and seen["json_path"] is None  # --exact and --json reach verify


def test_depth_and_trainer_options_reach_the_config(monkeypatch, capsys):
    """--dpt-weights, else SGLIB_DPT_WEIGHTS (read by the config builder); --accelerator, --devices
    and --precision; defaults leave the config as it was; no GPU where one is asked for: one line."""
    from sglib.core.config import profile_config

    parser = cli.build_parser()
    monkeypatch.delenv("SGLIB_DPT_WEIGHTS", raising=False)
    assert options.config_from_args(parser.parse_args(["sweep", "--profile", "smoke"])) == profile_config("smoke")
    monkeypatch.setenv("SGLIB_DPT_WEIGHTS", "/env/weights")
    config = options.config_from_args(
        parser.parse_args(["verify", "--depth-backend", "dpt", "--precision", "bf16-mixed"])
    )
    assert (config.data.depth_backend, config.data.dpt_weights, config.trainer.precision) == (
        "dpt",
        "/env/weights",
        "bf16-mixed",
    )
    given = options.config_from_args(parser.parse_args(["verify", "--dpt-weights", "/given"]))
    assert given.data.dpt_weights == "/given"
    import torch

    if not torch.cuda.is_available():
        assert cli.main(["sweep", "--profile", "smoke", "--accelerator", "gpu"]) == 2
        err = capsys.readouterr().err
        assert "finds 0 CUDA GPU(s)" in err and len(err.strip().splitlines()) == 1
    assert cli.main(["verify", "--profile", "smoke", "--precision", "16-mixed"]) == 2
    assert "16-mixed needs a GPU" in capsys.readouterr().err


def test_save_to_a_path_checks_the_format(tmp_path, cache, monkeypatch):
    from sglib.core.config import profile_config
    from sglib.runs.store.results import ResultsStore

    monkeypatch.setenv("SGLIB_FIGURES", str(tmp_path / "figures"))
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    store = ResultsStore.for_config(profile_config("smoke"), cache)
    fig = plt.figure()
    try:
        assert figures.save(store, fig, "x") == [tmp_path / "figures" / "x.png", tmp_path / "figures" / "x.pdf"]
        assert figures.save_as(fig, tmp_path / "a.SVG") == tmp_path / "a.SVG" and (tmp_path / "a.SVG").stat().st_size
        with pytest.raises(InputError, match="unsupported figure format 'gif'"):
            figures.save_as(fig, tmp_path / "a.gif")
        assert not (tmp_path / "a.gif").exists()
    finally:
        plt.close(fig)


def test_status_of_a_road_root_reads_its_own_results(road_copy, tmp_path, monkeypatch, capsys):
    import json

    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SGLIB_RESULTS", raising=False)
    args = ["status", "--profile", "smoke", "--road-root", str(road_copy), "--depth-backend", "ground", "--json"]
    assert cli.main(args) == 0
    assert json.loads(capsys.readouterr().out)["results"].endswith("build/road-smoke-ground/results")


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["train", "pretrain", "--profile", "smoke", "--batch-size", "-5"],
            "argument --batch-size: must be a positive integer, got -5",
        ),
        (
            ["train", "pretrain", "--profile", "smoke", "--batch-size", "0"],
            "argument --batch-size: must be a positive integer, got 0",
        ),
        (["depth", "--workers", "two"], "argument --workers: must be a non-negative integer, got 'two'"),
        (["retrieve", "--query", "-1"], "argument --query: must be a non-negative integer, got -1"),
    ],
)
def test_a_bad_count_is_one_usage_line_naming_the_option(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
