"""A small description of a controller step, from which both the Python step and the C are produced.

The knee controller (:mod:`.knee`) is written once, as a :class:`Program`: a
straight-line list of statements over real and boolean expressions. Two
printers turn it into code that performs the same IEEE operations in the
same order:

- :func:`compile_python` (here) prints Python source and compiles it, in
  double (``float``) or single precision (``numpy.float32``, every constant
  and input rounded to float as a C ``float`` would be);
- :mod:`prosthesis_sym.codegen.controller_c` prints C for the template of
  ``generated/c/knee_controller.c`` (``psym_real`` is ``float`` or ``double``).

Expressions are built with Python operators on :class:`Expr` nodes
(``a + b``, ``a * b``, ``-a``, ``a < b``, ...) and the functions below
(:func:`select`, :func:`absolute`, :func:`isfinite`, :func:`all_of`,
:func:`any_of`, :func:`negate`). There are no branches inside an expression
other than :func:`select`, and no library calls: ``|x|`` is a select and
finiteness is a test of the exponent bits in C (so that ``-ffast-math``
cannot fold it away), ``math.isfinite`` in Python.

Statements:

- :class:`Let`: a named local value;
- :class:`Require`: if the condition is false, the step stops with the
  fail-safe output and the latched fault (the caller's state keeps its memory);
- :class:`Result`: the step's outputs and the state's next memory, last.

>>> x = Ref("in", "x")
>>> program = Program("demo", inputs=("x",), statements=(
...     Let("y", x * Const(2.0)), Require(isfinite(Ref("local", "y")), "y finite"),
...     Result(outputs={"y": Ref("local", "y")}, memory=())))
>>> step = compile_python(program)
>>> step({}, (), 1.5)
(True, {'y': 3.0}, ())
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Expr",
    "Const",
    "Ref",
    "Op",
    "Let",
    "Require",
    "Result",
    "Program",
    "select",
    "absolute",
    "isfinite",
    "all_of",
    "any_of",
    "negate",
    "compile_python",
    "python_source",
    "compile_checks",
    "checks_source",
    "BOOLEAN_OPS",
]

SPACES = ("cfg", "mem", "in", "local")
"""Where a reference points: the configuration, the state's memory, the step's inputs, a local value."""

ARITHMETIC_OPS = ("+", "-", "*", "/", "neg")
BOOLEAN_OPS = ("<", "<=", ">", ">=", "==", "and", "or", "not", "isfinite", "config_ok")


class Expr:
    """A node of the description. Python's operators build new nodes."""

    def _wrap(self, other) -> Expr:
        return other if isinstance(other, Expr) else Const(float(other))

    def __add__(self, other):
        return Op("+", (self, self._wrap(other)))

    def __radd__(self, other):
        return Op("+", (self._wrap(other), self))

    def __sub__(self, other):
        return Op("-", (self, self._wrap(other)))

    def __rsub__(self, other):
        return Op("-", (self._wrap(other), self))

    def __mul__(self, other):
        return Op("*", (self, self._wrap(other)))

    def __rmul__(self, other):
        return Op("*", (self._wrap(other), self))

    def __truediv__(self, other):
        return Op("/", (self, self._wrap(other)))

    def __rtruediv__(self, other):
        return Op("/", (self._wrap(other), self))

    def __neg__(self):
        return Op("neg", (self,))

    def __lt__(self, other):
        return Op("<", (self, self._wrap(other)))

    def __le__(self, other):
        return Op("<=", (self, self._wrap(other)))

    def __gt__(self, other):
        return Op(">", (self, self._wrap(other)))

    def __ge__(self, other):
        return Op(">=", (self, self._wrap(other)))

    def equals(self, other) -> Expr:
        """``self == other`` (a node; ``==`` itself keeps Python's identity meaning)."""
        return Op("==", (self, self._wrap(other)))

    __hash__ = object.__hash__


@dataclass(frozen=True, eq=False)
class Const(Expr):
    """A real constant (printed with 17 significant digits; rounded to float in single precision)."""

    value: float


@dataclass(frozen=True, eq=False)
class Ref(Expr):
    """A named value: ``space`` is one of :data:`SPACES`; memory entries are named ``m0``, ``m1``, ..."""

    space: str
    name: str

    def __post_init__(self) -> None:
        if self.space not in SPACES:
            raise ValueError(f"unknown space {self.space!r}")


@dataclass(frozen=True, eq=False)
class Op(Expr):
    """An operation: arithmetic (:data:`ARITHMETIC_OPS`), boolean (:data:`BOOLEAN_OPS`) or ``select``."""

    op: str
    args: tuple[Expr, ...]


def select(condition: Expr, if_true, if_false) -> Expr:
    """``if_true`` where ``condition`` holds, else ``if_false`` (both are evaluated)."""
    return Op("select", (condition, condition._wrap(if_true), condition._wrap(if_false)))


def absolute(x: Expr) -> Expr:
    """``|x|`` as ``select(x < 0, -x, x)`` (no library call; ``|-0.0|`` stays ``-0.0``)."""
    return select(x < 0.0, -x, x)


def isfinite(x: Expr) -> Expr:
    """Neither NaN nor infinite."""
    return Op("isfinite", (x,))


def all_of(*conditions: Expr) -> Expr:
    out = conditions[0]
    for c in conditions[1:]:
        out = Op("and", (out, c))
    return out


def any_of(*conditions: Expr) -> Expr:
    out = conditions[0]
    for c in conditions[1:]:
        out = Op("or", (out, c))
    return out


def negate(condition: Expr) -> Expr:
    return Op("not", (condition,))


@dataclass(frozen=True)
class Let:
    """A local value ``name = expr``; boolean or real by its expression."""

    name: str
    expr: Expr


@dataclass(frozen=True)
class Require:
    """Stop with the fail-safe output and the latched fault unless ``condition`` holds."""

    condition: Expr
    reason: str


@dataclass(frozen=True)
class Result:
    """The outputs (name -> expression) and the next memory (one expression per entry)."""

    outputs: Mapping[str, Expr]
    memory: tuple[Expr, ...]


@dataclass(frozen=True)
class Program:
    """A controller step: its inputs (in call order) and its statements (the last one a :class:`Result`)."""

    name: str
    inputs: tuple[str, ...]
    statements: tuple
    integer_fields: tuple[str, ...] = field(default=())
    """Configuration fields that are integers (e.g. ``mode``); every other field is real."""

    def __post_init__(self) -> None:
        if not self.statements or not isinstance(self.statements[-1], Result):
            raise ValueError(f"{self.name}: the last statement must be a Result")

    @property
    def result(self) -> Result:
        return self.statements[-1]

    def is_boolean(self, expr: Expr, locals_: Mapping[str, bool]) -> bool:
        """Whether ``expr`` is a condition (True) or a real value (False)."""
        if isinstance(expr, Op):
            if expr.op in BOOLEAN_OPS:
                return True
            if expr.op == "select":
                return self.is_boolean(expr.args[1], locals_)
            return False
        if isinstance(expr, Ref) and expr.space == "local":
            return locals_[expr.name]
        return False

    def local_kinds(self) -> dict[str, bool]:
        """``{local name: is boolean}`` in order of definition."""
        kinds: dict[str, bool] = {}
        for st in self.statements:
            if isinstance(st, Let):
                kinds[st.name] = self.is_boolean(st.expr, kinds)
        return kinds


# --------------------------------------------------------------------------- Python printer

_PY_INFIX = {
    "+": "+",
    "-": "-",
    "*": "*",
    "/": "/",
    "<": "<",
    "<=": "<=",
    ">": ">",
    ">=": ">=",
    "==": "==",
    "and": "and",
    "or": "or",
}


def _py(expr: Expr, single: bool) -> str:
    if isinstance(expr, Const):
        text = repr(float(expr.value))
        return f"R({text})" if single else text
    if isinstance(expr, Ref):
        if expr.space == "cfg":
            return f"cfg[{expr.name!r}]"
        if expr.space == "mem":
            return f"mem[{int(expr.name[1:])}]"
        return expr.name if expr.space in ("in", "local") else expr.name
    assert isinstance(expr, Op)
    a = [_py(x, single) for x in expr.args]
    if expr.op in _PY_INFIX:
        return f"({a[0]} {_PY_INFIX[expr.op]} {a[1]})"
    if expr.op == "neg":
        return f"(-{a[0]})"
    if expr.op == "not":
        return f"(not {a[0]})"
    if expr.op == "isfinite":
        return f"isfinite({a[0]})"
    if expr.op == "select":
        return f"({a[1]} if {a[0]} else {a[2]})"
    if expr.op == "config_ok":
        return "(config_ok(cfg) == 0)"
    raise ValueError(f"unknown operation {expr.op!r}")


def python_source(program: Program, single: bool = False) -> str:
    """The Python source of ``program``'s step: ``step(cfg, mem, *inputs) -> (ok, outputs, memory)``.

    ``ok`` is False when a :class:`Require` failed (outputs and memory are then None).
    In single precision the inputs are rounded to float32 first, as a C caller's
    conversion to ``float`` would.
    """
    lines = [f"def step(cfg, mem, {', '.join(program.inputs)}):"]
    if single:
        lines += [f"    {name} = R({name})" for name in program.inputs]
    for st in program.statements:
        if isinstance(st, Let):
            lines.append(f"    {st.name} = {_py(st.expr, single)}")
        elif isinstance(st, Require):
            lines.append(f"    if not {_py(st.condition, single)}:  # {st.reason}")
            lines.append("        return False, None, None")
        elif isinstance(st, Result):
            outs = ", ".join(f"{k!r}: {_py(v, single)}" for k, v in st.outputs.items())
            memory = "".join(f"{_py(v, single)}, " for v in st.memory)
            lines.append(f"    return True, {{{outs}}}, ({memory})")
    return "\n".join(lines) + "\n"


def _isfinite(x) -> bool:
    return math.isfinite(x)


def checks_source(checks: tuple[tuple[int, Expr], ...], ok: int = 0) -> str:
    """Python source of ``check(cfg) -> int``: the code of the first condition that fails, else ``ok``."""
    lines = ["def check(cfg):"]
    for code, condition in checks:
        lines += [f"    if not {_py(condition, False)}:", f"        return {int(code)}"]
    lines.append(f"    return {int(ok)}")
    return "\n".join(lines) + "\n"


def compile_checks(checks: tuple[tuple[int, Expr], ...], ok: int = 0) -> Callable:
    """The configuration checks as a Python function ``check(cfg) -> int`` (see :func:`checks_source`)."""
    namespace = {"isfinite": _isfinite}
    exec(
        compile(checks_source(checks, ok), "<configuration checks, generated from control.program>", "exec"), namespace
    )  # noqa: S102 - printed from the checks above, never from input
    return namespace["check"]


def compile_python(program: Program, single: bool = False, helpers: Mapping[str, Callable] | None = None) -> Callable:
    """The step of ``program`` as a Python function (see :func:`python_source`).

    In single precision the configuration values must already be ``numpy.float32``
    (see :func:`prosthesis_sym.control.knee.config_values`); arithmetic on them
    stays in float32 and overflows to infinity silently, as in C. ``helpers``
    provides the functions a program calls (``config_ok``: the configuration checks).
    """
    namespace = {"R": np.float32 if single else float, "isfinite": _isfinite, **(helpers or {})}
    code = compile(python_source(program, single), f"<{program.name} step, generated from control.program>", "exec")
    exec(code, namespace)  # noqa: S102 - the source is printed from the program above, never from input
    step = namespace["step"]
    if not single:
        return step

    def single_step(cfg, mem, *inputs):
        with np.errstate(all="ignore"):
            return step(cfg, mem, *inputs)

    # A function's attributes are settable at run time; mypy does not model them.
    single_step.__wrapped__ = step  # type: ignore[attr-defined]
    return single_step
