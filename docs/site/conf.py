"""Sphinx configuration of the cvdrake documentation (built offline:
`sphinx-build -W -b html docs/site docs/_build/html`)."""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "_ext"))

project = "cvdrake"
author = "the cvdrake developers"
copyright = f"2026, {author}"  # the footer's line (unset, it reads a bare "(c).")
extensions = ["cvdrake_pages"]
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_theme_options = {"description": "Nonlinear and geometric controllers for rigid-body "
                                     "vehicles, on Drake", "fixed_sidebar": True,
                      "page_width": "1240px", "body_max_width": "none"}
html_static_path = []
html_show_sourcelink = False
pygments_style = "sphinx"
nitpicky = False
