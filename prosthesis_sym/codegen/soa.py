"""A second C form of every generated function: many points at once, structure of arrays, vectorizable.

CasADi's C code reads each argument through pointer arrays (``arg[k][j]``),
one point per call, so a loop over points cannot be vectorized. This module
prints the same SX algorithm (the instructions of each ``FunctionSpec``'s
``casadi.Function``, walked with ``n_instructions``, ``instruction_id``,
``instruction_input``, ``instruction_output`` and ``instruction_constant``)
as the body of one ``for`` loop over points, every operation on scalars and
every argument read from and written to arrays::

    int psym_leg_ode_soa(long long int n, const double* const* arg, const long long int* ld_arg,
                    double* const* res, const long long int* ld_res);

Entry ``j`` of point ``i`` of argument ``k`` is ``arg[k][j * ld_arg[k] + i]``
(``ld_arg[k] >= n``: each entry is a row of ``n`` consecutive points); the
outputs likewise, dense and column-major (structural zeros of a sparse output
are written as 0). Nothing is retyped: each C statement is one SX instruction,
in CasADi's order, so the result equals the scalar form's up to the math
library's ``sin``/``cos`` (and the other elementary functions).

The loop carries ``PROSTHESIS_SOA_SIMD`` (empty unless the file is compiled
with ``-DPROSTHESIS_SOA_VECTORIZE``, when it is ``_Pragma("omp simd")``), so the
file is plain ISO C99 for any compiler and warning-free with ``-std=c99
-Wall -Wextra -Werror -pedantic``. The fast-call driver
(:mod:`prosthesis_sym.runtime.fastcall.soa`) compiles it with ``-O3
-fopenmp-simd -DPROSTHESIS_SOA_VECTORIZE``, declares glibc's vector ``sin``
and ``cos`` (libmvec) and keeps GCC from merging ``sin(a)`` and ``cos(a)``
into a ``sincos`` that has no vector form (``-fno-builtin-sin
-fno-builtin-cos``); no ``-ffast-math``, so NaN in gives NaN out. The
elementary functions are called through the macros ``SOA_SIN`` etc. (the C
library's by default), so that another driver may substitute its own vector
math (e.g. SLEEF) without touching the generated text.
"""

from __future__ import annotations

import math
import re

import casadi as ca

from ..templates import render
from .functions import FunctionSpec
from .header import C_SYMBOL_PREFIX, header_comment

__all__ = ["soa_sources", "soa_function_text", "SOA_BASENAME"]

SOA_BASENAME = "prosthesis_model_soa"
_PACKAGE = "prosthesis_sym.codegen"  # its templates/ folder holds the file and function templates

_SOURCE = [
    "Source: the SX algorithms of the generated functions (prosthesis_sym.codegen.functions),",
    "printed instruction by instruction as one loop over points (structure of arrays).",
]

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!=", ca.OP_AND: "&&", ca.OP_OR: "||"}
# Elementary functions: called through a macro each, so that the driver may choose the vector versions.
_UNARY_CALL = {
    ca.OP_SIN: "SIN",
    ca.OP_COS: "COS",
    ca.OP_TAN: "TAN",
    ca.OP_ASIN: "ASIN",
    ca.OP_ACOS: "ACOS",
    ca.OP_ATAN: "ATAN",
    ca.OP_EXP: "EXP",
    ca.OP_LOG: "LOG",
    ca.OP_SQRT: "SQRT",
    ca.OP_FABS: "FABS",
    ca.OP_SINH: "SINH",
    ca.OP_COSH: "COSH",
    ca.OP_TANH: "TANH",
    ca.OP_ASINH: "ASINH",
    ca.OP_ACOSH: "ACOSH",
    ca.OP_ATANH: "ATANH",
    ca.OP_ERF: "ERF",
    ca.OP_FLOOR: "FLOOR",
    ca.OP_CEIL: "CEIL",
}
_BINARY_CALL = {
    ca.OP_POW: "POW",
    ca.OP_CONSTPOW: "POW",
    ca.OP_ATAN2: "ATAN2",
    ca.OP_FMIN: "FMIN",
    ca.OP_FMAX: "FMAX",
    ca.OP_FMOD: "FMOD",
    ca.OP_COPYSIGN: "COPYSIGN",
}


def _constant(value: float) -> str:
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    text = repr(float(value))  # the shortest text that reads back as the same double
    return f"({text})" if text.startswith("-") else text


def _statement(func: ca.Function, k: int, inputs: dict, outputs: dict) -> str:
    op = func.instruction_id(k)
    ins, outs = func.instruction_input(k), func.instruction_output(k)
    w = [f"w{i}" for i in ins]
    if op == ca.OP_INPUT:
        inputs.setdefault((ins[0], ins[1]), f"a{ins[0]}_{ins[1]}")
        return f"w{outs[0]} = a{ins[0]}_{ins[1]}[i];"
    if op == ca.OP_OUTPUT:
        name = outputs[(outs[0], outs[1])]
        return f"{name}[i] = w{ins[0]};"
    target = f"w{outs[0]}"
    if op == ca.OP_CONST:
        return f"{target} = {_constant(func.instruction_constant(k))};"
    if op == ca.OP_ASSIGN:
        return f"{target} = {w[0]};"
    if op in _BINARY:
        return f"{target} = {w[0]} {_BINARY[op]} {w[1]};"
    if op in _COMPARE:
        return f"{target} = (double) ({w[0]} {_COMPARE[op]} {w[1]});"
    if op == ca.OP_NEG:
        return f"{target} = -{w[0]};"
    if op == ca.OP_SQ:
        return f"{target} = {w[0]} * {w[0]};"
    if op == ca.OP_TWICE:
        return f"{target} = {w[0]} + {w[0]};"  # CasADi's casadi_twice: 2*x, exact either way
    if op == ca.OP_INV:
        return f"{target} = 1.0 / {w[0]};"
    if op == ca.OP_NOT:
        return f"{target} = (double) (!{w[0]});"
    if op == ca.OP_SIGN:  # CasADi's casadi_sign: NaN stays NaN
        return f"{target} = {w[0]} < 0 ? -1.0 : ({w[0]} > 0 ? 1.0 : {w[0]});"
    if op == ca.OP_IF_ELSE_ZERO:
        return f"{target} = {w[0]} ? {w[1]} : 0.0;"
    if op in _UNARY_CALL:
        return f"{target} = SOA_{_UNARY_CALL[op]}({w[0]});"
    if op in _BINARY_CALL:
        return f"{target} = SOA_{_BINARY_CALL[op]}({w[0]}, {w[1]});"
    raise NotImplementedError(f"{func.name()}: SX operation {op} has no structure-of-arrays form")


def _output_positions(func: ca.Function, j: int) -> tuple[int, list[int]]:
    """Dense size of output ``j`` and the column-major dense position of each of its nonzeros."""
    sp = func.sparsity_out(j)
    rows = sp.size1()
    return sp.numel(), [c * rows + r for r, c in zip(*sp.get_triplet())]


def soa_function_text(spec: FunctionSpec) -> tuple[str, str]:
    """``(declaration, definition)`` of ``<name>_soa`` for one generated function (templates
    ``soa_function.h`` and ``soa_function.c``, each without its final newline)."""
    func = spec.function
    if not func.is_a("SXFunction"):
        raise TypeError(f"{spec.name}: the structure-of-arrays form needs an SX function")
    for k in range(func.n_in()):
        if not func.sparsity_in(k).is_dense():
            raise ValueError(f"{spec.name}: input {k} is sparse; only dense inputs are supported")
    outputs, zeros = {}, []
    for j in range(func.n_out()):
        numel, positions = _output_positions(func, j)
        for nz, pos in enumerate(positions):
            outputs[(j, nz)] = f"r{j}_{pos}"
        zeros += [f"r{j}_{pos}" for pos in sorted(set(range(numel)) - set(positions))]
    inputs: dict = {}
    body = [_statement(func, k, inputs, outputs) for k in range(func.n_instructions())]
    body += [f"{name}[i] = 0.0;" for name in zeros]
    sizes = [
        func.n_in(),
        func.n_out(),
        *(func.numel_in(k) for k in range(func.n_in())),
        *(func.numel_out(j) for j in range(func.n_out())),
    ]
    names = dict(
        name=spec.name,
        function=f"{C_SYMBOL_PREFIX}{spec.name}_soa",
        size_count=len(sizes),
        inputs=", ".join(f"{a.name}[{a.shape[0] * a.shape[1]}]" for a in spec.inputs),
        outputs=", ".join(f"{a.name}[{a.shape[0] * a.shape[1]}]" for a in spec.outputs),
    )
    rows = [f"  const double* const a{k}_{j} = arg[{k}] + {j} * ld_arg[{k}];" for k, j in sorted(inputs)]
    rows += [
        f"  double* const r{j}_{pos} = res[{j}] + {pos} * ld_res[{j}];"
        for j in range(func.n_out())
        for pos in range(func.size1_out(j) * func.size2_out(j))
    ]
    used = {
        int(n[1:])
        for line in body
        for n in line.replace("(", " ").replace(")", " ").replace(";", " ").split()
        if n.startswith("w") and n[1:].isdigit()
    }
    work = [f"w{i}" for i in sorted(used)]
    decl = ["    double " + ", ".join(work[start : start + 12]) + ";" for start in range(0, len(work), 12)]
    if not (rows and decl and body):
        raise ValueError(f"{spec.name}: a function without arguments, work or instructions")
    declaration = render(_PACKAGE, "soa_function.h", **names)
    definition = render(
        _PACKAGE,
        "soa_function.c",
        **names,
        sizes=", ".join(map(str, sizes)),
        doc=spec.doc,
        pointers="\n".join(rows),
        work="\n".join(decl),
        body="\n".join("    " + line for line in body),
    )
    return declaration.rstrip("\n"), definition.rstrip("\n")


_MACRO = re.compile(r"^#define SOA_(\w+) ", flags=re.M)


def soa_sources(specs: list[FunctionSpec], digest: str) -> dict[str, bytes]:
    """The structure-of-arrays C source and header of ``specs``: ``{"c/<base>.c": ..., "c/<base>.h": ...}``.

    Rendered from the templates ``codegen/templates/prosthesis_model_soa.{c,h}`` (which define the
    elementary-function macros ``SOA_SIN`` etc.) and ``soa_function.{c,h}`` (one function's definition and
    declaration around its printed statements).

    Parameters
    ----------
    specs : list of FunctionSpec
        The generated functions (e.g. :func:`~.functions.all_functions`); each becomes ``<name>_soa``.
    digest : str
        The generator's input hash, written into the header comment.

    Returns
    -------
    dict of str to bytes
        Deterministic: the same specs and digest give the same bytes.

    Raises
    ------
    RuntimeError
        The source template does not define exactly the ``SOA_`` macros the printer calls.
    """
    pairs = [soa_function_text(spec) for spec in specs]
    layout = [
        "Structure of arrays: entry j of point i of argument k is arg[k][j * ld_arg[k] + i]",
        "(ld >= n), outputs likewise, dense and column-major. Returns 0. Functions [sizes]:",
        *(f"  {C_SYMBOL_PREFIX}{spec.name}_soa: {spec.doc}" for spec in specs),
    ]
    header = render(
        _PACKAGE,
        f"{SOA_BASENAME}.h",
        declarations="\n\n".join(d for d, _ in pairs),
        header=header_comment(f"{SOA_BASENAME}.h", "prosthesis_sym.codegen.soa", _SOURCE, digest, layout),
    )
    source = render(
        _PACKAGE,
        f"{SOA_BASENAME}.c",
        definitions="\n\n".join(c for _, c in pairs),
        header=header_comment(f"{SOA_BASENAME}.c", "prosthesis_sym.codegen.soa", _SOURCE, digest, layout),
    )
    defined, called = set(_MACRO.findall(source)), {*_UNARY_CALL.values(), *_BINARY_CALL.values()}
    if defined != called:
        raise RuntimeError(
            f"templates/{SOA_BASENAME}.c defines SOA_ macros {sorted(defined - called)} that the "
            f"printer never calls and lacks {sorted(called - defined)}"
        )
    return {f"c/{SOA_BASENAME}.c": source.encode(), f"c/{SOA_BASENAME}.h": header.encode()}
