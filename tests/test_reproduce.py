"""``sglib reproduce``: notebook selection, parameter checks, and real papermill runs of
small notebooks (a passing one and a failing one)."""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
import pytest

from sglib.core import paths
from sglib import reproduce
from sglib.runs.store import graph
from sglib.cli import main
from sglib.core.errors import InputError


def _notebook(path, *cells, parameters="PROFILE = None\nROAD_ROOT = None\nFORCE = False"):
    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
        "language_info": {"name": "python"},
    }
    nb.cells = [nbformat.v4.new_code_cell(parameters, metadata={"tags": ["parameters"]})] + [
        nbformat.v4.new_code_cell(c) for c in cells
    ]
    nbformat.write(nb, path)


@pytest.fixture()
def notebook_dir(tmp_path, monkeypatch):
    folder = tmp_path / "notebooks"
    folder.mkdir()
    monkeypatch.setattr(paths, "notebooks_dir", lambda: folder)
    monkeypatch.setenv("SGLIB_BUILD", str(tmp_path / "build"))
    own = {f"notebook:0{n}": graph.Result(f"notebook:0{n}", "notebook", "-", "-", "committed") for n in (1, 2, 3)}
    monkeypatch.setattr(graph, "BY_NAME", {**graph.BY_NAME, **own})  # the test's notebooks read nothing declared
    return folder


def test_repository_notebooks_are_numbered_and_declare_the_parameters():
    names = [p.stem for p in reproduce.notebooks()]
    assert names[:8] == [
        "01_data_and_depth",
        "02_graph_building",
        "03_encoder",
        "04_pretraining",
        "05_pf_url_baselines",
        "06_confusion_matrices",
        "07_umap",
        "08_attention_figures",
    ]
    for notebook in reproduce.notebooks():
        reproduce.check_parameters(notebook, {"PROFILE": "smoke", "ROAD_ROOT": None, "FORCE": False})
        nb = json.loads(notebook.read_text())
        assert nb["metadata"]["kernelspec"]["name"] == "python3"
        assert sum("parameters" in c["metadata"].get("tags", []) for c in nb["cells"]) == 1
        assert not any(
            "injected-parameters" in c["metadata"].get("tags", []) for c in nb["cells"]
        )  # outputs: test_executed


def test_select_by_name_number_and_from():
    assert [p.stem for p in reproduce.select(only=["07"])] == ["07_umap"]
    assert [p.stem for p in reproduce.select(only=["08_attention_figures", "06"])] == [
        "06_confusion_matrices",
        "08_attention_figures",
    ]
    assert reproduce.select(start_from="07_umap")[0].stem == "07_umap"
    with pytest.raises(InputError, match="unknown notebook"):
        reproduce.select(only=["99_nothing"])


def test_unknown_parameter_is_rejected_before_anything_runs(notebook_dir, capsys):
    _notebook(notebook_dir / "01_a.ipynb", "open('ran', 'w')")
    with pytest.raises(InputError, match="unknown parameter"):
        reproduce.run("smoke", extra={"EPOCHS": 3})
    assert main(["reproduce", "--profile", "smoke", "-p", "EPOCHS=3"]) == 2
    assert "unknown parameter" in capsys.readouterr().err


def test_runs_in_order_and_reports_each_notebook(notebook_dir, tmp_path, capfd):
    marker = tmp_path / "order.txt"
    for i in (1, 2):
        _notebook(notebook_dir / f"0{i}_step.ipynb", f"open({str(marker)!r}, 'a').write(f'{i}:{{PROFILE}};')")
    lines = []
    timings = reproduce.run("smoke", lanes=1, log=lines.append)
    assert [name for name, _ in timings] == ["01_step", "02_step"]
    assert marker.read_text() == "1:smoke;2:smoke;"
    assert lines[0].startswith("[1/2] 01_step:") and lines[-1].startswith("done: 2 notebook(s)")
    assert (tmp_path / "build" / "notebooks" / "smoke" / "02_step.ipynb").is_file()
    kernel_lines = [line for line in capfd.readouterr().err.splitlines() if "WARNING" in line or "ERROR" in line]
    assert kernel_lines == [], "a successful run prints no kernel warning or error (reproduce.kernel_manager_class)"


def test_failing_notebook_stops_the_run_and_names_the_cell(notebook_dir, tmp_path, capsys):
    marker = tmp_path / "second-ran"
    _notebook(notebook_dir / "01_fails.ipynb", "x = 1", "raise ValueError('broken on purpose')")
    _notebook(notebook_dir / "02_after.ipynb", f"open({str(marker)!r}, 'w')")
    with pytest.raises(
        reproduce.NotebookFailed,
        match=(
            r"01_fails.ipynb failed in cell 3 `raise ValueError\('broken on purpose'\)` "
            r"\(ValueError: broken on purpose\)"
        ),
    ):
        reproduce.run("smoke", lanes=1, log=lambda _: None)
    assert not marker.exists()
    assert main(["reproduce", "--profile", "smoke"]) == 1
    assert "01_fails.ipynb failed in cell" in capsys.readouterr().err


def test_notebooks_that_read_runs_only_run_beside_the_dataset_preparation(notebook_dir, tmp_path, monkeypatch):
    """The dataset is prepared once, in a process of its own: the notebooks the graph declares reading
    saved runs only run while it is prepared, on one lane fewer (its pools take a lane's cores);
    those reading the dataset start when it is ready."""
    declared = {
        f"notebook:{n}": graph.Result(f"notebook:{n}", "notebook", "-", "-", "committed", reads)
        for n, reads in (("01", ("dataset",)), ("02", ("dataset",)), ("03", ()), ("04", ()), ("05", ()))
    }  # 03-05 read no dataset (nothing to train either)
    monkeypatch.setattr(graph, "BY_NAME", {**graph.BY_NAME, **declared})
    beside, prepared, threads = tmp_path / "beside.log", tmp_path / "prepared", tmp_path / "threads"
    monkeypatch.setenv("PREPARED_MARKER", str(prepared))
    monkeypatch.setenv("BESIDE_MARKER", str(beside))
    monkeypatch.setattr(reproduce, "prepare_dataset", _slow_preparation)
    for name in ("01_reads_data", "02_reads_data"):
        _notebook(notebook_dir / f"{name}.ipynb", f"assert open({str(prepared)!r}).read() == 'True'")
    for n in ("03", "04"):
        ran = f"import time; open({str(beside)!r}, 'a').write('start {n}\\n'); time.sleep(0.5)"
        _notebook(notebook_dir / f"{n}_reads_runs.ipynb", ran, f"open({str(beside)!r}, 'a').write('end {n}\\n')")
    counts = "os.environ['OMP_NUM_THREADS'] + ',' + os.environ['OPENBLAS_NUM_THREADS']"
    _notebook(notebook_dir / "05_reads_runs.ipynb", f"import os; open({str(threads)!r}, 'w').write({counts})")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")  # a count the user set is kept
    order = [p.stem for p in reproduce.execution_order(reproduce.select())]
    assert order[:2] == ["03_reads_runs", "04_reads_runs"] and order[-2:] == ["01_reads_data", "02_reads_data"]
    lines = []
    reproduce.run("smoke", lanes=2, log=lines.append)
    assert prepared.read_text() == "True"  # notebooks 03 and 04 ran while the dataset was prepared
    assert beside.read_text().split() == ["start", "03", "end", "03", "start", "04", "end", "04"]  # one at a time
    assert threads.read_text() == "1,3"  # a lane's kernel: one thread per library unless the user set one
    readers = [i for i, line in enumerate(lines) if "_reads_data:" in line]
    assert len(readers) == 2 and lines.index("dataset ready in 0.0 s") < min(readers)


def _slow_preparation(config, cache) -> float:
    """A stand-in for :func:`reproduce.prepare_dataset` (spawned: importable at module level) that
    waits until both runs-only notebooks ran, then marks the dataset prepared."""
    import os
    import time

    beside = Path(os.environ["BESIDE_MARKER"])
    for _ in range(600):
        if beside.exists() and beside.read_text().count("end") == 2:
            break
        time.sleep(0.1)
    Path(os.environ["PREPARED_MARKER"]).write_text(str(beside.exists() and beside.read_text().count("end") == 2))
    return 0.0


def test_the_dataset_prepared_in_a_spawned_process_is_the_one_the_notebooks_load(road_copy, cache):
    """:func:`reproduce.prepare_dataset` as ``sglib reproduce`` runs it (config and cache pickled to a
    spawned process) fills the cache; loading the dataset afterwards rewrites nothing."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from sglib.core.cache import GRAPHS
    from sglib.core.config import profile_config
    from sglib.data.dataset import load_sequences

    config = profile_config("smoke", data={"road_root": str(road_copy)})
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as data:
        assert data.submit(reproduce.prepare_dataset, config, cache).result() > 0
    graphs = {p: p.stat().st_mtime_ns for p in (cache.root / GRAPHS).rglob("*") if p.is_file()}
    assert graphs
    assert len(load_sequences(config, cache)) > 0
    assert {p: p.stat().st_mtime_ns for p in graphs} == graphs


def test_every_notebook_is_declared_in_the_graph_and_every_declared_notebook_exists():
    numbers = [reproduce.notebook_number(p) for p in reproduce.notebooks()]
    declared = [r.name.split(":")[1] for r in graph.RESULTS if r.kind == "notebook"]
    assert numbers == declared
    assert all(
        graph.notebook_result(n).producer == f"notebooks/{p.name}" for n, p in zip(numbers, reproduce.notebooks())
    )
    assert all(read in graph.BY_NAME for r in graph.RESULTS for read in r.reads)


def test_notebooks_the_graph_says_read_runs_only_do_not_load_the_dataset():
    """What the graph declares (no ``dataset`` among a notebook's reads), for the repository's
    notebooks: no call that loads or locates the dataset."""
    runs_only = [
        reproduce.notebook_number(p)
        for p in reproduce.notebooks()
        if not graph.reads_dataset(reproduce.notebook_number(p))
    ]
    assert runs_only == ["05", "06", "07", "09", "11", "12", "16", "17"]
    for notebook in reproduce.select(only=runs_only):
        source = "\n".join(
            "".join(c["source"]) for c in json.loads(notebook.read_text())["cells"] if c["cell_type"] == "code"
        )
        assert not any(
            call in source for call in ("load_sequences", "load_annotations", "dataset_location", "dataset_root")
        ), notebook.name


def test_a_report_whose_models_are_gone_is_rebuilt_by_reproduce(tmp_path, monkeypatch):
    """A clone whose cache lacks the models of seeds other than 0 (they live in the machine's
    cache only) and whose explanation report is stale: ``sglib reproduce --only 15`` retrains
    the runs whose models the report loads, and notebook 15 runs (smoke profile)."""
    from sglib import session
    from sglib.runs.execution.runner import jobs_to_train
    from sglib.runs.reports import explanation_truth
    from sglib.runs.studies import plan

    for variable, folder in (("SGLIB_RESULTS", "results"), ("SGLIB_FIGURES", "figures"), ("SGLIB_BUILD", "build")):
        monkeypatch.setenv(variable, str(tmp_path / folder))
    config, store = session.setup("smoke")
    plan.train_studies(store, config, ["seeds"], workers=1)
    gone = {
        run
        for run in explanation_truth.models_read(store, config) | {"pretrain-seed1"}
        if graph.checkpoint_home(run, None if "pretrain" not in run else "pretrain") == "cache"
    }
    for run in gone:
        store.checkpoint(run).unlink()
    assert gone and all(store.checkpoint(run) is None for run in gone)
    jobs = plan.planned_jobs(config, ["seeds"])
    assert jobs_to_train(store, jobs) == [], "every run is cached: without a stale report nothing is retrained"
    models = reproduce.stale_report_models(store, config, ["15"])
    assert models == explanation_truth.models_read(store, config)
    assert {job.name for job in jobs_to_train(store, jobs, models=models)} == gone
    reproduce.run("smoke", only=["15"], lanes=1, log=lambda _: None)
    assert all(store.checkpoint(run) is not None for run in gone)
    assert explanation_truth.is_cached(store, config)
