"""Every run the numbered notebooks use, planned without training, and trained on one pool.

``sglib reproduce`` trains the runs of the studies its notebooks need here, before the
first notebook starts (:func:`train_studies`): one pool for all studies, each run
once (a run several studies share, such as the main pretraining, is one job), a PF/URL run
as soon as its pretraining is done, the longest chains first (:mod:`sglib.runs.execution.runner`).
The notebooks then find every run cached and only tabulate and plot. :func:`planned_jobs`
is also what ``sglib status`` lists as expected. The studies and their planners are those the
declared graph names (:func:`sglib.runs.store.graph.studies`).
"""

from __future__ import annotations

from sglib.core.config import Config
from sglib.core.errors import InputError
from sglib.runs.store import graph, results
from sglib.runs.execution.runner import Job, jobs_to_train, run_jobs
from sglib.runs.store.results import ResultsStore
from sglib.runs.studies.designs import PlannedRuns


def plan_pretraining(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> None:
    """The main pretraining (notebook 04)."""
    runner.pretrain(config, results.run_name("pretrain", config))


def plan_sweep(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> None:
    """The profile's pretraining sweep, as one job (notebook 14)."""
    runner.add(Job("sweep", config, "sweep"))


def planners() -> dict:
    """Study name -> planner(config, runner) that adds the study's runs to the runner, as the graph declares them."""
    return {name: result.resolve() for name, result in graph.studies().items()}


def planned_jobs(config: Config, studies: list[str] | None = None) -> list[Job]:
    """The jobs of ``studies`` (names of :func:`planners`; None: all), each run once, in
    planning order (:func:`planned_studies`)."""
    runner, planner = PlannedRuns(), planners()
    for name in planned_studies(config, studies):
        planner[name](config, runner)
    return list(runner.jobs.values())


def planned_configs(config: Config) -> dict[str, Config]:
    """Name -> config of every run the studies of ``config``'s profile plan (what ``sglib status`` expects)."""
    return {job.name: job.config for job in planned_jobs(config) if job.mode != "sweep"}


def planned_studies(config: Config, studies: list[str] | None = None) -> list[str]:
    """``studies`` (None: all) in planning order, known ones only; those of the embedded
    mini-ROAD only (difficulty levels) are left out on real ROAD."""
    known = graph.studies()
    if unknown := sorted(set(studies or ()) - set(known)):
        raise InputError(
            f"unknown stud{'ies' if len(unknown) > 1 else 'y'} {', '.join(unknown)} (known: {', '.join(known)})"
        )
    return [
        name
        for name in known
        if (studies is None or name in studies) and not (name == "ssl_map" and config.data.road_root)
    ]


def train_studies(
    store: ResultsStore,
    config: Config,
    studies: list[str] | None = None,
    *,
    force: bool = False,
    workers: int | None = None,
    models: frozenset[str] = frozenset(),
) -> list[Job]:
    """Train every run of ``studies`` (None: all) that is missing or stale in ``store`` (all of
    them with ``force``) on one pool, and those of ``models`` (runs whose model a stale report
    will load) that have no checkpoint; returns the jobs it trained."""
    todo = jobs_to_train(store, planned_jobs(config, studies), force, models)
    run_jobs(store, todo, force=force, workers=workers, models=models)
    return todo
