"""The package's layers and the imports allowed between them.

This module is the one place the layering is written down. The layer table
in ``docs/codegen.md`` (between ``<!-- layers:begin -->`` and ``<!-- layers:end -->``)
is rendered from it by :func:`markdown_table`, and ``tests/project/test_layers.py``
checks the package's imports, static and at run time, against it.

It imports nothing from the package (standard library only), so any layer
may read it.

Attributes
----------
LAYERS : tuple of (str, tuple of str, str)
    ``(layer, module prefixes, job)`` from the bottom layer to the top one.
    A prefix names a module and everything below it; the package root
    ``prosthesis_sym`` names only its own ``__init__``.
ALLOWED : dict of str to frozenset of str
    For each layer, the layers whose modules it may import (itself included).
THIRD_PARTY_FORBIDDEN : dict of str to frozenset of str
    For each layer, the top-level third-party modules it must not import.

Examples
--------
>>> layer_of("prosthesis_sym.simulate.swing")
'runtime'
>>> "symbolic" in ALLOWED["runtime"]
False
"""

from __future__ import annotations

__all__ = ["ROOT", "LAYERS", "ALLOWED", "THIRD_PARTY_FORBIDDEN", "layer_of", "markdown_table"]

ROOT = "prosthesis_sym"

LAYERS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    (
        "base",
        (
            "prosthesis_sym.errors",
            "prosthesis_sym.validate",
            "prosthesis_sym.files",
            "prosthesis_sym.figures",
            "prosthesis_sym.formatting",
            "prosthesis_sym.templates",
            "prosthesis_sym.layers",
            "prosthesis_sym.version",
        ),
        "errors, validation, atomic files, figure saving, small formatters, C template rendering, the version",
    ),
    (
        "model",
        ("prosthesis_sym.model", "prosthesis_sym.parameters", "prosthesis_sym.linear", "prosthesis_sym.data"),
        "names, units and order of every model vector; parameter sets; the numeric state-space contract",
    ),
    ("symbolic", ("prosthesis_sym.symbolic",), "SymPy derivations; their 30-digit reference values"),
    ("control", ("prosthesis_sym.control",), "controller laws, configuration, state and step; the voltage law"),
    (
        "codegen",
        ("prosthesis_sym.codegen",),
        "SymPy to CasADi functions, C sources and equation documents in `generated/`",
    ),
    (
        "runtime",
        ("prosthesis_sym.runtime",),
        "loading and verifying the generated functions, compiling C, fast calls into the compiled library",
    ),
    (
        "simulate",
        ("prosthesis_sym.simulate",),
        "the leg, the damper, the swing phase and the walk: integrators and sampled loops on the generated functions, "
        "and their figures",
    ),
    (
        "embedded",
        ("prosthesis_sym.embedded",),
        "generated controllers as firmware on emulated Cortex-M targets: toolchain, QEMU, traces, processor in the loop",
    ),
    (
        "identify",
        ("prosthesis_sym.identify",),
        "recorded experiments (pendulum test, damper bench test): least-squares fits, their covariance, the identified "
        "parameter file",
    ),
    ("design", ("prosthesis_sym.design",), "specifications, root locus, PI/PID designs, verification, report"),
    (
        "population",
        ("prosthesis_sym.population",),
        "population sweeps: sampling, evaluation, the end to end with a pendulum test, the Dask engine, results",
    ),
    (
        "cli",
        ("prosthesis_sym.cli", "prosthesis_sym.__main__", ROOT),
        "the `prosthesis-sym` command line and the package root",
    ),
)

_NAMES = tuple(name for name, _, _ in LAYERS)

ALLOWED: dict[str, frozenset[str]] = {
    "base": frozenset({"base"}),
    "model": frozenset({"base", "model"}),
    "symbolic": frozenset({"base", "model", "symbolic"}),
    "control": frozenset({"base", "model", "control"}),
    "codegen": frozenset({"base", "model", "symbolic", "control", "codegen"}),
    "runtime": frozenset({"base", "model", "control", "runtime"}),
    "simulate": frozenset({"base", "model", "control", "runtime", "simulate"}),
    "embedded": frozenset({"base", "model", "control", "runtime", "simulate", "embedded"}),
    "identify": frozenset({"base", "model", "control", "runtime", "simulate", "identify"}),
    "design": frozenset({"base", "model", "control", "runtime", "simulate", "design"}),
    "population": frozenset({"base", "model", "control", "runtime", "simulate", "identify", "design", "population"}),
    "cli": frozenset(_NAMES),
}

THIRD_PARTY_FORBIDDEN: dict[str, frozenset[str]] = {
    "base": frozenset({"casadi"}),
    "model": frozenset({"sympy", "casadi"}),
    "symbolic": frozenset({"casadi"}),
    "control": frozenset({"sympy", "casadi"}),
    "codegen": frozenset(),
    "runtime": frozenset({"sympy"}),
    "simulate": frozenset({"sympy"}),
    "embedded": frozenset({"sympy"}),
    "identify": frozenset({"sympy"}),
    "design": frozenset({"sympy", "casadi"}),
    "population": frozenset({"sympy"}),
    "cli": frozenset(),
}

# Prefixes that are directories (sub-packages, or package data); the others are single modules.
_DIRECTORIES = frozenset(
    {
        "prosthesis_sym.model",
        "prosthesis_sym.data",
        "prosthesis_sym.symbolic",
        "prosthesis_sym.control",
        "prosthesis_sym.codegen",
        "prosthesis_sym.runtime",
        "prosthesis_sym.simulate",
        "prosthesis_sym.embedded",
        "prosthesis_sym.identify",
        "prosthesis_sym.design",
        "prosthesis_sym.population",
        "prosthesis_sym.cli",
    }
)


def layer_of(module_name: str) -> str:
    """The layer of ``module_name``, by its longest matching prefix in :data:`LAYERS`.

    Parameters
    ----------
    module_name : str
        A dotted module name, e.g. ``"prosthesis_sym.simulate.leg"``.

    Returns
    -------
    str
        The layer's name.

    Raises
    ------
    KeyError
        If no layer lists a prefix of ``module_name``; the message names it.
    """
    best, best_len = None, -1
    for name, prefixes, _ in LAYERS:
        for prefix in prefixes:
            below = prefix != ROOT and module_name.startswith(prefix + ".")
            if (module_name == prefix or below) and len(prefix) > best_len:
                best, best_len = name, len(prefix)
    if best is None:
        raise KeyError(f"module {module_name!r} belongs to no layer of prosthesis_sym.layers.LAYERS")
    return best


def _path(prefix: str) -> str:
    if prefix == ROOT:
        return "`__init__.py`"
    if prefix in _DIRECTORIES:
        return "`" + prefix.replace(".", "/") + "/`"
    return "`" + prefix.rsplit(".", 1)[1] + ".py`"


def markdown_table() -> str:
    """The layer table of the documentation (docs/codegen.md), in Markdown, bottom layer first.

    Returns
    -------
    str
        A table with columns ``layer | modules | job | may import``, one row
        per layer, without a trailing newline. "may import" lists the other
        layers a layer may import, then the third-party modules it must not.
    """
    rows = ["| layer | modules | job | may import |", "|---|---|---|---|"]
    for name, prefixes, job in LAYERS:
        others = [other for other in _NAMES if other in ALLOWED[name] and other != name]
        may = ", ".join(others) if others else "nothing else"
        if THIRD_PARTY_FORBIDDEN[name]:
            may += "; never " + ", ".join(f"`{m}`" for m in sorted(THIRD_PARTY_FORBIDDEN[name]))
        cells = [name, ", ".join(_path(p) for p in prefixes), job, may]
        rows.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(rows)
