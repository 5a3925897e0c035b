"""The committed form of an executed notebook (sglib.executed), and that only the canonical
run writes it into notebooks/."""

from __future__ import annotations

import base64
import copy

import nbformat

from sglib import executed, reproduce
from sglib.runs.store.results import ResultsStore
from test_reproduce import _notebook, notebook_dir  # noqa: F401 (fixture)

PNG = base64.b64encode(b"\x89PNG\r\n\x1a\n fake").decode()


def _executed(start="2024-01-01T00:00:00", duration=1.5):
    """A notebook as papermill leaves it: timings, an injected-parameters cell, stderr, a
    machine path, a widget, a PNG and a Markdown display."""
    v4 = nbformat.v4
    nb = v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
        "language_info": {"name": "python", "version": "3.11.9"},
        "widgets": {"state": {}},
        "papermill": {
            "start_time": start,
            "end_time": start,
            "duration": duration,
            "parameters": {"PROFILE": "paper"},
            "input_path": "/tmp/xyz/in.ipynb",
            "output_path": "/tmp/xyz/out.ipynb",
        },
    }
    timing = {
        "papermill": {
            "start_time": start,
            "end_time": start,
            "duration": duration,
            "status": "completed",
            "exception": False,
        },
        "execution": {"iopub.status.busy": start, "shell.execute_reply": start},
    }
    cells = [
        v4.new_markdown_cell("# Title", id="md"),
        v4.new_code_cell("PROFILE = None", id="params", execution_count=1, metadata={"tags": ["parameters"], **timing}),
        v4.new_code_cell(
            'PROFILE = "paper"', id="injected", execution_count=2, metadata={"tags": ["injected-parameters"], **timing}
        ),
        v4.new_code_cell(
            "work()",
            id="work",
            execution_count=3,
            metadata=dict(timing),
            outputs=[
                v4.new_output("stream", name="stdout", text="trained 5 runs\n"),
                v4.new_output("stream", name="stderr", text="progress 100%\n"),
                v4.new_output("stream", name="stdout", text="wrote /tmp/xyz/file.py\n"),
                v4.new_output(
                    "display_data", data={"image/png": PNG, "text/plain": "<Figure size 640x480 with 1 Axes>"}
                ),
                v4.new_output(
                    "display_data",
                    data={"application/vnd.jupyter.widget-view+json": {"model_id": "abc"}, "text/plain": "HBox()"},
                ),
                v4.new_output(
                    "display_data",
                    data={
                        "text/markdown": "| a |\n|---|\n| 1 |",
                        "text/plain": "<IPython.core.display.Markdown object>",
                    },
                ),
                v4.new_output("execute_result", execution_count=3, data={"text/plain": "0.75"}),
            ],
        ),
    ]
    nb.cells = cells
    return nb


def test_deterministic_keeps_exactly_the_reproducible_outputs():
    nb = executed.deterministic(_executed())
    assert [c.id for c in nb.cells] == ["md", "params", "work"]
    assert nb.metadata == {
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
        "language_info": {"name": "python"},
    }
    assert all("papermill" not in c.metadata and "execution" not in c.metadata for c in nb.cells)
    assert nb.cells[1].metadata == {"tags": ["parameters"]} and nb.cells[1].source == "PROFILE = None"
    assert [c.execution_count for c in nb.cells[1:]] == [1, 2]
    outputs = nb.cells[2].outputs
    assert [(o.output_type, sorted(o.get("data", {})) or o.text) for o in outputs] == [
        ("stream", "trained 5 runs\n"),
        ("display_data", ["image/png", "text/plain"]),
        ("display_data", ["text/markdown", "text/plain"]),
        ("execute_result", ["text/plain"]),
    ]
    assert outputs[1].data["image/png"] == PNG and outputs[3].execution_count == 2
    nbformat.validate(nb)


def test_deterministic_is_idempotent_and_ignores_timings():
    once = nbformat.writes(executed.deterministic(_executed()))
    assert nbformat.writes(executed.deterministic(nbformat.reads(once, as_version=4))) == once
    other = nbformat.writes(executed.deterministic(_executed(start="2025-06-30T12:34:56", duration=99.0)))
    assert other == once


def test_committed_notebooks_are_in_deterministic_form():
    """Each committed notebook (with outputs or without) is a fixed point of the committed form."""
    for notebook in reproduce.notebooks():
        nb = nbformat.read(str(notebook), as_version=4)
        assert executed.deterministic(copy.deepcopy(nb)) == nb, notebook.name
        # nbval --nbval-lax compares only such cells: the paper outputs must never be compared to a smoke run's
        assert not any("NBVAL_CHECK_OUTPUT" in c.source for c in nb.cells), notebook.name


def test_only_the_canonical_run_writes_into_notebooks(notebook_dir, tmp_path, monkeypatch):
    _notebook(notebook_dir / "01_step.ipynb", "import sys\nprint('hello')\nprint('noise', file=sys.stderr)\n6 * 7")
    before = {p.name: p.read_bytes() for p in notebook_dir.iterdir()}
    reproduce.run("smoke", log=lambda _: None)
    assert {p.name: p.read_bytes() for p in notebook_dir.iterdir()} == before
    assert (tmp_path / "build" / "notebooks" / "smoke" / "01_step.ipynb").is_file()

    monkeypatch.setattr(ResultsStore, "committed", property(lambda self: True))
    reproduce.run("smoke", log=lambda _: None)
    first = (notebook_dir / "01_step.ipynb").read_text()
    cells = nbformat.reads(first, as_version=4).cells
    assert len(cells) == 2 and cells[0].source.startswith("PROFILE = None")
    assert [(o.output_type, o.get("text") or o.data["text/plain"]) for o in cells[1].outputs] == [
        ("stream", "hello\n"),
        ("execute_result", "42"),
    ]
    reproduce.run("smoke", log=lambda _: None)
    assert (notebook_dir / "01_step.ipynb").read_text() == first
