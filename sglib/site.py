"""The companion as a static site: the executed notebooks of a ``sglib reproduce`` run.

``python -m sglib.site build`` stages a Sphinx source folder from the last reproduce run
(``build/notebooks/<label>/``, the newest one unless ``--notebooks`` names it) and renders
it with myst-nb into ``build/site/``: README.md as the landing page, whose figure map
("Every figure of the paper, and where it is") links each paper figure to its file and to
its notebook's page, one page per notebook (its saved outputs: figures and tables; nothing
is executed), and docs/*.md. Sphinx runs with ``-W --keep-going -n``: a reference that
does not resolve or an image that is missing fails the build. ``python -m sglib.site check
DIR`` then reads every built page and fails on an ``src``/``href`` that points inside the
site at a file (or anchor) that does not exist (:func:`broken_links`).
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

from sglib.core import paths
from sglib.core.errors import InputError

CONF_DIR = paths.REPO_ROOT / "docs" / "site"
FIGURE_MAP = "### Every figure of the paper, and where it is"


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
    """The figures folder of the run labelled ``label`` (``paper``, ``smoke``, ``road-<profile>``)."""
    road = label.startswith("road-")
    config = {"profile": label.removeprefix("road-"), "data": {"road_root": "ROAD" if road else None}}
    return paths.figures_dir(config)


def _figure_cell(name: str, figures: Path) -> str:
    """The file column of one figure-map row: a link per format that exists (PNG always,
    so that a missing figure is a broken link that fails the build)."""
    links = [f"[{name}](figures/{name}.png)"]
    if (figures / f"{name}.pdf").exists():
        links.append(f"[PDF](figures/{name}.pdf)")
    return " ".join(links)


def landing_page(readme: str, notebooks: dict[str, str], figures: Path) -> str:
    """README.md with its figure map linked: ``figures/NAME`` -> the figure, the notebook
    number -> its page; then the table of contents."""
    lines, inside = readme.splitlines(), False
    for i, line in enumerate(lines):
        if line.strip() == FIGURE_MAP:
            inside = True
        elif inside and line.startswith("#"):
            inside = False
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
    toc = ["", "```{toctree}", ":maxdepth: 1", ":caption: Notebooks", ""]
    toc += [f"notebooks/{stem}" for stem in notebooks.values()]
    toc += ["```", "", "```{toctree}", ":maxdepth: 1", ":caption: Design notes", ":glob:", "", "docs/*", "```", ""]
    return "\n".join(lines) + "\n" + "\n".join(toc)


def stage(notebooks: Path, figures: Path, src: Path) -> Path:
    """Write the Sphinx source folder ``src`` (emptied first) from executed notebooks,
    a figures folder, README.md and docs/*.md."""
    executed = sorted(notebooks.glob("[0-9][0-9]_*.ipynb"))
    if not executed:
        raise InputError(f"no executed notebooks in {notebooks}")
    if src.exists():
        shutil.rmtree(src)
    (src / "notebooks").mkdir(parents=True)
    for notebook in executed:
        shutil.copy2(notebook, src / "notebooks" / notebook.name)
    shutil.copytree(paths.REPO_ROOT / "docs", src / "docs", ignore=shutil.ignore_patterns("site", "*.py"))
    (src / "figures").mkdir()
    for figure in sorted(figures.glob("*.png")) + sorted(figures.glob("*.pdf")) if figures.is_dir() else []:
        shutil.copy2(figure, src / "figures" / figure.name)
    by_number = {p.stem.split("_", 1)[0]: p.stem for p in executed}
    readme = (paths.REPO_ROOT / "README.md").read_text()
    (src / "index.md").write_text(landing_page(readme, by_number, figures))
    return src


def sphinx(src: Path, out: Path, doctrees: Path) -> int:
    """sphinx-build -W --keep-going -n (html) with docs/site/conf.py; 0 when it is clean."""
    from sphinx.cmd.build import build_main

    return build_main(["-b", "html", "-W", "--keep-going", "-n", "-q", "-c", str(CONF_DIR),
                       "-d", str(doctrees), str(src), str(out)])


def build(notebooks: Path | None = None, figures: Path | None = None, out: Path | None = None) -> Path:
    """Stage and render the site of a reproduce run; returns the HTML folder."""
    notebooks = notebooks or latest_run()
    figures = figures or figures_of(notebooks.name)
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


def broken_links(site: Path) -> list[str]:
    """Every reference of the built HTML under ``site`` that points inside the site and
    does not resolve: a missing file, a path outside the site, or a missing ``#anchor`` in
    a page. External links (a scheme or a host) are not followed. Empty list: all good."""
    site = Path(site).resolve()
    pages = sorted(site.rglob("*.html"))
    if not pages:
        return [f"{site}: no HTML pages"]
    parsed = {}
    for page in pages:
        parser = _Refs()
        parser.feed(page.read_text(errors="replace"))
        parsed[page] = parser
    broken = []
    for page, parser in parsed.items():
        for what, value in parser.refs:
            if not value.strip() or _external(value.strip()):
                continue
            parts = urlsplit(value.strip())
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if target.is_dir():
                target = target / "index.html"
            where = f"{page.relative_to(site)}: {what}={value!r}"
            if target != site and site not in target.parents:
                broken.append(f"{where} points outside the site")
            elif not target.is_file():
                broken.append(f"{where} -> missing {target.relative_to(site)}")
            elif parts.fragment and target.suffix == ".html":
                anchors = parsed[target].anchors if target in parsed else set()
                if unquote(parts.fragment) not in anchors:
                    broken.append(f"{where} -> no anchor #{parts.fragment} in {target.relative_to(site)}")
    return broken


def check(site: Path, log=print) -> int:
    """Print the broken internal references of ``site``; 0 when there are none."""
    broken = broken_links(site)
    for line in broken:
        log(f"broken: {line}")
    pages = len(list(Path(site).rglob("*.html")))
    log(f"{site}: {pages} page(s), {len(broken)} broken internal reference(s)")
    return 1 if broken else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sglib.site", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    b = commands.add_parser("build", help="render the site of the last reproduce run, then check it")
    b.add_argument("--notebooks", type=Path, help="executed notebooks (default: newest build/notebooks/<label>/)")
    b.add_argument("--figures", type=Path, help="the run's figures (default: that of the run's label)")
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
