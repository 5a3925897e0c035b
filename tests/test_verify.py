"""``sglib verify`` (sglib.verify) and ``sglib status`` (sglib.runs.store.status) on the road_mini fixture."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from sglib import verify as verify_mod
from sglib.core.atomic import write_json
from sglib.core.config import MODES, profile_config
from sglib.core.errors import InputError
from sglib.runs.execution import experiments
from sglib.runs.store import provenance, results
from sglib.runs.store.results import ResultsStore, save_arrays
from sglib.runs.store.status import status
from sglib.runs.studies.plan import planned_configs


@pytest.fixture
def committed_runs(fixture_workspace, cache, tmp_path):
    """The smoke paper runs trained into SGLIB_RESULTS (the default dispatch), copied to
    tmp_path/committed: ``(config, dataset, store, runs, committed)``."""
    from sglib.report import tables

    config, ds = fixture_workspace()
    store = ResultsStore.for_config(config, cache)
    runs = experiments.paper_runs(store, config, ds)
    tables.write_f1_table(store, runs, dataset_label="real ROAD")  # what verify labels a road_root run
    committed = tmp_path / "committed"
    shutil.copytree(store.root, committed)
    return config, ds, store, runs, committed


def _rows(lines: list[str]) -> dict[str, list[str]]:
    """The printed per-run rows by run name (name, committed, retrained, difference, same, tolerance, verdict)."""
    return {line.split()[0]: line.split() for line in lines if line.split() and line.split()[0] in MODES}


def test_verify_identical_and_tampered(committed_runs, tmp_path):
    config, ds, store, runs, committed = committed_runs
    lines = []
    out = tmp_path / "verify.json"
    assert (
        verify_mod.verify(config=config, cache=store.cache, committed=committed, json_path=out, log=lines.append) == 0
    ), "\n".join(lines)
    rows = _rows(lines)
    assert sorted(rows) == sorted(MODES) and all(r[-1] == "identical" and r[4] == "100.0%" for r in rows.values()), (
        lines
    )
    assert any(line.startswith(f"{verify_mod.TABLE}: identical") for line in lines), lines
    written = json.loads(out.read_text())
    assert [r["run"] for r in written["runs"]] == list(MODES)
    assert set(written["runs"][0]) == {
        "run",
        "committed_f1",
        "retrained_f1",
        "difference",
        "same_predictions",
        "tolerance",
        "verdict",
    }
    assert written["cpu_kind"] == provenance.cpu_kind() == written["committed_cpu_kind"] and written["exit_status"] == 0
    assert all(r["tolerance"] == verify_mod.TOLERANCE_MIN for r in written["runs"])  # one committed seed
    with pytest.raises(InputError, match=str(tmp_path / "empty")):
        verify_mod.verify(config=config, cache=store.cache, committed=tmp_path / "empty", log=lines.append)

    pf = committed / runs["pf"] / "predictions.npz"
    data = bytearray(pf.read_bytes())
    data[-30] ^= 0xFF
    pf.write_bytes(bytes(data))
    lines = []
    assert not verify_mod.compare(store.root, committed, verify_mod.compared_files(runs), lines.append)
    assert any(line.startswith("DIFFERENT") and "pf/predictions.npz" in line for line in lines)

    # status: all fresh, then a changed annotation file makes every run stale (data)
    rows = {r["run"]: r for r in status(store, planned_configs(config), "smoke")}
    assert all(rows[n]["state"] == "fresh" for n in runs.values()), rows
    ann = ds.ann.root / "road_trainval_v1.0.json"
    ann.write_text(ann.read_text() + " ")
    rows = {r["run"]: r for r in status(store, planned_configs(config), "smoke")}
    assert rows["pretrain"]["state"] == "stale" and rows["pretrain"]["reason"].startswith("data"), rows
    (store.root / runs["pretrain"] / results.MARKER).unlink()
    shutil.rmtree(store.root / runs["url"])
    rows = {r["run"]: r for r in status(store, planned_configs(config), "smoke")}
    assert rows["url"]["state"] == "missing"


def test_verify_on_torch_default_kernels_is_equivalent(committed_runs, tmp_path):
    """A retrain on another kernel dispatch (ATEN_CPU_CAPABILITY=default, as on another CPU kind)
    stays within the tolerance; bytes may or may not change."""
    config, _, _, _, committed = committed_runs
    out = tmp_path / "noise.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sglib",
            "verify",
            "--profile",
            "smoke",
            "--road-root",
            config.data.road_root,
            "--committed",
            str(committed),
            "--json",
            str(out),
        ],
        env={**os.environ, "ATEN_CPU_CAPABILITY": "default"},
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    rows = _rows(done.stdout.splitlines())
    assert sorted(rows) == sorted(MODES), done.stdout
    assert all(r[-1] in ("identical", "equivalent") and math.isfinite(float(r[3])) for r in rows.values()), done.stdout
    written = json.loads(out.read_text())
    assert (
        written["cpu_kind"]["torch_capability"] == "DEFAULT" and written["committed_cpu_kind"] == provenance.cpu_kind()
    )
    assert all(math.isfinite(r["difference"]) for r in written["runs"])


def test_verify_doctored_committed_files(committed_runs):
    """A committed F1 moved by 0.5 is ``different`` (exit 1); a flipped committed prediction
    fails --exact but not the default rule, which reports the share of same predictions."""
    config, _, store, runs, committed = committed_runs
    metrics = committed / runs["baseline_aug"] / results.MARKER
    saved = json.loads(metrics.read_text())
    write_json(metrics, {**saved, "weighted_f1": saved["weighted_f1"] + 0.5})
    lines = []
    assert verify_mod.report(store, committed, config, runs, log=lines.append) == 1, lines
    rows = _rows(lines)
    assert rows["baseline_aug"][-1] == "different" and float(rows["baseline_aug"][3]) == pytest.approx(-0.5, abs=1e-4)
    assert all(rows[m][-1] == "identical" for m in MODES if m != "baseline_aug"), lines
    write_json(metrics, saved)

    committed_store = ResultsStore(committed, committed, store.cache)
    arrays = committed_store.load_arrays(runs["pf"], "predictions.npz")
    arrays["y_pred"][0] = (arrays["y_pred"][0] + 1) % arrays["probs"].shape[1]
    save_arrays(committed / runs["pf"] / "predictions.npz", **arrays)
    lines = []
    assert verify_mod.report(store, committed, config, runs, exact=True, log=lines.append) == 1, lines
    assert any(line.startswith("DIFFERENT") and "pf/predictions.npz" in line for line in lines), lines
    lines = []
    assert verify_mod.report(store, committed, config, runs, log=lines.append) == 0, lines
    pf = _rows(lines)["pf"]
    assert pf[-1] == "equivalent" and float(pf[4].rstrip("%")) < 100, lines

    arrays["index"] = arrays["index"] + 1
    save_arrays(committed / runs["pf"] / "predictions.npz", **arrays)
    with pytest.raises(InputError, match="other validation windows"):
        verify_mod.report(store, committed, config, runs, log=lines.append)


def test_tolerance_from_the_committed_seed_spread(tmp_path, cache):
    config = profile_config("smoke")  # 2 seeds: baseline_no_aug, baseline_no_aug-seed1
    store = ResultsStore(tmp_path, tmp_path, cache)
    write_json(tmp_path / "baseline_no_aug" / results.MARKER, {"weighted_f1": 0.50})
    assert verify_mod.tolerance(store, config, "baseline_no_aug") == verify_mod.TOLERANCE_MIN
    write_json(tmp_path / "baseline_no_aug-seed1" / results.MARKER, {"weighted_f1": 0.60})
    write_json(tmp_path / "baseline_no_aug-seed2" / results.MARKER, {"weighted_f1": 0.99})  # beyond the profile's seeds
    assert verify_mod.tolerance(store, config, "baseline_no_aug") == pytest.approx(2 * np.std([0.5, 0.6], ddof=1))
    write_json(tmp_path / "baseline_no_aug-seed1" / results.MARKER, {"weighted_f1": 0.501})
    assert verify_mod.tolerance(store, config, "baseline_no_aug") == verify_mod.TOLERANCE_MIN


def test_verify_names_the_cpu_of_the_committed_runs(tmp_path):
    env = tmp_path / "environment.json"
    here = provenance.cpu_kind()
    assert here["torch_capability"] and here["model"]
    env.write_text(json.dumps({"cpu": here}))
    assert verify_mod.cpu_hint(env) is None
    env.write_text(json.dumps({"cpu": {"model": "Other CPU", "torch_capability": "AVX512"}}))
    hint = verify_mod.cpu_hint(env)
    assert "Other CPU (torch AVX512)" in hint and here["model"] in hint
    env.write_text(json.dumps({"seed": 0}))
    assert "does not record" in verify_mod.cpu_hint(env)
