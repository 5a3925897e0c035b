"""The companion site's check (sglib.site): broken internal links and missing figures in a
built site are found, external links are not followed; the README's figure map links each
paper figure to its file and its notebook page. No Sphinx run here (make site-smoke builds one)."""

from __future__ import annotations

from pathlib import Path

from sglib import site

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
    extra = ('<a href="notebooks/02_missing.html">broken</a> <img src="_images/gone.png">'
             ' <a href="notebooks/01_data.html#nowhere">bad anchor</a> <a href="../../etc/passwd">out</a>')
    broken = site.broken_links(fake_site(tmp_path, extra))
    assert len(broken) == 4
    assert any("02_missing.html" in b for b in broken)
    assert any("gone.png" in b for b in broken)
    assert any("#nowhere" in b for b in broken)
    assert any("outside the site" in b for b in broken)
    assert site.check(tmp_path, log=lambda _: None) == 1


def test_figure_map_links_figures_and_notebook_pages(tmp_path):
    (tmp_path / "07_umap.pdf").write_bytes(b"%PDF")
    readme = "\n".join([
        "# sglib", "", site.FIGURE_MAP, "", "| paper | file (PNG and PDF) | notebook |", "|---|---|---|",
        "| Fig. UMAP | `figures/07_umap` | 07 |", "| Fig. gone | `figures/99_gone` | 99 |", "", "## Next", "| a | `figures/x` | 07 |",
    ])
    page = site.landing_page(readme, {"07": "07_umap"}, tmp_path)
    assert "| [07_umap](figures/07_umap.png) [PDF](figures/07_umap.pdf) | [07](notebooks/07_umap.ipynb) |" in page
    assert "[99](notebooks/99_missing.ipynb)" in page  # a notebook the run lacks fails the Sphinx build
    assert "| a | `figures/x` | 07 |" in page  # only the figure map is rewritten
    assert "notebooks/07_umap\n" in page  # the table of contents
