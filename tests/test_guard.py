"""The output guard (sglib.core.paths, ResultsStore.for_config): only the canonical run writes
into paper_results/ and figures/; a store decided by an entry point is where everything below
it writes; a retraining replaces its run folder only when complete (sglib.runs.store.results)."""

from __future__ import annotations

import hashlib
import re
import stat
import subprocess
import sys

import pytest

from sglib.core import paths
from sglib.core.config import profile_config
from sglib.runs.store import results
from sglib.runs.store.results import ResultsStore
from sglib.runs.store.status import status


def _tree(folder):
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def routed(monkeypatch, tmp_path, cache):
    """Outputs routed under tmp_path; the ``cache`` fixture's folder is also SGLIB_CACHE, for the entry points."""
    monkeypatch.delenv("SGLIB_RESULTS", raising=False)
    monkeypatch.delenv("SGLIB_FIGURES", raising=False)
    monkeypatch.setenv("SGLIB_BUILD", str(tmp_path / "build"))
    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))
    return tmp_path


def test_labels_and_routes(routed, cache):
    assert results.output_label(profile_config("paper"), cache) is None
    assert results.output_label(profile_config("smoke"), cache) == "smoke"
    assert results.output_label(profile_config("paper", data={"road_root": "/x"}), cache) == "road-paper-ground"
    smoke = ResultsStore.for_config(profile_config("smoke"), cache)
    assert (smoke.root, smoke.figures) == (
        routed / "build" / "smoke" / "results",
        routed / "build" / "smoke" / "figures",
    )
    assert (
        not smoke.committed
        and smoke.explanations_dir == smoke.root / "explanations"
        and smoke.sweeps_dir == smoke.root / "sweeps"
    )
    paper = ResultsStore.for_config(profile_config("paper"), cache)
    assert (paper.root, paper.figures) == (paths.REPO_ROOT / "paper_results", paths.REPO_ROOT / "figures")
    assert paper.committed
    assert smoke.figures == routed / "build" / "smoke" / "figures"  # one store's choice does not move another's
    with pytest.raises(TypeError):
        paths.figures_dir()  # no process-wide route: the destination always comes from a config
    assert not hasattr(paths, "route_outputs")


def test_non_canonical_run_refused_in_paper_results(routed, cache, monkeypatch):
    monkeypatch.setenv("SGLIB_RESULTS", str(paths.REPO_ROOT / "paper_results"))
    assert ResultsStore.for_config(profile_config("paper"), cache).root == paths.REPO_ROOT / "paper_results"
    with pytest.raises(paths.OutputGuardError):
        ResultsStore.for_config(profile_config("smoke"), cache)
    with pytest.raises(paths.OutputGuardError):
        ResultsStore.for_config(profile_config("paper", data={"road_root": "/x"}), cache)
    assert ResultsStore.for_config(profile_config("paper"), cache).committed
    monkeypatch.setenv("SGLIB_RESULTS", str(routed / "elsewhere"))
    monkeypatch.setenv("SGLIB_FIGURES", str(paths.REPO_ROOT / "figures" / "inside"))
    with pytest.raises(paths.OutputGuardError):
        ResultsStore.for_config(profile_config("smoke"), cache)  # a folder inside the committed figures/ too


def test_each_depth_source_of_a_road_folder_has_its_own_folder(routed, cache, road_copy, tmp_path):
    """On real ROAD the label names the depth source (backend, and the digest of its inputs):
    the flat ground, two DPT weights and the user's maps never share a build folder."""
    weights = []
    for name in ("a", "b"):
        folder = tmp_path / f"weights-{name}"
        folder.mkdir()
        (folder / "config.json").write_text("{}")
        (folder / "model.safetensors").write_text(name)
        weights.append(str(folder))

    def label(**depth):
        return results.output_label(profile_config("paper", data={"road_root": str(road_copy), **depth}), cache)

    dpt = [label(depth_backend="dpt", dpt_weights=w) for w in weights]
    assert label() == label(depth_backend="ground") == "road-paper-ground"
    assert all(re.fullmatch(r"road-paper-dpt-[0-9a-f]{8}", d) for d in dpt) and dpt[0] != dpt[1]
    assert dpt[0] == label(depth_backend="auto", dpt_weights=weights[0])  # the source, not how it was named
    (road_copy / "depth").mkdir()
    assert re.fullmatch(r"road-paper-files-[0-9a-f]{8}", label())
    config = profile_config("smoke", data={"road_root": str(road_copy), "depth_backend": "ground"})
    assert ResultsStore.for_config(config, cache).root == routed / "build" / "road-smoke-ground" / "results"
    figures = ResultsStore.for_config(config.to_dict(), cache).figures
    assert figures == routed / "build" / "road-smoke-ground" / "figures"


def test_cli_train_on_a_road_folder_leaves_paper_results_untouched(routed, road_copy, capsys):
    from sglib import cli

    before = _tree(paths.REPO_ROOT / "paper_results")
    assert cli.main(["train", "pretrain", "--profile", "smoke", "--road-root", str(road_copy)]) == 0
    out = capsys.readouterr().out.strip().splitlines()[-1]
    run = routed / "build" / "road-smoke-ground" / "results" / "pretrain"
    assert out == str(run)
    assert (run / "metrics.json").is_file()
    assert _tree(paths.REPO_ROOT / "paper_results") == before
    mode = stat.S_IMODE((run / "config.json").stat().st_mode)
    assert mode & 0o044 == 0o044, oct(mode)


def test_interrupted_retrain_keeps_previous_run(fixture_workspace, cache, tmp_path, monkeypatch):
    import pytorch_lightning as pl

    from sglib.runs.execution import experiments
    from sglib.runs.store import results

    config, ds = fixture_workspace()
    store = ResultsStore.for_config(config, cache)
    name = experiments.pretrain(store, config, ds)
    folder = store.run_dir(name)
    assert folder.parent == store.root
    before = _tree(folder)

    def broken_fit(self, *args, **kwargs):
        assert any(p.name.startswith(f"{name}{results.STAGING}") for p in folder.parent.iterdir())
        raise RuntimeError("killed midway")

    monkeypatch.setattr(pl.Trainer, "fit", broken_fit)
    with pytest.raises(RuntimeError, match="killed midway"):
        experiments.pretrain(store, config, ds, force=True)
    assert _tree(folder) == before
    assert store.is_complete(name, store.load_config(name)["key"])
    monkeypatch.undo()  # SGLIB_RESULTS is gone: the store, decided once, still says where the run goes
    monkeypatch.setenv("SGLIB_CACHE", str(tmp_path / "elsewhere"))  # and its cache where the cache goes
    experiments.pretrain(store, config, ds, force=True)  # a completed retraining swaps in, leaving no staging/trash
    assert store.cache is cache and not (tmp_path / "elsewhere").exists()
    assert sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(name)) == [name]
    assert store.is_complete(name, store.load_config(name)["key"])


def test_sweep_retrieve_and_a_notebook_on_the_fixture_leave_committed_results_untouched(routed, road_copy, capsys):
    """`sglib sweep` (smoke mini-ROAD), and a notebook run through `sglib reproduce` and
    `sglib retrieve` on a ROAD folder (no SGLIB_RESULTS / SGLIB_FIGURES) write under build/ only."""
    from sglib import cli

    committed = {name: _tree(paths.REPO_ROOT / name) for name in ("paper_results", "figures")}
    root = ["--profile", "smoke", "--road-root", str(road_copy)]
    assert cli.main(["sweep", "--profile", "smoke", "--trials", "1"]) == 0  # the fixture is too small to sweep
    assert any((routed / "build" / "smoke" / "results" / "sweeps").iterdir())
    assert cli.main(["reproduce", *root, "--only", "05"]) == 0
    assert (
        cli.main(
            ["retrieve", "--run", "pf", "--query", "0", "--k", "1", "--road-root", str(road_copy), "--profile", "smoke"]
        )
        == 0
    )
    assert {name: _tree(paths.REPO_ROOT / name) for name in committed} == committed
    assert (routed / "build" / "road-smoke-ground" / "results" / "pf" / "metrics.json").is_file()
    assert (routed / "build" / "notebooks" / "road-smoke-ground" / "05_pf_url_baselines.ipynb").is_file()


def test_committed_results_are_trained_from_committed_code_only(routed, cache, monkeypatch):
    """A run into paper_results/ is refused while the code runs depend on has uncommitted
    changes (here in a scratch checkout standing in for the repository); a clean tree or a
    change outside those stages lets it start."""
    import subprocess

    from sglib.runs.store import provenance

    checkout = routed / "checkout"
    (checkout / "sglib" / "learn").mkdir(parents=True)
    (checkout / "sglib" / "report").mkdir()
    (checkout / "sglib" / "learn" / "modules.py").write_text("x = 1\n")
    (checkout / "sglib" / "report" / "tables.py").write_text("y = 1\n")
    git = ["git", "-C", str(checkout), "-c", "user.name=t", "-c", "user.email=t@t"]
    for command in (["init", "-q"], ["add", "-A"], ["commit", "-qm", "base"]):
        subprocess.run(git + command, check=True)
    monkeypatch.setattr(paths, "REPO_ROOT", checkout)
    config = profile_config("paper").to_dict()
    (checkout / "sglib" / "report" / "tables.py").write_text("y = 2\n")  # no run depends on it
    assert provenance.uncommitted_code() == []
    store = ResultsStore.for_config(config, cache)
    assert store.committed
    assert store.start_run("pretrain", "key", config).parent == checkout / "paper_results"
    (checkout / "sglib" / "learn" / "modules.py").write_text("x = 2\n")
    assert provenance.uncommitted_code() == ["sglib/learn/modules.py"]
    with pytest.raises(paths.OutputGuardError, match="sglib/learn/modules.py changed: commit first"):
        store.start_run("pretrain", "key", config)
    monkeypatch.setenv("SGLIB_RESULTS", str(routed / "elsewhere"))
    elsewhere = ResultsStore.for_config(config, cache)
    assert not elsewhere.committed
    assert elsewhere.start_run("pretrain", "key", config).parent == routed / "elsewhere"


def test_a_fresh_report_and_its_cached_copy_are_the_same_object_in_the_same_order(tmp_path, cache):
    store = ResultsStore(tmp_path / "results", tmp_path / "figures", cache)
    report = {"key": "k", "checks": {"url": 1.0, "baseline_no_aug": float("nan"), "pf": 2}, "b": [1], "a": 0}
    fresh = store.save_report("r", report)
    cached = store.cached_report("r", "k")
    assert fresh == cached and list(fresh) == list(cached) and list(fresh["checks"]) == list(cached["checks"])
    assert fresh["checks"]["baseline_no_aug"] is None and store.cached_report("r", "other") is None


def test_a_killed_trainings_staging_folder_is_listed_by_status_and_removed_by_the_next_training(tmp_path, cache):
    store = ResultsStore.for_config(profile_config("smoke"), cache, tmp_path / "results", tmp_path / "figures")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    leftover = store.root / f"pretrain{results.STAGING}{dead.pid}"
    (leftover / "checkpoints").mkdir(parents=True)
    assert store.leftovers() == [leftover]
    rows = status(store, {}, "smoke")
    assert [(r["run"], r["state"]) for r in rows] == [(leftover.name, "leftover")]
    store.start_run("pretrain", "key", {})
    assert not leftover.exists() and store.leftovers() == []


def _cache_location_reads(source: str) -> list[tuple[str, int, str]]:
    """``(call, line, enclosing function)`` of each call in ``source`` that finds the cache
    location in the environment: ``cache_dir()`` (:func:`sglib.core.paths.cache_dir`, also
    imported by name) and ``Cache.from_environment()``."""
    import ast

    found = []

    def visit(node, function):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, child.name)
                continue
            if isinstance(child, ast.Call):
                called = child.func
                name = called.attr if isinstance(called, ast.Attribute) else getattr(called, "id", None)
                if name in ("cache_dir", "from_environment"):
                    found.append((name, child.lineno, function))
            visit(child, function)

    visit(ast.parse(source), None)
    return found


def test_only_the_entry_points_read_the_cache_location_from_the_environment():
    """The cache is passed down (:class:`sglib.core.cache.Cache`): ``paths.cache_dir()`` is called
    by ``Cache.from_environment`` only, and that by the entry points only (the commands, options,
    a notebook's session, the ledger's ``main``, the benchmarks); a module below them that read
    SGLIB_CACHE itself would split one run's data between two caches."""

    def entry_point(module: str, function: str | None) -> bool:
        return (
            module.startswith(("sglib/commands/", "benchmarks/"))
            or module in ("sglib/options.py", "sglib/session.py")
            or (module, function) == ("sglib/report/ledger.py", "main")
        )

    modules = sorted([*(paths.REPO_ROOT / "sglib").rglob("*.py"), *(paths.REPO_ROOT / "benchmarks").rglob("*.py")])
    calls = {}
    for path in modules:
        module = path.relative_to(paths.REPO_ROOT).as_posix()
        for name, line, function in _cache_location_reads(path.read_text()):
            calls.setdefault(name, []).append((module, line, function))
    assert [(m, f) for m, _, f in calls["cache_dir"]] == [("sglib/core/cache.py", "from_environment")]
    below = [call for call in calls["from_environment"] if not entry_point(call[0], call[2])]
    assert calls["from_environment"], "no entry point makes the cache"
    assert below == [], below
    planted = "def f(data):\n    return paths.cache_dir() / Cache.from_environment().root\n"
    assert _cache_location_reads(planted) == [("cache_dir", 2, "f"), ("from_environment", 2, "f")]  # the scan sees them
