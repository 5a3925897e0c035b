"""The independent runs of a study on a process pool, with live progress.

A study (:mod:`sglib.runs.studies`) plans its runs as :class:`Job` s; :func:`run_jobs`
trains the missing ones with joblib (Varoquaux et al., https://joblib.readthedocs.io):
pretrainings first, then the downstream runs that may use them. Each run seeds itself
(``seed_everything``) and uses one torch thread, so the pool gives the same files as a
serial run; cached runs are skipped in the parent without starting a worker.

The backend is joblib's: ``loky`` (local processes, the default) or any backend joblib
knows, e.g. ``dask`` on a ``dask.distributed`` cluster (docs/distributed.md).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import joblib

from sglib.core import paths
from sglib.core.config import Config
from sglib.core.fingerprint import code_fingerprint
from sglib.runs import experiments, results


@dataclass(frozen=True)
class Job:
    """One run of a study: ``mode`` is ``pretrain`` or a downstream mode; PF and URL name
    the pretraining run they start from."""

    mode: str
    config: Config
    name: str
    pretrained: str | None = None


def default_workers() -> int:
    """Workers of the pool: SGLIB_WORKERS, else the machine's cores."""
    return int(os.environ.get("SGLIB_WORKERS") or os.cpu_count() or 1)


def is_cached(job: Job, dataset_key: str) -> bool:
    """Whether a complete run with the job's current cache key exists (no training)."""
    if job.mode == "pretrain":
        key = experiments.pretrain_key(job.config, dataset_key, code_fingerprint("pretrain"))
    else:
        pretrained_key = results.load_config(job.pretrained, job.config)["key"] if job.pretrained else None
        key = experiments.downstream_key(job.config, dataset_key, code_fingerprint("downstream"), job.mode, pretrained_key)
    return results.is_complete(job.name, key, job.config)


_datasets: dict = {}  # per worker process: the dataset of each data/graph config, loaded once


def _environment() -> dict[str, str]:
    """The parent's SGLIB_* variables (results, cache and build folders), for the workers."""
    return {k: v for k, v in os.environ.items() if k.startswith("SGLIB_")}


def _train(job: Job, force: bool, environment: dict[str, str]) -> tuple[str, float]:
    """Train one job in a worker (a pooled process may have served another study before:
    it takes the parent's SGLIB_* variables and the job's output route); returns (name, seconds)."""
    from sglib.data.dataset import load_sequences

    for name in [k for k in os.environ if k.startswith("SGLIB_")]:
        del os.environ[name]
    os.environ.update(environment)
    paths.route_outputs(job.config)
    started = time.perf_counter()
    cache_key = (job.config.data, job.config.graph)
    if cache_key not in _datasets:
        _datasets[cache_key] = load_sequences(job.config)
    dataset = _datasets[cache_key]
    if job.mode == "pretrain":
        experiments.pretrain(job.config, dataset, force=force, name=job.name)
    else:
        experiments.downstream(job.config, dataset, job.mode, pretrained=job.pretrained, force=force, name=job.name)
    return job.name, time.perf_counter() - started


def _progress(message: str) -> None:
    print(f"sglib: {message}", file=sys.stderr, flush=True)


def _needs_training(job: Job, dataset_key: str, force: bool, retrained: set[str]) -> bool:
    if force or job.pretrained in retrained:
        return True
    if job.pretrained and not (results.run_dir(job.pretrained, job.config) / results.MARKER).is_file():
        return True
    return not is_cached(job, dataset_key)


def _train_all(todo: list[Job], force: bool, workers: int, backend: str):
    """(name, seconds) of each job as it finishes, on the pool (a local pool of one: in this process)."""
    n_jobs = min(workers, len(todo))
    local_and_alone = backend == "loky" and n_jobs == 1
    with joblib.parallel_config(backend="sequential" if local_and_alone else backend, n_jobs=n_jobs):
        yield from joblib.Parallel(return_as="generator_unordered")(joblib.delayed(_train)(job, force, _environment()) for job in todo)


def run_jobs(jobs: list[Job], dataset_key: str, *, force: bool = False, workers: int | None = None,
             backend: str = "loky") -> None:
    """Train every job that is not cached (all of them with ``force``), pretrainings first,
    on ``workers`` processes of ``backend``; prints each run as it ends, with runs done /
    total, elapsed time and an estimate of the time left."""
    workers = workers or default_workers()
    pretrainings = [j for j in jobs if j.mode == "pretrain"]
    first = [j for j in pretrainings if _needs_training(j, dataset_key, force, set())]
    retrained = {j.name for j in first}
    later = [j for j in jobs if j.mode != "pretrain"]
    total = len(first) + sum(_needs_training(j, dataset_key, force, retrained) for j in later)
    if not total:
        return
    _progress(f"{total} of {len(jobs)} run(s) to train on up to {min(workers, total)} worker(s) ({backend})")
    done, started = 0, time.perf_counter()
    for wave in (first, None):
        todo = wave if wave is not None else [j for j in later if _needs_training(j, dataset_key, force, retrained)]
        for name, seconds in _train_all(todo, force, workers, backend) if todo else ():
            done += 1
            elapsed = time.perf_counter() - started
            left = max(total - done, 0) * elapsed / done
            _progress(f"[{done}/{total}] {name} done in {seconds:.0f} s; elapsed {elapsed:.0f} s, about {left:.0f} s left")
