"""Similar-scene retrieval (sglib.analysis.retrieval): precision@k and AP against hand-computed
values, leave-one-out, the nearest scenes of a run built on the road_mini fixture, its
figure, and ``sglib retrieve`` on good and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sglib import cli
from sglib.report import explanation_tables
from sglib.runs.store import results
from sglib.runs.store.results import ResultsStore
from sglib.runs.reports import similar_scenes
from sglib.analysis import retrieval
from sglib.core import stats
from sglib.core.atomic import write_json
from sglib.core.config import profile_config
from sglib.core.errors import InputError

FIXTURE = Path(__file__).parent / "fixtures" / "road_mini"


def _angles(*degrees) -> np.ndarray:
    r = np.radians(degrees)
    return np.stack([np.cos(r), np.sin(r)], 1)


def test_precision_and_average_precision_by_hand():
    gallery, gallery_labels = _angles(10, 20, 30, 90), np.array([0, 1, 0, 1])
    queries, query_labels = _angles(0, 27), np.array([0, 1])
    distance = retrieval.cosine_distances(queries, gallery)
    np.testing.assert_allclose(distance[0], 1 - np.cos(np.radians([10, 20, 30, 90])), atol=1e-12)
    s = retrieval.ranking_scores(distance, query_labels, gallery_labels, ks=(1, 2, 3))
    # query 0 ranks 10 (hit), 20, 30 (hit), 90; query 1 ranks 30, 20 (hit), 10, 90 (hit)
    np.testing.assert_allclose(s["precision"], [[1, 1 / 2, 2 / 3], [0, 1 / 2, 1 / 3]])
    np.testing.assert_allclose(s["ap"], [(1 + 2 / 3) / 2, (1 / 2 + 2 / 4) / 2])
    np.testing.assert_allclose(s["chance"], [0.5, 0.5])
    summary = retrieval.summarise(s, query_labels, ks=(1, 2, 3), n_boot=200)
    assert summary["mAP"] == pytest.approx((5 / 6 + 1 / 2) / 2) and summary["macro_mAP"] == pytest.approx(2 / 3)
    assert summary["p@1"] == pytest.approx(0.5) and summary["queries"] == 2
    assert summary["mAP_ci"][0] <= summary["mAP"] <= summary["mAP_ci"][1]
    with pytest.raises(InputError, match="exceeds the gallery"):
        retrieval.ranking_scores(distance, query_labels, gallery_labels, ks=(5,))


def test_ties_keep_gallery_order_and_queries_without_relevant_items_are_left_out():
    s = retrieval.ranking_scores(np.zeros((2, 3)), np.array([1, 4]), np.array([0, 1, 1]), ks=(1, 2))
    np.testing.assert_allclose(s["precision"][0], [0, 1 / 2])  # equal distances: gallery order 0, 1, 2
    assert s["ap"][0] == pytest.approx((1 / 2 + 2 / 3) / 2) and np.isnan(s["ap"][1])
    summary = retrieval.summarise(s, np.array([1, 4]), ks=(1, 2), n_boot=50)
    assert summary["queries"] == 1 and summary["queries_without_relevant"] == 1
    assert summary["mAP"] == pytest.approx(s["ap"][0])


def test_precision_at_one_k_equals_the_full_ranking_ties_included():
    rng = np.random.default_rng(3)
    distance = rng.integers(0, 4, size=(40, 30)) / 4.0  # four distinct values: ties everywhere
    query_labels, gallery_labels = rng.integers(0, 3, 40), rng.integers(0, 3, 30)
    for k in (1, 5, 10, 30):
        full = retrieval.ranking_scores(distance, query_labels, gallery_labels, ks=(k,))
        fast = retrieval.precision_at(distance, query_labels, gallery_labels, k)
        np.testing.assert_array_equal(fast["precision"], full["precision"][:, 0])
        np.testing.assert_array_equal(fast["relevant"], full["relevant"])
        np.testing.assert_array_equal(fast["chance"], full["chance"])
    tied = retrieval.precision_at(np.zeros((1, 3)), np.array([1]), np.array([0, 1, 1]), 1)
    assert tied["precision"][0] == 0  # equal distances: the gallery's first item ranks first
    with pytest.raises(InputError, match="exceeds the gallery"):
        retrieval.precision_at(distance, query_labels, gallery_labels, 31)


def test_leave_one_out_never_retrieves_the_query_itself():
    points, labels = _angles(0, 5, 50, 55), np.array([0, 1, 1, 0])
    s = retrieval.ranking_scores(
        retrieval.cosine_distances(points, points), labels, labels, ks=(1, 3), leave_one_out=True
    )
    # 0 -> 5, 50, 55 (hit at 3); 5 -> 0, 50 (hit), 55; 50 -> 55, 5 (hit), 0; 55 -> 50, 5, 0 (hit)
    np.testing.assert_allclose(s["precision"], [[0, 1 / 3], [0, 1 / 3], [0, 1 / 3], [0, 1 / 3]])
    np.testing.assert_allclose(s["ap"], [1 / 3, 1 / 2, 1 / 2, 1 / 3])
    np.testing.assert_allclose(s["chance"], [1 / 3] * 4)
    with pytest.raises(InputError):
        retrieval.ranking_scores(
            retrieval.cosine_distances(points, points), labels, labels, ks=(4,), leave_one_out=True
        )


def test_bootstrap_helpers_are_seeded():
    assert np.array_equal(stats.resample(7, 20, seed=3), stats.resample(7, 20, seed=3))
    assert stats.interval(np.arange(101.0)) == pytest.approx((2.5, 97.5))
    assert np.isnan(stats.interval(np.array([np.nan]))[0])


@pytest.fixture()
def fake_run(tmp_path, cache, monkeypatch):
    """Run 'pf' of the smoke profile on road_mini: windows 0 (video A, frames 1-21, next
    action TurRht), 1 (A, 26-46, Mov), 2 (C, 1-21, Stop); validation queries = windows 1, 2.
    Returns (its store, the run name)."""
    root = tmp_path / "road"
    shutil.copytree(FIXTURE, root)
    monkeypatch.setenv("SGLIB_CACHE", str(cache.root))  # for ``sglib retrieve`` (an entry point)
    for name in ("SGLIB_RESULTS", "SGLIB_FIGURES"):
        monkeypatch.setenv(name, str(tmp_path / name.lower()))
    config = profile_config("smoke", data={"road_root": str(root)})
    store = ResultsStore.for_config(config, cache)
    folder = store.run_dir("pf")
    write_json(folder / "config.json", {"key": "k", **config.to_dict(), "mode": "pf"})
    results.save_arrays(
        folder / "embeddings.npz",
        train_index=np.array([0, 2, 0]),
        train_embedding=_angles(80, 10, 40),
        train_label=np.array([2, 0, 2]),
        train_video=np.array([0, 2, 0]),
        val_index=np.array([1, 2]),
        val_embedding=_angles(0, 15),
        val_label=np.array([1, 0]),
        val_video=np.array([0, 2]),
    )
    write_json(folder / results.MARKER, {"kind": "downstream"})
    return store, "pf"


def test_retrieve_returns_the_nearest_training_scenes(fake_run):
    store, fake_run = fake_run
    scenes = similar_scenes.retrieve(store, fake_run, 0, k=3)
    assert [s.window for s in scenes] == [2, 0, 0]
    np.testing.assert_allclose([s.distance for s in scenes], 1 - np.cos(np.radians([10, 40, 80])))
    assert scenes[0] == similar_scenes.Scene(
        2, scenes[0].distance, "AV-Stop", "2015-02-03-08-45-10_stereo_centre_02", (1, 6, 11, 16, 21)
    )
    assert scenes[1].label == "AV-TurRht" and scenes[1].frames == (1, 6, 11, 16, 21)
    assert similar_scenes.query_scene(store, fake_run, 0) == similar_scenes.Scene(
        1, 0.0, "AV-Mov", "2014-06-25-16-45-34_stereo_centre_02", (26, 31, 36, 41, 46)
    )
    with pytest.raises(InputError, match="out of range"):
        similar_scenes.retrieve(store, fake_run, 2, k=1)
    with pytest.raises(InputError, match="k must be in 1..3"):
        similar_scenes.retrieve(store, fake_run, 0, k=4)
    with pytest.raises(InputError, match="no complete run"):
        similar_scenes.retrieve(store, "url", 0)


def test_retrieval_table_is_written_from_embeddings(fake_run):
    store, fake_run = fake_run
    rows = similar_scenes.retrieval_table(store, {"pf": fake_run}, ks=(1,), n_boot=20)
    explanation_tables.write_retrieval_table(store, rows, (1,), n_boot=20, seed=0)
    assert [r["variant"] for r in rows] == list(retrieval.VARIANTS)
    # query 0 (Mov) has no relevant scene anywhere; query 1 (Stop) finds the Stop training scene first
    assert rows[0]["queries"] == 1 and rows[0]["mAP"] == 1.0 and rows[0]["p@1"] == 1.0
    assert rows[1]["queries"] == 0 and rows[1]["mAP"] is None
    folder = store.explanations_dir
    assert json.loads((folder / "retrieval.json").read_text())["rows"] == rows
    assert (folder / "retrieval.csv").read_text().splitlines()[1].startswith("PF,val->train,cosine,1,1.0000,")


def _cli(argv, capsys):
    status = cli.main(argv)
    out = capsys.readouterr()
    return status, out.out, out.err


def test_cli_retrieve_prints_neighbours_and_rejects_bad_input(fake_run, capsys, tmp_path):
    status, out, _ = _cli(
        ["retrieve", "--run", "pf", "--query", "0", "--k", "2", "--profile", "smoke", "--json"], capsys
    )
    assert status == 0
    data = json.loads(out)
    assert data["query"]["window"] == 1 and [n["window"] for n in data["neighbours"]] == [2, 0]
    figure = tmp_path / "neighbours.png"
    status, out, _ = _cli(
        ["retrieve", "--query", "0", "--k", "1", "--profile", "smoke", "--figure", str(figure)], capsys
    )
    assert status == 0 and figure.stat().st_size > 0 and "window 2" in out
    for argv, message in (
        (["--run", "url", "--query", "0"], "no complete run 'url'"),
        (["--query", "5"], "query 5 out of range"),
        (["--query", "-1"], "argument --query: must be a non-negative integer, got -1"),
        (["--query", "0", "--k", "0"], "argument --k: must be a positive integer, got 0"),
        (["--query", "0", "--k", "1", "--figure", str(tmp_path / "x.gif")], "unsupported figure format"),
    ):
        status, _, err = _cli(["retrieve", "--profile", "smoke", *argv], capsys)
        assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_the_embedding_family_compares_each_methods_neighbour_share_with_chance_seed_by_seed(tmp_path, cache):
    """Two seeds whose validation windows sit exactly on training windows of their own action:
    every nearest neighbour shares it (share 1), against chance = the share of training windows
    with that action; the family decides it, method by method."""
    from sglib.report import findings

    store = ResultsStore.for_config(profile_config("smoke"), cache, tmp_path / "results", tmp_path / "figures")
    train_label = np.array([0] * 15 + [1] * 5)
    train = np.stack([np.eye(20)[label] + 0.01 * np.arange(20)[i % 20] for i, label in enumerate(train_label)])
    for name in ("pf", "pf-seed1"):
        folder = store.run_dir(name)
        folder.mkdir(parents=True)
        results.save_arrays(
            folder / results.EMBEDDINGS,
            train_embedding=train,
            train_label=train_label,
            val_embedding=train[[0, 16]],
            val_label=np.array([0, 1]),
        )
        write_json(folder / results.MARKER, {})
    compared = similar_scenes.neighbour_comparisons(store, {"pf": ("pf", "pf-seed1")}, k=5)
    c = compared[("pf", "chance", "")]
    assert c.a == pytest.approx([1.0, 1.0]) and c.b == pytest.approx([(0.75 + 0.25) / 2] * 2)
    rows = findings.embedding_findings(store, {"pf": ("pf", "pf-seed1")}, floor=0.025)
    assert [(r["a"], r["b"], r["comparison"].family_size) for r in rows] == [("pf", "chance", 1)]
    # a gallery smaller than the declared k (a tiny fixture) decides nothing, and says nothing
    assert similar_scenes.neighbour_comparisons(store, {"pf": ("pf", "pf-seed1")}, k=21) == {}
