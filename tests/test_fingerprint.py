"""Code fingerprints (sglib.core.fingerprint): what a run's key says about the code it can execute."""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

from sglib.core import fingerprint
from sglib.core.fingerprint import CODE_STAGES, code_fingerprint, code_text, import_closure

PACKAGE = Path(fingerprint.__file__).resolve().parents[1]


def test_code_text_ignores_comments_docstrings_and_blank_lines_only():
    source = (
        b'"""Module docstring."""\nimport os  # why\n\n\ndef f(x):\n    """Doc \xc3\xa9."""\n    return x + 1  # add\n'
    )
    same = b'"""Another text, on\ntwo lines."""\nimport os\n\ndef f(x):\n    return x + 1\n'
    other = b"import os\n\ndef f(x):\n    return x + 2\n"
    assert code_text(source) == code_text(same) == b"import os\ndef f(x):\n    return x + 1"
    assert code_text(other) != code_text(source)
    assert code_text(b'x = "# not a comment"\n') == b'x = "# not a comment"'


@pytest.fixture
def package(tmp_path):
    """A copy of the sglib sources, to edit."""
    copy = tmp_path / "sglib"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_a_key_follows_the_code_a_run_can_execute(package):
    before = {kind: code_fingerprint(kind, package) for kind in CODE_STAGES}
    _edit(package / "data" / "dataset.py", '"""', '"""Reworded. ')  # the module docstring
    (package / "data" / "engine.py").write_text("def run():\n    return 1\n")  # imported by nothing
    with open(package / "learn" / "depth_engine.py", "a") as handle:  # imported by no training module
        handle.write("\nUNUSED_BY_TRAINING = 1\n")
    assert {kind: code_fingerprint(kind, package) for kind in CODE_STAGES} == before
    _edit(
        package / "data" / "dataset.py",
        "\ndef ",
        "\ndef _engine():\n    from sglib.data import engine\n    return engine\n\n\ndef ",
    )
    after = code_fingerprint("pretrain", package)
    assert after != before["pretrain"] and code_fingerprint("mini_road", package) == before["mini_road"]
    _edit(package / "data" / "engine.py", "return 1", "return 2")  # now in the closure
    assert code_fingerprint("pretrain", package) != after
    with open(package / "synth" / "world.py", "a") as handle:
        handle.write("\nX = 0\n")
    assert code_fingerprint("mini_road", package) != before["mini_road"]


def test_every_stage_module_training_imports_is_in_the_closure():
    closure = set(import_closure("pretrain"))
    execution = PACKAGE / "runs" / "execution"
    for path in execution.glob("*.py"):
        module = f"sglib.runs.execution.{path.stem}"
        for name in fingerprint._imported_modules(ast.parse(path.read_bytes()), module, False):
            found = fingerprint._module_file(PACKAGE, name)
            if found and any(PACKAGE / stage in found.parents for stage in CODE_STAGES["pretrain"]):
                assert found in closure, f"{path.name} imports {name}, which no run key covers"
