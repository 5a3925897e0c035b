"""paper_results/<run>/: what one training run leaves behind (DESIGN.md, Results layout).

A run folder holds ``config.json`` (with the cache key), ``predictions.npz``,
``embeddings.npz``, ``attention.npz``, ``model.ckpt``, ``environment.json``, CSV logs,
and ``metrics.json``. Every file is written atomically and ``metrics.json`` is written
last: it marks the run complete, so an interrupted run is never trusted as a cache hit.
"""

from __future__ import annotations

import json
import platform
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np

from sglib.core import paths
from sglib.core.atomic import atomic_path, write_json
from sglib.core.config import MODES, Config
from sglib.core.errors import InputError

MARKER = "metrics.json"
PACKAGES = ("torch", "torch-geometric", "pytorch-lightning", "numpy", "umap-learn", "matplotlib", "sglib")


def run_dir(name: str) -> Path:
    return paths.results_dir() / name


def run_name(base: str, config: Config) -> str:
    """Run folder name: ``base`` for seed 0, ``base-seedN`` otherwise."""
    return base if config.seed == 0 else f"{base}-seed{config.seed}"


def run_names(config: Config) -> dict[str, str]:
    """Names of the pretraining run and the four downstream runs of a config's seed."""
    return {"pretrain": run_name("pretrain", config), **{mode: run_name(mode, config) for mode in MODES}}


def require_runs(config: Config) -> dict[str, str]:
    """The run names of ``config``, checked complete (figure notebooks never train)."""
    names = run_names(config)
    missing = [n for n in names.values() if not (run_dir(n) / MARKER).is_file()]
    if missing:
        raise InputError(f"{run_dir(missing[0]).parent}: missing run(s) {', '.join(missing)}; run notebooks 04-05 first")
    return names


def is_complete(name: str, key: str) -> bool:
    """True when run ``name`` finished with the cache ``key`` (same data, config and seed)."""
    folder = run_dir(name)
    try:
        config = json.loads((folder / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return config.get("key") == key and (folder / MARKER).is_file()


def start_run(name: str, key: str, config: dict) -> Path:
    """Invalidate any previous run ``name`` (marker first) and write its new config."""
    folder = run_dir(name)
    (folder / MARKER).unlink(missing_ok=True)
    for stale in ("logs",):
        shutil.rmtree(folder / stale, ignore_errors=True)
    write_json(folder / "config.json", {"key": key, **config})
    return folder


def save_arrays(path: Path, **arrays) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez_compressed(handle, **arrays)


def load_arrays(name: str, file: str) -> dict[str, np.ndarray]:
    with np.load(run_dir(name) / file, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def load_config(name: str) -> dict:
    return json.loads((run_dir(name) / "config.json").read_text())


def load_metrics(name: str) -> dict:
    return json.loads((run_dir(name) / MARKER).read_text())


def finish_run(folder: Path, metrics: dict, seed: int) -> None:
    write_json(folder / "environment.json", environment(seed))
    write_json(folder / MARKER, metrics)


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=paths.REPO_ROOT, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def environment(seed: int) -> dict:
    versions = {}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": versions,
        "seed": seed,
        "git_commit": git_commit(),
    }
