"""What retraining each study costs, from the seconds its saved runs recorded.

Every run's ``metrics.json`` holds ``seconds``, the time of its ``trainer.fit``; the sweep's
table holds each trial's duration. Summed per study of :func:`sglib.runs.plan.planned_studies`
(a run two studies share counts once, in the first), they tell where ``sglib reproduce
--force`` spends its training time and what leaving a study out would save, without
training anything. Predictions, UMAP maps, saving and the dataset builds come on top.
"""

from __future__ import annotations

import json
from pathlib import Path

from sglib.core.config import Config
from sglib.runs import plan, results, sweep
from sglib.runs.studies import PlannedRuns


def _recorded_seconds(job, folder: Path) -> float | None:
    """The fit seconds the saved run of ``job`` in ``folder`` recorded (the sweep: its trials'), None when absent."""
    try:
        if job.mode == "sweep":
            trials = json.loads((sweep.sweeps_dir(folder) / f"{sweep.profile_study(job.config)}.json").read_text())
            return float(sum(t["duration_s"] or 0.0 for t in trials))
        return float(json.loads((folder / job.name / results.MARKER).read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def study_costs(config: Config, folder: Path) -> list[dict]:
    """One row per study of ``config``: its runs, how many are saved in the results ``folder``,
    and the seconds those recorded."""
    counted: set[str] = set()
    rows = []
    for study in plan.planned_studies(config):
        runner = PlannedRuns()
        plan.PLANNERS[study](config, runner)
        jobs = [job for name, job in runner.jobs.items() if name not in counted]
        counted.update(job.name for job in jobs)
        seconds = [s for s in (_recorded_seconds(job, folder) for job in jobs) if s is not None]
        rows.append({"study": study, "runs": len(jobs), "saved": len(seconds), "seconds": round(sum(seconds), 1)})
    return rows
