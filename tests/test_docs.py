"""The API reference builds from the docstrings with warnings as errors, one page per module (issue 15)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from prosthesis_sym.runtime.functions import PROJECT_ROOT

pytestmark = pytest.mark.slow

DOCS = PROJECT_ROOT / "docs"


def test_sphinx_builds_without_warnings_and_documents_every_module(tmp_path):
    out = tmp_path / "html"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            "-d",
            str(tmp_path / "doctrees"),
            str(DOCS),
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-6000:]
    package = PROJECT_ROOT / "prosthesis_sym"
    modules = {
        ".".join(p.relative_to(PROJECT_ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in package.rglob("*.py")
        if p.name == "__init__.py" or not p.name.startswith("_")
    } - {"prosthesis_sym"}  # private: not API
    pages = {p.stem for p in (out / "_autosummary").glob("*.html")}
    assert not sorted(modules - pages), "modules without an API page (add them to docs/api.rst)"
    # The model's equations are in the repository, and the README points there.
    assert (out / "model.html").is_file()
    readme = (PROJECT_ROOT / "README.md").read_text()
    assert "docs/model.md" in readme and "../shared/spec" not in readme
    # A docstring with an absolute value |x| renders as text, not as a broken substitution.
    assert "|theta|" in (out / "_autosummary" / "prosthesis_sym.cli.simulate.html").read_text()
