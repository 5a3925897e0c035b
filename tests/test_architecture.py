"""The house in stages (docs/architecture.md): every module of ``sglib`` imports only from
its own stage or earlier ones, the stages form no import cycle, and no file passes 400 lines.

An ``ast`` walk over the sources, so the check needs nothing beyond the standard library.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SGLIB = Path(__file__).resolve().parent.parent / "sglib"
#: The stages in order; runs/ is itself a row of four (the store below execution below studies
#: below reports, docs/architecture.md).
STAGES = (
    "core",
    "synth",
    "data",
    "models",
    "learn",
    "analysis",
    "runs.store",
    "runs.execution",
    "runs.studies",
    "runs.reports",
    "report",
)
TOP = len(STAGES)  # cli, reproduce, session, __main__: on top of every stage
MAX_LINES = 400


def module_name(path: Path) -> str:
    parts = path.relative_to(SGLIB.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def stage_of(module: str) -> int:
    """Stage index of ``sglib.<stage>...``; top-level modules and the package itself are on top."""
    parts = module.split(".")[1:]
    for length in (2, 1):
        if ".".join(parts[:length]) in STAGES:
            return STAGES.index(".".join(parts[:length]))
    return TOP


def imported_modules(path: Path) -> set[tuple[str, str | None]]:
    """(module, imported name or None) for every sglib import of ``path``, at module level or
    inside functions; relative imports are resolved against the file's package."""
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {(a.name, None) for a in node.names if a.name.split(".")[0] == "sglib"}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base.split(".")[0] == "sglib":
                found |= {(base, a.name) for a in node.names}
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the sglib modules it imports; ``from pkg import name`` is an edge to
    ``pkg.name`` where that is a module, else to ``pkg``."""
    raw = {module_name(p): imported_modules(p) for p in sorted(SGLIB.rglob("*.py"))}
    return {m: {f"{b}.{n}" if n and f"{b}.{n}" in raw else b for b, n in deps} for m, deps in raw.items()}


def stage_violations(graph: dict[str, set[str]]) -> list[str]:
    return [
        f"{m} (stage {STAGES[stage_of(m)] if stage_of(m) < TOP else 'top'}) imports {d}"
        for m, deps in graph.items()
        for d in sorted(deps)
        if d != "sglib" and stage_of(d) > stage_of(m)
    ]


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Import cycles between modules (depth-first search; a package import counts as an edge)."""
    known = set(graph)
    edges = {m: {d for d in deps if d in known and d != m and not m.startswith(d + ".")} for m, deps in graph.items()}
    found, state = [], {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = "open"
        for nxt in sorted(edges[node]):
            if state.get(nxt) == "open":
                found.append(trail[trail.index(nxt) :] + [nxt] if nxt in trail else [node, nxt])
            elif nxt not in state:
                visit(nxt, trail + [nxt])
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    return found


def test_no_module_imports_a_later_stage():
    assert stage_violations(import_graph()) == []


def test_no_import_cycle():
    assert cycles(import_graph()) == []


def test_docs_architecture_names_every_module():
    """docs/architecture.md lists each module of sglib (as `stage.module`) in its tables."""
    text = (SGLIB.parent / "docs" / "architecture.md").read_text()
    names = [module_name(p).removeprefix("sglib.") for p in sorted(SGLIB.rglob("*.py")) if p.name != "__init__.py"]
    assert [n for n in names if f"`{n}`" not in text] == []


def test_no_file_longer_than_400_lines():
    long = {
        str(p.relative_to(SGLIB)): n for p in SGLIB.rglob("*.py") if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert long == {}


@pytest.mark.parametrize(
    "source, expected",
    [
        ("from sglib.runs import results\n", ["sglib.data.x (stage data) imports sglib.runs"]),
        ("from ..report.tables import COLUMNS\n", ["sglib.data.x (stage data) imports sglib.report.tables"]),
        ("def f():\n    from sglib.cli import main\n", ["sglib.data.x (stage data) imports sglib.cli"]),
        ("from sglib.core import paths\n", []),
    ],
)
def test_the_check_catches_a_later_stage_import(tmp_path, monkeypatch, source, expected):
    fake = tmp_path / "sglib"
    (fake / "data").mkdir(parents=True)
    (fake / "data" / "x.py").write_text(source)
    monkeypatch.setattr(__import__(__name__), "SGLIB", fake)
    assert stage_violations(import_graph()) == expected


def test_the_check_orders_the_four_stages_of_runs(tmp_path, monkeypatch):
    fake = tmp_path / "sglib"
    for stage in ("store", "execution", "studies"):
        (fake / "runs" / stage).mkdir(parents=True)
    (fake / "runs" / "execution" / "fit.py").write_text("from sglib.runs.store import results\n")
    (fake / "runs" / "store" / "results.py").write_text("from sglib.runs.execution import fit\n")
    (fake / "runs" / "studies" / "plan.py").write_text("from sglib.runs.execution.fit import x\n")
    monkeypatch.setattr(__import__(__name__), "SGLIB", fake)
    assert stage_violations(import_graph()) == [
        "sglib.runs.store.results (stage runs.store) imports sglib.runs.execution.fit"
    ]


def test_the_check_catches_a_cycle(tmp_path, monkeypatch):
    fake = tmp_path / "sglib"
    (fake / "runs").mkdir(parents=True)
    (fake / "runs" / "a.py").write_text("from sglib.runs import b\n")
    (fake / "runs" / "b.py").write_text("from sglib.runs.a import thing\n")
    monkeypatch.setattr(__import__(__name__), "SGLIB", fake)
    assert cycles(import_graph()) == [["sglib.runs.a", "sglib.runs.b", "sglib.runs.a"]]


def test_no_code_is_left_unformatted():
    """Every file is formatted: pyproject.toml's [tool.ruff] excludes nothing from ``ruff format``
    (the closure of the run keys was formatted with a canonical retrain)."""
    import tomllib

    ruff = tomllib.loads((SGLIB.parent / "pyproject.toml").read_text())["tool"]["ruff"]
    assert "exclude" not in ruff.get("format", {}) and "exclude" not in ruff
