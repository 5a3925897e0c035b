"""Where a run came from: the environment a run records (``environment.json``: Python,
packages, CPU kind, seed, git commit) and which of the sources its key depends on differ
from the checkout's last commit (the guard of the committed results).
"""

from __future__ import annotations

import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from sglib.core import paths
from sglib.core.fingerprint import CODE_STAGES

PACKAGES = ("torch", "torch-geometric", "pytorch-lightning", "numpy", "umap-learn", "matplotlib", "sglib")


def _git(*args: str, timeout: int = 10) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", *args], cwd=paths.REPO_ROOT, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.SubprocessError):
        return None


def uncommitted_code() -> list[str]:
    """The sources runs depend on (the stages of :data:`sglib.core.fingerprint.CODE_STAGES`)
    that differ from the checkout's last commit, as ``git status`` lists them; none outside
    a git checkout."""
    stages = sorted({stage for stages in CODE_STAGES.values() for stage in stages})
    out = _git("status", "--porcelain", "--", *(f"sglib/{s}" for s in stages), timeout=30)
    return [line[3:] for line in out.stdout.splitlines()] if out is not None and out.returncode == 0 else []


def git_commit() -> str | None:
    out = _git("rev-parse", "HEAD")
    return (out.stdout.strip() or None) if out is not None else None


def cpu_kind() -> dict:
    """The CPU model and the instruction set torch dispatches its kernels to: runs are
    bit-identical only on one kind (README, Determinism)."""
    import torch

    model = platform.processor() or platform.machine()
    try:
        model = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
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
