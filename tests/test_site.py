"""The companion site's check (sglib.site): broken internal links and missing figures in a
built site are found, external links are not followed; the README's figure map links each
paper figure to its file and its notebook page. No Sphinx run here (make site-smoke builds one)."""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import struct
import subprocess
import zlib
from html.parser import HTMLParser
from pathlib import Path

import nbformat
import pytest

from sglib import site
from sglib.core import paths

PAGE = """<html><head><link rel="stylesheet" href="_static/style.css"></head><body>
<h1 id="top">Index</h1>
<a href="notebooks/01_data.html#cell-1">good page and anchor</a>
<img src="_images/fig.png">
<a href="https://example.org/x.html">external</a> <a href="#top">self</a> <a href="#">empty</a>
{extra}
</body></html>"""


def fake_site(root: Path, extra: str = "") -> Path:
    (root / "_static").mkdir(parents=True)
    (root / "_images").mkdir()
    (root / "notebooks").mkdir()
    (root / "_static" / "style.css").write_text("")
    (root / "_images" / "fig.png").write_bytes(b"\x89PNG")
    (root / "notebooks" / "01_data.html").write_text('<p id="cell-1"><a href="../index.html">up</a></p>')
    (root / "index.html").write_text(PAGE.format(extra=extra))
    return root


def test_good_site_has_no_broken_links(tmp_path):
    assert site.broken_links(fake_site(tmp_path)) == []
    assert site.check(tmp_path, log=lambda _: None) == 0


def test_broken_link_missing_figure_and_anchor_are_found(tmp_path):
    extra = (
        '<a href="notebooks/02_missing.html">broken</a> <img src="_images/gone.png">'
        ' <a href="notebooks/01_data.html#nowhere">bad anchor</a> <a href="../../etc/passwd">out</a>'
        ' <script src="https://cdn.example.org/mathjax.js"></script>'
    )
    broken = site.broken_links(fake_site(tmp_path, extra))
    assert len(broken) == 5
    assert any("mathjax.js" in b and "fetched from outside" in b for b in broken)
    assert any("02_missing.html" in b for b in broken)
    assert any("gone.png" in b for b in broken)
    assert any("#nowhere" in b for b in broken)
    assert any("outside the site" in b for b in broken)
    assert site.check(tmp_path, log=lambda _: None) == 1


def test_figure_map_links_figures_and_notebook_pages(tmp_path):
    (tmp_path / "07_umap.pdf").write_bytes(b"%PDF")
    readme = "\n".join(
        [
            "# sglib",
            "",
            site.FIGURE_MAP,
            "",
            "| paper | file (PNG and PDF) | notebook |",
            "|---|---|---|",
            "| Fig. UMAP | `figures/07_umap` | 07 |",
            "| Fig. gone | `figures/99_gone` | 99 |",
            "",
            "## Next",
            "| a | `figures/x` | 07 |",
        ]
    )
    page = site.landing_page(readme, {"07": "07_umap"}, tmp_path)
    assert "| [07_umap](figures/07_umap.png) [PDF](figures/07_umap.pdf) | [07](notebooks/07_umap.ipynb) |" in page
    assert "[99](notebooks/99_missing.ipynb)" in page  # a notebook the run lacks fails the Sphinx build
    assert "| a | `figures/x` | 07 |" in page  # only the figure map is rewritten
    assert "notebooks/07_umap\n" in page  # the table of contents
    assert "What sglib finds" not in page  # no ledger page: no ledger section


def test_landing_page_says_what_the_ledger_of_claims_finds(tmp_path):
    claims = tmp_path / "claims.md"
    claims.write_text(
        "# The paper's claims\n\n| claim |\n|---|\n\n## What the ledger says\n\n- A sentence.\n- Another.\n"
    )
    page = site.landing_page("# sglib\n\n## Commands\n", {}, tmp_path, claims=claims)
    assert "## What sglib finds\n\n- A sentence.\n- Another.\n" in page
    assert "[the ledger of the paper's claims](docs/claims.md)" in page


# --------------------------------------------------------------------------- a real build


TABLE = "| method | weighted F1 |\n|---|---|\n| PF | 0.71 ± 0.02 |\n| URL | 0.65 ± 0.03 |\n"
#: what a page must never show: a machine's absolute paths
ABSOLUTE = re.compile(r"(?<![\w.:/])/(tmp|root|home|work|usr|opt|var)/")


def tiny_png(width: int = 8, height: int = 6) -> bytes:
    """A valid RGB PNG (a red rectangle), without an image library."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = b"".join(b"\x00" + b"\xcc\x22\x22" * width for _ in range(height))
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


def executed_notebook() -> nbformat.NotebookNode:
    """What papermill leaves of a notebook: its parameters cell, the injected one after it,
    a Markdown table output, math in Markdown, a figure and a stream."""
    v4 = nbformat.v4
    cells = [
        v4.new_markdown_cell("# 05 A synthetic notebook\nIts outputs as a reproduce run saves them."),
        v4.new_code_cell(
            "# profile: paper or smoke (None: the SGLIB_PROFILE variable, else paper)\nPROFILE = None\n"
            "# retrain even when cached results exist\nFORCE = False",
            metadata={"tags": ["parameters"]},
        ),
        v4.new_code_cell(
            '# Parameters\nPROFILE = "smoke"\nFORCE = False\n', metadata={"tags": ["injected-parameters"]}
        ),
        v4.new_code_cell(
            "Markdown(tables.write_headline_tables(store, summary, label))",
            execution_count=3,
            outputs=[
                v4.new_output(
                    "execute_result",
                    execution_count=3,
                    data={"text/markdown": TABLE, "text/plain": "<IPython.core.display.Markdown object>"},
                )
            ],
        ),
        v4.new_markdown_cell("## A red rectangle\nIts width $w_\\theta$ is\n$$w_\\theta = \\frac{8}{6} h$$"),
        v4.new_code_cell(
            "figures.save(store, fig, '05_fig')",
            execution_count=4,
            outputs=[
                v4.new_output("stream", name="stdout", text="saved figures/05_fig.png\n"),
                v4.new_output(
                    "display_data",
                    data={
                        "image/png": base64.b64encode(tiny_png()).decode(),
                        "text/plain": "<Figure size 800x600 with 1 Axes>",
                    },
                ),
            ],
        ),
    ]
    notebook = v4.new_notebook(cells=cells)
    notebook.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return notebook


README = "\n".join(
    [
        "# sglib",
        "",
        "The companion.",
        "",
        "## The paper",
        "",
        site.FIGURE_MAP,
        "",
        "| paper | file | notebook |",
        "|---|---|---|",
        "| Fig. synthetic | `figures/05_fig` | 05 |",
        "",
        "## Install",
        "",
        "`make test`",
        "",
    ]
)


class _Text(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.parts: list[str] = []
        self.images: list[str] = []
        self.skip = 0

    def handle_starttag(self, tag, attrs):
        if tag in ("script", "style"):
            self.skip += 1
        if tag == "img":
            self.images.append(dict(attrs).get("src", ""))

    def handle_endtag(self, tag):
        if tag in ("script", "style"):
            self.skip -= 1

    def handle_data(self, data):
        if not self.skip:
            self.parts.append(data)


def page_text(path: Path) -> _Text:
    parser = _Text()
    parser.feed(path.read_text())
    return parser


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The site of one synthetic executed notebook, rendered by Sphinx with docs/site/conf.py."""
    root = tmp_path_factory.mktemp("site")
    (root / "run").mkdir()
    nbformat.write(executed_notebook(), str(root / "run" / "05_synthetic.ipynb"))
    (root / "figures").mkdir()
    (root / "figures" / "05_fig.png").write_bytes(tiny_png())
    (root / "README.md").write_text(README)
    src = site.stage(root / "run", root / "figures", root / "src", readme=root / "README.md", docs=root / "no-docs")
    out = root / "html"
    assert site.sphinx(src, out, root / "doctrees") == 0, "sphinx-build -W failed on the synthetic site"
    return out


def test_fold_parameters_keeps_one_cell_with_the_run_values():
    notebook = site.fold_parameters(executed_notebook())
    assert not [c for c in notebook.cells if "injected-parameters" in c.metadata.get("tags", [])]
    (declared,) = [c for c in notebook.cells if "parameters" in c.metadata.get("tags", [])]
    assert declared.source.splitlines() == [
        "# profile: paper or smoke (None: the SGLIB_PROFILE variable, else paper)",
        'PROFILE = "smoke"  # this run (default: None)',
        "# retrain even when cached results exist",
        "FORCE = False",
    ]
    bare = executed_notebook()
    bare.cells = [c for c in bare.cells if "injected-parameters" not in c.metadata.get("tags", [])]
    assert site.fold_parameters(bare) == bare  # not executed by papermill: as it is


def test_markdown_table_output_is_an_html_table(built):
    page = (built / "notebooks" / "05_synthetic.html").read_text()
    assert "|---" not in page and "| PF |" not in page, "a Markdown table output rendered as text"
    tables = re.findall(r"<table.*?</table>", page, flags=re.S)
    assert any("PF" in t and "0.71 ± 0.02" in t and "<th" in t for t in tables), tables


def test_figure_output_is_an_image_that_exists(built):
    page = built / "notebooks" / "05_synthetic.html"
    images = page_text(page).images
    assert images, "the PNG output is not on the page"
    for src in images:
        assert (page.parent / src).is_file(), src
        assert (page.parent / src).read_bytes().startswith(b"\x89PNG")


def test_parameters_are_shown_once(built):
    text = "".join(page_text(built / "notebooks" / "05_synthetic.html").parts)
    assert len(re.findall(r"PROFILE\s*=", text)) == 1, text
    assert 'PROFILE = "smoke"  # this run (default: None)' in text
    assert "# Parameters" not in text


def test_no_page_shows_a_machine_path(built):
    for page in built.rglob("*.html"):
        text = "".join(page_text(page).parts)
        assert not ABSOLUTE.search(text), f"{page.name}: {ABSOLUTE.search(text).group(0)}"
    assert site.leaked_paths(built, [str(built.parent)]) == []
    assert site.check(built, log=lambda _: None) == 0


def test_landing_page_links_the_figure_map(built):
    index = (built / "index.html").read_text()
    assert 'href="notebooks/05_synthetic.html"' in index
    assert re.search(r'href="_downloads/[0-9a-f]+/05_fig\.png"', index), "the figure map's figure link"
    assert "<table" in index


def test_leaked_paths_are_found(tmp_path):
    fake_site(tmp_path, extra="<pre>/opt/venv/lib/tqdm/auto.py:21: TqdmWarning: IProgress not found</pre>")
    leaks = site.leaked_paths(tmp_path, ["/opt/venv"])
    assert leaks == ["index.html: shows '/opt/venv/lib/tqdm/auto.py:21:' (under /opt/venv)"]
    assert site.leaked_paths(tmp_path, ["/elsewhere"]) == []


# --------------------------------------------------------------------------- in a browser

#: Injected at the end of a copy of a page: once it loaded, writes what the browser shows
#: into the DOM for --dump-dom: each table's size, rows and whether its last column is in view
#: without scrolling (neither the table nor a box around it scrolls sideways, nor the page),
#: each image's natural size, alt text and caption, and the prose (the text outside code and
#: MathML, where raw TeX would show).
PROBE = """<script>
window.addEventListener('load', function () {
  var prose = document.body.cloneNode(true);
  prose.querySelectorAll('pre, code, script, style, math, #sglib-probe').forEach(function (e) { e.remove(); });
  var out = {tables: [], images: [], text: document.body.innerText, prose: prose.textContent,
             maths: document.querySelectorAll('math').length,
             page_scrolls: document.documentElement.scrollWidth > window.innerWidth + 1};
  document.querySelectorAll('table').forEach(function (t) {
    var box = t.getBoundingClientRect(), style = getComputedStyle(t), scrolls = false;
    for (var e = t; e && e !== document.body; e = e.parentElement) {
      if (e.scrollWidth > e.clientWidth + 1 && getComputedStyle(e).overflowX !== 'visible') { scrolls = true; }
    }
    var head = t.rows.length ? t.rows[0].cells : [], last = head.length ? head[head.length - 1] : null;
    var right = last ? last.getBoundingClientRect().right : box.right;
    out.tables.push({rows: t.rows.length, width: box.width, height: box.height, text: t.innerText,
                     last_column: last ? last.innerText : '', scrolls: scrolls,
                     last_in_view: !scrolls && right <= Math.min(box.right, window.innerWidth) + 1,
                     visible: box.width > 0 && box.height > 0 && style.display !== 'none'
                              && style.visibility !== 'hidden'});
  });
  document.querySelectorAll('img').forEach(function (i) {
    var figure = i.closest('figure'), caption = figure && figure.querySelector('figcaption');
    out.images.push({src: i.getAttribute('src'), loaded: i.complete && i.naturalWidth > 0, width: i.naturalWidth,
                     alt: i.getAttribute('alt') || '', caption: caption ? caption.innerText.trim() : ''});
  });
  var pre = document.createElement('pre');
  pre.id = 'sglib-probe';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""
#: Raw TeX a reader would see: ``$...$`` or a TeX command outside code and MathML.
RAW_TEX = re.compile(r"\$[^$\s][^$]*\$|\\[a-zA-Z]{2,}")
#: Alt text that names a file or a hash, not the figure.
HASH_ALT = re.compile(r"[0-9a-f]{16,}|\.(png|svg|jpe?g)$")


def chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if not found:
        pytest.skip(
            "chromium not installed: the browser check needs Debian's `chromium` "
            "(apt-get install --no-install-recommends chromium; .ci/run tries it)"
        )
    return found


def in_browser(page: Path, profile: Path) -> dict:
    """What headless Chromium shows of ``page`` 1280 px wide: its tables, images and prose (:data:`PROBE`)."""
    probe = page.with_name(f"_probe_{page.name}")
    probe.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    try:
        done = subprocess.run(
            [
                chromium(),
                "--headless",
                "--disable-gpu",
                "--no-sandbox",
                "--disable-dev-shm-usage",
                "--no-first-run",
                f"--user-data-dir={profile}",
                "--window-size=1280,900",
                "--virtual-time-budget=10000",
                "--dump-dom",
                probe.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        probe.unlink()
    found = re.search(r'<pre id="sglib-probe"[^>]*>(.*?)</pre>', done.stdout, flags=re.S)  # the theme adds tabindex
    assert found, f"chromium showed no probe (rc {done.returncode}): {done.stderr[-2000:]}"
    return json.loads(html.unescape(found.group(1)))


def test_browser_shows_the_table_and_the_images(built, tmp_path):
    shown = in_browser(built / "notebooks" / "05_synthetic.html", tmp_path / "profile")
    assert "|---" not in shown["text"] and "| PF |" not in shown["text"]
    (table,) = [t for t in shown["tables"] if "PF" in t["text"]]
    assert table["visible"] and table["rows"] == 3, table
    assert shown["images"] and all(i["loaded"] and i["width"] == 8 for i in shown["images"]), shown["images"]
    assert len(re.findall(r"PROFILE\s*=", shown["text"])) == 1
    # math twice in the text and once in the figure's caption, and no raw TeX
    assert shown["maths"] == 3 and not RAW_TEX.search(shown["prose"]), shown["prose"]
    (image,) = shown["images"]
    assert image["caption"].startswith("Figure 05.1. A red rectangle: Its width"), image
    assert image["alt"] == (
        "Figure 05.1: A red rectangle: Its width w_theta is. File figures/05_fig. The paper's Fig. synthetic."
    ), image

    assert reading_problems(built, built / "notebooks" / "05_synthetic.html", tmp_path / "profile") == []
    index = in_browser(built / "index.html", tmp_path / "profile")
    (figure_map,) = [t for t in index["tables"] if "Fig. synthetic" in t["text"]]
    assert figure_map["visible"] and figure_map["rows"] == 2, figure_map
    assert all(i["loaded"] for i in index["images"]), index["images"]


@pytest.fixture(scope="module")
def real_site(tmp_path_factory):
    """The site of the committed, executed notebooks and figures (what a reader browses)."""
    root = tmp_path_factory.mktemp("real-site")
    return site.build(notebooks=paths.notebooks_dir(), figures=paths.REPO_ROOT / "figures", out=root / "html")


def test_browser_shows_the_headline_table_of_notebook_05(real_site, tmp_path):
    page = in_browser(real_site / "notebooks" / "05_pf_url_baselines.html", tmp_path / "profile")
    headline = [t for t in page["tables"] if "Weighted Avg." in t["text"] and "stability" in t["text"]]
    assert headline and all(t["visible"] and t["rows"] >= 5 for t in headline), page["tables"]
    assert "|---" not in page["text"]
    assert page["images"] and all(i["loaded"] for i in page["images"]), page["images"]
    index = in_browser(real_site / "index.html", tmp_path / "profile")
    figure_map = [t for t in index["tables"] if t["visible"] and "Per-class and weighted F1 scores" in t["text"]]
    assert figure_map, index["tables"]
    assert all(i["loaded"] for i in index["images"]), index["images"]


def reading_problems(site_root: Path, page: Path, profile: Path) -> list[str]:
    """What a reader of ``page`` at 1280 px would trip over: raw TeX, a table whose last column
    needs a sideways scroll, a page that scrolls sideways, a figure without caption or with hash alt text."""
    shown, name = in_browser(page, profile), page.relative_to(site_root)
    problems = [f"{name}: raw TeX {m.group()!r}" for m in RAW_TEX.finditer(shown["prose"])]
    problems += [
        f"{name}: the table ending in {t['last_column']!r} scrolls sideways ({t['width']:.0f} px)"
        for t in shown["tables"]
        if t["visible"] and not t["last_in_view"]
    ]
    problems += [f"{name}: the page scrolls sideways"] if shown["page_scrolls"] else []
    problems += [
        f"{name}: figure {i['src']}: caption {i['caption'][:60]!r}, alt {i['alt'][:60]!r}"
        for i in shown["images"]
        if not i["caption"] or not i["alt"] or HASH_ALT.search(i["alt"])
    ]
    return problems


def test_browser_reads_every_page_of_the_real_site(real_site, tmp_path):
    """Issue 35: on every page (landing page, notebooks, design notes), math rendered, the last
    column of every table in view at 1280 px, every figure captioned."""
    pages = [
        real_site / "index.html",
        *sorted((real_site / "notebooks").glob("*.html")),
        *sorted((real_site / "docs").glob("*.html")),
    ]
    problems = [p for page in pages for p in reading_problems(real_site, page, tmp_path / "profile")]
    assert problems == [], "\n".join(problems)


# --------------------------------------------------------------------------- what a page shows


def test_pandas_tables_show_numbers_formatted_once():
    from sglib import pages

    def dataframe(head, *rows):
        cells = "".join(f"<th>{h}</th>" for h in head)
        body = "".join("<tr><th>0</th>" + "".join(f"<td>{v}</td>" for v in row) + "</tr>" for row in rows)
        return (
            f'<table border="1" class="dataframe"><thead><tr><th></th>{cells}</tr></thead><tbody>{body}</tbody></table>'
        )

    def shown(table):
        return re.findall(r"<td>(.*?)</td>", pages.format_tables(f"<div>{table}</div>"))

    # a row of counts saved as floats (notebook 02's one-column table), with a mean below
    assert shown(dataframe(["value"], ["4031.00"], ["5.55"], ["806.00"])) == ["4031", "5.550", "806"]
    distances = dataframe(["distance"], ["0.000254"], ["0.000516"], ["0.001200"])
    assert shown(distances) == ["0.000254", "0.000516", "0.001200"]  # a column of small values: 3 significant digits
    wide = dataframe(
        ["gap_ci", "k", "characterization"],
        ["[0.082672, 0.117647]", "1.0", "0.920543"],
        ["(3001, 3006)", "2.0", "NaN"],
        ["integrated_gradients", "3.0", "1.000000"],
        ["-", "4.0", "0.000254"],
    )
    assert shown(wide) == [
        "[0.083, 0.118]",
        "1",
        "0.921",
        "(3001, 3006)",
        "2",
        "n/a",
        "integrated_<wbr>gradients",
        "3",
        "1.000",
        "-",
        "4",
        "0.000254",
    ]
    headers = pages.format_tables(wide)
    assert "<th>gap_<wbr>ci</th>" in headers and "<th>characte<wbr>rization</th>" in headers
    assert pages.format_tables("<table><tr><td>0.123456</td></tr></table>").count("0.123456") == 1  # not pandas


def test_every_figure_gets_a_numbered_caption_and_alt_text():
    from sglib import pages

    notebook = site.fold_parameters(executed_notebook())
    pages.caption_figures(notebook, "05", {"05_fig": 'Fig. "Synthetic"'})
    (cell,) = [c for c in notebook.cells if "mystnb" in c.metadata]
    figure, image = cell.metadata["mystnb"]["figure"], cell.metadata["mystnb"]["image"]
    assert figure["caption"] == (
        "**Figure 05.1.** A red rectangle: Its width $w_\\theta$ is. File `figures/05_fig`. "
        'The paper\'s Fig. "Synthetic".'
    )
    assert figure["name"] == "figure-05-1"
    assert image["alt"] == (
        'Figure 05.1: A red rectangle: Its width w_theta is. File figures/05_fig. The paper\'s Fig. "Synthetic".'
    )


@pytest.fixture
def runs(tmp_path, monkeypatch):
    """A build folder whose only reproduce run (``paper``) holds notebook 07 alone."""
    monkeypatch.setenv("SGLIB_BUILD", str(tmp_path / "build"))
    partial = tmp_path / "build" / "notebooks" / "paper"
    partial.mkdir(parents=True)
    shutil.copy(paths.notebooks_dir() / "07_umap.ipynb", partial)
    return partial


def test_a_partial_run_falls_back_to_the_committed_notebooks(runs):
    said = []
    notebooks, figures = site.sources(log=said.append)
    assert notebooks == paths.notebooks_dir() and figures == paths.REPO_ROOT / "figures"
    (line,) = said
    assert "lacks 01_data_and_depth" in line and "07_umap," not in line and "committed notebooks/" in line
    for notebook in paths.notebooks_dir().glob("[0-9][0-9]_*.ipynb"):
        shutil.copy(notebook, runs)
    assert site.sources(log=said.append) == (runs, site.figures_of("paper")) and len(said) == 1
    shutil.rmtree(runs.parent)
    assert site.sources(log=said.append)[0] == paths.notebooks_dir() and "no reproduce run" in said[-1]


def test_a_named_partial_folder_is_refused_and_notebooks_finds_its_figures(runs):
    with pytest.raises(site.InputError, match=r"lacks 01_data_and_depth, .*16_where_ssl_helps"):
        site.sources(runs)
    assert site.sources(Path("notebooks").resolve()) == (paths.notebooks_dir(), paths.REPO_ROOT / "figures")


def test_reading_problems_are_found(tmp_path):
    """The browser check can fail: raw TeX, a table wider than the window, a figure without caption."""
    (tmp_path / "fig.png").write_bytes(tiny_png())
    cells = "".join(f"<td>column {i} of a table far too wide</td>" for i in range(40))
    (tmp_path / "page.html").write_text(
        f"<html><body><p>The loss $\\mathcal{{L}}$ here.</p><div style='overflow-x: auto'><table><tr>{cells}"
        "<td>Weighted Avg.</td></tr></table></div><img src='fig.png' alt='3f2a9c1d0e4b5a6978877665'></body></html>"
    )
    problems = reading_problems(tmp_path, tmp_path / "page.html", tmp_path / "profile")
    assert len(problems) == 3, problems
    assert "raw TeX" in problems[0] and "'Weighted Avg.' scrolls sideways" in problems[1] and "fig.png" in problems[2]
