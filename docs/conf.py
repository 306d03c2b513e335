"""Sphinx configuration of the documentation (``make docs``; built with ``-W --keep-going`` by tests/project/test_docs.py).

The user guide is MyST Markdown; the example notebook is executed at build time by myst-nb (``nb_execution_mode
= "force"``: the committed notebook has no outputs, and its test reads the rendered page); the command reference
is sphinx-argparse on the parsers themselves; the tables of plausible ranges and specification bounds are rendered
from the code by ``_ext/psym_tables.py``. The figures are committed copies under ``_static/figures`` of what
``make`` draws (``make docs-figures`` refreshes them), so that a clean clone builds the pages without drawing.
"""

import re
import shutil
import sys
from pathlib import Path

from prosthesis_sym import __version__

DOCS = Path(__file__).resolve().parent
# The local extensions, and the scripts whose parsers the command reference documents (imported as modules).
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent / "scripts"))

project = "prosthesis-sym"
author = "prosthesis-sym developers"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",
    "sphinxarg.ext",
    "psym_tables",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "jupyter_execute"]
templates_path = ["_templates"]

autosummary_generate = True
# autosummary writes its stubs into the source folder and never removes one: a module that moved would leave a
# stub naming its old path, and the build would fail on an import error in a working copy (a clean clone has none).
# The stubs are derived, so every build starts without them.
shutil.rmtree(Path(__file__).resolve().parent / "_autosummary", ignore_errors=True)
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
myst_enable_extensions = ["colon_fence"]

# The notebook runs once per build, from the docs folder (its generated functions come from the package).
nb_execution_mode = "force"
nb_execution_timeout = 180
nb_execution_raise_on_error = True
nb_execution_show_tb = True

html_theme = "pydata_sphinx_theme"
html_title = f"prosthesis-sym {release}"
html_static_path = ["_static"]
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": [],
}
html_sidebars = {"**": ["sidebar-nav-bs"]}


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
