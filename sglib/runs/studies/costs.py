"""What retraining each study costs, from the seconds its saved runs recorded.

Every run's ``metrics.json`` holds ``seconds``, the time of its ``trainer.fit``; the sweep's
table holds each trial's duration. Summed per study of :func:`sglib.runs.studies.plan.planned_studies`
(a run two studies share counts once, in the first), they tell where ``sglib reproduce
--force`` spends its training time and what leaving a study out would save, without
training anything. Predictions, UMAP maps, saving and the dataset builds come on top.
"""

from __future__ import annotations

import json

from sglib.core.config import Config
from sglib.runs.execution import sweep
from sglib.core.workers import pool_workers
from sglib.runs.execution.runner import Job
from sglib.runs.store.results import TEST_SPLIT_DIR, ResultsStore
from sglib.runs.studies import plan
from sglib.runs.studies.designs import PlannedRuns

#: Per study, its runs with the fit seconds their saved runs recorded (None: not saved).
RecordedRuns = dict[str, list[tuple[Job, float | None]]]


def _recorded_seconds(job, store: ResultsStore) -> float | None:
    """The fit seconds the saved run of ``job`` in ``store`` recorded (the sweep: its trials'), None when absent."""
    try:
        if job.mode == "sweep":
            trials = json.loads((store.sweeps_dir / f"{sweep.profile_study(job.config)}.json").read_text())
            return float(sum(t["duration_s"] or 0.0 for t in trials))
        return float(store.load_metrics(job.name)["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def recorded_runs(store: ResultsStore, config: Config, studies: list[str] | None = None) -> RecordedRuns:
    """Per study of ``studies`` (None: all) of ``config``, in planning order: its
    runs, each under the first study that plans it, with the seconds its saved run in the
    ``store`` recorded (None when not saved). Planned and read once."""
    counted: set[str] = set()
    runs, planners = {}, plan.planners()
    for study in plan.planned_studies(config, studies):
        runner = PlannedRuns()
        planners[study](config, runner)
        jobs = [job for name, job in runner.jobs.items() if name not in counted]
        counted.update(job.name for job in jobs)
        runs[study] = [(job, _recorded_seconds(job, store)) for job in jobs]
    return runs


def study_costs(runs: RecordedRuns) -> list[dict]:
    """One row per study of :func:`recorded_runs`: its runs, how many are saved, and the seconds those recorded."""
    rows = []
    for study, recorded in runs.items():
        seconds = [s for _, s in recorded if s is not None]
        rows.append({"study": study, "runs": len(recorded), "saved": len(seconds), "seconds": round(sum(seconds), 1)})
    return rows


def least_training_seconds(runs: RecordedRuns, workers: int) -> float:
    """A floor under the wall time of training the :func:`recorded_runs` on ``workers``
    processes, at the speed they recorded: the larger of all their seconds shared out evenly
    and the longest chain (a pretraining, then the costliest run that fine-tunes it), since
    a PF/URL run starts only once its pretraining is done. Runs not saved count as free."""
    seconds = {job.name: s or 0.0 for recorded in runs.values() for job, s in recorded}
    after: dict[str, float] = {}
    for recorded in runs.values():
        for job, _ in recorded:
            if job.pretrained:
                after[job.pretrained] = max(after.get(job.pretrained, 0.0), seconds[job.name])
    chain = max((seconds[name] + after.get(name, 0.0) for name in seconds), default=0.0)
    return round(max(sum(seconds.values()) / workers, chain), 1)


def report_seconds(store: ResultsStore) -> dict[str, float]:
    """Inference seconds the store's reports recorded: each explanation report (its ``seconds`` per
    run and explainer) and the test split's predictions (``test_split/seconds.json``, per studies and level)."""
    out = {}
    for path in sorted(store.explanations_dir.glob("*.json")):
        try:
            seconds = json.loads(path.read_text()).get("seconds")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(seconds, dict):
            out[path.stem] = round(sum(seconds.values()), 1)
    try:
        levels = json.loads((store.root / TEST_SPLIT_DIR / "seconds.json").read_text())
        out["test_split"] = round(sum(levels.values()), 1)
    except (OSError, ValueError, AttributeError):
        pass
    return out


def costs_report(
    store: ResultsStore, config: Config, studies: list[str] | None = None, workers: int | None = None
) -> dict:
    """``sglib status --costs``: the recorded seconds of each study's runs in ``store``, their
    total, and the least wall time their training takes on ``workers`` (default: the pool's)."""
    workers = workers or pool_workers()
    runs = recorded_runs(store, config, studies)
    rows = study_costs(runs)
    return {
        "studies": rows,
        "seconds": round(sum(r["seconds"] for r in rows), 1),
        "workers": workers,
        "least_wall_seconds": least_training_seconds(runs, workers),
        "reports": report_seconds(store),
    }


def costs_lines(report: dict) -> list[str]:
    """:func:`costs_report` as the lines ``sglib status --costs`` prints."""
    rows, total, workers, least = report["studies"], report["seconds"], report["workers"], report["least_wall_seconds"]
    lines = [
        f"{row['study']:<17} {row['runs']:>3} run(s), {row['saved']:>3} saved, {row['seconds']:>8.1f} s" for row in rows
    ]
    lines.append(
        f"{'total':<17} {sum(r['runs'] for r in rows):>3} run(s), "
        f"{sum(r['saved'] for r in rows):>3} saved, {total:>8.1f} s "
        "of training on one worker"
    )
    lines.append(
        f"on {workers} worker(s) training takes at least {least:.1f} s ({least / 60:.1f} min), "
        "before data and notebooks"
    )
    lines += [f"report {name:<10} {seconds:>8.1f} s of inference" for name, seconds in report["reports"].items()]
    return lines
