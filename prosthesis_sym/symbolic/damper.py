"""The MR damper: modified Bouc-Wen model (Spencer et al. 1997), MODEL.md section 2.

States ``s = (y, z, u)``: internal displacement y [m], evolutionary
hysteretic variable z [m], filtered coil voltage u [V]. Inputs: the piston
drive ``xd = (x, xdot)`` [m, m/s] and the commanded voltage v [V].
Parameters follow :data:`prosthesis_sym.model.layout.DAMPER_PARAMETERS`.
This is the fixed argument order ``(s, xd, v, p)`` of the generated
functions ``damper_ode``, ``damper_force`` and ``damper_jacobians``.

The equations are, with ``w = x - y`` (so ``wdot = xdot - ydot``)::

    F    = c1 ydot + k1 (x - x0)
    ydot = [alpha z + c0 xdot + k0 (x - y)] / (c0 + c1)
    zdot = -gamma |wdot| z |z|^(n-1) - beta wdot |z|^n + A wdot
    udot = -eta (u - v)
    alpha = alpha_a + alpha_b u,  c1 = c1a + c1b u,  c0 = c0a + c0b u

(the paper writes mu for beta; n is the exponent, eta the filter rate).

Only ``Abs``, ``sign`` and ``Pow`` appear, so that the code generator can
print every expression to CasADi and to C. The odd and even powers are
written ``z*Abs(z)**(n - 1)`` and ``Abs(z)**n``: both are finite and zero at
z = 0 for every n >= 1 (SymPy, C and CasADi all take ``0**0 = 1``).

Derivatives at the non-smooth points. SymPy's ``d|w|/dw = sign(w)`` is 0 at
w = 0, and the Jacobians use the same convention for the powers of z:

- ``d/dz [z |z|^(n-1)] = n |z|^(n-1)``: at z = 0 it is 0 for n > 1 and
  1 for n = 1 (the exact derivative of z);
- ``d/dz [|z|^n] = n sign(z) |z|^(n-1)``: 0 at z = 0 for every n >= 1.

Hence at z = 0 the hysteresis terms leave only their smooth parts:
``d zdot/dz = -A alpha/(c0 + c1) - n 0^(n-1) gamma |wdot|`` (the second term
is 0 for n > 1, ``-gamma |wdot|`` for n = 1) and ``d zdot/d(wdot) = A``. At
``wdot = 0`` the |wdot| term contributes nothing to any derivative
(sign(0) = 0), so ``d zdot/d(wdot) = A - beta |z|^n`` there.
SymPy's own derivative of ``Abs(z)**n`` is ``n Abs(z)**n sign(z)/Abs(z)``,
which is 0/0 at z = 0; the Jacobians here are built with the forms above
instead, and they agree with SymPy's wherever z != 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from ..model import layout
from .leg import symbol

__all__ = ["DamperModel", "DamperSymbols", "damper_symbols", "derive_damper"]


@dataclass(frozen=True)
class DamperSymbols:
    """The symbols of the damper model, in their public order.

    Attributes
    ----------
    state : tuple of Symbol
        ``(y, z, u)`` [m, m, V].
    drive : tuple of Symbol
        ``(x, xdot)`` [m, m/s], the piston displacement and rate (input ``xd``).
    voltage : Symbol
        Commanded coil voltage v [V].
    params : tuple of Symbol
        In the order of :data:`~prosthesis_sym.model.layout.DAMPER_PARAMETERS`.
    """

    state: tuple[sp.Symbol, ...]
    drive: tuple[sp.Symbol, ...]
    voltage: sp.Symbol
    params: tuple[sp.Symbol, ...]

    @property
    def inputs(self) -> tuple[sp.Symbol, ...]:
        """``(x, xdot, v)``: the columns of :attr:`DamperModel.jacobian_input`."""
        return (*self.drive, self.voltage)

    def param(self, name: str) -> sp.Symbol:
        """The parameter symbol called ``name`` (an entry of ``DAMPER_PARAMETERS``)."""
        return self.params[layout.DAMPER_PARAMETERS.index(name)]


def damper_symbols() -> DamperSymbols:
    """Build the damper's symbols from :mod:`~prosthesis_sym.model.layout` (names and signs)."""
    return DamperSymbols(
        state=tuple(symbol(e) for e in layout.DAMPER_STATE),
        drive=tuple(symbol(e) for e in layout.DAMPER_DRIVE),
        voltage=symbol(layout.DAMPER_VOLTAGE.entries[0]),
        params=tuple(symbol(e) for e in layout.DAMPER_PARAMETERS),
    )


class _OddPower(sp.Function):
    """``z |z|^(m-1)`` during differentiation, with the derivative valid at z = 0."""

    nargs = 2

    def fdiff(self, argindex=1):
        z, m = self.args
        if argindex == 1:
            return m * _AbsPower(z, m - 1)
        raise sp.ArgumentIndexError(self, argindex)


class _AbsPower(sp.Function):
    """``|z|^m`` during differentiation, with the derivative valid at z = 0."""

    nargs = 2

    def fdiff(self, argindex=1):
        z, m = self.args
        if argindex == 1:
            return m * sp.sign(z) * _AbsPower(z, m - 1)
        raise sp.ArgumentIndexError(self, argindex)


def _expand_powers(expr):
    """Replace the placeholder powers by Abs and Pow."""
    return expr.replace(_OddPower, lambda z, m: z * sp.Abs(z) ** (m - 1)).replace(
        _AbsPower, lambda z, m: sp.Abs(z) ** m
    )


@dataclass(frozen=True)
class DamperModel:
    """Modified Bouc-Wen MR damper, derived from MODEL.md section 2.

    Attributes
    ----------
    symbols : DamperSymbols
    alpha, c0, c1 : Expr
        Voltage-dependent coefficients [N/m], [N s/m], [N s/m] as functions of u.
    ydot : Expr
        Rate of the internal displacement [m/s] (also ``state_derivative[0]``).
    state_derivative : Matrix, shape(3, 1)
        ``(ydot, zdot, udot)`` [m/s, m/s, V/s].
    force : Expr
        Damper force F [N] (positive in the direction of x).
    jacobian_state : Matrix, shape(3, 3)
        ``d state_derivative / d(y, z, u)``.
    jacobian_input : Matrix, shape(3, 3)
        ``d state_derivative / d(x, xdot, v)``.
    stored_energy : Expr
        ``S = k1 (x - x0)^2 / 2 + k0 (x - y)^2 / 2 + alpha z^2 / (2 A)`` [J]
        (MODEL.md section 5).
    """

    symbols: DamperSymbols
    alpha: sp.Expr
    c0: sp.Expr
    c1: sp.Expr
    ydot: sp.Expr
    state_derivative: sp.Matrix
    force: sp.Expr
    jacobian_state: sp.Matrix
    jacobian_input: sp.Matrix
    stored_energy: sp.Expr

    @property
    def state_names(self) -> tuple[str, ...]:
        """``("y", "z", "u")``."""
        return tuple(str(s) for s in self.symbols.state)

    @property
    def input_names(self) -> tuple[str, ...]:
        """``("x", "xdot", "v")``: the columns of ``jacobian_input``."""
        return tuple(str(s) for s in self.symbols.inputs)

    def time_derivative(self, expr: sp.Expr, xddot: sp.Expr | None = None) -> sp.Expr:
        """d/dt of an expression in ``(s, x, xdot, v, p)`` along the model's trajectories.

        Parameters
        ----------
        expr : Expr
        xddot : Expr, optional
            Piston acceleration [m/s^2]; needed only if ``expr`` depends on xdot.
            The voltage v and the parameters are held constant.
        """
        x, xdot = self.symbols.drive
        rate = sp.diff(expr, x) * xdot
        for state, derivative in zip(self.symbols.state, self.state_derivative):
            rate += sp.diff(expr, state) * derivative
        if expr.has(xdot):
            if xddot is None:
                raise ValueError("expr depends on xdot: pass xddot")
            rate += sp.diff(expr, xdot) * xddot
        return rate


@cache
def derive_damper() -> DamperModel:
    """Build the damper's equations and their Jacobians.

    Returns
    -------
    DamperModel

    >>> model = derive_damper()
    >>> model.state_derivative[2]
    -eta*(u - v)
    >>> model.jacobian_state.shape
    (3, 3)
    """
    s = damper_symbols()
    y, z, u = s.state
    x, xdot = s.drive
    v = s.voltage
    p = {name: sym for name, sym in zip(layout.DAMPER_PARAMETERS.names, s.params)}
    n = p["n"]

    alpha = p["alpha_a"] + p["alpha_b"] * u
    c0 = p["c0a"] + p["c0b"] * u
    c1 = p["c1a"] + p["c1b"] * u
    ydot = (alpha * z + c0 * xdot + p["k0"] * (x - y)) / (c0 + c1)
    wdot = xdot - ydot

    def rhs(odd_power, abs_power):
        zdot = -p["gamma"] * sp.Abs(wdot) * odd_power(z, n) - p["beta"] * wdot * abs_power(z, n) + p["A"] * wdot
        udot = -p["eta"] * (u - v)
        return sp.Matrix([ydot, zdot, udot])

    def odd_power(base, m):
        return base * sp.Abs(base) ** (m - 1)

    def abs_power(base, m):
        return sp.Abs(base) ** m

    state_derivative = rhs(odd_power, abs_power)
    placeholder = rhs(_OddPower, _AbsPower)
    jacobian_state = placeholder.jacobian(sp.Matrix(s.state)).applyfunc(_expand_powers)
    jacobian_input = placeholder.jacobian(sp.Matrix(s.inputs)).applyfunc(_expand_powers)

    force = c1 * ydot + p["k1"] * (x - p["x0"])
    stored_energy = (
        sp.Rational(1, 2) * p["k1"] * (x - p["x0"]) ** 2
        + sp.Rational(1, 2) * p["k0"] * (x - y) ** 2
        + alpha * z**2 / (2 * p["A"])
    )
    return DamperModel(
        symbols=s,
        alpha=alpha,
        c0=c0,
        c1=c1,
        ydot=ydot,
        state_derivative=state_derivative,
        force=force,
        jacobian_state=jacobian_state,
        jacobian_input=jacobian_input,
        stored_energy=stored_energy,
    )
