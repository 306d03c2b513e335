"""The rounding error of evaluating a SymPy expression in double precision, as the generated code evaluates it.

A test that compares a generated function with a high-precision reference
needs a tolerance that says how far double precision may honestly be from
the exact value at that point: a few units of roundoff times the point's
conditioning, never a fixed ``1e-12``. This module gives that conditioning
for an expression tree.

:func:`running_error` walks the tree the way
:class:`~prosthesis_sym.codegen.translate.SXTranslator` translates it
(``Add`` and ``Mul`` as left folds in SymPy's argument order, ``x**2`` as
``x*x``, other powers through ``pow``, ``sqrt``, the elementary functions)
and returns, with each value, ``E`` such that, to first order in the unit
roundoff ``u = 2**-53``,

    |fl(e) - e| <= u * E.

This is the running error bound of Wilkinson (Higham, *Accuracy and
Stability of Numerical Algorithms*, 2nd ed., section 3.3): each operation
``c = a op b`` contributes its own rounding ``|c|`` plus the errors of its
operands propagated by the partial derivatives,

    E(a + b) = E(a) + E(b) + |a + b|,
    E(a * b) = |b| E(a) + |a| E(b) + |a b|,
    E(f(a))  = |f'(a)| E(a) + 2 |f(a)|        (libm's elementary functions: within 1 ulp = 2u),
    E(a**k)  = |k a**(k-1)| E(a) + |a**k|      (2 |a**k| for the reciprocal square root: two roundings),

with ``E = 0`` for inputs (doubles, exact) and for dyadic constants. It
captures cancellation where it happens: ``(y + sqrt(y**2 + eps**2)) / 2``
at ``y = -1 cm``, ``eps = 1e-4 m`` (the contact's depth a centimetre up) is
``2.5e-7`` with ``E = 2e-2``, a relative error bound of ``8e4 u`` (the
actual error there is ``1.8e4 u``), which a bound on the final value alone
would miss.

Known inputs with errors (an acceleration solved beforehand, say) enter
through ``errors``.

It is first order (products of two roundings are dropped: ``u**2``
relative, irrelevant here) and a bound for the tree as written; CasADi may
fold a few nodes (``x * 1``, ``0 + x``), which only removes roundings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp

__all__ = ["UNIT_ROUNDOFF", "running_error", "solve_error"]

UNIT_ROUNDOFF = float(np.finfo(float).eps) / 2
"""u = 2**-53: a correctly rounded operation has a relative error of at most u."""


def _dyadic(number: sp.Number) -> bool:
    """A rational constant that a double holds exactly (integer over a power of two)."""
    return bool(number.is_Rational and (number.q & (number.q - 1)) == 0 and abs(number.p) < 2**53)


def running_error(
    exprs: Sequence[sp.Expr],
    values: Mapping[sp.Symbol, np.ndarray],
    errors: Mapping[sp.Symbol, np.ndarray] | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(value, E)`` of each expression at N points, evaluated in double precision (see the module docstring).

    Parameters
    ----------
    exprs : sequence of Expr
        Built from ``Add``, ``Mul``, ``Pow``, ``sin``, ``cos``, ``tanh``, ``asinh``, ``asin``, ``exp``, ``cosh``, ``Abs``,
        numbers and symbols.
    values : mapping of Symbol to array, shape(N,)
        The value of every free symbol at each point.
    errors : mapping of Symbol to array, shape(N,), optional
        ``E`` of inputs that are themselves computed (0 for the others).

    Returns
    -------
    list of (array, array)
        The value (double precision, for the magnitudes) and ``E`` [the unit of the expression, divided by u].
    """
    errors = errors or {}
    count = len(next(iter(values.values())))
    zero = np.zeros(count)
    memo: dict[sp.Basic, tuple[np.ndarray, np.ndarray]] = {}

    def visit(e: sp.Basic) -> tuple[np.ndarray, np.ndarray]:
        hit = memo.get(e)
        if hit is not None:
            return hit
        if e.is_Symbol:
            out = (np.broadcast_to(np.asarray(values[e], float), (count,)), errors.get(e, zero))
        elif e.is_Number or e.is_NumberSymbol:  # a NumberSymbol (pi) is printed rounded to a double
            v = np.full(count, float(e))
            out = (v, zero if e.is_Number and _dyadic(e) else np.abs(v))
        elif isinstance(e, (sp.Add, sp.Mul)):
            parts = [visit(a) for a in e.args]
            v, err = parts[0]
            for pv, pe in parts[1:]:  # a left fold, as the translator's functools.reduce
                if isinstance(e, sp.Add):
                    v, err = v + pv, err + pe + np.abs(v + pv)
                else:
                    v, err = v * pv, np.abs(pv) * err + np.abs(v) * pe + np.abs(v * pv)
            out = (v, err)
        elif isinstance(e, sp.Pow):
            b, eb = visit(e.base)
            if e.exp.is_Number:
                k = float(e.exp)
                v = b**k
                if k in (0.0, 1.0):
                    err = eb if k == 1.0 else zero
                else:
                    err = np.abs(k * b ** (k - 1)) * eb + (2 if k == -0.5 else 1) * np.abs(v)
            else:  # pow(b, k) with a computed exponent (the damper's |z|**n)
                k, ek = visit(e.exp)
                v = b**k
                with np.errstate(divide="ignore"):
                    log_b = np.where(b == 0, 0.0, np.log(np.abs(np.where(b == 0, 1.0, b))))
                err = np.abs(k * b ** (k - 1)) * eb + np.abs(v * log_b) * ek + 2 * np.abs(v)
            out = (v, err)
        elif isinstance(e, sp.Abs):
            a, ea = visit(e.args[0])
            out = (np.abs(a), ea)
        elif isinstance(e, (sp.sin, sp.cos, sp.tanh, sp.asinh, sp.asin, sp.exp, sp.cosh)):
            a, ea = visit(e.args[0])
            if isinstance(e, sp.exp):
                v = slope = np.exp(a)
            elif isinstance(e, sp.cosh):
                v, slope = np.cosh(a), np.sinh(a)
            elif isinstance(e, sp.sin):
                v, slope = np.sin(a), np.cos(a)
            elif isinstance(e, sp.cos):
                v, slope = np.cos(a), np.sin(a)
            elif isinstance(e, sp.tanh):
                v = np.tanh(a)
                slope = 1 - v**2
            elif isinstance(e, sp.asin):
                v, slope = np.arcsin(a), 1 / np.sqrt(1 - a**2)
            else:
                v, slope = np.arcsinh(a), 1 / np.sqrt(1 + a**2)
            out = (v, np.abs(slope) * ea + 2 * np.abs(v))
        else:
            raise TypeError(f"no rounding model for {type(e).__name__}: {e}")
        memo[e] = out
        return out

    return [visit(sp.sympify(e)) for e in exprs]


def solve_error(
    mass: np.ndarray, mass_error: np.ndarray, forcing_error: np.ndarray, solution: np.ndarray
) -> np.ndarray:
    """``E`` of ``x`` from ``M x = F`` solved in double precision, with ``M`` and ``F`` known to ``u E_M``, ``u E_F``.

    First-order perturbation of the solution (Higham, section 7.1), with the solver's backward error taken
    normwise, ``|dM| <= n u ||M||_inf`` in every entry (CasADi's symbolic solve is a QR factorization, backward
    stable in norm but not row by row: the body's rows weigh 80 kg and the foot's 0.03 kg m^2)::

        |dx| <= u |M^-1| (E_F + E_M |x| + n ||M||_inf ||x||_inf) + u |x|      (the final rounding).

    Parameters
    ----------
    mass, mass_error : array, shape(n, n)
        M and E_M at the point.
    forcing_error : array, shape(n,)
        E_F at the point.
    solution : array, shape(n,)
        The exact (high-precision) solution x.
    """
    n = len(solution)
    backward = n * np.max(np.abs(mass).sum(axis=1)) * np.max(np.abs(solution))
    return np.abs(np.linalg.inv(mass)) @ (forcing_error + mass_error @ np.abs(solution) + backward) + np.abs(solution)
