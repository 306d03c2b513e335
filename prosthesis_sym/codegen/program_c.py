"""Print a controller step described as a :class:`~prosthesis_sym.control.program.Program` as C.

One printer for every embeddable controller (``knee_controller.c`` from
:mod:`.controller_c`, ``walk_controller.c`` from :mod:`.walk_controller_c`):
the same expression rules, the same statement shapes, only the symbol prefix
and what the fail-safe and the outputs look like differ (:class:`CPrinter`).
Every operation is parenthesized, as the Python printer of
:mod:`prosthesis_sym.control.program` does, so that both perform the same
IEEE operations in the same order; constants are ``<PREFIX>_REAL(<repr>)``
(17 significant digits: the double build reads back the very value, the float
build rounds it as ``numpy.float32`` does); ``|x|`` is a select and
finite-ness is ``<prefix>_isfinite`` (a test of the IEEE bits that the
template defines), so the printed C calls no library.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..control.program import Const, Expr, Let, Op, Program, Ref, Require, Result

__all__ = ["CPrinter", "real_literal"]

_INFIX = {
    "+": "+",
    "-": "-",
    "*": "*",
    "/": "/",
    "<": "<",
    "<=": "<=",
    ">": ">",
    ">=": ">=",
    "==": "==",
    "and": "&&",
    "or": "||",
}


def real_literal(value: float, macro: str) -> str:
    """A real constant of the controller whose macros start with ``macro``: ``<macro>_REAL(<repr>)``, always with
    a decimal point or an exponent."""
    text = repr(float(value))
    if "e" not in text and "." not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return f"{macro}_REAL({text})"


@dataclass(frozen=True)
class CPrinter:
    """The C of one program for one controller's names.

    Attributes
    ----------
    program : Program
    prefix : str
        The controller's symbol prefix without the trailing underscore (``psym_knee``): functions and types are
        ``<prefix>_...``, macros ``<PREFIX>_...``.
    fail_safe : str
        The call a failed :class:`~prosthesis_sym.control.program.Require` returns (the template defines it),
        e.g. ``psym_knee_fail_safe(state, out)``.
    int_outputs : tuple of str
        Outputs of the :class:`~prosthesis_sym.control.program.Result` that the C output struct holds as ``int``
        (the program computes them as reals holding whole numbers, e.g. a state code).
    extra_outputs : tuple of (str, str)
        ``(field, C value)`` assigned after the program's outputs on success (``("fault", "false")``).
    """

    program: Program
    prefix: str
    fail_safe: str
    int_outputs: tuple[str, ...] = ()
    extra_outputs: tuple[tuple[str, str], ...] = (("fault", "false"),)

    @property
    def macro(self) -> str:
        """The macro prefix (``PSYM_KNEE``)."""
        return self.prefix.upper()

    def literal(self, value: float) -> str:
        """A real constant (:func:`real_literal`)."""
        return real_literal(value, self.macro)

    def expression(self, expr: Expr) -> str:
        """C of one expression (every operation parenthesized)."""
        if isinstance(expr, Const):
            return self.literal(expr.value)
        if isinstance(expr, Ref):
            if expr.space == "cfg":
                return f"cfg->{expr.name}"
            if expr.space == "mem":
                return f"state->memory[{int(expr.name[1:])}]"
            return expr.name
        assert isinstance(expr, Op)
        if expr.op == "==" and isinstance(expr.args[0], Ref) and expr.args[0].name in self.program.integer_fields:
            code = expr.args[1]
            assert isinstance(code, Const), "an integer field is compared with a constant code"
            return f"({self.expression(expr.args[0])} == {int(code.value)})"
        a = [self.expression(x) for x in expr.args]
        if expr.op in _INFIX:
            return f"({a[0]} {_INFIX[expr.op]} {a[1]})"
        if expr.op == "neg":
            return f"(-{a[0]})"
        if expr.op == "not":
            return f"(!{a[0]})"
        if expr.op == "isfinite":
            return f"{self.prefix}_isfinite({a[0]})"
        if expr.op == "select":
            return f"({a[0]} ? {a[1]} : {a[2]})"
        if expr.op == "config_ok":
            return f"({self.prefix}_check_config(cfg) == {self.macro}_CONFIG_OK)"
        raise ValueError(f"unknown operation {expr.op!r}")

    def step_body(self) -> tuple[str, str]:
        """``(declarations, body)`` of the step function: one local per line (MISRA 12.3), then the statements;
        the body ends with ``return <PREFIX>_STEP_OK;``."""
        kinds = self.program.local_kinds()
        reals = [name for name, boolean in kinds.items() if not boolean]
        bools = [name for name, boolean in kinds.items() if boolean]
        declarations = []
        for type_name, names in ((f"{self.prefix}_real", reals), ("bool", bools)):
            declarations += [f"    {type_name} {name};" for name in names]
        body = []
        for st in self.program.statements:
            if isinstance(st, Let):
                body.append(f"    {st.name} = {self.expression(st.expr)};")
            elif isinstance(st, Require):
                body += [
                    f"    if (!{self.expression(st.condition)}) {{ /* {st.reason} */",
                    f"        return {self.fail_safe};",
                    "    }",
                ]
            elif isinstance(st, Result):
                for name, value in st.outputs.items():
                    text = self.expression(value)
                    body.append(
                        f"    out->{name} = (int){text};" if name in self.int_outputs else f"    out->{name} = {text};"
                    )
                body += [f"    out->{name} = {value};" for name, value in self.extra_outputs]
                body += [f"    state->memory[{i}] = {self.expression(v)};" for i, v in enumerate(st.memory)]
                body.append(f"    return {self.macro}_STEP_OK;")
        return "\n".join(declarations), "\n".join(body)

    def checks(self, checks, code_names: dict[int, str]) -> str:
        """The body of ``<prefix>_check_config`` after its NULL test: one ``if`` per ``(code, condition)``,
        returning ``<PREFIX>_<code_names[code]>`` when the condition fails."""
        lines = []
        for code, condition in checks:
            lines += [
                f"    if (!{self.expression(condition)}) {{",
                f"        return {self.macro}_{code_names[code]};",
                "    }",
            ]
        return "\n".join(lines)
