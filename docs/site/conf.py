"""Sphinx configuration of the companion site (``make site``; sglib/site.py stages the sources).

The source folder is staged by :func:`sglib.site.stage` from the last ``sglib reproduce``
run: the README as the landing page, one page per executed notebook, the docs, and the
run's figures. Nothing is executed and nothing is fetched: no intersphinx; sphinx-book-theme
(Jupyter Book's look), whose scripts, styles and fonts ship in the package; math as MathML
written at build time (sglib.pages).
"""

from sglib import pages

project = "sglib"
author = "sglib authors"
copyright = "2023, Kochakarn, De Martini, Omeiza, Kunze"

extensions = ["myst_nb"]

# The executed notebooks of a `sglib reproduce` run are rendered as they are.
nb_execution_mode = "off"
nb_merge_streams = True
nb_output_stderr = "show"
# A text/markdown output (``Markdown(tables.write_...)``) is parsed as GitHub-flavoured
# Markdown, as GitHub and JupyterLab show it: myst-nb's default, "commonmark", has no
# pipe tables, so every table became one paragraph of pipes.
nb_render_markdown_format = "gfm"
myst_heading_anchors = 3
# $...$ and $$...$$ in Markdown are math, rendered to MathML when the page is built.
myst_enable_extensions = ["dollarmath"]
html_math_renderer = "mathml"

# Every internal reference must resolve (run with -W --keep-going -n).
nitpicky = True
exclude_patterns = ["_build", "**.ipynb_checkpoints"]

html_theme = "sphinx_book_theme"
# No links out of the site (repository, download, launch buttons); no right-hand page contents,
# so that the page column holds wide tables at 1280 px (sglib.css).
html_theme_options = {"home_page_in_toc": True, "show_toc_level": 2, "use_download_button": False,
                      "use_fullscreen_button": False, "use_repository_button": False,
                      "secondary_sidebar_items": []}
html_title = "sglib: the reproducible companion"
html_copy_source = False
html_show_sourcelink = False
html_show_sphinx = False  # no footer links out of the site
html_static_path = ["_static"]  # sglib.css: wide tables fit the page column
html_css_files = ["sglib.css"]


def setup(app):
    pages.setup_math(app)
