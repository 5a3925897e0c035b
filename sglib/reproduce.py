"""``sglib reproduce``: papermill runs the numbered notebooks in order (docs/design.md).

First every run the chosen notebooks use and that is missing or stale (every run with
``force``) is trained on one pool (:func:`sglib.runs.plan.train_notebook_runs`); the
notebooks then find their runs cached and tabulate and plot. Each notebook runs with kernel
python3 and the repository root as working directory; executed copies go to
``build/notebooks/<profile>/``. One progress line per notebook; the first failing notebook
stops the run and names its failing cell. Parameters a notebook does not declare in its
``parameters`` cell are rejected before anything runs.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from sglib.core import paths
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
        raise InputError(f"{notebook.name}: unknown parameter(s) {', '.join(sorted(unknown))} (declared: {', '.join(sorted(declared))})")


def run(
    profile: str = "paper",
    *,
    only: list[str] | None = None,
    start_from: str | None = None,
    road_root: str | None = None,
    force: bool = False,
    extra: dict | None = None,
    cell_timeout: int = 3600,
    log=print,
) -> list[tuple[str, float]]:
    """Execute the selected notebooks in order; returns (name, seconds) per notebook."""
    import papermill
    from papermill.exceptions import PapermillExecutionError

    from sglib import session
    from sglib.runs import plan

    chosen = select(only, start_from)
    parameters = {"PROFILE": profile, "ROAD_ROOT": road_root, "FORCE": False, **(extra or {})}
    for notebook in chosen:
        check_parameters(notebook, parameters)
    label = f"road-{profile}" if road_root else profile
    out_dir = paths.build_dir() / "notebooks" / label
    out_dir.mkdir(parents=True, exist_ok=True)
    timings = []
    total = time.perf_counter()
    trained = plan.train_notebook_runs(session.setup(profile, road_root), [p.stem.split("_", 1)[0] for p in chosen], force=force)
    if trained:
        log(f"trained {len(trained)} run(s) for these notebooks in {time.perf_counter() - total:.1f} s")
    for i, notebook in enumerate(chosen, 1):
        started = time.perf_counter()
        try:
            papermill.execute_notebook(
                str(notebook),
                str(out_dir / notebook.name),
                parameters=parameters,
                kernel_name="python3",
                language="python",
                cwd=str(paths.REPO_ROOT),
                execution_timeout=cell_timeout,
                progress_bar=False,
                stderr_file=sys.stderr,  # live training progress (sglib.runs.experiments) as the notebook runs
            )
        except PapermillExecutionError as error:
            # papermill inserts one cell of injected parameters after the tagged cell
            cell = error.cell_index if error.cell_index <= _parameters_cell(notebook) else error.cell_index - 1
            first_line = (error.source or "").strip().splitlines()[0] if (error.source or "").strip() else ""
            raise NotebookFailed(
                f"{notebook.name} failed in cell {cell + 1} `{first_line}` ({error.ename}: {error.evalue}); "
                f"executed copy: {out_dir / notebook.name}"
            ) from None
        seconds = time.perf_counter() - started
        timings.append((notebook.stem, seconds))
        log(f"[{i}/{len(chosen)}] {notebook.stem}: {seconds:.1f} s")
    log(f"done: {len(chosen)} notebook(s) in {time.perf_counter() - total:.1f} s")
    return timings
