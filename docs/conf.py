"""Sphinx configuration of the laksa-ocp documentation.

The reference pages (command line, problem files, parameters and build options, the
model pages from the model cards) and the tutorials (the notebooks, not executed here:
the test suite executes them) are generated into ``docs/_generated`` at every build by
:mod:`docs._generate`, so they follow the code.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import _generate  # noqa: E402

project = "laksa-ocp"
author = "laksa-ocp developers"
copyright = "laksa-ocp developers"
release = version = "0.1.0"

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "off"  # the notebooks are executed by the tests, not here

napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
autosummary_generate = False

html_theme = "furo"
html_title = "laksa-ocp"
html_static_path: list[str] = []
# a local build needs no network: no intersphinx inventories are fetched


def setup(app):
    app.connect("builder-inited", lambda app: _generate.generate(HERE / "_generated"))
