"""Sphinx configuration of the API reference (``make docs``; checked with ``-W --keep-going`` by tests/test_docs.py)."""

import re

from prosthesis_sym import __version__

project = "prosthesis-sym"
author = "prosthesis-sym developers"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
templates_path = ["_templates"]

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": False}
# numpydoc renders the Parameters/Returns sections; its class members come from autosummary's pages.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# The docstrings name the units in brackets ("x : float [m]"): the type field is free text, not a cross-reference.
numpydoc_xref_param_type = False

# ":mod:`.damper`" in a docstring may match several modules of that name (cli, runtime, symbolic);
# Sphinx picks the nearest and warns. The references resolve; the warning is not an error here.
suppress_warnings = ["ref.python"]

myst_heading_anchors = 3
html_theme = "alabaster"
html_static_path = []


# The docstrings write absolute values as in the physics, |theta| [rad]; reStructuredText reads
# |...| as a substitution reference. Escape the bars outside inline literals (``...``) and outside
# tables and line blocks (lines that start with a bar).
_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(app, what, name, obj, options, lines):
    for i, line in enumerate(lines):
        if "|" not in line or line.lstrip().startswith("|"):
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(part if part.startswith("``") else part.replace("|", "\\|") for part in parts)


def setup(app):
    app.connect("autodoc-process-docstring", _escape_bars, priority=400)
