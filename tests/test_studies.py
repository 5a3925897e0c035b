"""Studies beyond the paper (sglib.runs.studies.designs) on the hand-written ROAD fixture, smoke sizes, 1 epoch."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sglib.runs.execution import experiments
from sglib.runs.execution.runner import run_jobs
from sglib.runs.studies import references
from sglib.runs.studies import ablations, designs, headline, plan
from sglib.runs.store import results
from sglib.runs.store.results import DEPTH_COLUMN, ResultsStore
from sglib.core.cache import Cache
from sglib.core.config import profile_config
from sglib.data.dataset import load_sequences, split_indices, subsample_labels
from sglib.core.config import F1_COLUMNS as COLUMNS
from sglib.report import findings, tables

FIXTURE = Path(__file__).parent / "fixtures" / "road_mini"
# smoke sizes; one seed where the test is not about seeds, to stay fast
ONE_SEED = {**designs.STUDY_SIZES["smoke"], "seeds": 1, "label_seeds": 1, "split_seeds": 1}
DEFAULTS = {"conv": "mrgin", "pooling": "sag", "temporal": "lstm_attn", "augment": "both"}  # the paper's encoder


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """One results store for the module, so the studies share the main runs as in a notebook."""
    tmp = tmp_path_factory.mktemp("studies")
    shutil.copytree(FIXTURE, tmp / "road")
    cache = Cache(tmp / "cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SGLIB_RESULTS", str(tmp / "results"))
        config = profile_config(
            "smoke",
            data={"road_root": str(tmp / "road")},
            pretrain={"epochs": 1},
            downstream={"epochs": 1, "baseline_epochs": 1},
        )
        store = ResultsStore.for_config(config, cache)
        assert store.root == tmp / "results"
        yield config, load_sequences(config, cache), store


def _csv(folder: Path, stem: str) -> list[dict]:
    assert (folder / f"{stem}.md").is_file()
    with open(folder / f"{stem}.csv") as handle:
        return list(csv.DictReader(handle))


def _trained(store, config, planner, sizes=None) -> None:
    """Train the runs ``planner`` plans for ``config`` (the studies' tables read them, train nothing)."""
    runner = designs.PlannedRuns()
    planner(config, runner, sizes)
    run_jobs(store, list(runner.jobs.values()), workers=1)


def _value_columns(names, seeds: int = 1) -> list[str]:
    """A seed table's value columns, then the depth source (the fixture is real ROAD: ResultsStore.write_table)."""
    values = (n for c in names for n in (c, f"{c} std", *(f"{c} seed{k}" for k in range(seeds))))
    return ["seeds", *values, DEPTH_COLUMN]


def test_ablation_default_cell_reuses_main_pf_run(workspace):
    config, ds, store = workspace
    folder = store.root
    pretrained = experiments.pretrain(store, config, ds)
    experiments.downstream(store, config, ds, "pf", pretrained=pretrained)
    stamps = {
        p: p.stat().st_mtime_ns
        for p in (folder / "pf" / "metrics.json", folder / "pf" / "model.ckpt", folder / "pretrain" / "model.ckpt")
    }
    plan.train_studies(store, config, ["ablations"])
    study = ablations.ablation_table(store, config)
    tables.write_seed_table(store, study["table"])
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    defaults = [c for c in study["cells"] if c.labels["default"]]
    assert [c.labels["factor"] for c in defaults] == ["conv", "pooling", "temporal", "augment"]
    assert all(c.runs == ("pf",) and c.labels["pretrain"] == ("pretrain",) for c in defaults)
    rows = _csv(folder, "table_ablations")
    sizes = designs.STUDY_SIZES["smoke"]["ablations"]
    assert list(rows[0]) == ["factor", "setting", "PF run", *_value_columns(("weighted F1", "Δ vs default"))]
    assert [(r["factor"], r["setting"].split()[0]) for r in rows] == [
        (f, s) for f, alternatives in sizes.items() for s in (DEFAULTS[f], *alternatives)
    ]
    assert rows[0]["PF run"] == "pf" and float(rows[0]["Δ vs default"]) == 0.0
    # each alternative trained its own encoder with the factor changed, under its own name
    augment = store.load_config("ablation-augment-none-pretrain")
    assert augment["pretrain"]["node_drop"] == 0.0 and augment["pretrain"]["proximity_shift"] == 0.0
    assert store.load_config("ablation-conv-rgcn-pretrain")["model"]["conv"] == "rgcn"
    assert store.load_config("ablation-conv-rgcn-pf")["pretrained"] == "ablation-conv-rgcn-pretrain"
    # study runs keep no checkpoint in their folder: the pretraining's lives in the cache, by key
    assert not (folder / "ablation-conv-rgcn-pretrain" / results.CHECKPOINT).exists()
    assert store.checkpoint("ablation-conv-rgcn-pretrain") == store.cached_checkpoint(
        store.run_key("ablation-conv-rgcn-pretrain")
    )
    assert not (folder / "ablation-conv-rgcn-pf" / results.CHECKPOINT).exists()


def test_label_efficiency_table_and_subsets(workspace):
    config, ds, store = workspace
    folder = store.root
    _trained(store, config, designs.plan_label_efficiency, ONE_SEED)
    study = designs.label_efficiency(store, config, sizes=ONE_SEED)
    tables.write_seed_table(store, study["table"])
    fractions = designs.STUDY_SIZES["smoke"]["label_fractions"]
    rows = _csv(folder, "table_label_efficiency")
    assert list(rows[0]) == [
        "label fraction",
        "labelled sequences",
        *_value_columns(("Baseline (No Aug.)", "URL", "PF")),
    ]
    assert [float(r["label fraction"]) for r in rows] == list(fractions)
    train, _ = split_indices(config, ds)
    labels = ds.labels.numpy()
    for cell in study["cells"]:
        seed0 = cell.runs[0]
        assert cell.labels["fraction"] < 1 or seed0 == cell.labels["mode"]  # fraction 1: the main runs
        assert store.load_metrics(seed0)["train_sequences"] == len(
            subsample_labels(labels, train, cell.labels["fraction"], 0)
        )
        if cell.labels["mode"] != "baseline_no_aug":
            assert store.load_config(seed0)["pretrained"] == "pretrain"  # pretrained once, on all training graphs


def test_subsample_labels_is_nested_and_stratified():
    rng = np.random.default_rng(0)
    labels = rng.permutation(np.repeat(np.arange(5), [400, 120, 40, 9, 1]))
    indices = np.sort(rng.choice(len(labels), 500, replace=False))
    counts = np.bincount(labels[indices], minlength=5)
    previous = np.array([], dtype=np.int64)
    for fraction in (0.01, 0.05, 0.10, 0.25, 1.0):
        subset = subsample_labels(labels, indices, fraction, seed=3)
        assert np.isin(subset, indices).all() and len(np.unique(subset)) == len(subset)
        expected = np.where(counts > 0, np.maximum(1, np.ceil(fraction * counts - 1e-9)), 0)
        np.testing.assert_array_equal(np.bincount(labels[subset], minlength=5), expected)
        assert np.isin(previous, subset).all()  # a larger share keeps every label of a smaller one
        previous = subset
    np.testing.assert_array_equal(previous, indices)


def test_subsample_labels_of_relabelled_windows_differ_only_where_labels_do():
    rng = np.random.default_rng(1)
    labels = rng.permutation(np.repeat(np.arange(4), [600, 250, 100, 50]))
    indices = np.sort(rng.choice(len(labels), 800, replace=False))
    relabelled = labels.copy()
    changed = rng.choice(indices, 20, replace=False)
    relabelled[changed] = (relabelled[changed] + 1) % 4  # a few windows get another label (a harder level)
    for fraction in (0.05, 0.25):
        a, b = (subsample_labels(x, indices, fraction, seed=5) for x in (labels, relabelled))
        assert len(np.setxor1d(a, b)) <= 2 * 20 + 8, fraction  # the changed windows, and a class boundary shift each
        other_seed = subsample_labels(labels, indices, fraction, seed=6)
        assert len(np.intersect1d(a, other_seed)) < 0.6 * len(a)  # the seed does choose the windows


def test_seed_table_mean_std_from_per_seed_metrics(workspace):
    config, ds, store = workspace
    folder = store.root
    _trained(store, config, designs.plan_seeds)
    study = designs.seeds_table(store, config)
    tables.write_seed_table(store, study["table"])
    rows = _csv(folder, "table_f1_seeds")
    assert list(rows[0]) == ["method", *_value_columns(COLUMNS, seeds=2)]
    assert [r["method"] for r in rows] == ["Baseline (No Aug.)", "Baseline (Aug.)", "URL", "PF"]
    pf = next(c for c in study["cells"] if c.labels["mode"] == "pf")
    assert pf.runs == ("pf", "pf-seed1")
    # give the two cached PF runs distinct scores; the table is rebuilt from them without training
    originals = {run: (folder / run / "metrics.json").read_text() for run in pf.runs}
    try:
        for run, weighted, stop in zip(pf.runs, (0.8, 0.5), (0.9, 0.3)):
            metrics = json.loads(originals[run])
            metrics["f1"][0], metrics["weighted_f1"] = stop, weighted
            (folder / run / "metrics.json").write_text(json.dumps(metrics))
        tables.write_seed_table(store, designs.seeds_table(store, config)["table"])
        row = next(r for r in _csv(folder, "table_f1_seeds") if r["method"] == "PF")
        assert row["seeds"] == "2"
        assert float(row["Weighted Avg."]) == pytest.approx(0.65, abs=1e-4)
        assert float(row["Weighted Avg. std"]) == pytest.approx(0.3 / np.sqrt(2), abs=1e-4)  # sample std, ddof = 1
        assert float(row["Stop std"]) == pytest.approx(np.std([0.9, 0.3], ddof=1), abs=1e-4)
        assert "0.650 ± 0.212" in (folder / "table_f1_seeds.md").read_text()
        assert (float(row["Weighted Avg. seed0"]), float(row["Weighted Avg. seed1"])) == (0.8, 0.5)
    finally:
        for run, text in originals.items():
            (folder / run / "metrics.json").write_text(text)


def test_headline_tables_over_seeds(workspace):
    config, ds, store = workspace
    folder = store.root
    _trained(store, config, designs.plan_seeds)
    study = designs.seeds_table(store, config)
    summary = headline.headline(store, config, study["cells"])
    saved = store.root / results.REFERENCES  # the references' fit, kept: read again, never refitted
    fitted = saved.stat().st_mtime_ns
    assert references.is_cached(store, config) and references.models_read(store, config) == frozenset()
    again = headline.headline(store, config, study["cells"])
    assert saved.stat().st_mtime_ns == fitted and again.references.keys() == summary.references.keys()
    assert all(
        np.array_equal(again.references[n][s], summary.references[n][s], equal_nan=True)
        for n in summary.references
        for s in headline.SUBSETS
    )
    _, val = split_indices(config, ds)
    assert summary.validation_windows == len(val) and summary.classes == ds.class_names
    results.save_arrays(saved, key=np.array("another fit"))  # stale: fitted again on the dataset
    assert not references.is_cached(store, config)
    headline.headline(store, config, study["cells"])
    assert results.saved_key(saved) == references.references_key(store, config)
    pf, compared = summary.methods["pf"], summary.comparisons
    assert summary.seeds == 2 and pf.rows["all"].shape == (2, 8) and pf.stability.shape == (2,)
    assert pf.n["transition"] + pf.n["steady"] <= summary.validation_windows
    assert set(compared.paired) == {"baseline_no_aug", "baseline_aug", "url"}
    assert set(summary.references) == {"majority", "continue", "boosted_tree", "boosted_tree_weighted"}
    vs_majority = compared.against_references["pf"]["majority"]["all"]  # the reference's one value on every seed
    assert vs_majority.b == [summary.references["majority"]["all"][0, -1]] * 2
    weighted = {m: summary.methods[m].weighted("all") for m in ("pf", "url")}
    pf_url = compared.paired["url"]["all"]  # seed by seed: the per-seed differences of the weighted F1
    assert pf_url.differences == pytest.approx((weighted["pf"] - weighted["url"]).tolist()) and pf_url.n == 2
    markdown = tables.write_headline_tables(store, summary, "test data", floor=0.01)
    assert "PF - Baseline (No Aug.), all windows" in markdown and "oracle reference" in markdown
    decided = {(r["family"], r["a"], r["b"]): r for r in findings.headline_findings(compared, 0.01)}
    assert len(decided) == 2 * 3 + 3 + 2 * 16  # headline and references on all and transition windows; paper_pairs
    row = decided[("headline", "pf", "url")]
    assert row["comparison"].differences == pytest.approx(pf_url.differences)
    assert row["comparison"].family_size == 3
    assert "| headline | PF - URL | on all windows | 2 |" in markdown and f"**{row['verdict']}**" in markdown
    rows = _csv(folder, "table_f1")
    assert [r["method"] for r in rows][:4] == ["Baseline (No Aug.)", "Baseline (Aug.)", "URL", "PF"] and len(rows) == 8
    assert {"Weighted Avg. seed1", "stability (last 5 epochs)"} <= set(rows[0])
    transitions = _csv(folder, "table_f1_transitions")
    assert {r["windows"] for r in transitions} == {"transition windows", "steady windows", "all windows"}


def test_every_method_is_held_against_each_reference_whose_value_is_that_of_every_seed():
    rows = {"all": np.array([[0.1, 0.80], [0.2, 0.90]]), "transition": np.array([[0.0, 0.5], [0.0, 0.7]])}
    methods = {"pf": headline.MethodScores(("pf", "pf-seed1"), rows, {"all": 2, "transition": 1}, np.zeros(2))}
    references = {"continue": {"all": np.array([[0.3, 0.95]]), "transition": np.array([[0.0, 0.0]])}}
    d = headline.against_references(methods, references)["pf"]["continue"]
    assert set(d) == set(headline.COMPARED)
    assert d["all"].b == [0.95, 0.95] and d["all"].differences == pytest.approx([-0.15, -0.05])
    assert d["transition"].differences == pytest.approx([0.5, 0.7])  # copying scores 0 on transitions


def test_video_split_keeps_each_video_on_one_side(workspace):
    config, ds, store = workspace
    folder = store.root
    _trained(store, config, designs.plan_video_split, ONE_SEED)
    study = designs.video_split(store, config, ds, sizes=ONE_SEED)
    tables.write_seed_table(store, study["table"])
    rows = _csv(folder, "table_f1_video_split")
    assert list(rows[0]) == ["split", "method", *_value_columns(COLUMNS)]
    assert len(rows) == 8 and {r["split"] for r in rows} == {"random 80%/20%", "video train_1/val_1"}
    train, val = split_indices(config.override(data={"split": "video"}), ds)
    videos = ds.windows.video
    assert not set(videos[train]) & set(videos[val])
    assert np.isin(np.flatnonzero(np.isin(videos, videos[val])), val).all()  # every window of a val video is in val
    report = study["split"]
    assert report["val_videos"] == ["2015-02-03-08-45-10_stereo_centre_02"]  # fixture video C: val_1
    assert "AV-Mov" in report["absent_from_val"] and "AV-Stop" not in report["absent_from_val"]
    pf = next(c for c in study["cells"] if c.labels == {"mode": "pf", "split": "video"})
    assert pf.runs == ("split-video-pf",)
    saved = store.load_arrays(pf.runs[0], "embeddings.npz")
    assert not set(saved["train_video"]) & set(saved["val_video"])
    assert next(r for r in rows if r["split"].startswith("video") and r["method"] == "PF")["Mov"] == ""  # absent: n/a


def test_study_sizes_per_profile():
    paper = designs.study_sizes(profile_config("paper"))
    assert paper["label_fractions"] == (0.01, 0.05, 0.10, 0.25, 1.0) and paper["seeds"] == 5
    assert {f: len(v) for f, v in paper["ablations"].items()} == {"conv": 2, "pooling": 1, "temporal": 2, "augment": 3}
    assert designs.study_sizes(profile_config("smoke"))["seeds"] == 2
