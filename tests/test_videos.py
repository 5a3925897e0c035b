"""Real ROAD as its users hold it, ``videos/<video>.mp4`` and no ``rgb-images/`` (docs/road_format.md,
"Frames from videos"): ``sglib depth``, ``sglib data build`` and ``sglib reproduce --only 01 02`` end to
end on road_mini's videos with a tiny random DPT; ``data build --precision`` reads the shards of that
precision, and a build never runs DPT silently."""

from __future__ import annotations

import json

import pytest

from sglib import cli
from sglib.core.errors import InputError
from sglib.data import rids
from sglib.data.depth import DptDepth
from sglib.session import depth_settings
from test_depth import offline, tiny_dpt  # noqa: F401 (fixtures)
from test_depth_engine import depth_args, road, road_videos, with_boxes  # noqa: F401 (fixtures)


def build_args(root, weights, *extra) -> list[str]:
    return ["data", "build", "--profile", "smoke", "--road-root", str(root), "--dpt-weights", str(weights), *extra]


def test_depth_build_and_reproduce_run_from_videos(road_videos, tiny_dpt, offline, tmp_path, capsys, monkeypatch):
    root, ann, rows, decoded = road_videos
    for variable in ("SGLIB_RESULTS", "SGLIB_FIGURES", "SGLIB_BUILD"):
        monkeypatch.setenv(variable, str(tmp_path / variable.lower()))
    assert cli.main(depth_args(root, tiny_dpt, "--workers", "2")) == 0
    with monkeypatch.context() as patch:  # the build reads the shards `sglib depth` wrote
        patch.setattr(DptDepth, "shard_rids", lambda self, ann, shards: pytest.fail("DPT ran again"))
        assert cli.main(build_args(root, tiny_dpt)) == 0
    assert "windows of" in capsys.readouterr().out
    reproduce = ["reproduce", "--profile", "smoke", "--road-root", str(root), "--dpt-weights", str(tiny_dpt)]
    assert cli.main([*reproduce, "--only", "01", "02"]) == 0
    figures = tmp_path / "sglib_figures"
    assert {"01_depth_examples.png", "02_scene_graph.png"} <= {p.name for p in figures.iterdir()}
    executed = json.loads(next((tmp_path / "sglib_build").rglob("01_data_and_depth.ipynb")).read_text())
    errors = [o for c in executed["cells"] for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert errors == [] and not (root / "rgb-images").exists()  # frames decoded, nothing extracted to disk


def test_data_build_precision_reads_the_shards_of_that_precision(
    road_videos, cache, tiny_dpt, offline, capsys, monkeypatch
):
    root, ann, rows, _ = road_videos
    assert cli.main(build_args(root, tiny_dpt, "--precision", "bf16-mixed")) == 2
    err = capsys.readouterr().err.strip()
    assert f"`sglib depth --road-root {root} --profile smoke --dpt-weights {tiny_dpt} --precision bf16-mixed`" in err
    assert "(dpt/bf16-mixed)" in err and "\n" not in err
    assert cli.main(depth_args(root, tiny_dpt, "--precision", "bf16-mixed")) == 0
    monkeypatch.setattr(DptDepth, "shard_rids", lambda self, ann, shards: pytest.fail("DPT ran in the build"))
    assert cli.main(build_args(root, tiny_dpt)) == 2  # fp32 asked for, only bf16 shards: stop, no fp32 pass
    assert f"--dpt-weights {tiny_dpt}` first" in capsys.readouterr().err
    capsys.readouterr()
    assert cli.main(build_args(root, tiny_dpt, "--precision", "bf16-mixed")) == 0
    built = capsys.readouterr().out
    mixed = DptDepth(tiny_dpt, precision="bf16-mixed")
    rid, done = rids.read_shards(rids.rid_cache_dir(ann, mixed, cache), ann, "dpt/bf16-mixed")
    assert done[with_boxes(ann, rows)].all() and "windows of" in built
    monkeypatch.setenv("SGLIB_DPT_PRECISION", "bf16-mixed")  # what reproduce's notebooks read (session.setup)
    assert depth_settings(road_root=str(root))["dpt_precision"] == "bf16-mixed"
    assert cli.main(build_args(root, tiny_dpt)) == 0 and capsys.readouterr().out == built  # the same dataset
    monkeypatch.setenv("SGLIB_DPT_PRECISION", "16")
    with pytest.raises(InputError, match="SGLIB_DPT_PRECISION: unknown precision '16'"):
        depth_settings()


@pytest.mark.parametrize(
    "command",
    [["data", "build"], ["train", "pretrain"], ["sweep", "--trials", "1"], ["reproduce", "--only", "01"], ["verify"]],
)
def test_no_command_runs_dpt_silently(command, road, tiny_dpt, offline, tmp_path, capsys, monkeypatch):
    """No silent DPT pass from rgb-images/ either: building, training, sweeping or reproducing stops naming
    the command that runs DPT (on its devices, with progress)."""
    root, _, _ = road
    for variable in ("SGLIB_RESULTS", "SGLIB_FIGURES", "SGLIB_BUILD"):
        monkeypatch.setenv(variable, str(tmp_path / variable.lower()))
    monkeypatch.setattr(DptDepth, "shard_rids", lambda self, ann, shards: pytest.fail("DPT ran silently"))
    where = ["--profile", "smoke", "--road-root", str(root), "--dpt-weights", str(tiny_dpt)]
    assert cli.main([*command, *where]) == 2
    err = capsys.readouterr().err.strip()
    assert f"sglib depth --road-root {root} --profile smoke --dpt-weights {tiny_dpt}`" in err and "\n" not in err
