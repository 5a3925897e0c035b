"""``sglib verify``: retrain the paper's five runs into a temporary results folder and compare
them with the committed ones. Per downstream run: weighted F1 committed vs retrained, the
share of validation windows predicted alike, and a verdict: ``identical`` (predictions.npz
bytes equal), ``equivalent`` (F1 within the tolerance of :func:`tolerance`) or
``different``; exit status 1 on a ``different`` run. ``exact``: byte identity of every
compared file (predictions.npz and table_f1_seed0.md) decides instead."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from sglib.core.atomic import write_json
from sglib.core.cache import Cache
from sglib.core.config import MODES, Config, profile_config
from sglib.core.errors import InputError
from sglib.runs.store.results import ENVIRONMENT, MARKER, PREDICTIONS, ResultsStore, run_name, run_names
from sglib.session import announce_depth

TABLE = "table_f1_seed0.md"
TOLERANCE_MIN = 0.01


def compared_files(runs: dict[str, str]) -> list[str]:
    return [f"{runs[m]}/{PREDICTIONS}" for m in MODES] + [TABLE]


def compare(fresh: Path, committed: Path, files: list[str], log=print) -> bool:
    """One byte verdict line per file; True when every file is byte-identical."""
    same = True
    for rel in files:
        a, b = fresh / rel, committed / rel
        if not b.is_file():
            verdict = "MISSING (committed)"
        elif not a.is_file():
            verdict = "MISSING (retrained)"
        else:
            verdict = "identical" if a.read_bytes() == b.read_bytes() else "DIFFERENT"
        same &= verdict == "identical"
        log(f"{verdict:<20} {rel}")
    return same


def committed_cpu(environment: Path) -> dict | None:
    """The CPU kind an environment.json records; None when it does not say."""
    try:
        return json.loads(environment.read_text()).get("cpu")
    except (OSError, ValueError, AttributeError):
        return None


def cpu_hint(committed_environment: Path) -> str | None:
    """One line when the committed run was made on another kind of CPU (or does not say)."""
    from sglib.runs.store.provenance import cpu_kind

    here, there = cpu_kind(), committed_cpu(committed_environment)
    if there == here:
        return None
    made = f"{there['model']} (torch {there['torch_capability']})" if there else "a CPU it does not record"
    return (
        f"verify: the committed runs were made on {made}, this machine is {here['model']} "
        f"(torch {here['torch_capability']}); runs are byte-identical only on one kind of CPU"
    )


def tolerance(committed: ResultsStore, config: Config, mode: str) -> float:
    """max(2 x sample std of ``mode``'s weighted F1 over the committed seeds, TOLERANCE_MIN)."""
    from sglib.runs.studies.designs import study_sizes

    names = [run_name(mode, config.override(seed=k)) for k in range(study_sizes(config)["seeds"])]
    f1 = [committed.load_metrics(n)["weighted_f1"] for n in names if committed.has_run(n)]
    return max(2 * float(np.std(f1, ddof=1)), TOLERANCE_MIN) if len(f1) >= 2 else TOLERANCE_MIN


def require_committed(committed: Path, runs: dict[str, str]) -> None:
    missing = [runs[m] for m in MODES if not all((committed / runs[m] / f).is_file() for f in (MARKER, PREDICTIONS))]
    if missing:
        raise InputError(
            f"{committed}: no complete committed run(s) {', '.join(missing)} to compare with; "
            "pass the folder that holds them (--committed DIR)"
        )


def compare_runs(fresh: ResultsStore, committed: ResultsStore, config: Config, runs: dict[str, str]) -> list[dict]:
    """One row per downstream run: F1 committed and retrained, difference, same-prediction share, tolerance, verdict."""
    rows = []
    for mode in MODES:
        name = runs[mode]
        ours, theirs = fresh.load_arrays(name, PREDICTIONS), committed.load_arrays(name, PREDICTIONS)
        if not np.array_equal(ours["index"], theirs["index"]):
            raise InputError(
                f"{committed.run_dir(name) / PREDICTIONS}: other validation windows than the retrained run's; "
                "compare runs of the same data and split"
            )
        f1_new, f1_old = (float(s.load_metrics(name)["weighted_f1"]) for s in (fresh, committed))
        diff, tol = f1_new - f1_old, tolerance(committed, config, mode)
        same_bytes = (fresh.run_dir(name) / PREDICTIONS).read_bytes() == (
            committed.run_dir(name) / PREDICTIONS
        ).read_bytes()
        verdict = "different" if not abs(diff) <= tol else "identical" if same_bytes else "equivalent"
        rows.append(
            {
                "run": name,
                "committed_f1": f1_old,
                "retrained_f1": f1_new,
                "difference": diff,
                "same_predictions": float(np.mean(ours["y_pred"] == theirs["y_pred"])) if len(ours["y_pred"]) else 1.0,
                "tolerance": tol,
                "verdict": verdict,
            }
        )
    return rows


def format_rows(rows: list[dict]) -> list[str]:
    width = max(len("run"), *(len(r["run"]) for r in rows))
    lines = [
        f"{'run':<{width}}  {'committed':>9}  {'retrained':>9}  {'difference':>10}  "
        f"{'same pred.':>10}  {'tolerance':>9}  verdict"
    ]
    lines += [
        f"{r['run']:<{width}}  {r['committed_f1']:>9.4f}  {r['retrained_f1']:>9.4f}  {r['difference']:>+10.4f}  "
        f"{r['same_predictions']:>10.1%}  {r['tolerance']:>9.4f}  {r['verdict']}"
        for r in rows
    ]
    return lines


def report(
    fresh: ResultsStore,
    committed: Path,
    config: Config,
    runs: dict[str, str],
    *,
    exact: bool = False,
    json_path: Path | None = None,
    log=print,
) -> int:
    """Compare a retrained store with the committed folder; log the rows, return the exit status."""
    from sglib.runs.store.provenance import cpu_kind

    require_committed(committed, runs)
    rows = compare_runs(fresh, ResultsStore.for_config(config, fresh.cache, committed), config, runs)
    for line in format_rows(rows):
        log(line)
    a, b = fresh.root / TABLE, committed / TABLE
    table = (
        "missing"
        if not (a.is_file() and b.is_file())
        else "identical"
        if a.read_bytes() == b.read_bytes()
        else "different"
    )
    if exact:
        failed = not compare(fresh.root, committed, compared_files(runs), log)
        log("verify --exact: " + (f"byte differences against {committed}" if failed else "all files identical"))
    else:
        failed = any(r["verdict"] == "different" for r in rows)
        log(f"{TABLE}: {table} (informational; bytes decide only with --exact)")
        log(
            "verify: "
            + (f"F1 outside the tolerance against {committed}" if failed else "every run identical or equivalent")
        )
    environment = committed / runs[MODES[0]] / ENVIRONMENT
    if any(r["verdict"] != "identical" for r in rows) and (hint := cpu_hint(environment)):
        log(hint)
    if json_path:
        write_json(
            json_path,
            {
                "runs": rows,
                "table": table,
                "exact": exact,
                "exit_status": int(failed),
                "cpu_kind": cpu_kind(),
                "committed_cpu_kind": committed_cpu(environment),
            },
        )
    return int(failed)


def verify(
    profile: str = "paper",
    *,
    cache: Cache,
    committed: Path | None = None,
    road_root: str | None = None,
    config: Config | None = None,
    exact: bool = False,
    json_path: Path | None = None,
    log=print,
) -> int:
    """Retrain into a temporary folder (the data from ``cache``) and :func:`report`; returns the exit status."""
    from sglib.data.dataset import load_sequences
    from sglib.learn.depth_engine import require_rids
    from sglib.report import tables
    from sglib.runs.execution import experiments

    if config is None:
        config = profile_config(profile, **({"data": {"road_root": road_root}} if road_root else {}))
    require_rids(config, cache)  # DPT's RIDs come from `sglib depth`, never from a silent pass here
    committed = Path(committed) if committed else ResultsStore.for_config(config, cache).root
    require_committed(committed, run_names(config))
    scratch = Path(tempfile.mkdtemp(prefix="sglib-verify-"))
    store = ResultsStore.for_config(config, cache, scratch / "results", scratch / "figures")
    announce_depth(store.depth_note)
    try:
        runs = experiments.paper_runs(store, config, load_sequences(config, cache), force=True)
        label = "real ROAD" if config.data.road_root else f"mini-ROAD ({config.profile} profile)"
        tables.write_f1_table(store, runs, dataset_label=label)
        return report(store, committed, config, runs, exact=exact, json_path=json_path, log=log)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
