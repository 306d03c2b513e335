"""First-order Taylor linearization of the leg, through M and F.

With ``M(q) qdd = F(q, qd, u)`` and ``qdd* = M(q*)^-1 F(x*, u*)``, the
Jacobians of the explicit form ``dx = f(x, u)`` are obtained without inverting
the mass matrix symbolically::

    M(q*) d(qdd)/dx = dF/dx - d(M qdd*)/dx      (qdd* held fixed)
    M(q*) d(qdd)/du = dF/du

The symbolic form keeps the parameters as symbols and substitutes only the
operating point; the numeric form substitutes parameter values too and solves
with numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..errors import InputError
from ..linear import LinearModel
from ..parameters import LegParams
from .leg import LegModel

__all__ = ["JacobianParts", "jacobian_parts", "symbolic_linearization", "linearize", "input_indices"]


@dataclass(frozen=True)
class JacobianParts:
    """The pieces of ``A`` and ``B`` before the solve with ``M``.

    Attributes
    ----------
    mass_matrix : Matrix, shape(N, N)
        M(q*) [kg m^2].
    dforcing_dx : Matrix, shape(N, 2N)
        dF/dx - d(M qdd*)/dx at the point [N m per state unit].
    dforcing_du : Matrix, shape(N, N)
        dF/du [-].
    qdd : Matrix, shape(N, 1)
        qdd* [rad/s^2].
    """

    mass_matrix: sp.Matrix
    dforcing_dx: sp.Matrix
    dforcing_du: sp.Matrix
    qdd: sp.Matrix


def _point(model: LegModel, x_eq, u_eq) -> dict:
    s = model.symbols
    n = model.segments
    x_eq = np.zeros(2 * n) if x_eq is None else np.asarray(x_eq, float)
    u_eq = np.zeros(n) if u_eq is None else np.asarray(u_eq, float)
    if x_eq.shape != (2 * n,) or u_eq.shape != (n,):
        raise InputError(f"operating point must have {2 * n} states and {n} inputs, got {x_eq.shape} and {u_eq.shape}")
    if not (np.all(np.isfinite(x_eq)) and np.all(np.isfinite(u_eq))):
        raise InputError("operating point must be finite")
    subs = {sym: sp.Float(v) if v else sp.Integer(0) for sym, v in zip(s.state, x_eq)}
    subs.update({sym: sp.Float(v) if v else sp.Integer(0) for sym, v in zip(s.tau, u_eq)})
    return subs


def jacobian_parts(model: LegModel, x_eq=None, u_eq=None) -> JacobianParts:
    """Jacobian pieces at an operating point, parameters still symbolic."""
    s = model.symbols
    point = _point(model, x_eq, u_eq)
    x = sp.Matrix(s.state)
    u = sp.Matrix(s.tau)
    mass = model.mass_matrix.subs(point)
    forcing_at = model.forcing.subs(point)
    if forcing_at.is_zero_matrix:
        qdd = sp.zeros(model.segments, 1)
    else:
        qdd = mass.LUsolve(forcing_at)
    residual = model.forcing - model.mass_matrix * qdd
    return JacobianParts(
        mass_matrix=mass,
        dforcing_dx=residual.jacobian(x).subs(point),
        dforcing_du=model.forcing.jacobian(u).subs(point),
        qdd=qdd,
    )


def _assemble(n: int, qdd_dx, qdd_du):
    """Interleave ``d(qd)/dx`` (identity rows) and ``d(qdd)/dx`` into A and B."""
    a_rows, b_rows = [], []
    for i in range(n):
        ident = [0] * (2 * n)
        ident[2 * i + 1] = 1
        a_rows.append(ident)
        a_rows.append(list(qdd_dx[i, :]))
        b_rows.append([0] * n)
        b_rows.append(list(qdd_du[i, :]))
    return a_rows, b_rows


def symbolic_linearization(model: LegModel, x_eq=None, u_eq=None) -> tuple[sp.Matrix, sp.Matrix]:
    """Symbolic A, B (all N inputs) at an operating point, parameters as symbols.

    Solves with the mass matrix at the point, which is a constant matrix in
    the parameters: fine for the small chains this is used to display.
    """
    parts = jacobian_parts(model, x_eq, u_eq)
    solve = parts.mass_matrix.LUsolve
    qdd_dx = solve(parts.dforcing_dx).applyfunc(sp.simplify)
    qdd_du = solve(parts.dforcing_du).applyfunc(sp.simplify)
    a_rows, b_rows = _assemble(model.segments, qdd_dx, qdd_du)
    return sp.Matrix(a_rows), sp.Matrix(b_rows)


def input_indices(model: LegModel, inputs: str | tuple[str, ...]) -> list[int]:
    """Column indices of the chosen inputs: ``"knee"`` (tau2, the default), ``"all"``, or names."""
    names = model.input_names
    if inputs == "all":
        return list(range(len(names)))
    if inputs == "knee":
        if model.segments < 2:
            raise InputError("a leg of one segment has no knee torque tau2")
        return [1]
    chosen = (inputs,) if isinstance(inputs, str) else tuple(inputs)
    unknown = [c for c in chosen if c not in names]
    if unknown:
        raise InputError(f"unknown input(s) {', '.join(unknown)}; the leg's inputs are {', '.join(names)}")
    return [names.index(c) for c in chosen]


def linearize(
    model: LegModel,
    params: LegParams,
    x_eq=None,
    u_eq=None,
    inputs: str | tuple[str, ...] = "knee",
    require_equilibrium: bool = True,
) -> LinearModel:
    """Numeric linear model of the leg at an operating point.

    Parameters
    ----------
    model : LegModel
    params : LegParams
        Must have ``model.segments`` segments.
    x_eq : array_like, shape(2N,), optional
        Operating state (default: hanging vertical at rest).
    u_eq : array_like, shape(N,), optional
        Operating generalized forces [N m] (default 0).
    inputs : {"knee", "all"} or tuple of str
        Columns of B kept: the knee torque tau2 alone (the paper) or all.
    require_equilibrium : bool
        If True, raise unless ``f(x_eq, u_eq) = 0``.

    Returns
    -------
    LinearModel
        Outputs are the angles (C picks theta_i), D = 0.
    """
    if params.segments != model.segments:
        raise InputError(f"parameters have {params.segments} segments, the model {model.segments}")
    s = model.symbols
    values = dict(zip(s.params, params.vector()))
    parts = jacobian_parts(model, x_eq, u_eq)

    def num(mat: sp.Matrix) -> np.ndarray:
        return np.array(mat.subs(values).evalf(), dtype=float)

    mass = num(parts.mass_matrix)
    qdd = num(parts.qdd.subs(values)).reshape(-1)
    n = model.segments
    x_eq_arr = np.zeros(2 * n) if x_eq is None else np.asarray(x_eq, float)
    u_eq_arr = np.zeros(n) if u_eq is None else np.asarray(u_eq, float)
    if require_equilibrium:
        rates = x_eq_arr[1::2]
        if np.max(np.abs(np.concatenate([rates, qdd]))) > 1e-9:
            raise InputError("the operating point is not an equilibrium (nonzero rates or accelerations)")
    qdd_dx = np.linalg.solve(mass, num(parts.dforcing_dx))
    qdd_du = np.linalg.solve(mass, num(parts.dforcing_du))
    a_rows, b_rows = _assemble(n, qdd_dx, qdd_du)
    cols = input_indices(model, inputs)
    a = np.array(a_rows, dtype=float)
    b = np.array(b_rows, dtype=float)[:, cols]
    c = np.zeros((n, 2 * n))
    for i in range(n):
        c[i, 2 * i] = 1.0
    return LinearModel(
        A=a,
        B=b,
        C=c,
        D=np.zeros((n, len(cols))),
        state=model.state_names,
        input=tuple(model.input_names[j] for j in cols),
        output=tuple(str(q) for q in s.q),
        x_eq=x_eq_arr,
        u_eq=u_eq_arr,
    )
