"""The front door and the design notes: README.md stays short, docs/results.md is what
``make docs`` makes from the committed files, and no result number is typed by hand into
README.md or docs/*.md (issue 26)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sglib.report.summary import HEADER, main, results_summary
from sglib.report.tables import PAPER_F1

REPO = Path(__file__).resolve().parent.parent
README_MAX_LINES = 200
GENERATED = REPO / "docs" / "results.md"
#: Every page a generator writes (docs/claims.md: tests/test_ledger.py).
GENERATED_PAGES = {GENERATED, REPO / "docs" / "claims.md"}
#: A decimal with three or more decimals: how a measured F1, AUROC or interval is written.
RESULT_NUMBER = re.compile(r"(?<![\w.])[+-]?\d+\.\d{3,}\b")
#: The paper's published F1 values (sglib.report.tables.PAPER_F1) may be quoted.
ALLOWED = {f"{v:.3f}" for row in PAPER_F1.values() for v in row}
#: Identifiers that look like decimals: arXiv ids (``arXiv 2102.11585``, ``arXiv:2102.11585``).
IDENTIFIER = re.compile(r"\barXiv[: ]\d{4}\.\d{4,5}\b", re.IGNORECASE)


def readme_line_count(text: str) -> int:
    return len(text.splitlines())


def typed_numbers(text: str) -> list[tuple[int, str]]:
    """(line number, line) of every line outside fenced code blocks with a result-like number
    that is not one of the paper's published values."""
    found, fenced = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
            continue
        if fenced:
            continue
        if any(m.group().lstrip("+-") not in ALLOWED for m in RESULT_NUMBER.finditer(IDENTIFIER.sub("", line))):
            found.append((number, line))
    return found


def hand_written_docs() -> list[Path]:
    return [REPO / "README.md"] + sorted(p for p in (REPO / "docs").glob("*.md") if p not in GENERATED_PAGES)


def test_readme_is_at_most_200_lines():
    lines = readme_line_count((REPO / "README.md").read_text())
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines (at most {README_MAX_LINES}); move detail to docs/"


def test_results_page_is_what_make_docs_makes():
    expected = results_summary(REPO / "paper_results", REPO / "benchmarks")
    assert expected.startswith(HEADER + "\n")
    assert GENERATED.read_text() == expected, "docs/results.md is stale: run `make docs` and commit it"


def test_no_result_number_is_typed_into_readme_or_docs():
    offending = [
        f"{p.relative_to(REPO)}:{n}: {line.strip()}"
        for p in hand_written_docs()
        for n, line in typed_numbers(p.read_text())
    ]
    assert not offending, "result numbers typed by hand (put them in a generated table and point to it):\n" + "\n".join(
        offending
    )


# --- the checks can fail -------------------------------------------------------------------------


def test_the_line_limit_catches_a_long_readme():
    assert readme_line_count("x\n" * (README_MAX_LINES + 1)) > README_MAX_LINES


def test_the_scan_finds_typed_numbers_and_spares_code_and_paper_values():
    text = "\n".join(
        [
            "PF reaches weighted F1 0.881 on mini-ROAD.",  # 1: a typed result
            "the gap is +0.050 [+0.036, +0.064]",  # 2: a typed interval
            "the paper's PF reaches 0.874 on ROAD",  # 3: published value: allowed
            "RID <= 0.15 visible, version 2.13.0, lr 1e-3",  # 4: not result-like
            "```",
            "tolerance 0.0123",
            "```",  # 5-7: code block: skipped
            "file table_f1.md, x1.234",  # 8: inside a word: skipped
            "Singh et al. 2021, arXiv 2102.11585",  # 9: an arXiv id: skipped
        ]
    )
    assert [n for n, _ in typed_numbers(text)] == [1, 2]


def test_a_stale_results_page_is_caught(tmp_path, capsys):
    results, benchmarks = tmp_path / "paper_results", tmp_path / "benchmarks"
    results.mkdir()
    benchmarks.mkdir()
    (results / "table_f1.md").write_text("**F1**\n\n| a |\n|---|\n| 1 |\n")
    (benchmarks / "results.json").write_text('{"profile": "paper", "explain": {"median_ms": 1.5}}')
    out = tmp_path / "results.md"
    args = ["--out", str(out), "--results", str(results), "--benchmarks", str(benchmarks)]
    assert main(args + ["--check"]) == 1  # missing
    assert main(args) == 0
    page = out.read_text()
    assert page.startswith(HEADER) and "| 1 |" in page and "`median_ms` | 1.500" in page
    assert "05_pf_url_baselines" in page
    assert main(args + ["--check"]) == 0
    (results / "table_f1.md").write_text("**F1**\n\n| a |\n|---|\n| 2 |\n")
    assert main(args + ["--check"]) == 1
    assert "stale" in capsys.readouterr().err


def test_noise_floor_is_included_when_present(tmp_path):
    (tmp_path / "results.json").write_text('{"profile": "paper"}')
    assert "Noise floor" not in results_summary(tmp_path / "none", tmp_path)
    (tmp_path / "noise_floor.json").write_text(
        '{"runs": [{"run": "pf", "difference": -0.01234, "verdict": "equivalent"}], "table": "different", '
        '"exit_status": 0}'
    )
    page = results_summary(tmp_path / "none", tmp_path)
    assert "Noise floor" in page and "| pf | -0.0123 | equivalent |" in page and "exit status 0" in page


@pytest.mark.parametrize("name", ["README.md", "docs/mini_road.md"])
def test_a_typed_number_in_a_real_page_would_be_found(name):
    text = (REPO / name).read_text() + "\nPF reaches 0.881 here.\n"
    assert typed_numbers(text)[-1][1] == "PF reaches 0.881 here."
