"""The study runner (sglib.runs.execution.runner): a process pool gives the same runs as a serial run,
cached runs are skipped, progress is reported, the store the parent decided is where workers
write, and only the paper's runs keep a checkpoint in their folder."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from sglib.runs.execution.runner import Job, jobs_to_train, run_jobs
from sglib.runs.store import graph, results
from sglib.runs.store.results import ResultsStore


def _jobs(config):
    seeds = [config.override(seed=s) for s in (0, 1)]
    return [
        Job("pretrain", seeds[1], "pretrain-seed1"),
        Job("baseline_no_aug", seeds[0], "baseline_no_aug"),
        Job("pf", seeds[1], "pf-seed1", "pretrain-seed1"),
    ]


def test_pool_and_serial_runs_are_identical(fixture_workspace, cache, tmp_path, monkeypatch, capsys):
    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "elsewhere"))  # the workers get the cache with the store
    saved = {}
    for workers in (1, 2):
        folder = tmp_path / f"results-{workers}"
        # not SGLIB_RESULTS nor SGLIB_CACHE: the workers write where the parent decided
        store = ResultsStore(folder, tmp_path / f"figures-{workers}", cache)
        run_jobs(store, _jobs(config), workers=workers)
        saved[workers] = {
            run: (folder / run / "predictions.npz").read_bytes() for run in ("baseline_no_aug", "pf-seed1")
        }
        assert store.is_complete("pretrain-seed1", store.load_config("pretrain-seed1")["key"])
    assert saved[1] == saved[2]
    assert not (tmp_path / "results").exists(), "a worker wrote to the environment's folder, not the store it was given"
    assert not (tmp_path / "elsewhere").exists(), "a worker used the environment's cache, not the store's"
    err = capsys.readouterr().err
    assert "[3/3]" in err and "left" in err
    run_jobs(store, _jobs(config), workers=2)  # everything cached: nothing to train, no output
    assert "run(s) to train" not in capsys.readouterr().err
    assert np.load(tmp_path / "results-2" / "pf-seed1" / "predictions.npz")["y_pred"].shape[0] > 0


def test_dask_cluster_gives_the_same_runs(fixture_workspace, cache, tmp_path):
    """The same jobs on joblib's Dask backend (a local dask.distributed cluster stands in for
    a SLURM or cloud cluster, docs/distributed.md) give byte-identical runs."""
    from dask.distributed import Client, LocalCluster

    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    jobs = _jobs(config)[1:2]  # one downstream run without a pretraining
    saved = {}
    for backend in ("loky", "dask"):
        folder = tmp_path / f"results-{backend}"
        store = ResultsStore(folder, tmp_path / f"figures-{backend}", cache)
        if backend == "dask":
            with (
                LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
                Client(cluster),
            ):
                run_jobs(store, jobs, workers=2, backend="dask")
        else:
            run_jobs(store, jobs, workers=1)
        saved[backend] = (folder / "baseline_no_aug" / "predictions.npz").read_bytes()
    assert saved["loky"] == saved["dask"]
    assert not (tmp_path / "results").exists(), (
        "the dask worker wrote to the environment's folder, not the store it was given"
    )


def test_where_the_declared_graph_keeps_each_runs_checkpoint():
    assert graph.checkpoint_home("sslmap-level1-pretrain-seed2", "pretrain") == "cache"
    assert (
        graph.checkpoint_home("pf-seed3", "downstream")
        == graph.checkpoint_home("baseline_aug-seed1", "downstream")
        == "cache"
    )
    assert graph.checkpoint_home("pf", "downstream") == graph.checkpoint_home("pretrain", "pretrain") == "committed"
    for name in ("labels-0.05-pf-seed1", "sslmap-level1-labels-0.05-pf"):  # their test predictions read them
        assert graph.checkpoint_home(name, "downstream") == "cache", name
    assert graph.checkpoint_home("ablation-conv-rgcn-pf", "downstream") == "discarded"


def test_only_the_paper_runs_keep_a_checkpoint(fixture_workspace, cache, tmp_path):
    """A pretraining other than the main one, and a method of the headline on another seed,
    keep their checkpoint in the cache (by key); a PF/URL run that must retrain after that cached
    checkpoint is gone brings its pretraining back into the plan, and a run whose model a stale
    report needs is trained again when its cached checkpoint is gone, to the same bytes."""
    config, ds = fixture_workspace(pretrain={"epochs": 1}, downstream={"epochs": 1, "baseline_epochs": 1})
    store = ResultsStore.for_config(config, cache)
    jobs = _jobs(config)
    run_jobs(store, jobs, workers=1)
    assert store.root == tmp_path / "results"

    cached = store.cached_checkpoint(store.run_key("pretrain-seed1"))
    assert cached.is_relative_to(cache.root), "a cached checkpoint lives in the store's cache"
    assert not (store.run_dir("pretrain-seed1") / results.CHECKPOINT).exists()
    assert cached.is_file() and store.checkpoint("pretrain-seed1") == cached
    assert not (store.run_dir("pf-seed1") / results.CHECKPOINT).exists()
    assert store.checkpoint("pf-seed1") == store.cached_checkpoint(store.run_key("pf-seed1"))
    assert (store.run_dir("baseline_no_aug") / results.CHECKPOINT).is_file()  # one of the paper's five
    assert jobs_to_train(store, jobs) == []

    cached.unlink()
    assert store.checkpoint("pretrain-seed1") is None
    assert jobs_to_train(store, jobs) == [], "no dependent retrains: the pretraining is not retrained for nothing"
    (store.run_dir("pf-seed1") / results.MARKER).unlink()  # the PF run must retrain, from a checkpoint that is gone
    assert [j.name for j in jobs_to_train(store, jobs)] == ["pretrain-seed1", "pf-seed1"]
    run_jobs(store, jobs, workers=1)
    assert cached.is_file() and store.has_run("pf-seed1")
    assert not (store.run_dir("pretrain-seed1") / results.CHECKPOINT).exists()
    assert jobs_to_train(store, jobs) == []

    model = store.checkpoint("pf-seed1")
    before = (model.read_bytes(), (store.run_dir("pf-seed1") / results.PREDICTIONS).read_bytes())
    model.unlink()
    assert jobs_to_train(store, jobs) == [], "nothing reads the model: nothing is rebuilt"
    assert [j.name for j in jobs_to_train(store, jobs, models=frozenset({"pf-seed1"}))] == ["pf-seed1"]
    run_jobs(store, jobs, workers=1, models=frozenset({"pf-seed1"}))
    assert (model.read_bytes(), (store.run_dir("pf-seed1") / results.PREDICTIONS).read_bytes()) == before


def test_reading_cached_runs_does_not_import_lightning():
    """Lightning takes ~5 s to import and only training needs it: the modules that plan, key and
    read runs (what every notebook and ``sglib status`` import) leave it to sglib.runs.execution.fit and
    sglib.runs.execution.sweep_trial, which import it when a run trains."""
    readers = (
        "studies.plan",
        "store.status",
        "execution.experiments",
        "execution.runner",
        "studies.designs",
        "studies.headline",
        "studies.ssl_map",
        "execution.sweep",
        "store.results",
        "store.keys",
        "store.provenance",
    )
    code = (
        f"import sys; import {', '.join('sglib.runs.' + m for m in readers)}; "
        "print([m for m in ('pytorch_lightning', 'lightning_fabric', 'sglib.learn.modules') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _visible_device(seconds: float) -> str:
    """What a worker sees in CUDA_VISIBLE_DEVICES, after ``seconds`` (to keep it busy)."""
    import os
    import time

    time.sleep(seconds)
    return os.environ.get("CUDA_VISIBLE_DEVICES", "")


def test_each_worker_gets_one_gpu_of_a_faked_two(monkeypatch):
    """Runs on one GPU each, with 2 GPUs (faked): 2 workers, each seeing its own GPU only
    through CUDA_VISIBLE_DEVICES (real loky processes); CPU runs: no GPU, as before."""
    import torch

    from sglib.core.config import profile_config
    from sglib.runs.execution import runner

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.delenv("CUDA_VISIBLE_DEVICES", raising=False)
    cpu = profile_config("smoke")
    gpu = cpu.override(trainer={"accelerator": "gpu"})
    assert runner.job_gpus([Job("pretrain", cpu, "p")]) == []
    assert (
        runner.job_gpus([Job("pretrain", gpu.override(trainer={"devices": 2}), "p")]) == []
    )  # a DDP run takes them all
    assert runner.job_gpus([Job("pretrain", gpu, "p"), Job("pf", gpu, "pf", "p")]) == ["0", "1"]
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3,5")
    assert runner.visible_gpus() == ["3", "5"]

    executor, slots = runner._executor("loky", 4, ["3", "5"])
    assert slots == 2
    try:
        first, second = (
            executor.submit(_visible_device, 0.5),
            executor.submit(_visible_device, 0.5),
        )  # both busy at once
        assert {executor.busy[first], executor.busy[second]} == set(executor.pools)
        assert sorted((first.result(), second.result())) == ["3", "5"]
    finally:
        executor.shutdown()
    assert runner._executor("loky", 4, [])[1] == 4  # CPU workers as always
