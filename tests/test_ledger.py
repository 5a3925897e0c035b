"""The ledger of the paper's claims (sglib.report.ledger; issue 35): docs/claims.md is what the
generator makes from the committed store alone, the verdicts read as the claims expect, and the
chapters' interpretive sentences differ from one another."""

from __future__ import annotations

from pathlib import Path

import pytest

from sglib.analysis.evidence import adjust_family, seed_comparison
from sglib.core.config import profile_config
from sglib.report import ledger
from sglib.runs.store.results import ResultsStore

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """The paper profile's committed store (with an empty cache) and its ledger rows, with no dataset loaded."""
    import sglib.data.dataset as dataset
    from sglib.core.cache import Cache
    from sglib.runs.reports import counterfactual_scenes, held_out

    def refuse(*args, **kwargs):
        pytest.fail("the ledger loaded the dataset")

    with pytest.MonkeyPatch.context() as patch:  # the modules that bound the name on import, restored after
        for module in (dataset, held_out, counterfactual_scenes):
            patch.setattr(module, "load_sequences", refuse)
        config = profile_config("paper")
        store = ResultsStore.for_config(config, Cache(tmp_path_factory.mktemp("cache")))
        yield config, store, ledger.ledger(store, config)


def test_claims_page_is_what_the_ledger_makes(committed):
    config, _, rows = committed
    expected = ledger.claims_page(rows, ledger.data_name(config.data))
    assert expected.startswith(ledger.HEADER + "\n")
    assert (REPO / "docs" / "claims.md").read_text() == expected, (
        "docs/claims.md is stale: run `python -m sglib.report.ledger --out docs/claims.md` and commit it"
    )


def test_every_claim_is_decided_from_the_committed_store(committed):
    _, _, rows = committed
    assert {r["claim"] for r in rows} == {c.key for c in ledger.CLAIMS}
    assert all(r["status"] in ledger.STATUSES and r["n"] >= 2 for r in rows)
    decided = {
        (
            r["claim"],
            r["family"].removesuffix(" (test split)"),
            r["comparison"],
            r["where"].replace(" of the test split", ""),
        )
        for r in rows
    }
    assert len(decided) == sum(len(c.comparisons) for c in ledger.CLAIMS), "each comparison on one split or both"
    assert any("(test split)" in r["family"] for r in rows), "the test split's verdicts are in the ledger"


@pytest.mark.parametrize(
    "verdict, expected, word",
    [
        ("better", ("better",), "reproduced"),
        ("worse", ("better",), "not reproduced"),
        ("equivalent", ("better",), "equivalent"),
        ("inconclusive", ("better",), "inconclusive"),
        ("equivalent", ("worse", "equivalent"), "reproduced"),
        ("better", ("worse", "equivalent"), "not reproduced"),
    ],
)
def test_a_verdict_reads_against_what_the_claim_expects(verdict, expected, word):
    assert ledger.status(verdict, expected) == word


def test_the_paper_number_is_the_published_weighted_f1():
    assert ledger.paper_number("headline", "pf", "baseline_no_aug") == "0.874 vs 0.524 (+0.350)"
    assert ledger.paper_number("references", "pf", "continue") == "not measured"


def _decided(family: str, verdicts: list[str]) -> list[dict]:
    five = adjust_family([seed_comparison([0.1] * 5, [0.0] * 5)])[0]  # only its n (seeds) is read
    return [{"family": family, "cell": f"cell {i}", "verdict": v, "comparison": five} for i, v in enumerate(verdicts)]


def test_no_sentence_is_repeated_across_chapters(committed):
    config, store, rows = committed
    data = ledger.data_name(config.data)
    by_chapter = {
        chapter: ledger.chapter_sentences(chapter, rows, data)
        for chapter in dict.fromkeys(c.chapter for c in ledger.CLAIMS)
    }
    by_chapter["16"] = ledger.ssl_map_sentences(
        _decided("ssl_map", ["inconclusive"] * 3) + _decided("ssl_map_transitions", ["better", "worse"]), data
    )
    weighted = {"PF": [0.9, 0.8, 0.85], "Baseline (No Aug.)": [0.86, 0.87, 0.84]}
    by_chapter["13"] = ledger.seed_sentences(weighted, 0.01, data)
    by_chapter["14"] = ledger.sweep_sentences(
        {"num_layers": 1, "pool_ratio": 0.5, "dropout": 0.0, "lr": 1e-3, "weight_decay": 1e-5}, config, data
    )
    by_chapter["12"] = ledger.label_sentences({(0.05, "pf"): [0.8], (0.05, "baseline_no_aug"): [0.7]}, data)
    by_chapter["08"] = [ledger.illustration_sentence("attention_explains")]
    for chapter, claim in (
        ("06", "ssl_beats_supervised"),
        ("09", "attention_explains"),
        ("10", "scenes_cluster_by_action"),
    ):
        by_chapter[chapter] = [ledger.one_seed_sentence(claim)]
    sentences = [s for found in by_chapter.values() for s in found]
    assert all(by_chapter.values()) and len(sentences) == len(set(sentences))


def test_the_ssl_map_sentence_says_where_the_rule_decides():
    (undecided,) = ledger.ssl_map_sentences(_decided("ssl_map", ["inconclusive"] * 2), "data")
    assert "0 of 2 cells" in undecided and "too few" in undecided
    (helped,) = ledger.ssl_map_sentences(_decided("ssl_map", ["better", "inconclusive"]), "data")
    assert "appears only cell 0" in helped


def test_a_store_without_tables_or_causes_decides_what_its_runs_hold(committed, tmp_path):
    """As on real ROAD: the runs alone (no table_f1.csv, no recorded causes) decide the claims between
    methods; the reference and explainer claims are listed as not tested."""
    import shutil

    from sglib.runs.reports.explanation_truth import seed_runs

    config, store, _ = committed
    for runs in seed_runs(config).values():
        for run in runs:
            (tmp_path / run).mkdir()
            for name in ("metrics.json", "predictions.npz", "config.json"):
                shutil.copy(store.run_dir(run) / name, tmp_path / run / name)
    rows = ledger.ledger(ResultsStore.for_config(config, store.cache, root=tmp_path, figures=tmp_path), config)
    assert {r["claim"] for r in rows} == {"ssl_beats_supervised", "pf_beats_url", "augmentation_alone"}  # no embeddings
    page = ledger.claims_page(rows, "runs only")
    assert "Not tested on this store: the SAGPool and LSTM attention scores explain the predictions." in page


@pytest.mark.parametrize("number", ["05", "06", "07", "08", "09", "10", "12", "13", "14", "15", "16", "17"])
def test_what_this_shows_prints_the_sentences_checked_here(number):
    """The closing cell of these chapters prints the ledger's sentences, the ones whose distinctness is tested above."""
    import nbformat

    (notebook,) = (REPO / "notebooks").glob(f"{number}_*.ipynb")
    cells = nbformat.read(str(notebook), as_version=4).cells
    assert cells[-2].source.startswith("## What this shows") and "ledger." in cells[-1].source


def test_no_sentence_of_the_committed_chapters_is_repeated_in_another():
    """Across the committed executed notebooks, no sentence of an output (tables, the lines that
    introduce them, and the data line every chapter opens with, :func:`sglib.session.describe`,
    aside) appears in two chapters."""
    import re
    from collections import defaultdict

    import nbformat

    chapters = defaultdict(set)
    for notebook in sorted((REPO / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        for cell in nbformat.read(str(notebook), as_version=4).cells:
            for output in cell.get("outputs", []) if cell.cell_type == "code" else []:
                for line in str(output.get("data", {}).get("text/markdown", "")).splitlines():
                    if line.startswith(("|", "Data:", "**")) or line.endswith(":"):
                        continue
                    for sentence in re.split(r"(?<=[.;])\s+", line.strip("- ")):
                        if len(sentence) > 40:
                            chapters[sentence].add(notebook.name[:2])
    assert {s: sorted(c) for s, c in chapters.items() if len(c) > 1} == {}
