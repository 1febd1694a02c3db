"""Sphinx configuration of the hecg-workbench documentation.

Sphinx with MyST-Parser (the pages are Markdown), numpydoc (the docstrings are numpydoc),
autodoc and autosummary (the API reference), and MyST-NB (the notebooks as pages, not
executed here: the test suite executes them, ``tests/workbench/test_notebooks.py``).
Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))

project = "hecg-workbench"
author = "the hecg-workbench maintainers"
copyright = "2026, the hecg-workbench maintainers"
release = "0.1.0"

extensions = [
    "myst_nb",                     # Markdown pages (MyST-Parser) and notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
]

# The notebooks live in notebooks/ (executed by the test suite); they are copied in here at
# every build, so the site shows the committed notebooks and nothing else has to keep them in
# step.
_NB = DOCS / "notebooks"
if _NB.exists():
    shutil.rmtree(_NB)
_NB.mkdir()
for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
    shutil.copy2(nb, _NB / nb.name)

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints", "img/make_tui_pictures.py"]

nb_execution_mode = "off"
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3
# README-style pages point at files of the repository (code, data) outside the site; a link
# that resolves to no page is still an error, except these (the pages that name them say
# why).
suppress_warnings = ["myst.header"]

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"
# a Textual widget's inherited docstrings are Textual's (Google style), not this project's
autodoc_inherit_docstrings = False
autodoc_mock_imports: list[str] = []
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_title = "hecg-workbench"
html_static_path: list[str] = []
templates_path = ["_templates"]
