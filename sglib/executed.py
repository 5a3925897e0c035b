"""The committed form of an executed notebook (``sglib reproduce``, docs/design.md).

The canonical run (profile ``paper`` on mini-ROAD) writes each notebook it executed back
into ``notebooks/`` with its outputs, so that the repository reads without running anything.
:func:`deterministic` keeps only what the same code, data and package versions reproduce
byte for byte: no timings, no papermill bookkeeping, no injected-parameters cell, no stderr,
no output that names a path of the machine that ran it, no widget state; so a fresh clone's
``make reproduce`` leaves ``notebooks/`` unchanged.
"""

from __future__ import annotations

import functools
import os
import re
import sys
from pathlib import Path

from sglib.core import atomic, paths

#: The display formats an output keeps (each one present); an output left with none is dropped.
KEPT_FORMATS = ("text/plain", "text/markdown", "text/html", "image/png")
WIDGET = "application/vnd.jupyter.widget-view+json"
#: Text that differs between machines or runs: absolute paths and object addresses.
_MACHINE_PATH = re.compile(r"(?<![\w.~])/(?:tmp|root|home|work|Users|var|private|opt|usr|mnt)/|\bat 0x[0-9a-f]{6,}\b")


@functools.cache
def _machine_strings() -> tuple[str, ...]:
    """The absolute folders of this machine an output must not name (checkout, Python, home)."""
    folders = {str(paths.REPO_ROOT), sys.prefix, sys.base_prefix, os.path.expanduser("~")}
    return tuple(f for f in folders if len(f) > 1)


def _text(value) -> str:
    return "".join(value) if isinstance(value, list) else str(value)


def _machine_specific(output) -> bool:
    """Whether a (text) part of ``output`` names a machine path or an object address."""
    if output.get("output_type") == "stream":
        texts = [_text(output.get("text", ""))]
    elif output.get("output_type") == "error":
        texts = [_text(output.get("traceback", [])), _text(output.get("evalue", ""))]
    else:
        texts = [_text(v) for k, v in output.get("data", {}).items() if k.startswith("text/")]
    return any(_MACHINE_PATH.search(t) or any(s in t for s in _machine_strings()) for t in texts)


def _kept(output):
    """The output as committed, or None when it is dropped (stderr, a widget, machine-specific, no kept format)."""
    if output.get("output_type") == "stream" and output.get("name") == "stderr":
        return None
    if output.get("output_type") in ("display_data", "execute_result"):
        if WIDGET in output.get("data", {}):  # a live widget (a progress bar): its text is a moment of it
            return None
        output["data"] = {k: v for k, v in output.get("data", {}).items() if k in KEPT_FORMATS}
        output["metadata"] = {k: v for k, v in output.get("metadata", {}).items() if k in KEPT_FORMATS}
        if not output["data"]:
            return None
        output.pop("transient", None)
    return None if _machine_specific(output) else output


def deterministic(notebook):
    """``notebook`` (nbformat, changed in place and returned) in its committed form: papermill's
    metadata and injected-parameters cell removed, cell timings removed, stderr and
    machine-specific outputs dropped, only :data:`KEPT_FORMATS` kept, the executed cells
    numbered 1..n. Idempotent; a notebook without outputs is left as it is."""
    meta = notebook.metadata
    meta.pop("papermill", None)
    meta.pop("widgets", None)
    if "language_info" in meta:  # the kernel adds its Python's exact version: keep the name only
        meta["language_info"] = {"name": meta["language_info"].get("name", "python")}
    notebook.cells = [c for c in notebook.cells if "injected-parameters" not in c.metadata.get("tags", [])]
    count = 0
    for cell in notebook.cells:
        cell.metadata.pop("papermill", None)
        cell.metadata.pop("execution", None)
        if cell.cell_type != "code":
            continue
        cell.outputs = [o for o in (_kept(o) for o in cell.outputs) if o is not None]
        if cell.execution_count is not None:
            count += 1
            cell.execution_count = count
        for output in cell.outputs:
            if output.output_type == "execute_result":
                output.execution_count = cell.execution_count
    return notebook


def write_committed(executed: Path, target: Path) -> None:
    """Write the deterministic form of the executed notebook ``executed`` onto ``target``
    (atomically; nbformat's layout, indent 1, as the committed notebooks are)."""
    import nbformat

    notebook = deterministic(nbformat.read(str(executed), as_version=4))
    atomic.write_text(target, nbformat.writes(notebook) + "\n")
