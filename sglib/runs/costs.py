"""What retraining each study costs, from the seconds its saved runs recorded.

Every run's ``metrics.json`` holds ``seconds``, the time of its ``trainer.fit``; the sweep's
table holds each trial's duration. Summed per study of :data:`sglib.runs.plan.PLANNERS`
(a run two studies share counts once, in the first), they tell where ``sglib reproduce
--force`` spends its training time and what leaving a study out would save, without
training anything. Predictions, UMAP maps, saving and the dataset builds come on top.
"""

from __future__ import annotations

import json

from sglib.core.config import Config
from sglib.runs import plan, results, sweep
from sglib.runs.studies import PlannedRuns


def _recorded_seconds(job) -> float | None:
    """The fit seconds a saved run of ``job`` recorded (the sweep: its trials'), None when absent."""
    try:
        if job.mode == "sweep":
            trials = json.loads((sweep.sweeps_dir() / f"pretrain-{job.config.profile}.json").read_text())
            return float(sum(t["duration_s"] or 0.0 for t in trials))
        return float(json.loads((results.run_dir(job.name, job.config) / results.MARKER).read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def study_costs(config: Config) -> list[dict]:
    """One row per study: its runs, how many of them are saved, and their recorded seconds."""
    counted: set[str] = set()
    rows = []
    for study, planner in plan.PLANNERS.items():
        if study == "ssl_map" and config.data.road_root:
            continue
        runner = PlannedRuns()
        planner(config, runner)
        jobs = [job for name, job in runner.jobs.items() if name not in counted]
        counted.update(job.name for job in jobs)
        seconds = [s for s in map(_recorded_seconds, jobs) if s is not None]
        rows.append({"study": study, "runs": len(jobs), "saved": len(seconds), "seconds": round(sum(seconds), 1)})
    return rows
