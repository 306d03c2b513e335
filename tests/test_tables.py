"""Every table the documentation shows is what its tool prints now.

A table is marked in a page (``README.md`` or ``docs/*.md``) by ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->``; the test of each tool runs it and compares (so the table may move between pages, it
is found wherever it is, once). The embedded tables come from ``scripts/embedded_report.py`` run on the
session's builds (``embedded_measurements``, which test_embedded.py checks too, and
``walk_embedded_measurements`` for ``--controller walk``, which test_walk_embedded.py checks), so that the
tables cost no second build. The swing table (``simulate_gait``) is checked in test_gait_swing.py, on the comparison that
module simulates anyway. The benchmark tables are checked against what ``make bench`` wrote (test_readme.py):
they are timings, never reproduced in a test. The sweep's table (1000 subjects, redesigned and robust) is not
rerun here: it takes minutes.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from prosthesis_sym.runtime.functions import generated_dir

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("**/*.md"))]
SCRIPT = ROOT / "scripts" / "embedded_report.py"


def marked_block(name: str) -> tuple[Path, str]:
    """The one block marked ``name`` in the pages: ``(page, text between the markers)``."""
    pattern = re.compile(rf"<!-- {re.escape(name)}:begin -->\n(.*?)<!-- {re.escape(name)}:end -->", re.S)
    found = [
        (page, m.group(1))
        for page in PAGES
        if page.exists()
        for m in pattern.finditer(page.read_text(encoding="utf-8"))
    ]
    assert len(found) == 1, f"the block {name} must be marked once in the pages, found {len(found)}"
    return found[0]


@pytest.fixture(scope="module")
def embedded_report():
    """``scripts/embedded_report.py`` loaded as a module (a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("embedded_report", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_embedded_table_is_what_embedded_report_prints(embedded_measurements, embedded_report, monkeypatch, capsys):
    monkeypatch.setattr(embedded_report, "measure", lambda workdir, steps=None: embedded_measurements)
    assert embedded_report.main([]) == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    page, block = marked_block("embedded_report")
    assert block.splitlines() == printed, (
        f"{page.name}'s embedded table differs from what scripts/embedded_report.py prints now: paste its table again"
    )


def test_the_walk_embedded_table_is_what_embedded_report_prints(
    walk_embedded_measurements, embedded_report, monkeypatch, capsys
):
    monkeypatch.setattr(embedded_report, "measure_walk", lambda workdir: walk_embedded_measurements)
    assert embedded_report.main(["--controller", "walk"]) == 0
    out = capsys.readouterr().out
    printed = [line for line in out.splitlines() if line.startswith("|")]
    page, block = marked_block("walk_embedded_report")
    assert block.splitlines() == printed, (
        f"{page.name}'s walking controller table differs from what "
        "scripts/embedded_report.py --controller walk prints now: paste it again"
    )
    note = next(line for line in out.splitlines() if line.startswith("Instructions per step"))
    text = re.sub(r"\s+", " ", page.read_text(encoding="utf-8"))
    assert note in text, "the line under the walking controller's table is what the script prints"


def test_the_header_and_the_readme_state_the_measured_cost_of_double_on_the_m4f(embedded_measurements):
    """The generated header's and the README's "N times the instructions" is the M4F's double over float."""
    mean = {
        m.precision: sum(m.instructions) / len(m.instructions)
        for m in embedded_measurements
        if m.target.name == "cortex-m4f"
    }
    ratio = round(mean["double"] / mean["float"])
    header = re.sub(r"\s*\n \*\s*", " ", (generated_dir() / "c" / "knee_controller.h").read_text())
    assert f"about {ratio} times the instructions per step" in header, "codegen/templates/knee_controller.h"
    readme = re.sub(r"\s+", " ", (ROOT / "README.md").read_text())
    assert f"({ratio} times the instructions, below)" in readme


def test_embedded_report_imports_the_package_not_the_test_suite():
    """A script of the package must not import the test suite: from a fresh interpreter it runs (bad input:
    one line, status 2) with nothing of tests/ imported."""
    tree = ast.parse(SCRIPT.read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
    assert not [name for name in imported if name == "tests" or name.startswith("tests.")], imported
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--steps", "0"], capture_output=True, text=True, timeout=120, cwd=ROOT / "scripts"
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--steps" in proc.stderr, proc.stderr
