"""Sphinx configuration of the cvdrake documentation (built offline:
`sphinx-build -W -b html docs/site docs/_build/html`)."""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "_ext"))

project = "cvdrake"
author = "the cvdrake developers"
copyright = f"2026, {author}"  # the footer's line (unset, it reads a bare "(c).")
# Markdown pages (the errata, `docs/ERRATA.md`), the notebooks with their committed outputs
# (MyST-NB, not executed at build time: the tests execute them), and MathJax copied into the
# built site (`_static/mathjax`): the equations render with no network at build or view time
extensions = ["cvdrake_pages", "myst_nb", "sphinx-mathjax-offline"]
nb_execution_mode = "off"
myst_enable_extensions = ["dollarmath", "amsmath"]
smartquotes = False  # `--set` stays two hyphens in a command, never an en dash
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_theme_options = {"description": "Nonlinear and geometric controllers for rigid-body "
                                     "vehicles, on Drake", "fixed_sidebar": True,
                      "page_width": "1240px", "body_max_width": "none"}
html_static_path = ["_static"]
html_css_files = ["cvdrake.css"]
html_show_sourcelink = False
pygments_style = "sphinx"
nitpicky = False
