"""The study runner (sglib.runs.execution.runner): a process pool gives the same runs as a serial run,
cached runs are skipped, and progress is reported."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from sglib.runs.store import results
from sglib.runs.execution.runner import Job, run_jobs


def _jobs(config):
    seeds = [config.override(seed=s) for s in (0, 1)]
    return [Job("pretrain", seeds[1], "pretrain-seed1"),
            Job("baseline_no_aug", seeds[0], "baseline_no_aug"),
            Job("pf", seeds[1], "pf-seed1", "pretrain-seed1")]


def test_pool_and_serial_runs_are_identical(fixture_workspace, tmp_path, monkeypatch, capsys):
    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    saved = {}
    for workers in (1, 2):
        folder = tmp_path / f"results-{workers}"
        monkeypatch.setenv("SGLIB_RESULTS", str(folder))
        run_jobs(_jobs(config), workers=workers)
        saved[workers] = {run: (folder / run / "predictions.npz").read_bytes() for run in ("baseline_no_aug", "pf-seed1")}
        assert results.is_complete("pretrain-seed1", results.load_config("pretrain-seed1")["key"])
    assert saved[1] == saved[2]
    err = capsys.readouterr().err
    assert "[3/3]" in err and "left" in err
    run_jobs(_jobs(config), workers=2)  # everything cached: nothing to train, no output
    assert "run(s) to train" not in capsys.readouterr().err
    assert np.load(tmp_path / "results-2" / "pf-seed1" / "predictions.npz")["y_pred"].shape[0] > 0


def test_dask_cluster_gives_the_same_runs(fixture_workspace, tmp_path, monkeypatch):
    """The same jobs on joblib's Dask backend (a local dask.distributed cluster stands in for
    a SLURM or cloud cluster, docs/distributed.md) give byte-identical runs."""
    from dask.distributed import Client, LocalCluster

    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    jobs = _jobs(config)[1:2]  # one downstream run without a pretraining
    saved = {}
    for backend in ("loky", "dask"):
        folder = tmp_path / f"results-{backend}"
        monkeypatch.setenv("SGLIB_RESULTS", str(folder))
        if backend == "dask":
            with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster):
                run_jobs(jobs, workers=2, backend="dask")
        else:
            run_jobs(jobs, workers=1)
        saved[backend] = (folder / "baseline_no_aug" / "predictions.npz").read_bytes()
    assert saved["loky"] == saved["dask"]


def test_reading_cached_runs_does_not_import_lightning():
    """Lightning takes ~5 s to import and only training needs it: the modules that plan, key and
    read runs (what every notebook and ``sglib status`` import) leave it to sglib.runs.execution.fit and
    sglib.runs.execution.sweep_trial, which import it when a run trains."""
    readers = ("plan", "status", "experiments", "studies", "headline", "ssl_map", "sweep", "results")
    code = (f"import sys; import {', '.join('sglib.runs.' + m for m in readers)}; "
            "print([m for m in ('pytorch_lightning', 'lightning_fabric', 'sglib.learn.modules') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
