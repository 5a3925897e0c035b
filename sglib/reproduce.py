"""``sglib reproduce``: papermill runs the numbered notebooks (docs/design.md).

First every run the chosen notebooks use and that is missing or stale (every run with
``force``) is trained on one pool (:func:`sglib.runs.studies.plan.train_studies`); the
notebooks then find their runs cached and tabulate and plot, two at a time (one lane per
worker, SGLIB_WORKERS; one thread per numerical library in each, :func:`one_thread_per_library`).
The dataset (mini-ROAD's build, its box RIDs and graphs) is prepared once, in a process of its
own: the notebooks that read it start when it is ready, and those that read saved runs only run
beside it, on one lane fewer (its pools take a lane's cores; what each notebook reads is declared
once, in :mod:`sglib.runs.store.graph`). Each
notebook runs with kernel python3 and the repository root as working directory; executed
copies go to ``build/notebooks/<profile>/``; the canonical run (the committed store: profile
``paper`` on mini-ROAD) also writes each one back into ``notebooks/`` in its deterministic form
(:mod:`sglib.executed`), any other run never writes there. One progress line per notebook; the first
failing notebook stops the run and names its failing cell. Parameters a notebook does not declare in its
``parameters`` cell are rejected before anything runs.
"""

from __future__ import annotations

import functools
import inspect
import os
import sys
import time
from pathlib import Path

from sglib.core import paths
from sglib.runs.store import graph
from sglib.core.errors import InputError


class NotebookFailed(RuntimeError):
    """A notebook raised; the message names the notebook and the failing cell."""


def notebooks() -> list[Path]:
    return sorted(paths.notebooks_dir().glob("[0-9][0-9]_*.ipynb"))


def select(only: list[str] | None = None, start_from: str | None = None) -> list[Path]:
    """The notebooks to run: all, ``only`` some (by name or number prefix), or from one on."""
    available = notebooks()
    by_name = {p.stem: p for p in available}

    def resolve(name: str) -> Path:
        matches = [p for stem, p in by_name.items() if stem == name or stem.split("_", 1)[0] == name]
        if len(matches) != 1:
            raise InputError(f"unknown notebook {name!r} (choose from {', '.join(by_name)})")
        return matches[0]

    if only:
        chosen = {resolve(n) for n in only}
        return [p for p in available if p in chosen]
    if start_from:
        first = resolve(start_from)
        return available[available.index(first) :]
    return available


def _parameters_cell(notebook: Path) -> int:
    import nbformat

    cells = nbformat.read(str(notebook), as_version=4).cells
    return next(i for i, c in enumerate(cells) if "parameters" in c.metadata.get("tags", []))


def check_parameters(notebook: Path, parameters: dict) -> None:
    import papermill

    declared = set(papermill.inspect_notebook(str(notebook)))
    unknown = set(parameters) - declared
    if unknown:
        raise InputError(
            f"{notebook.name}: unknown parameter(s) {', '.join(sorted(unknown))} "
            f"(declared: {', '.join(sorted(declared))})"
        )


def studies_of(numbers: list[str]) -> list[str]:
    """The studies the notebooks ``numbers`` need, each once (:func:`sglib.runs.store.graph.studies_of`)."""
    return graph.studies_of(numbers)


def notebook_number(notebook: Path) -> str:
    """``"05"`` for ``05_pf_url_baselines.ipynb``: what the declared graph names notebooks by."""
    return notebook.stem.split("_", 1)[0]


def execution_order(chosen: list[Path]) -> list[Path]:
    """The order notebooks start in: those that read saved runs only (they run while the dataset
    is prepared), then those whose report loads models (the longest when it is not cached), then
    the rest, each group in notebook order (all from the declared graph, :mod:`sglib.runs.store.graph`)."""

    def rank(notebook: Path) -> tuple[bool, bool]:
        number = notebook_number(notebook)
        return graph.reads_dataset(number), not graph.loads_models(number)

    return sorted(chosen, key=rank)


def prepare_dataset(config, cache) -> float:
    """The declared ``dataset`` result (:func:`sglib.data.dataset.load_sequences`: mini-ROAD's build,
    the box RIDs and the graphs, each cached), made once before the notebooks that read it, so no
    two of them build it at once; returns its seconds."""
    from sglib.data.dataset import load_sequences

    started = time.perf_counter()
    load_sequences(config, cache)
    return time.perf_counter() - started


def stale_report_models(store, config, numbers: list[str]) -> frozenset[str]:
    """The runs whose models the reports of notebooks ``numbers`` will load: those of every
    declared report (:func:`sglib.runs.store.graph.reports_of`) not cached under its current
    key. The planner rebuilds those whose checkpoint is gone (a clone without the machine's cache)."""
    import importlib

    models: set[str] = set()
    for report in graph.reports_of(numbers):
        module = importlib.import_module(report.producer.rpartition(".")[0])
        if not module.is_cached(store, config):
            models |= module.models_read(store, config)
    return frozenset(models)


@functools.cache
def kernel_manager_class() -> type:
    """The kernel manager papermill starts each notebook's kernel with: jupyter_client's
    AsyncKernelManager over local IPC sockets (nothing listens on TCP, so ipykernel has no
    unencrypted port to warn about), and without the interrupt jupyter_client sends a kernel
    before shutting it down (papermill shuts down only an idle kernel, whose ipykernel then
    logs a KeyboardInterrupt as an ERROR on every successful notebook). Each kernel's sockets
    are files of their own in Jupyter's runtime folder, removed when it shuts down."""
    import uuid

    from jupyter_client import AsyncKernelManager
    from jupyter_core.paths import jupyter_runtime_dir
    from traitlets import default

    class NotebookKernelManager(AsyncKernelManager):
        @default("transport")
        def _default_transport(self) -> str:
            return "ipc"

        @default("ip")
        def _default_ip(self) -> str:  # socket files of its own (jupyter_client's default is ./kernel-ipc-N)
            Path(jupyter_runtime_dir()).mkdir(parents=True, exist_ok=True)
            return str(Path(jupyter_runtime_dir()) / f"sglib-kernel-{uuid.uuid4().hex}")

        async def _async_interrupt_kernel(self) -> None:
            if not self.shutting_down:
                await super()._async_interrupt_kernel()

    return NotebookKernelManager


#: The numerical libraries' thread counts (OpenMP: torch; OpenBLAS: numpy), read when they load.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread_per_library() -> None:
    """The initializer of every process ``sglib reproduce`` runs beside another (the lanes, whose
    kernels inherit it, and the dataset's preparation): one thread per numerical library where the
    user set no count. The processes already take every core, and a kernel's idle library threads
    would spin while the other lane computes (``benchmarks/fresh_reproduce.py --threads-as-cores``
    measures it)."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def _execute(notebook: str, output: str, parameters: dict, cell_timeout: int) -> dict:
    """Run one notebook with papermill (in a lane's process); returns its seconds, or the
    failing cell and error as plain values."""
    import papermill
    from papermill.exceptions import PapermillExecutionError

    started = time.perf_counter()
    try:
        papermill.execute_notebook(
            notebook,
            output,
            parameters=parameters,
            kernel_name="python3",
            language="python",
            cwd=str(paths.REPO_ROOT),
            execution_timeout=cell_timeout,
            progress_bar=False,
            kernel_manager_class=kernel_manager_class(),
            stderr_file=sys.stderr,  # live training progress (sglib.runs.execution.experiments) as the notebook runs
        )
    except PapermillExecutionError as error:
        return {
            "failed": {
                "cell_index": error.cell_index,
                "source": error.source or "",
                "ename": error.ename,
                "evalue": error.evalue,
            }
        }
    return {"seconds": time.perf_counter() - started}


def _failure(notebook: Path, output: Path, failed: dict) -> NotebookFailed:
    # papermill inserts one cell of injected parameters after the tagged cell
    index = failed["cell_index"]
    cell = index if index <= _parameters_cell(notebook) else index - 1
    source = failed["source"].strip()
    first_line = source.splitlines()[0] if source else ""
    return NotebookFailed(
        f"{notebook.name} failed in cell {cell + 1} `{first_line}` ({failed['ename']}: {failed['evalue']}); "
        f"executed copy: {output}"
    )


def run(
    profile: str = "paper",
    *,
    only: list[str] | None = None,
    start_from: str | None = None,
    road_root: str | None = None,
    force: bool = False,
    extra: dict | None = None,
    cell_timeout: int = 3600,
    lanes: int | None = None,
    settings: dict | None = None,
    log=print,
) -> list[tuple[str, float]]:
    """Train the runs the selected notebooks use, then execute the notebooks ``lanes`` at a
    time (default: the runner's workers) in :func:`execution_order`; one that reads the dataset
    starts once :func:`prepare_dataset` finished (in a process of its own, beside one lane fewer);
    the notebooks only read cached results, so their order does not matter otherwise. ``settings`` are
    :func:`sglib.session.setup`'s depth and trainer keywords (depth_backend, dpt_weights,
    accelerator, devices, precision), passed to every notebook as its upper-case parameter where
    not the default. Returns (name, seconds) per
    notebook in notebook order; the first failure stops the run (no new notebook starts)."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from sglib import executed, session
    from sglib.runs.studies import plan
    from sglib.core.workers import pool_workers
    from sglib.runs.store.results import output_label

    chosen = select(only, start_from)
    defaults = {
        k: p.default for k, p in inspect.signature(session.setup).parameters.items() if p.kind is p.KEYWORD_ONLY
    }
    settings = {
        k: v for k, v in (settings or {}).items() if v != defaults[k]
    }  # the notebooks declare the same defaults
    parameters = {
        "PROFILE": profile,
        "ROAD_ROOT": road_root,
        "FORCE": False,
        **{k.upper(): v for k, v in settings.items()},
        **(extra or {}),
    }
    for notebook in chosen:
        check_parameters(notebook, parameters)
    total = time.perf_counter()
    config, store = session.setup(profile, road_root, **settings)
    if road_root:  # no silent DPT pass in a notebook: its RIDs come from `sglib depth`
        from sglib.learn.depth_engine import require_rids

        require_rids(config, store.cache)
    out_dir = paths.build_dir() / "notebooks" / (output_label(config, store.cache) or paths.CANONICAL_PROFILE)
    out_dir.mkdir(parents=True, exist_ok=True)
    numbers = [notebook_number(p) for p in chosen]
    models = stale_report_models(store, config, numbers)
    trained = plan.train_studies(store, config, studies_of(numbers), force=force, models=models)
    if trained:
        log(f"trained {len(trained)} run(s) for these notebooks in {time.perf_counter() - total:.1f} s")
    for report in graph.reports_of(numbers):
        if report.before_notebooks:  # several notebooks read it: computed once, not by each of them
            report.resolve()(store, config)
    seconds: dict[Path, float] = {}

    def finished(notebook: Path, result: dict) -> None:
        if "failed" in result:
            raise _failure(notebook, out_dir / notebook.name, result["failed"])
        seconds[notebook] = result["seconds"]
        if store.committed:  # the canonical run only: notebooks/ shows its outputs (sglib.executed)
            executed.write_committed(out_dir / notebook.name, notebook)
        log(f"[{len(seconds)}/{len(chosen)}] {notebook.stem}: {result['seconds']:.1f} s")

    def arguments(notebook: Path) -> tuple:
        return str(notebook), str(out_dir / notebook.name), parameters, cell_timeout

    waiting = execution_order(chosen)
    reading = any(graph.reads_dataset(notebook_number(p)) for p in chosen)

    def prepared(seconds: float) -> None:
        log(f"dataset ready in {seconds:.1f} s")

    lanes = min(lanes or pool_workers(), len(chosen))
    if lanes <= 1:
        if reading:
            prepared(prepare_dataset(config, store.cache))
        for notebook in waiting:
            finished(notebook, _execute(*arguments(notebook)))
    elif waiting:
        spawn = multiprocessing.get_context("spawn")
        apart = {"mp_context": spawn, "initializer": one_thread_per_library}
        with ProcessPoolExecutor(lanes, **apart) as pool, ProcessPoolExecutor(1, **apart) as data:
            preparing = data.submit(prepare_dataset, config, store.cache) if reading else None
            running = {}
            try:
                while waiting or running:
                    ready = preparing is None or preparing.done()
                    if preparing is not None and ready:
                        prepared(preparing.result())
                        preparing = None
                    startable = [p for p in waiting if ready or not graph.reads_dataset(notebook_number(p))]
                    free = (lanes if ready else lanes - 1) - len(running)  # its pools take a lane's cores
                    for notebook in startable[:free]:
                        waiting.remove(notebook)
                        running[pool.submit(_execute, *arguments(notebook))] = notebook
                    done, _ = wait([*running, *([preparing] if preparing else [])], return_when=FIRST_COMPLETED)
                    for future in sorted(done - {preparing}, key=lambda f: running[f].name):
                        finished(running.pop(future), future.result())
            except BaseException:
                waiting.clear()  # no new notebook starts; the running ones finish
                raise
    log(f"done: {len(chosen)} notebook(s) in {time.perf_counter() - total:.1f} s")
    return [(p.stem, seconds[p]) for p in chosen]
