"""paper_results/<run>/: what one training run leaves behind (docs/design.md, Results layout).

A run folder holds ``config.json`` (with the cache key), ``predictions.npz``,
``embeddings.npz``, ``attention.npz``, ``model.ckpt``, ``environment.json``, CSV logs,
and ``metrics.json``. Every file is written atomically and ``metrics.json`` is written
last: it marks the run complete, so an interrupted run is never trusted as a cache hit.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np

from sglib.core import paths
from sglib.core.atomic import atomic_path, write_json
from sglib.core.config import MODES, Config, DataConfig, section_from_dict
from sglib.core.errors import InputError
from sglib.core.fingerprint import CODE_STAGES

MARKER = "metrics.json"
PACKAGES = ("torch", "torch-geometric", "pytorch-lightning", "numpy", "umap-learn", "matplotlib", "sglib")


STAGING = ".staging-"
TRASH = ".trash-"


def run_dir(name: str, config=None) -> Path:
    """The folder of run ``name``: under the results folder of ``config`` (a Config or its
    dict; the guard of :func:`sglib.core.paths.results_dir`), else of the routed run."""
    return paths.results_dir(config) / name


def _token() -> str:
    """One id per training, shared with DDP workers (they inherit the environment)."""
    return os.environ.setdefault("SGLIB_RUN_TOKEN", str(os.getpid()))


def staging_dir(name: str, config=None) -> Path:
    """Where a (re)training of ``name`` writes until :func:`finish_run` swaps it in."""
    final = run_dir(name, config)
    return final.with_name(f"{final.name}{STAGING}{_token()}")


def final_dir(folder: Path) -> Path:
    """The run folder a staging folder becomes (``folder`` itself when it is no staging folder)."""
    return folder.with_name(folder.name.split(STAGING)[0]) if STAGING in folder.name else folder


def _pid_alive(pid: str) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


def _clear_leftovers(final: Path) -> None:
    """Staging and trash folders of ``final`` left by dead processes."""
    if not final.parent.is_dir():
        return
    for marker in (STAGING, TRASH):
        for old in final.parent.glob(f"{final.name}{marker}*"):
            if old.name != f"{final.name}{marker}{_token()}" and not _pid_alive(old.name.rsplit("-", 1)[-1]):
                shutil.rmtree(old, ignore_errors=True)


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


def is_complete(name: str, key: str, config=None) -> bool:
    """True when run ``name`` finished with the cache ``key`` (same data, config, seed and code)."""
    folder = run_dir(name, config)
    try:
        config = json.loads((folder / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return config.get("key") == key and (folder / MARKER).is_file()


def uncommitted_code() -> list[str]:
    """The sources runs depend on (the stages of :data:`sglib.core.fingerprint.CODE_STAGES`)
    that differ from the checkout's last commit, as ``git status`` lists them; none outside
    a git checkout."""
    stages = sorted({stage for stages in CODE_STAGES.values() for stage in stages})
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--", *(f"sglib/{s}" for s in stages)],
                             cwd=paths.REPO_ROOT, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return []
    return [line[3:] for line in out.stdout.splitlines()] if out.returncode == 0 else []


def start_run(name: str, key: str, config: dict, inputs: dict | None = None) -> Path:
    """A fresh staging folder for run ``name`` holding its config (with the cache ``key``
    and the key's ``inputs``, what ``sglib status`` re-checks); the previous run stays
    untouched until :func:`finish_run` replaces it. Routes this process to ``config``'s outputs.

    The committed results come from committed code only: a run into them while the code it
    depends on has uncommitted changes is refused (:func:`uncommitted_code`)."""
    paths.route_outputs(config)
    final = run_dir(name, config)
    if paths.committed_results_dir() in final.parents and (changed := uncommitted_code()):
        raise paths.OutputGuardError(f"{final}: the committed results are trained from committed code only; "
                                     f"{', '.join(changed[:3])}{' ...' if len(changed) > 3 else ''} changed: commit first, "
                                     "or set SGLIB_RESULTS")
    _clear_leftovers(final)
    folder = staging_dir(name, config)
    shutil.rmtree(folder, ignore_errors=True)
    write_json(folder / "config.json", {"key": key, **config, **({"key_inputs": inputs} if inputs else {})})
    return folder


def save_arrays(path: Path, **arrays) -> None:
    """A compressed .npz, byte-reproducible: fixed member timestamps (np.savez stamps now),
    so a retraining with the same results writes the same bytes (``sglib verify``)."""
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for key, value in arrays.items():
                info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                with archive.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def load_arrays(name: str, file: str) -> dict[str, np.ndarray]:
    with np.load(run_dir(name) / file, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def load_config(name: str, config=None) -> dict:
    return json.loads((run_dir(name, config) / "config.json").read_text())


def load_data_config(name: str) -> DataConfig:
    """The data config a saved run was trained with."""
    return section_from_dict(DataConfig, load_config(name)["data"])


def load_metrics(name: str) -> dict:
    return json.loads((run_dir(name) / MARKER).read_text())


def finish_run(folder: Path, metrics: dict, seed: int) -> Path:
    """Write the environment and the marker, then swap the staging folder in by rename
    (old run -> trash name, staging -> final, trash deleted); returns the run folder."""
    write_json(folder / "environment.json", environment(seed))
    write_json(folder / MARKER, metrics)
    final = final_dir(folder)
    if final == folder:
        return folder
    trash = final.with_name(f"{final.name}{TRASH}{_token()}")
    shutil.rmtree(trash, ignore_errors=True)
    if final.exists():
        os.rename(final, trash)
    os.rename(folder, final)
    shutil.rmtree(trash, ignore_errors=True)
    return final


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=paths.REPO_ROOT, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def cpu_kind() -> dict:
    """The CPU model and the instruction set torch dispatches its kernels to: runs are
    bit-identical only on one kind (README, Determinism)."""
    import torch

    model = platform.processor() or platform.machine()
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"model": model, "torch_capability": torch.backends.cpu.get_cpu_capability()}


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
        "cpu": cpu_kind(),
        "seed": seed,
        "git_commit": git_commit(),
    }
