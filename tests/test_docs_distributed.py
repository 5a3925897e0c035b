"""docs/distributed.md, the real-ROAD guide, runs: each ``bash`` block's commands on the CPU
with the test fixture (road_mini with generated frames and a tiny random DPT), the GPU
options replaced by their CPU equivalents, and the imports of each ``python`` block."""

from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

import numpy as np

from sglib import cli
from sglib.core.cache import Cache
from sglib.core.config import profile_config
from sglib.data.dataset import load_annotations
from sglib.data.windows import make_windows
from test_depth import offline, save_tiny_dpt, write_jpg  # noqa: F401 (fixture)

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "distributed.md"
#: On the CPU: the GPU options' CPU equivalents, one process, the smoke profile's epochs.
ON_THE_CPU = (
    (r"--device cuda", "--device cpu"),
    (r"--accelerator gpu", "--accelerator cpu"),
    (r"--precision 16-mixed", "--precision bf16-mixed"),
    (r"--devices \d+", "--devices 1"),
    (r"--strategy ddp", "--strategy auto"),
    (r"--workers \d+", "--workers 2"),
)


def blocks(language: str) -> list[str]:
    text = GUIDE.read_text()
    return re.findall(rf"^```{language}\n(.*?)^```$", text, flags=re.S | re.M)


def test_every_block_names_its_kind():
    fences = re.findall(r"^```(\S*)$", GUIDE.read_text(), flags=re.M)
    openings = fences[::2]
    assert set(openings) <= {"bash", "text", "python"} and len(fences) % 2 == 0, openings


def test_the_bash_blocks_run_on_the_cpu(road_copy, tmp_path, monkeypatch, offline, capsys):
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SGLIB_RESULTS", str(tmp_path / "results"))
    monkeypatch.setenv("SGLIB_FIGURES", str(tmp_path / "figures"))
    monkeypatch.setenv("SGLIB_BUILD", str(tmp_path / "build"))
    monkeypatch.setenv("SGLIB_WORKERS", "1")
    monkeypatch.delenv("SGLIB_DPT_WEIGHTS", raising=False)
    ann, _ = load_annotations(
        profile_config("smoke", data={"road_root": str(road_copy)}).data, Cache(tmp_path / "cache")
    )
    for i, r in enumerate(np.unique(make_windows(ann).rows)):
        write_jpg(ann.image_path(r), 24, 32, seed=i)
    weights = save_tiny_dpt(tmp_path / "dpt-large")
    commands = [line for block in blocks("bash") for line in block.splitlines() if line.strip()]
    assert {shlex.split(c.split("sglib ", 1)[1])[0] for c in commands} == {"depth", "data", "reproduce", "train"}
    for command in commands:
        for pattern, cpu in ON_THE_CPU:
            command = re.sub(pattern, cpu, command)
        argv = shlex.split(command.replace("~/road", str(road_copy)).replace("~/weights/dpt-large", str(weights)))
        variables = {}
        while "=" in argv[0]:  # VARIABLE=value before the command (SGLIB_DPT_PRECISION): for it only
            name, value = argv.pop(0).split("=", 1)
            variables[name] = "bf16-mixed" if value == "16-mixed" else value
        assert argv[0] == "sglib"
        argv = [*argv[1:], "--profile", "smoke", *(["--only", "02"] if argv[1] == "reproduce" else [])]
        with monkeypatch.context() as patch:
            for name, value in variables.items():
                patch.setenv(name, value)
            assert cli.main(argv) == 0, (command, capsys.readouterr().err[-2000:])
    assert "FLAT-GROUND" not in capsys.readouterr().err  # the weights reached every command


def test_the_python_blocks_import_what_they_name():
    python = blocks("python")
    assert python
    for block in python:
        for node in ast.walk(ast.parse(block)):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                exec(compile(ast.Module([node], []), "<docs/distributed.md>", "exec"), {})
