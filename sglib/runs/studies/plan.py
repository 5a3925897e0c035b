"""Every run the numbered notebooks use, planned without training, and trained on one pool.

``sglib reproduce`` trains the runs of the notebooks it is about to execute here, before the
first notebook starts (:func:`train_notebook_runs`): one pool for all studies, each run
once (a run several studies share, such as the main pretraining, is one job), a PF/URL run
as soon as its pretraining is done, the longest chains first (:mod:`sglib.runs.execution.runner`).
The notebooks then find every run cached and only tabulate and plot. :func:`planned_jobs`
is also what ``sglib status`` lists as expected.
"""

from __future__ import annotations

from sglib.core.config import Config
from sglib.runs.store import results
from sglib.runs.studies import ssl_map, designs
from sglib.runs.execution.runner import Job, jobs_to_train, run_jobs
from sglib.runs.store.results import ResultsStore
from sglib.runs.studies.designs import PlannedRuns


def _pretraining(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> None:
    runner.pretrain(config, results.run_name("pretrain", config))


def _sweep(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> None:
    runner.add(Job("sweep", config, "sweep"))


#: Study name -> planner(config, runner) that adds the study's runs to the runner.
PLANNERS = {
    "pretrain": _pretraining,
    "seeds": designs.plan_seeds,  # seed 0 is the main runs (paper, Table "Per-class and weighted F1 scores")
    "ablations": designs.plan_ablations,
    "label_efficiency": designs.plan_label_efficiency,
    "video_split": designs.plan_video_split,
    "sweep": _sweep,
    "ssl_map": ssl_map.plan,
}

#: The studies whose runs each notebook (by number) trains or reads; notebooks 06-10 and 15
#: read the main runs, which notebook 05's seeds include.
NOTEBOOK_STUDIES = {
    "04": ("pretrain",),
    "05": ("seeds",),
    "06": ("seeds",),
    "07": ("seeds",),
    "08": ("seeds",),
    "09": ("seeds",),
    "10": ("seeds",),
    "11": ("ablations",),
    "12": ("label_efficiency",),
    "13": ("seeds", "video_split"),
    "14": ("sweep",),
    "15": ("seeds",),
    "16": ("ssl_map",),
}


def planned_jobs(config: Config, notebooks: list[str] | None = None) -> list[Job]:
    """The jobs of the notebooks (numbers, e.g. ``["05", "11"]``; None: all), each run once,
    in planning order (:func:`planned_studies`)."""
    runner = PlannedRuns()
    for name in planned_studies(config, notebooks):
        PLANNERS[name](config, runner)
    return list(runner.jobs.values())


def planned_configs(config: Config) -> dict[str, Config]:
    """Name -> config of every run the notebooks of ``config``'s profile plan (what ``sglib status`` expects)."""
    return {job.name: job.config for job in planned_jobs(config) if job.mode != "sweep"}


def planned_studies(config: Config, notebooks: list[str] | None = None) -> list[str]:
    """The studies of the notebooks (None: all), in planning order; those of the embedded
    mini-ROAD only (difficulty levels) are left out on real ROAD."""
    wanted = [n for n in NOTEBOOK_STUDIES if notebooks is None or n in notebooks]
    return [name for name in dict.fromkeys(s for n in wanted for s in NOTEBOOK_STUDIES[n])
            if not (name == "ssl_map" and config.data.road_root)]


def train_notebook_runs(store: ResultsStore, config: Config, notebooks: list[str] | None = None, *, force: bool = False,
                        workers: int | None = None) -> list[Job]:
    """Train every run of the notebooks that is missing or stale in ``store`` (all of them
    with ``force``) on one pool; returns the jobs it trained."""
    todo = jobs_to_train(store, planned_jobs(config, notebooks), force)
    run_jobs(store, todo, force=force, workers=workers)
    return todo
