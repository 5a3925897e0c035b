"""Every path sglib reads or writes, in one place.

Paths are relative to the repository root (or the installed package's parent), never to
the working directory, and each can be overridden by an environment variable.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def _env_path(name: str, default: Path) -> Path:
    value = os.environ.get(name)
    return Path(value).expanduser().resolve() if value else default


def cache_dir() -> Path:
    """Generated datasets, depth and graph caches (outside git). Env: SGLIB_CACHE."""
    return _env_path("SGLIB_CACHE", REPO_ROOT / ".cache")


def results_dir() -> Path:
    """Trained runs and tables (paper_results/). Env: SGLIB_RESULTS."""
    return _env_path("SGLIB_RESULTS", REPO_ROOT / "paper_results")


def figures_dir() -> Path:
    """Rendered figures, PNG and PDF. Env: SGLIB_FIGURES."""
    return _env_path("SGLIB_FIGURES", REPO_ROOT / "figures")


def build_dir() -> Path:
    """Executed notebook copies written by ``sglib reproduce``. Env: SGLIB_BUILD."""
    return _env_path("SGLIB_BUILD", REPO_ROOT / "build")


def notebooks_dir() -> Path:
    return REPO_ROOT / "notebooks"
