"""The leg as a planar serial chain, derived by Euler-Lagrange from its energies.

Generalized coordinates are absolute angles from the downward vertical,
theta1 (thigh), theta2 (shank), theta3 (foot), ... Each segment carries a
point mass at its CoM plus an optional moment of inertia about it. Friction
is a Rayleigh function on the absolute rates, as in the paper.

The derivation keeps the form ``M(q) qdd = F(q, qd, tau)``; the mass matrix
is never inverted symbolically (the generated functions solve it).

State order is interleaved, as the paper: ``x = (theta1, omega1, theta2,
omega2, ...)`` with ``omega_i = d theta_i / dt``; inputs are the generalized
forces ``u = (tau1, ..., tauN)``; parameters follow
:func:`prosthesis_sym.model.layout.leg_parameters`. Every symbol's name and
assumption comes from that layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from .. import validate
from ..errors import ParameterError
from ..model import layout

__all__ = ["LegModel", "derive_leg", "leg_symbols", "LegSymbols", "symbol"]


@dataclass(frozen=True)
class LegSymbols:
    """The symbols of an N-segment leg, in their public order.

    Attributes
    ----------
    q, qd, qdd : tuple of Symbol
        Angles [rad], rates [rad/s], accelerations [rad/s^2].
    tau : tuple of Symbol
        Generalized forces on each absolute angle [N m].
    m, l, r, inertia, beta : tuple of Symbol
        Masses [kg], lengths [m], CoM distances [m], inertias [kg m^2],
        friction [N m s/rad].
    g : Symbol
        Gravity [m/s^2].
    params : tuple of Symbol
        p in the order of :func:`~prosthesis_sym.model.layout.leg_parameters`.
    """

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    m: tuple[sp.Symbol, ...]
    l: tuple[sp.Symbol, ...]
    r: tuple[sp.Symbol, ...]
    inertia: tuple[sp.Symbol, ...]
    beta: tuple[sp.Symbol, ...]
    g: sp.Symbol
    params: tuple[sp.Symbol, ...]

    @property
    def state(self) -> tuple[sp.Symbol, ...]:
        """x = (theta1, omega1, theta2, omega2, ...)."""
        return tuple(s for pair in zip(self.q, self.qd) for s in pair)


_ASSUMPTIONS = {"positive": dict(positive=True), "nonnegative": dict(nonnegative=True), "real": dict(real=True)}


def symbol(entry: layout.Entry) -> sp.Symbol:
    """The SymPy symbol of a layout entry: its name, with the assumption of its sign."""
    return sp.Symbol(entry.name, **_ASSUMPTIONS[entry.sign])


def leg_symbols(segments: int) -> LegSymbols:
    """Build the symbols of an N-segment leg from :mod:`~prosthesis_sym.model.layout` (all real)."""
    params = layout.leg_parameters(segments)
    by_field = {field: tuple(symbol(e) for e in params.select(field)) for field in ("m", "l", "r", "inertia", "beta")}
    state = tuple(symbol(e) for e in layout.leg_state(segments))
    return LegSymbols(
        q=state[0::2],
        qd=state[1::2],
        qdd=tuple(symbol(e) for e in layout.leg_acceleration(segments)),
        tau=tuple(symbol(e) for e in layout.leg_input(segments)),
        **by_field,
        g=symbol(params.entry("g")),
        params=tuple(symbol(e) for e in params),
    )


@dataclass(frozen=True)
class LegModel:
    """Equations of motion of an N-segment leg, derived from T, V and D.

    Attributes
    ----------
    segments : int
    symbols : LegSymbols
    com_positions : tuple of Matrix, shape(2, 1)
        CoM of each segment (horizontal, vertical) [m], hip at the origin.
    kinetic_energy, potential_energy, dissipation, lagrangian : Expr
        T [J], V [J], Rayleigh function D [W/2... i.e. J/s], L = T - V [J].
    equations : Matrix, shape(N, 1)
        Euler-Lagrange residuals ``d/dt dL/dqd - dL/dq + dD/dqd - tau`` (= 0).
    mass_matrix : Matrix, shape(N, N)
        M(q) [kg m^2].
    forcing : Matrix, shape(N, 1)
        F(q, qd, tau) [N m], so that ``M qdd = F``.
    """

    segments: int
    symbols: LegSymbols
    com_positions: tuple[sp.Matrix, ...]
    kinetic_energy: sp.Expr
    potential_energy: sp.Expr
    dissipation: sp.Expr
    lagrangian: sp.Expr
    equations: sp.Matrix
    mass_matrix: sp.Matrix
    forcing: sp.Matrix

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of x, with units: ``theta1 [rad], omega1 [rad/s], ...``."""
        return tuple(str(s) for s in self.symbols.state)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(str(s) for s in self.symbols.tau)

    @property
    def state_derivative(self) -> tuple[sp.Expr, ...]:
        """dx/dt with the accelerations left as the symbols ``alpha_i`` (= M^-1 F)."""
        s = self.symbols
        return tuple(e for pair in zip(s.qd, s.qdd) for e in pair)


def _bilinear_simplify(expr: sp.Expr) -> sp.Expr:
    """Fold cos a cos b + sin a sin b into cos(a - b) in a small expression."""
    return sp.trigsimp(sp.expand(expr))


@cache
def derive_leg(segments: int = 2) -> LegModel:
    """Derive the leg's equations of motion by Euler-Lagrange.

    Parameters
    ----------
    segments : int
        Number of segments N >= 1 (2: the paper's thigh and shank).

    Returns
    -------
    LegModel

    Notes
    -----
    T is built from the CoM velocities obtained by differentiating the CoM
    positions; each product of two position Jacobian columns is simplified on
    its own (``cos(theta_j - theta_k)`` forms), which keeps the derivation
    quadratic in N instead of simplifying one large expression. The time
    derivative in the Euler-Lagrange equations is taken by the chain rule on
    plain symbols: ``d/dt g(q, qd) = g_q qd + g_qd qdd``.

    >>> model = derive_leg(2)
    >>> model.mass_matrix[0, 1]
    l1*m2*r2*cos(theta1 - theta2)
    """
    validate.integer("segments", segments, minimum=1, error=ParameterError)
    s = leg_symbols(segments)
    n = segments
    q = sp.Matrix(s.q)
    qdd = sp.Matrix(s.qdd)

    def direction(theta: sp.Symbol) -> sp.Matrix:
        return sp.Matrix([sp.sin(theta), -sp.cos(theta)])

    joint = sp.zeros(2, 1)
    coms = []
    for i in range(n):
        coms.append(joint + s.r[i] * direction(s.q[i]))
        if i < n - 1:
            joint = joint + s.l[i] * direction(s.q[i])

    kinetic = sp.Integer(0)
    potential = sp.Integer(0)
    for i, com in enumerate(coms):
        jac = com.jacobian(q)
        columns = [jac[:, j] for j in range(n)]
        speed_sq = sp.Integer(0)
        for j in range(n):
            for k in range(n):
                if jac[:, j].is_zero_matrix or jac[:, k].is_zero_matrix:
                    continue
                speed_sq += _bilinear_simplify(columns[j].dot(columns[k])) * s.qd[j] * s.qd[k]
        kinetic += sp.Rational(1, 2) * s.m[i] * speed_sq + sp.Rational(1, 2) * s.inertia[i] * s.qd[i] ** 2
        potential += s.m[i] * s.g * com[1]
    dissipation = sum((sp.Rational(1, 2) * s.beta[i] * s.qd[i] ** 2 for i in range(n)), sp.Integer(0))
    lagrangian = kinetic - potential

    residuals = []
    for j in range(n):
        dl_dqd = sp.diff(lagrangian, s.qd[j])
        ddt = sum(
            (sp.diff(dl_dqd, s.q[k]) * s.qd[k] + sp.diff(dl_dqd, s.qd[k]) * s.qdd[k] for k in range(n)), sp.Integer(0)
        )
        residual = ddt - sp.diff(lagrangian, s.q[j]) + sp.diff(dissipation, s.qd[j]) - s.tau[j]
        residuals.append(sp.expand(residual))
    equations = sp.Matrix(residuals)
    mass_matrix = equations.jacobian(qdd).applyfunc(sp.factor_terms)
    zero_acc = {a: 0 for a in s.qdd}
    forcing = (-equations.subs(zero_acc)).applyfunc(lambda e: sp.collect(sp.expand(e), list(s.qd) + list(s.tau)))
    return LegModel(
        segments=n,
        symbols=s,
        com_positions=tuple(coms),
        kinetic_energy=kinetic,
        potential_energy=sp.expand(potential),
        dissipation=dissipation,
        lagrangian=lagrangian,
        equations=equations,
        mass_matrix=mass_matrix,
        forcing=forcing,
    )
