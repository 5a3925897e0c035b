"""A fresh clone's ``sglib reproduce --profile paper``: wall time, CPU and files changed.

    .venv/bin/python benchmarks/fresh_reproduce.py [--runs 1] [--threads-as-cores] [--output FILE]

Clones this checkout's last commit into a temporary folder and runs the canonical reproduction
there with an empty cache (``SGLIB_CACHE``), through this checkout's virtual environment, as a
user's first ``make reproduce`` after the install would. Prints one JSON object per run: wall
seconds, the CPU seconds (user + sys) of every process it started, the seconds the dataset took
to be ready (its log line) and how many files ``git status --porcelain`` shows changed
afterwards (the committed results say 0). ``--threads-as-cores`` sets the numerical libraries'
thread counts (:data:`sglib.reproduce.THREAD_VARIABLES`) to the number of cores, as they were
before :func:`sglib.reproduce.one_thread_per_library`: run it beside a plain run to compare.
Nothing else should run meanwhile. Not part of benchmarks/run.py (minutes per run).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from sglib.reproduce import THREAD_VARIABLES  # noqa: E402


def fresh_run(threads_as_cores: bool) -> dict:
    """One reproduction in a fresh clone with an empty cache."""
    with tempfile.TemporaryDirectory(prefix="sglib-fresh-") as tmp:
        clone, cache = Path(tmp) / "clone", Path(tmp) / "cache"
        subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
        cache.mkdir()
        env = {**os.environ, "PYTHONPATH": str(clone), "SGLIB_CACHE": str(cache)}
        if threads_as_cores:
            env.update({name: str(os.cpu_count()) for name in THREAD_VARIABLES})
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "sglib", "reproduce", "--profile", "paper"],
            cwd=clone,
            env=env,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode:
            raise SystemExit(f"sglib reproduce failed in the clone:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
        ready = re.search(r"dataset ready in ([0-9.]+) s", done.stdout)
        status = ["git", "status", "--porcelain"]
        changed = subprocess.run(status, cwd=clone, capture_output=True, text=True, check=True)
        return {
            "threads": "cores" if threads_as_cores else "one per library",
            "wall_s": round(wall, 1),
            "cpu_s": round(sum(getattr(after, f) - getattr(before, f) for f in ("ru_utime", "ru_stime")), 1),
            "dataset_ready_s": float(ready.group(1)) if ready else None,
            "files_changed": len(changed.stdout.splitlines()),
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="runs of each kind (default 1)")
    parser.add_argument("--threads-as-cores", action="store_true", help="also run with the former thread counts")
    parser.add_argument("--output", type=Path, help="also write the runs as a JSON list to FILE")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    kinds = [False, True] if args.threads_as_cores else [False]
    runs = []
    for _ in range(args.runs):
        for kind in kinds:  # alternated, so a machine that slows down weighs on both kinds
            runs.append(fresh_run(kind))
            print(json.dumps(runs[-1]), flush=True)
    if args.output:
        args.output.write_text(json.dumps(runs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
