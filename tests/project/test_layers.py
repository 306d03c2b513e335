"""The package's layering, checked against the matrix in ``prosthesis_sym/layers.py``.

Statically (``ast``, every import including those inside functions): each
import of a ``prosthesis_sym`` module goes to a layer its importer may import,
no layer imports a third-party module it must not, and modules import each
other without cycles. At run time (fresh interpreters): the numeric modules
load no SymPy, and importing a layer loads no module of a layer it may not
import. The layer table of the documentation (docs/codegen.md) is the one ``markdown_table()`` renders.
"""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from prosthesis_sym.layers import ALLOWED, ROOT, THIRD_PARTY_FORBIDDEN, layer_of, markdown_table

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / ROOT


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


FILES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
MODULES = set(FILES)


def _package_of(module: str) -> str:
    return module if FILES[module].name == "__init__.py" else module.rpartition(".")[0]


def _imports(module: str) -> list[str]:
    """Every module ``module`` imports, absolute, relative imports resolved; third-party ones too."""
    found = []
    for node in ast.walk(ast.parse(FILES[module].read_text(), str(FILES[module]))):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = _package_of(module).split(".")
                base = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module
            # `from pkg import a` imports the module pkg.a when there is one, else a name of pkg.
            subs = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in MODULES]
            found += subs if len(subs) == len(node.names) else [base, *subs]
    return found


def _internal_edges() -> set[tuple[str, str]]:
    return {(m, t) for m in MODULES for t in _imports(m) if t == ROOT or t.startswith(ROOT + ".")}


def _layer_or_none(module: str) -> str | None:
    try:
        return layer_of(module)
    except KeyError:
        return None


def test_every_module_of_the_package_belongs_to_a_layer():
    assert sorted(m for m in MODULES if _layer_or_none(m) is None) == []


def test_every_import_between_package_modules_is_allowed_by_the_layer_matrix():
    offending = []
    for importer, imported in sorted(_internal_edges()):
        source, target = _layer_or_none(importer), _layer_or_none(imported)
        if source is None or target not in ALLOWED[source]:
            offending.append(f"{importer} -> {imported} ({source} -> {target})")
    assert not offending, "imports the layer matrix forbids:\n" + "\n".join(offending)


def test_no_layer_imports_a_forbidden_third_party_module():
    offending = []
    for module in sorted(MODULES):
        layer = _layer_or_none(module)
        banned = THIRD_PARTY_FORBIDDEN.get(layer, frozenset())
        for top in sorted({name.split(".")[0] for name in _imports(module)} & banned):
            offending.append(f"{module} ({layer}) imports {top}")
    assert not offending, "forbidden third-party imports:\n" + "\n".join(offending)


def test_layers_module_imports_only_the_standard_library():
    tops = {name.split(".")[0] for name in _imports("prosthesis_sym.layers")}
    assert tops <= set(sys.stdlib_module_names), tops - set(sys.stdlib_module_names)


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as [a, b, ..., a], or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph):
        if start in state:
            continue
        path, stack = [start], [iter(sorted(graph[start]))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


def test_modules_import_each_other_without_cycles():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for importer, imported in _internal_edges():
        if imported in MODULES and imported != importer:
            graph[importer].add(imported)
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def _loaded_by_importing(modules: list[str]) -> tuple[list[str], list[str]]:
    """(sys.modules, modules that do not exist) after a fresh interpreter imports those of ``modules`` that do."""
    code = (
        "import importlib, importlib.util, json, sys\n"
        f"wanted = {modules!r}\n"
        "missing = [m for m in wanted if importlib.util.find_spec(m) is None]\n"
        "for m in wanted:\n"
        "    if m not in missing: importlib.import_module(m)\n"
        "print(json.dumps([sorted(sys.modules), missing]))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 0, f"importing {', '.join(modules)} failed:\n{run.stderr.strip()}"
    loaded, missing = json.loads(run.stdout)
    return loaded, missing


NUMERIC_MODULES = [
    "prosthesis_sym.simulate.leg",
    "prosthesis_sym.simulate.damper",
    "prosthesis_sym.simulate.swing",
    "prosthesis_sym.design",
    "prosthesis_sym.control",
    "prosthesis_sym.population.evaluate",
    "prosthesis_sym.linear",
]


def test_importing_the_numeric_modules_loads_no_sympy_at_run_time():
    loaded, missing = _loaded_by_importing(NUMERIC_MODULES)
    assert "sympy" not in loaded, "importing the numeric modules loads sympy"
    assert not missing, "no such module (yet?): " + ", ".join(missing)


@pytest.mark.parametrize("layer", ["control", "runtime", "simulate", "embedded", "design"])
def test_importing_a_layer_loads_only_layers_it_may_import(layer):
    modules = sorted(m for m in MODULES if _layer_or_none(m) == layer)
    assert modules, f"layer {layer!r} has no modules under {PACKAGE} (yet?)"
    loaded, _ = _loaded_by_importing(modules)
    forbidden = [
        f"{m} ({_layer_or_none(m)})"
        for m in loaded
        if m.startswith(ROOT + ".") and _layer_or_none(m) not in ALLOWED[layer]
    ]
    # The package root itself is loaded as every module's parent; it imports nothing.
    assert not forbidden, f"importing the {layer} layer loads:\n" + "\n".join(forbidden)


def test_the_documented_layer_table_is_the_one_layers_renders():
    from ..project.test_tables import marked_block

    page, block = marked_block("layers")
    assert block.strip() == markdown_table(), (
        f"{page.name}'s layer table is stale; paste prosthesis_sym.layers.markdown_table()"
    )


# A module may take a private name of another module of the package only where it is listed here, with why
# (CONTRIBUTING.md, "Where a change goes", repeats the rule). The list is empty: every helper that another
# module needs is public in one module.
PRIVATE_IMPORT_EXCEPTIONS: dict[tuple[str, str], str] = {}


def test_no_module_imports_a_private_name_of_another_module():
    offending = []
    for module in sorted(MODULES):
        for node in ast.walk(ast.parse(FILES[module].read_text(), str(FILES[module]))):
            if not isinstance(node, ast.ImportFrom):
                continue
            for alias in node.names:
                private = alias.name.startswith("_") and not alias.name.startswith("__")
                if private and (module, alias.name) not in PRIVATE_IMPORT_EXCEPTIONS:
                    source = "." * node.level + (node.module or "")
                    offending.append(f"{module}: from {source} import {alias.name}")
    assert not offending, "private names imported across modules:\n" + "\n".join(offending)


def test_the_design_package_exports_lazily_what_its_type_checker_imports_name():
    # Its names are imported on first use (module __getattr__); the TYPE_CHECKING imports name them for mypy.
    import prosthesis_sym.design as design

    tree = ast.parse(FILES["prosthesis_sym.design"].read_text())
    guarded = next(n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING")
    typed = {
        (node.module, alias.name) for node in guarded.body if isinstance(node, ast.ImportFrom) for alias in node.names
    }
    exported = {(module, name) for module, names in design.EXPORTS.items() for name in names}
    assert typed == exported, f"only typed: {sorted(typed - exported)}; only exported: {sorted(exported - typed)}"
    loaded, _ = _loaded_by_importing(["prosthesis_sym.design"])
    assert not [m for m in loaded if m.startswith("prosthesis_sym.design.") or m == "casadi"], loaded
    for module, name in sorted(exported):
        assert getattr(design, name) is getattr(importlib.import_module(f"prosthesis_sym.design.{module}"), name)
    assert sorted(design.__all__) == sorted(name for _, name in exported)
