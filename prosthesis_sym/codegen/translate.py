"""Translate SymPy expressions into CasADi SX, sharing common subexpressions.

The translation walks each expression tree once with a memo keyed by the
SymPy node, so a subexpression that appears in several outputs (or several
times in one) becomes one SX node; CasADi's code generator then emits it once.

Supported constructs are exactly those the models use: numbers, symbols,
``Add``, ``Mul``, ``Pow``, trigonometric and exponential functions, ``Abs``,
``sign``, ``Min``/``Max``, ``Piecewise`` and relations. ``sign`` prints to C
as a comparison expression, ``Abs`` as ``fabs``; nothing prints as
"Not supported in C". Any other node raises :class:`TranslationError`, naming
it, instead of producing wrong code.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Iterable, Mapping

import casadi as ca
import sympy as sp

__all__ = ["TranslationError", "SXTranslator", "to_sx"]


class TranslationError(TypeError):
    """A SymPy construct has no CasADi counterpart here."""


_UNARY = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.tanh: ca.tanh,
    sp.asinh: ca.asinh,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
    sp.floor: ca.floor,
    sp.ceiling: ca.ceil,
}

_RELATIONS = {
    sp.StrictLessThan: ca.lt,
    sp.LessThan: ca.le,
    sp.StrictGreaterThan: ca.gt,
    sp.GreaterThan: ca.ge,
    sp.Equality: ca.eq,
    sp.Unequality: ca.ne,
}


class SXTranslator:
    """Translate many SymPy expressions over one symbol table, with one shared memo.

    Parameters
    ----------
    symbols : Mapping[Symbol, SX]
        Every free symbol an expression may contain, mapped to a scalar SX.
    """

    def __init__(self, symbols: Mapping[sp.Symbol, ca.SX]):
        self._memo: dict[sp.Basic, ca.SX] = dict(symbols)
        self._symbols = frozenset(symbols)

    def __call__(self, expr: sp.Basic) -> ca.SX:
        expr = sp.sympify(expr)
        if isinstance(expr, sp.MatrixBase):
            return self.matrix(expr)
        free = expr.free_symbols - self._symbols
        if free:
            names = ", ".join(sorted(str(s) for s in free))
            raise TranslationError(f"expression has symbols not among the function's arguments: {names}")
        return self._node(expr)

    def matrix(self, mat: sp.MatrixBase) -> ca.SX:
        rows, cols = mat.shape
        out = ca.SX(rows, cols)
        for i in range(rows):
            for j in range(cols):
                out[i, j] = self(mat[i, j])
        return out

    def _node(self, expr: sp.Basic) -> ca.SX:
        memo = self._memo
        if expr in memo:
            return memo[expr]
        result = self._build(expr)
        memo[expr] = result
        return result

    def _build(self, expr: sp.Basic) -> ca.SX:
        if expr.is_Number:
            if expr in (sp.oo, -sp.oo, sp.nan, sp.zoo):
                raise TranslationError(f"non-finite constant {expr}")
            return ca.SX(float(expr))
        if expr is sp.true:
            return ca.SX(1.0)
        if expr is sp.false:
            return ca.SX(0.0)
        if expr.is_NumberSymbol:
            return ca.SX(float(expr))
        if isinstance(expr, sp.Add):
            return self._fold(operator.add, expr.args)
        if isinstance(expr, sp.Mul):
            return self._fold(operator.mul, expr.args)
        if isinstance(expr, sp.Pow):
            return self._power(expr)
        for func, op in _UNARY.items():
            if isinstance(expr, func):
                return op(self._node(expr.args[0]))
        if isinstance(expr, sp.atan2):
            return ca.atan2(self._node(expr.args[0]), self._node(expr.args[1]))
        if isinstance(expr, (sp.Max, sp.Min)):
            return self._fold(ca.fmax if isinstance(expr, sp.Max) else ca.fmin, expr.args)
        for rel, op in _RELATIONS.items():
            if isinstance(expr, rel):
                return op(self._node(expr.lhs), self._node(expr.rhs))
        if isinstance(expr, sp.And):
            return self._fold(ca.logic_and, expr.args)
        if isinstance(expr, sp.Or):
            return self._fold(ca.logic_or, expr.args)
        if isinstance(expr, sp.Not):
            return ca.logic_not(self._node(expr.args[0]))
        if isinstance(expr, sp.Piecewise):
            return self._piecewise(expr)
        raise TranslationError(f"no CasADi translation for {type(expr).__name__}: {expr}")

    def _fold(self, op, args) -> ca.SX:
        """Left fold of a binary CasADi operation over translated arguments (in SymPy's order)."""
        return functools.reduce(op, (self._node(a) for a in args))

    def _power(self, expr: sp.Pow) -> ca.SX:
        base, exponent = expr.args
        b = self._node(base)
        if exponent.is_Integer:
            k = int(exponent)
            if k == 2:
                return b * b
            if k == -1:
                return 1 / b
            if k == 1:
                return b
            if k == 0:
                return ca.SX(1.0)
            return ca.constpow(b, ca.SX(float(k)))
        if exponent == sp.Rational(1, 2):
            return ca.sqrt(b)
        if exponent == -sp.Rational(1, 2):
            return 1 / ca.sqrt(b)
        if exponent.is_Number:
            return ca.constpow(b, ca.SX(float(exponent)))
        return ca.power(b, self._node(exponent))

    def _piecewise(self, expr: sp.Piecewise) -> ca.SX:
        # Build from the last branch backwards: if_else(c1, e1, if_else(c2, e2, ...)).
        pieces = list(expr.args)
        value, cond = pieces[-1]
        if cond is not sp.true:
            # No branch applies outside the given conditions: SymPy calls that undefined.
            raise TranslationError(f"Piecewise without a default branch: {expr}")
        acc = self._node(value)
        for value, cond in reversed(pieces[:-1]):
            acc = ca.if_else(self._node(cond), self._node(value), acc)
        return acc


def to_sx(exprs: Iterable[sp.Basic] | sp.Basic, symbols: Mapping[sp.Symbol, ca.SX]):
    """Translate one expression or matrix (or an iterable of them) with one shared memo."""
    translate = SXTranslator(symbols)
    if isinstance(exprs, (sp.Basic, sp.MatrixBase)):
        return translate(exprs)
    return [translate(e) for e in exprs]
