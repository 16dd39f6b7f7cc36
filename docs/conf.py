"""Sphinx configuration: MyST Markdown pages, the API from the docstrings (autodoc), Furo.

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` (warnings are errors).
"""

project = "ltima-gym"
author = "the ltima-gym developers"
extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon",
              "sphinx.ext.viewcode"]
source_suffix = {".md": "markdown"}
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3
root_doc = "index"
exclude_patterns = ["_build", "evaluation/evaluation.md", "scenarios/*.md"]
html_theme = "furo"
html_title = "ltima-gym"
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = False
napoleon_numpy_docstring = False
