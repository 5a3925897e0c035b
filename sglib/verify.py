"""``sglib verify``: retrain the paper's five runs into a temporary results folder and
compare their predictions.npz and the one-seed F1 table (table_f1_seed0.md) with the committed ones,
byte for byte; one verdict line per file, non-zero exit status on any difference."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

from sglib.core import paths
from sglib.core.config import MODES, Config, profile_config
from sglib.runs.store.results import ResultsStore

TABLE = "table_f1_seed0.md"


def compared_files(runs: dict[str, str]) -> list[str]:
    return [f"{runs[m]}/predictions.npz" for m in MODES] + [TABLE]


def compare(fresh: Path, committed: Path, files: list[str], log=print) -> bool:
    """One verdict line per file; True when every file is byte-identical."""
    same = True
    for rel in files:
        a, b = fresh / rel, committed / rel
        if not b.is_file():
            verdict = "MISSING (committed)"
        elif not a.is_file():
            verdict = "MISSING (retrained)"
        elif a.read_bytes() == b.read_bytes():
            verdict = "identical"
        else:
            verdict = "DIFFERENT"
        same &= verdict == "identical"
        log(f"{verdict:<20} {rel}")
    return same


def cpu_hint(committed_environment: Path) -> str | None:
    """One line when the committed run was made on another kind of CPU (or does not say),
    the usual reason for differences: float rounding follows the CPU's kernels."""
    from sglib.runs.store.provenance import cpu_kind

    here = cpu_kind()
    try:
        there = json.loads(committed_environment.read_text()).get("cpu")
    except (OSError, ValueError):
        there = None
    if there == here:
        return None
    made = f"{there['model']} (torch {there['torch_capability']})" if there else "a CPU it does not record"
    return (f"verify: the committed runs were made on {made}, this machine is {here['model']} "
            f"(torch {here['torch_capability']}); runs are byte-identical only on one kind of CPU")


def verify(profile: str = "paper", *, committed: Path | None = None, road_root: str | None = None,
           config: Config | None = None, log=print) -> int:
    """Retrain and compare; returns 0 when every file matches, 1 otherwise."""
    from sglib.data.dataset import load_sequences
    from sglib.report import tables
    from sglib.runs.execution import experiments

    if config is None:
        config = profile_config(profile, **({"data": {"road_root": road_root}} if road_root else {}))
    committed = Path(committed) if committed else paths.results_dir(config)
    scratch = Path(tempfile.mkdtemp(prefix="sglib-verify-"))
    store = ResultsStore(scratch / "results", scratch / "figures")
    try:
        runs = experiments.paper_runs(store, config, load_sequences(config), force=True)
        label = "real ROAD" if config.data.road_root else f"mini-ROAD ({config.profile} profile)"
        tables.write_f1_table(store, runs, dataset_label=label)
        same = compare(store.root, committed, compared_files(runs), log)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    log("verify: " + ("all files identical" if same else f"differences against {committed}"))
    hint = None if same else cpu_hint(committed / runs["pretrain"] / "environment.json")
    if hint:
        log(hint)
    return 0 if same else 1
