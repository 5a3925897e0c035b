"""Sphinx configuration of the companion site (``make site``; sglib/site.py stages the sources).

The source folder is staged by :func:`sglib.site.stage` from the last ``sglib reproduce``
run: the README as the landing page, one page per executed notebook, the docs, and the
run's figures. Nothing is executed and nothing is fetched: no intersphinx, built-in theme.
"""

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

# Every internal reference must resolve (run with -W --keep-going -n).
nitpicky = True
exclude_patterns = ["_build", "**.ipynb_checkpoints"]

html_theme = "alabaster"
html_theme_options = {"description": "Explainable Action Prediction through Self-Supervision on Scene Graphs (ICRA 2023)",
                      "sidebar_collapse": True, "fixed_sidebar": False,
                      "show_powered_by": False}
html_title = "sglib: the reproducible companion"
html_copy_source = False
html_show_sourcelink = False
html_show_sphinx = False  # no footer links out of the site
html_static_path = ["_static"]  # sglib.css: wide tables scroll in the page column
html_css_files = ["sglib.css"]
