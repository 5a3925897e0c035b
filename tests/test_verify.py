"""``sglib verify`` (sglib.verify) and ``sglib status`` (sglib.runs.store.status) on the road_mini fixture."""

from __future__ import annotations

import json
import shutil

from sglib import verify as verify_mod
from sglib.runs.execution import experiments
from sglib.runs.store import provenance, results
from sglib.runs.store.results import ResultsStore
from sglib.runs.store.status import status
from sglib.runs.studies.plan import planned_configs


def test_verify_identical_and_tampered(fixture_workspace, tmp_path):
    from sglib.report import tables

    config, ds = fixture_workspace()
    store = ResultsStore.for_config(config)
    runs = experiments.paper_runs(store, config, ds)
    tables.write_f1_table(store, runs, dataset_label="real ROAD")  # what verify labels a road_root run
    committed = tmp_path / "committed"
    for rel in verify_mod.compared_files(runs):
        (committed / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(store.root / rel, committed / rel)
    lines = []
    assert verify_mod.verify(config=config, committed=committed, log=lines.append) == 0, "\n".join(lines)
    assert sum(line.startswith("identical") for line in lines) == 5
    pf = committed / runs["pf"] / "predictions.npz"
    data = bytearray(pf.read_bytes())
    data[-30] ^= 0xFF
    pf.write_bytes(bytes(data))
    lines = []
    assert not verify_mod.compare(store.root, committed, verify_mod.compared_files(runs), lines.append)
    assert any(line.startswith("DIFFERENT") and "pf/predictions.npz" in line for line in lines)

    # status: all fresh, then a changed annotation file makes every run stale (data)
    rows = {r["run"]: r for r in status(store.root, planned_configs(config), "smoke")}
    assert all(rows[n]["state"] == "fresh" for n in runs.values()), rows
    ann = ds.ann.root / "road_trainval_v1.0.json"
    ann.write_text(ann.read_text() + " ")
    rows = {r["run"]: r for r in status(store.root, planned_configs(config), "smoke")}
    assert rows["pretrain"]["state"] == "stale" and rows["pretrain"]["reason"].startswith("data"), rows
    (store.root / runs["pretrain"] / results.MARKER).unlink()
    shutil.rmtree(store.root / runs["url"])
    rows = {r["run"]: r for r in status(store.root, planned_configs(config), "smoke")}
    assert rows["url"]["state"] == "missing"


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
