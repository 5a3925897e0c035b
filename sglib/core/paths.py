"""Every path sglib reads or writes, in one place.

Paths are relative to the repository root (or the installed package's parent), never to
the working directory, and each can be overridden by an environment variable.
"""

from __future__ import annotations

import os
from pathlib import Path

from sglib.core.errors import InputError

REPO_ROOT = Path(__file__).resolve().parents[2]


def _env_path(name: str, default: Path) -> Path:
    value = os.environ.get(name)
    return Path(value).expanduser().resolve() if value else default


def cache_dir() -> Path:
    """Generated datasets, depth and graph caches (outside git). Env: SGLIB_CACHE."""
    return _env_path("SGLIB_CACHE", REPO_ROOT / ".cache")


#: The one run whose outputs are committed: profile ``paper`` on the embedded mini-ROAD.
CANONICAL_PROFILE = "paper"
_CANONICAL = {"SGLIB_RESULTS": "paper_results", "SGLIB_FIGURES": "figures"}


class OutputGuardError(InputError):
    """A non-canonical run tried to write into the committed paper_results/ or figures/."""


def _output_dir(env: str, kind: str, label: str | None) -> Path:
    """The guard: where outputs of the run labelled ``label`` go (None for the canonical run, else
    its build label: :func:`sglib.runs.store.results.output_label`). Only the
    canonical run may resolve to the committed folder; any other goes under build/<label>/<kind>
    unless the environment names a folder, and a folder inside the committed one is refused."""
    committed = REPO_ROOT / _CANONICAL[env]
    if os.environ.get(env):
        folder = _env_path(env, committed)
    else:
        folder = committed if label is None else build_dir() / label / kind
    if label is not None and (folder == committed or committed in folder.parents):
        raise OutputGuardError(
            f"{folder}: only the canonical run (profile paper on mini-ROAD) may write here, not {label!r}"
        )
    return folder


def committed_results_dir() -> Path:
    """paper_results/ of the checkout: the results only the canonical run writes."""
    return REPO_ROOT / _CANONICAL["SGLIB_RESULTS"]


def results_dir(label: str | None) -> Path:
    """Trained runs and tables of the run labelled ``label``: paper_results/ for the canonical run
    (None), else build/<label>/results. Env: SGLIB_RESULTS. Entry points hold it as a
    :class:`sglib.runs.store.results.ResultsStore`."""
    return _output_dir("SGLIB_RESULTS", "results", label)


def figures_dir(label: str | None) -> Path:
    """Rendered figures, PNG and PDF: figures/ (None or ``paper``: the canonical run) or
    build/<label>/figures. Env: SGLIB_FIGURES."""
    return _output_dir("SGLIB_FIGURES", "figures", None if label == CANONICAL_PROFILE else label)


def build_dir() -> Path:
    """Executed notebook copies written by ``sglib reproduce``. Env: SGLIB_BUILD."""
    return _env_path("SGLIB_BUILD", REPO_ROOT / "build")


def notebooks_dir() -> Path:
    return REPO_ROOT / "notebooks"
