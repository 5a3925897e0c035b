"""The independent runs of studies on a process pool, with live progress.

A study (:mod:`sglib.runs.studies.designs`, :mod:`sglib.runs.studies.plan`) plans its runs as
:class:`Job` s; :func:`run_jobs` trains the missing ones. A run starts as soon as the
pretraining it fine-tunes is done (no wave of pretrainings first), the longest chain of
work first (:func:`priorities`), so that the workers stay busy to the end. Each run seeds
itself (``seed_everything``) and uses one torch thread, so the pool gives the same files as
a serial run; cached runs are skipped in the parent without starting a worker.

Executors (``concurrent.futures`` interface): ``loky`` (joblib's reusable process pool,
https://joblib.readthedocs.io; workers = cores or SGLIB_WORKERS, each loads a dataset once;
for runs on one GPU each, one worker per visible GPU that sees only its own through
CUDA_VISIBLE_DEVICES, :func:`job_gpus`) or ``dask``: the executor of the current
``dask.distributed`` client, e.g. a cluster on SLURM (docs/distributed.md).
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import time
from dataclasses import dataclass

from sglib.core.cache import Cache
from sglib.core.config import Config, for_profile
from sglib.core.fingerprint import code_fingerprint
from sglib.data.dataset import data_inputs
from sglib.core.workers import pool_workers
from sglib.runs.execution import experiments, progress, sweep
from sglib.runs.store import keys
from sglib.runs.store.results import ResultsStore

BACKENDS = ("loky", "dask")


@dataclass(frozen=True)
class Job:
    """One run: ``mode`` is ``pretrain``, a downstream mode, or ``sweep`` (the profile's
    pretraining sweep, :func:`sglib.runs.execution.sweep.complete_sweep`, as one job); PF and URL
    name the pretraining run they start from."""

    mode: str
    config: Config
    name: str
    pretrained: str | None = None


def job_dataset_key(config: Config, cache: Cache, memo: dict | None = None) -> str:
    """The dataset part of a run key for ``config`` (file digests remembered in ``cache``; no
    dataset is built or loaded), remembered in ``memo`` per data/graph config."""
    memo = {} if memo is None else memo
    which = (config.data, config.graph)
    if which not in memo:
        memo[which] = data_inputs(config, cache)["dataset"]
    return memo[which]


def is_cached(store: ResultsStore, job: Job, memo: dict | None = None) -> bool:
    """Whether a complete run with the job's current cache key exists in ``store`` (no training)."""
    key_of_data = job_dataset_key(job.config, store.cache, memo)
    if job.mode == "sweep":
        return sweep.pending_trials(store, job.config, key_of_data) == 0
    if job.mode == "pretrain":
        key = keys.pretrain_key(job.config, key_of_data, code_fingerprint("pretrain"))
    else:
        pretrained_key = store.load_config(job.pretrained)["key"] if job.pretrained else None
        key = keys.downstream_key(job.config, key_of_data, code_fingerprint("downstream"), job.mode, pretrained_key)
    return store.is_complete(job.name, key)


#: Relative cost of one epoch of each kind of run on the full training split (this
#: machine's seconds; they only order the work) and of the convolutions (RGCN and RGAT
#: pretrain at about 0.8-0.85x the MR-GIN's speed).
EPOCH_SECONDS = {"pretrain": 1.5, "baseline_no_aug": 1.1, "baseline_aug": 1.2, "pf": 1.1, "url": 0.6}
CONV_COST = {"mrgin": 1.0, "rgcn": 0.8, "rgat": 0.85}


def estimated_seconds(job: Job) -> float:
    """A rough cost of ``job`` from its epochs, label share and convolution (for ordering)."""
    c = job.config
    conv = CONV_COST.get(c.model.conv, 1.0)
    if job.mode == "sweep":
        return (
            for_profile(sweep.PROFILE_TRIALS, c.profile, "sweep trials")
            * c.pretrain.epochs
            * EPOCH_SECONDS["pretrain"]
            * 0.6
        )
    if job.mode == "pretrain":
        return c.pretrain.epochs * EPOCH_SECONDS["pretrain"] * conv
    d = c.downstream
    epochs = d.baseline_epochs if job.mode.startswith("baseline") else d.epochs
    return epochs * EPOCH_SECONDS.get(job.mode, 1.0) * conv * (0.15 + 0.85 * d.label_fraction)


def priorities(jobs: list[Job]) -> dict[str, float]:
    """Each job's longest chain of work: its own cost plus that of its costliest dependent
    (the critical path), which orders the ready jobs."""
    dependents: dict[str, list[Job]] = {}
    for job in jobs:
        if job.pretrained:
            dependents.setdefault(job.pretrained, []).append(job)
    out: dict[str, float] = {}

    def chain(job: Job) -> float:
        if job.name not in out:
            out[job.name] = estimated_seconds(job) + max((chain(d) for d in dependents.get(job.name, ())), default=0.0)
        return out[job.name]

    for job in jobs:
        chain(job)
    return out


_datasets: dict = {}  # per worker process: the dataset of each data/graph config, loaded once


def _environment() -> dict[str, str]:
    """The parent's SGLIB_* variables (worker count, build folder) that loky sets in its workers (the
    cache travels with the store, :class:`~sglib.runs.store.results.ResultsStore`); a
    changed set starts new workers (a pooled process may have served another study before)."""
    return {k: v for k, v in os.environ.items() if k.startswith("SGLIB_")}


def _dataset(config: Config, cache: Cache):
    """The dataset of ``config`` from ``cache``, loaded once per process."""
    from sglib.data.dataset import load_sequences

    memo = (config.data, config.graph, cache.root)
    if memo not in _datasets:
        _datasets[memo] = load_sequences(config, cache)
    return _datasets[memo]


def _train(store: ResultsStore, job: Job, force: bool) -> tuple[str, float]:
    """Train one job into ``store`` in a worker (``force``: even if cached, as for a run whose
    checkpoint is needed and gone: a cache hit would not bring it back); returns (name, seconds)."""
    started = time.perf_counter()
    dataset = _dataset(job.config, store.cache)
    if job.mode == "sweep":
        sweep.complete_sweep(store, job.config, dataset, force=force)
    elif job.mode == "pretrain":
        experiments.pretrain(store, job.config, dataset, force=force, name=job.name)
    else:
        experiments.downstream(
            store, job.config, dataset, job.mode, pretrained=job.pretrained, force=force, name=job.name
        )
    return job.name, time.perf_counter() - started


class _InProcess(cf.Executor):
    """A pool of one: runs each job here when it is submitted."""

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as error:  # re-raised by future.result() in the scheduling loop
            future.set_exception(error)
        return future


def visible_gpus() -> list[str]:
    """The CUDA devices this process sees, as CUDA_VISIBLE_DEVICES names them (their indices
    where it is unset); none without CUDA."""
    import torch

    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    named = [d for d in os.environ.get("CUDA_VISIBLE_DEVICES", "").split(",") if d.strip()]
    return (named or [str(i) for i in range(count)])[:count]


def job_gpus(jobs: list[Job]) -> list[str]:
    """The GPUs to give one worker each: the visible ones when the jobs train on one GPU each
    (accelerator gpu or auto, devices 1), else none (CPU workers, as always)."""
    on_gpu = jobs and all(
        j.config.trainer.accelerator in ("gpu", "auto") and j.config.trainer.devices == 1 for j in jobs
    )
    return visible_gpus() if on_gpu else []


class _OneGpuEach(cf.Executor):
    """One single-process loky pool per GPU, its worker seeing that GPU only (as ``cuda:0``,
    through CUDA_VISIBLE_DEVICES); a job goes to an idle one (the scheduler keeps at most one
    job per GPU in flight)."""

    def __init__(self, gpus: list[str]):
        from joblib.externals.loky.process_executor import ProcessPoolExecutor

        self.pools = [
            ProcessPoolExecutor(max_workers=1, timeout=60, env={**_environment(), "CUDA_VISIBLE_DEVICES": gpu})
            for gpu in gpus
        ]
        self.busy: dict[cf.Future, cf.Executor] = {}

    def submit(self, fn, /, *args, **kwargs):
        self.busy = {f: pool for f, pool in self.busy.items() if not f.done()}
        pool = next(p for p in self.pools if p not in self.busy.values())
        future = pool.submit(fn, *args, **kwargs)
        self.busy[future] = pool
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False):
        for pool in self.pools:
            pool.shutdown(wait=wait)


def _executor(backend: str, workers: int, gpus: list[str] = ()) -> tuple[cf.Executor, int]:
    """The executor of ``backend`` and how many jobs to keep in flight on it; with ``gpus``
    (loky, several workers), one worker per GPU, at most ``workers``."""
    if backend == "loky":
        if workers == 1:
            return _InProcess(), 1
        if gpus:
            return _OneGpuEach(list(gpus)[:workers]), min(workers, len(gpus))
        from joblib.externals.loky import get_reusable_executor

        return get_reusable_executor(max_workers=workers, timeout=60, env=_environment()), workers
    if backend == "dask":
        from distributed import get_client

        client = get_client()  # the user's client (a LocalCluster, SLURMCluster, ...)
        return client.get_executor(pure=False), workers
    raise ValueError(f"unknown runner backend {backend!r}; choose from {', '.join(BACKENDS)}")


def models_to_rebuild(store: ResultsStore, jobs: list[Job], models: frozenset[str] = frozenset()) -> set[str]:
    """The runs among ``jobs`` whose checkpoint is needed and gone (kept in the machine's
    cache, :func:`sglib.runs.store.graph.checkpoint_home`, so a fresh clone lacks it): the
    pretrainings of the PF/URL runs to train, and the runs of ``models`` (a stale report
    will load them)."""
    names = {j.name for j in jobs}
    needed = {j.pretrained for j in jobs if j.pretrained} | set(models)
    return {name for name in needed & names if store.checkpoint(name) is None}


def jobs_to_train(
    store: ResultsStore, jobs: list[Job], force: bool = False, models: frozenset[str] = frozenset()
) -> list[Job]:
    """The jobs to train into ``store``: all with ``force``; else the uncached ones, the PF/URL
    runs of pretrainings that are retrained (or absent), and the cached runs whose checkpoint
    is needed and gone: the pretrainings of PF/URL runs to train, and the runs of ``models``."""
    ordered = sorted(jobs, key=lambda j: j.pretrained is not None)  # pretrainings decide their dependents
    todo: dict[str, Job] = {}
    memo: dict = {}
    for job in ordered:
        absent = job.pretrained is not None and not store.has_run(job.pretrained)
        if force or job.pretrained in todo or absent or not is_cached(store, job, memo):
            todo[job.name] = job
    for job in ordered:
        if job.name in models and job.name not in todo and store.checkpoint(job.name) is None:
            todo[job.name] = job
    needed = {
        j.pretrained
        for j in todo.values()
        if j.pretrained and j.pretrained not in todo and store.checkpoint(j.pretrained) is None
    }
    return [job for job in ordered if job.name in todo or job.name in needed]


def run_jobs(
    store: ResultsStore,
    jobs: list[Job],
    *,
    force: bool = False,
    workers: int | None = None,
    backend: str = "loky",
    models: frozenset[str] = frozenset(),
) -> None:
    """Train every job that is not cached in ``store`` (all of them with ``force``) on ``workers``
    processes of ``backend`` (runs on several devices: one at a time, here): a PF/URL run starts
    when its pretraining is done, the longest chain first; prints each run as it ends, with runs done / total, elapsed
    time and an estimate of the time left (from the planned costs)."""
    workers = workers or pool_workers()
    todo = jobs_to_train(store, jobs, force, models)
    rebuild = models_to_rebuild(store, todo, models)
    if any(job.config.trainer.devices != 1 for job in todo):
        workers = 1  # a run on several devices takes them all: one at a time, in this process
    if not todo:
        return
    for job in todo:  # built here, once: workers then only read the caches (and start no process pool of their own)
        _dataset(job.config, store.cache)
    executor, slots = _executor(backend, min(workers, len(todo)), job_gpus(todo))
    progress.report(f"{len(todo)} of {len(jobs)} run(s) to train on up to {slots} worker(s) ({backend})")
    priority = priorities(todo)
    waiting = {job.name: job for job in todo}
    pending = {job.pretrained for job in todo if job.pretrained in waiting}
    running: dict[cf.Future, Job] = {}
    done, started, planned = 0, time.perf_counter(), sum(estimated_seconds(j) for j in todo)
    finished_cost = 0.0
    while waiting or running:
        ready = sorted((j for j in waiting.values() if j.pretrained not in pending), key=lambda j: -priority[j.name])
        for job in ready[: slots - len(running)]:
            del waiting[job.name]
            running[executor.submit(_train, store, job, force or job.name in rebuild)] = job
        finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
        for future in finished:
            job = running.pop(future)
            name, seconds = future.result()
            pending.discard(name)
            done += 1
            finished_cost += estimated_seconds(job)
            elapsed = time.perf_counter() - started
            left = elapsed * (planned - finished_cost) / finished_cost if finished_cost else 0.0
            progress.report(
                f"[{done}/{len(todo)}] {name} done in {seconds:.0f} s; elapsed {elapsed:.0f} s, about {left:.0f} s left"
            )
