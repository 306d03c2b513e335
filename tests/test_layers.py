"""The pipeline's layering: only symbolic/ and codegen/ may import SymPy; symbolic/ never imports CasADi."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "prosthesis_sym"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("layer", ["runtime", "design", "population"])
def test_runtime_design_and_population_never_import_sympy(layer):
    offenders = [p.name for p in (PACKAGE / layer).rglob("*.py") if "sympy" in _imports(p)]
    assert offenders == []


def test_symbolic_never_imports_casadi():
    offenders = [p.name for p in (PACKAGE / "symbolic").rglob("*.py") if "casadi" in _imports(p)]
    assert offenders == []


def test_importing_runtime_and_design_loads_no_sympy_at_run_time():
    code = ("import sys, prosthesis_sym.runtime.leg, prosthesis_sym.runtime.damper, prosthesis_sym.design, "
            "prosthesis_sym.population.evaluate, prosthesis_sym.runtime.gait, prosthesis_sym.linear; print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
