"""The companion as a static site: the executed notebooks of a ``sglib reproduce`` run.

``python -m sglib.site build`` stages a Sphinx source folder from a complete set of executed
notebooks (:func:`sources`: the newest ``build/notebooks/<label>/`` that holds every notebook,
else the committed notebooks/, unless ``--notebooks`` names a folder) and renders it with
myst-nb and sphinx-book-theme into ``build/site/``: README.md as the landing page (the headline
figure first; its figure map, "Every figure of the paper, and where it is", links each paper
figure to its file and to its notebook's page), one page per notebook (its saved outputs,
nothing executed; papermill's injected-parameters cell folded into the parameters cell, so
that the parameters show once, with the run's values; tables, math and figure captions as
:mod:`sglib.pages` writes them), and docs/*.md. Sphinx runs with ``-W --keep-going -n``: a
reference that does not resolve or an image that is missing fails the build. ``python -m
sglib.site check DIR`` then reads every built page and fails on an ``src``/``href`` that points
inside the site at a file (or anchor) that does not exist or at a script, style sheet or image
outside the site (:func:`broken_links`), and on an absolute path of the machine that built
it (the checkout, the Python installation, the home folder: :func:`leaked_paths`) in any page.
"""

from __future__ import annotations

import argparse
import ast
import os
import re
import shutil
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

from sglib import pages
from sglib.core import paths
from sglib.core.errors import InputError

CONF_DIR = paths.REPO_ROOT / "docs" / "site"
FIGURE_MAP = "### Every figure of the paper, and where it is"
#: The README sections whose tables get their figures and notebook numbers linked.
LINKED_SECTIONS = (FIGURE_MAP, "### Beyond the paper")


# --------------------------------------------------------------------------- staging


def latest_run(build: Path | None = None) -> Path:
    """The notebooks folder of the last reproduce run: the ``build/notebooks/<label>/``
    whose newest executed notebook is the newest."""
    root = (build or paths.build_dir()) / "notebooks"
    runs = [d for d in root.glob("*") if d.is_dir() and any(d.glob("[0-9][0-9]_*.ipynb"))]
    if not runs:
        raise InputError(f"no executed notebooks under {root}: run `sglib reproduce` first")
    return max(runs, key=lambda d: max(p.stat().st_mtime for p in d.glob("[0-9][0-9]_*.ipynb")))


def figures_of(label: str) -> Path:
    """The figures folder of the run labelled ``label`` (``paper``, ``smoke``,
    ``road-<profile>-<depth source>``: :func:`sglib.runs.store.results.output_label`)."""
    return paths.figures_dir(label)


def _figure_cell(name: str, figures: Path) -> str:
    """The file column of one figure-map row: a link per format that exists (PNG always,
    so that a missing figure is a broken link that fails the build)."""
    links = [f"[{name}](figures/{name}.png)"]
    if (figures / f"{name}.pdf").exists():
        links.append(f"[PDF](figures/{name}.pdf)")
    return " ".join(links)


def landing_page(
    readme: str, notebooks: dict[str, str], figures: Path, design_notes: bool = True, claims: Path | None = None
) -> str:
    """README.md with its figure map (and the "Beyond the paper" table,
    :data:`LINKED_SECTIONS`) linked: ``figures/NAME`` -> the figure, the notebook number ->
    its page; then the table of contents (the design notes docs/*.md when ``design_notes``)."""
    lines, inside = readme.splitlines(), False
    for i, line in enumerate(lines):
        if line.startswith("#"):
            inside = line.strip().startswith(LINKED_SECTIONS)
        if not (inside and line.startswith("|") and not line.startswith("|---")):
            continue
        cells = line.strip().strip("|").split("|")
        if cells[-1].strip() == "notebook":
            continue
        number = cells[-1].strip()
        if number in notebooks:
            cells[-1] = f" [{number}](notebooks/{notebooks[number]}.ipynb) "
        elif re.fullmatch(r"\d\d", number):  # a notebook the run lacks: a link that cannot resolve
            cells[-1] = f" [{number}](notebooks/{number}_missing.ipynb) "
        cells[1] = re.sub(r"`figures/([\w.-]+)`", lambda m: _figure_cell(m.group(1), figures), cells[1])
        lines[i] = "|" + "|".join(cells) + "|"
    first = next((i for i, line in enumerate(lines) if line.startswith("## ")), len(lines))
    lines[first:first] = pages.headline(notebooks, figures, claims)
    toc = ["", "```{toctree}", ":maxdepth: 1", ":caption: Notebooks", ""]
    toc += [f"notebooks/{stem}" for stem in notebooks.values()]
    toc += ["```", ""]
    if design_notes:
        toc += ["```{toctree}", ":maxdepth: 1", ":caption: Design notes", ":glob:", "", "docs/*", "```", ""]
    return "\n".join(lines) + "\n" + "\n".join(toc)


def paper_figures(readme: str) -> dict[str, str]:
    """File stem -> the paper's figure it reproduces, from the README's figure map (rows ``Fig. ...``)."""
    found, inside = {}, False
    for line in readme.splitlines():
        if line.startswith("#"):
            inside = line.strip().startswith(FIGURE_MAP)
        cells = line.strip().strip("|").split("|")
        if inside and line.startswith("|") and len(cells) > 1 and cells[0].strip().startswith("Fig."):
            found |= {stem: cells[0].strip() for stem in re.findall(r"`figures/([\w.-]+)`", cells[1])}
    return found


def _tagged(cell, tag: str) -> bool:
    return tag in cell.get("metadata", {}).get("tags", [])


def _assignments(source: str) -> dict[str, ast.Assign] | None:
    """The top-level ``NAME = value`` statements of a cell by name; None when it does not parse."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return None
    return {
        node.targets[0].id: node
        for node in tree.body
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)
    }


def fold_parameters(notebook: dict) -> dict:
    """The notebook with papermill's ``injected-parameters`` cell folded into the cell tagged
    ``parameters``: each parameter the run set to another value than the default reads
    ``NAME = value  # this run (default: ...)``, the parameter's comments stay, and the
    injected cell goes, so that the page shows the parameters once, as the run used them.
    A notebook without an injected cell is returned as it is; one whose cells do not parse
    as plain assignments keeps the injected cell only (the values the run used)."""
    cells = notebook["cells"]
    injected = next((c for c in cells if _tagged(c, "injected-parameters")), None)
    declared = next((c for c in cells if _tagged(c, "parameters")), None)
    if injected is None or declared is None:
        return notebook
    source = "".join(declared["source"]) if isinstance(declared["source"], list) else declared["source"]
    injected_source = "".join(injected["source"]) if isinstance(injected["source"], list) else injected["source"]
    defaults, values = _assignments(source), _assignments(injected_source)
    starts = [node.lineno for node in (defaults or {}).values()]
    if defaults is None or values is None or not set(values) <= set(defaults) or len(set(starts)) < len(starts):
        cells.remove(declared)
        return notebook
    lines = source.splitlines()
    # bottom-up, so that the line numbers of the statements above stay valid
    for name, node in sorted(defaults.items(), key=lambda item: -item[1].lineno):
        if name not in values:
            continue
        value = ast.get_source_segment(injected_source, values[name].value)
        default = ast.get_source_segment(source, node.value)
        if ast.dump(values[name].value) == ast.dump(node.value):
            continue
        default = default if "\n" not in default else "see the notebook"
        lines[node.lineno - 1 : node.end_lineno] = [f"{name} = {value}  # this run (default: {default})"]
    declared["source"] = "\n".join(lines)
    cells.remove(injected)
    return notebook


def stage(notebooks: Path, figures: Path, src: Path, readme: Path | None = None, docs: Path | None = None) -> Path:
    """Write the Sphinx source folder ``src`` (emptied first) from executed notebooks (their
    parameters folded: :func:`fold_parameters`; their tables formatted and figures captioned:
    :mod:`sglib.pages`), a figures folder, README.md and docs/*.md (``readme`` and ``docs``:
    the checkout's unless given; ``docs`` may not exist)."""
    import nbformat

    executed = sorted(notebooks.glob("[0-9][0-9]_*.ipynb"))
    if not executed:
        raise InputError(f"no executed notebooks in {notebooks}")
    if src.exists():
        shutil.rmtree(src)
    (src / "notebooks").mkdir(parents=True)
    text = (readme or paths.REPO_ROOT / "README.md").read_text()
    paper = paper_figures(text)
    for notebook in executed:
        page = fold_parameters(nbformat.read(str(notebook), as_version=4))
        page = pages.caption_figures(pages.format_outputs(page), notebook.name[:2], paper)
        nbformat.write(page, str(src / "notebooks" / notebook.name))
    docs = paths.REPO_ROOT / "docs" if docs is None else docs
    design_notes = docs.is_dir() and any(docs.glob("*.md"))
    if design_notes:
        shutil.copytree(docs, src / "docs", ignore=shutil.ignore_patterns("site", "*.py"))
    (src / "figures").mkdir()
    for figure in sorted(figures.glob("*.png")) + sorted(figures.glob("*.pdf")) if figures.is_dir() else []:
        shutil.copy2(figure, src / "figures" / figure.name)
    by_number = {p.stem.split("_", 1)[0]: p.stem for p in executed}
    claims = docs / "claims.md" if design_notes else None
    (src / "index.md").write_text(landing_page(text, by_number, figures, design_notes, claims))
    return src


def sphinx(src: Path, out: Path, doctrees: Path) -> int:
    """sphinx-build -W --keep-going -n (html) with docs/site/conf.py; 0 when it is clean."""
    from sphinx.cmd.build import build_main

    return build_main(
        ["-b", "html", "-W", "--keep-going", "-n", "-q", "-c", str(CONF_DIR), "-d", str(doctrees), str(src), str(out)]
    )


def missing_notebooks(folder: Path) -> list[str]:
    """The numbered notebooks of the checkout (notebooks/) that ``folder`` lacks, by stem."""
    have = {p.name for p in Path(folder).glob("[0-9][0-9]_*.ipynb")}
    return [p.stem for p in sorted(paths.notebooks_dir().glob("[0-9][0-9]_*.ipynb")) if p.name not in have]


def sources(notebooks: Path | None = None, figures: Path | None = None, log=print) -> tuple[Path, Path]:
    """The executed notebooks and figures a site is built from, never a partial run: by default
    the newest reproduce run (:func:`latest_run`) when it holds every notebook, else (saying which
    it lacks) the committed notebooks/, which carry the paper run's outputs, with figures/. A
    ``notebooks`` folder that is named and lacks some is an error that names them. The figures
    default to those of the notebooks' run: figures/ for notebooks/."""
    committed = paths.notebooks_dir()
    if notebooks is None:
        try:
            notebooks = latest_run()
            missing = missing_notebooks(notebooks)
            why = f"{notebooks} lacks {', '.join(missing)}"
        except InputError:
            missing, why = True, "no reproduce run under build/notebooks/"
        if missing:
            log(f"sglib.site: {why}: the site is built from the committed notebooks/ (the paper run) instead")
            notebooks = committed
    elif missing := missing_notebooks(notebooks):
        raise InputError(
            f"{notebooks} lacks {', '.join(missing)}: a site is built from every notebook "
            "(run them all with `sglib reproduce`, or leave out --notebooks)"
        )
    if figures is None:
        same = Path(notebooks).resolve() == committed.resolve()
        figures = paths.REPO_ROOT / "figures" if same else figures_of(Path(notebooks).name)
    return Path(notebooks), figures


def build(notebooks: Path | None = None, figures: Path | None = None, out: Path | None = None) -> Path:
    """Stage and render the site of a reproduce run (:func:`sources`); returns the HTML folder."""
    notebooks, figures = sources(notebooks, figures, log=lambda line: print(line, file=sys.stderr))
    out = out or paths.build_dir() / "site"
    work = out.parent / f".{out.name}-src"
    stage(notebooks, figures, work / "src")
    if out.exists():
        shutil.rmtree(out)
    if sphinx(work / "src", out, work / "doctrees"):
        raise InputError(f"sphinx-build failed on the site of {notebooks} (figures: {figures})")
    return out


# --------------------------------------------------------------------------- the check


class _Refs(HTMLParser):
    """Collects (attribute, value) of every src/href and every id/name of one page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.refs: list[tuple[str, str]] = []
        self.anchors: set[str] = set()

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if value is None:
                continue
            if key in ("src", "href") or (tag == "object" and key == "data"):
                self.refs.append((f"<{tag} {key}>", value))
            elif key == "id" or (tag == "a" and key == "name"):
                self.anchors.add(value)


def _external(value: str) -> bool:
    parts = urlsplit(value)
    return bool(parts.scheme or parts.netloc) or value.startswith(("//", "javascript:", "data:"))


def site_pages(site: Path) -> list[Path]:
    """The built pages of ``site``: its HTML files outside ``_static/``, where a theme keeps
    the templates it copies (sphinx-book-theme's ``webpack-macros.html``)."""
    return sorted(p for p in Path(site).rglob("*.html") if "_static" not in p.relative_to(site).parts)


def broken_links(site: Path) -> list[str]:
    """Every reference of the built HTML under ``site`` that points inside the site and
    does not resolve: a missing file, a path outside the site, or a missing ``#anchor`` in
    a page; and every script, style sheet or image a page would fetch from outside the site
    (the site works offline). External links (``<a href>``) are not followed. Empty: all good."""
    site = Path(site).resolve()
    found = site_pages(site)
    if not found:
        return [f"{site}: no HTML pages"]
    parsed = {}
    for page in found:
        parser = _Refs()
        parser.feed(page.read_text(errors="replace"))
        parsed[page] = parser
    broken = []
    for page, parser in parsed.items():
        for what, value in parser.refs:
            where = f"{page.relative_to(site)}: {what}={value!r}"
            if value.strip() and _external(value.strip()):
                if what != "<a href>" and not value.strip().startswith(("data:", "javascript:")):
                    broken.append(f"{where} is fetched from outside the site")
                continue
            if not value.strip():
                continue
            parts = urlsplit(value.strip())
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if target.is_dir():
                target = target / "index.html"
            if target != site and site not in target.parents:
                broken.append(f"{where} points outside the site")
            elif not target.is_file():
                broken.append(f"{where} -> missing {target.relative_to(site)}")
            elif parts.fragment and target.suffix == ".html":
                anchors = parsed[target].anchors if target in parsed else set()
                if unquote(parts.fragment) not in anchors:
                    broken.append(f"{where} -> no anchor #{parts.fragment} in {target.relative_to(site)}")
    return broken


def machine_paths() -> list[str]:
    """The absolute paths of this machine that no page may show: the checkout, the Python
    installation (the virtual environment and its base), the home folder, and the output
    folders the environment names (``SGLIB_RESULTS``, ``SGLIB_FIGURES``, ``SGLIB_BUILD``)."""
    found = [paths.REPO_ROOT, Path(sys.prefix), Path(sys.base_prefix), Path.home()]
    found += [
        Path(os.environ[name])
        for name in ("SGLIB_RESULTS", "SGLIB_FIGURES", "SGLIB_BUILD", "SGLIB_CACHE")
        if os.environ.get(name)
    ]
    # longest first, so that a page names the most specific prefix it leaks
    return sorted({str(p.resolve()) for p in found if str(p.resolve()) != "/"}, key=len, reverse=True)


def leaked_paths(site: Path, prefixes: list[str] | None = None) -> list[str]:
    """Every page of ``site`` that shows an absolute path under one of ``prefixes``
    (default: :func:`machine_paths`): a warning's file name, a printed path. Empty: none."""
    prefixes = machine_paths() if prefixes is None else prefixes
    leaks = []
    for page in site_pages(site):
        text = page.read_text(errors="replace")
        for prefix in prefixes:
            at = text.find(prefix + "/")
            if at >= 0:
                shown = text[at : at + 80].split("<")[0].split()[0] if text[at : at + 80].split() else prefix
                leaks.append(f"{page.relative_to(site)}: shows {shown!r} (under {prefix})")
                break
    return leaks


def check(site: Path, log=print) -> int:
    """Print the broken internal references of ``site`` and its pages that show a path of
    this machine; 0 when there are none."""
    broken = broken_links(site)
    for line in broken:
        log(f"broken: {line}")
    leaks = leaked_paths(site)
    for line in leaks:
        log(f"machine path: {line}")
    log(
        f"{site}: {len(site_pages(site))} page(s), {len(broken)} broken internal reference(s), "
        f"{len(leaks)} page(s) showing a machine path"
    )
    return 1 if broken or leaks else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sglib.site", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    b = commands.add_parser("build", help="render the site of the last reproduce run, then check it")
    b.add_argument(
        "--notebooks",
        type=Path,
        help="executed notebooks, every one (default: the newest "
        "build/notebooks/<label>/ when complete, else the committed notebooks/)",
    )
    b.add_argument(
        "--figures", type=Path, help="the run's figures (default: that of the run's label; figures/ for notebooks/)"
    )
    b.add_argument("--out", type=Path, help="HTML folder (default: build/site)")
    c = commands.add_parser("check", help="fail on a broken internal link or missing figure in a built site")
    c.add_argument("site", type=Path, nargs="?", help="HTML folder (default: build/site)")
    args = parser.parse_args(argv)
    try:
        if args.command == "build":
            out = build(args.notebooks, args.figures, args.out)
            return check(out)
        return check(args.site or paths.build_dir() / "site")
    except InputError as error:
        print(f"sglib.site: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
