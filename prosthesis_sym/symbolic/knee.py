"""The MR damper across the knee: leg and damper as one model, MODEL.md section 5.

The linear damper of :mod:`.damper` is mounted across the knee with a moment
arm ``a`` [m], so that its piston displacement follows the knee's relative
angle::

    x    = x_mid + a (theta2 - theta1)        (= x_mid - a * knee flexion)
    xdot = a (omega2 - omega1)

Knee flexion is ``theta1 - theta2`` (GAIT.md), so flexing the knee pushes the
piston in (x decreases) and compresses the accumulator spring k1 further
(x0 > 0): the accumulator assists extension, as in MR knees. The damper force
F (:attr:`.damper.DamperModel.force`, the force the leg applies to the
piston along x) acts back on the leg as ``-F``; the virtual work
``delta W = -F delta x = F a delta theta1 - F a delta theta2`` gives the
generalized forces ::

    Q1 = +a F    (on the thigh angle theta1)
    Q2 = -a F    (on the shank angle theta2)

and ``Q . qdot = -F xdot``: the power the leg gives to the damper.

Extension stop. A unilateral spring-damper at full extension keeps the knee
from hyperextending, derived like the rest from an energy and a dissipation
function of the knee flexion ``phi = theta1 - theta2``: with the
penetration ``p = phi_s - phi`` past the stop angle ``phi_s`` and the smooth
positive part ``s(p) = (p + sqrt(p^2 + eps^2))/2`` (``s`` -> max(p, 0) as
eps -> 0, but infinitely differentiable, so the implicit integrators see a
smooth model),

    V_stop = k_s * int_0^p s(u) du          (SymPy integrates it)
    D_stop = c_s * s'(p) * phidot^2 / 2     (damping only while engaged)
    Q_stop = -dV_stop/dq - dD_stop/dqd      (= (+T, -T, 0, ...), T flexing the knee)

Combined equations: ``M(q) qdd = F_leg(q, qd, tau) + Q(q, qd, y, z, u) + Q_stop``
together with the damper's ``(ydot, zdot, udot)``. The state is
``(theta1, omega1, theta2, omega2, [theta3, omega3,] y, z, u)``.

The hip is driven by prescribed motion: the thigh's angular acceleration
``alpha1`` is an input (``hip``), so theta1 and omega1 follow the reference
exactly when they start on it; the first equation of motion then only
says which hip torque that takes (:attr:`KneeModel.hip_torque`). The other
rows give the accelerations of the distal segments,
``M_rr alpha_r = F_r + Q_r - M_r1 alpha1`` (r = 2..N), solved numerically by
the generated function; the mass matrix is never inverted symbolically.

SymPy only (no CasADi).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from .. import validate
from ..errors import ParameterError
from ..model import layout
from .damper import DamperModel, derive_damper
from .leg import LegModel, derive_leg, symbol

__all__ = ["KneeModel", "KneeSymbols", "derive_knee", "extension_stop"]


@dataclass(frozen=True)
class KneeSymbols:
    """Symbols the mounting adds.

    Attributes
    ----------
    moment_arm : Symbol
        a [m], positive.
    x_mid : Symbol
        Piston displacement with the knee straight [m].
    hip : Symbol
        Prescribed thigh angular acceleration alpha1 [rad/s^2] (the leg's ``qdd[0]``).
    """

    moment_arm: sp.Symbol
    x_mid: sp.Symbol
    hip: sp.Symbol

    @property
    def params(self) -> tuple[sp.Symbol, ...]:
        return (self.moment_arm, self.x_mid)


@dataclass(frozen=True)
class KneeModel:
    """Leg + MR damper at the knee, hip driven by prescribed acceleration.

    Attributes
    ----------
    leg : LegModel
    damper : DamperModel
    symbols : KneeSymbols
    state : tuple of Symbol
        ``(theta1, omega1, ..., thetaN, omegaN, y, z, u)`` [rad, rad/s, m, m, V].
    params : tuple of Symbol
        Leg parameters, damper parameters, then ``(moment_arm, x_mid)``.
    piston, piston_rate : Expr
        x [m] and xdot [m/s] as functions of the leg state.
    knee_flexion, knee_flexion_rate : Expr
        ``theta1 - theta2`` [rad] and its rate [rad/s].
    force : Expr
        Damper force F [N] with the piston driven by the knee.
    generalized_forces : Matrix, shape(N, 1)
        Q [N m] on the absolute angles: ``(a F, -a F, 0, ...)``.
    mass_matrix : Matrix, shape(N, N)
        The leg's M(q) [kg m^2].
    forcing : Matrix, shape(N, 1)
        ``F_leg(q, qd, tau) + Q`` [N m], so that ``M qdd = forcing``; tau
        are the leg's generalized-force symbols (external actuators).
    damper_rates : Matrix, shape(3, 1)
        ``(ydot, zdot, udot)`` with the piston driven by the knee.
    damper_jacobian_state : Matrix, shape(3, 3)
        ``d damper_rates / d(y, z, u)``, valid at z = 0 (see :mod:`.damper`).
    damper_jacobian_drive : Matrix, shape(3, 2)
        ``d damper_rates / d(x, xdot)`` at the mounted piston, valid at z = 0.
    damper_jacobian_voltage : Matrix, shape(3, 1)
        ``d damper_rates / d v``.
    stored_energy : Expr
        The damper's S = k1 (x - x0)^2/2 + k0 (x - y)^2/2 + alpha z^2/(2A) [J].
    damper_power : Expr
        ``F xdot`` [W]: power the leg gives to the damper.
    alpha_rate_power : Expr
        ``(d alpha/dt) z^2 / (2A)`` [W], the only term through which the
        damper can return more than its springs stored (MODEL.md section 5).
    hip_torque : Expr
        tau1 [N m] that the prescribed thigh motion needs, from the first
        equation of motion, in terms of the accelerations ``qdd``.
    stop_forces : Matrix, shape(N, 1)
        Q_stop [N m] of the extension stop on the absolute angles (included in ``forcing``).
    stop_energy : Expr
        V_stop [J], the stop's potential (0 at the stop angle).
    """

    leg: LegModel
    damper: DamperModel
    symbols: KneeSymbols
    state: tuple[sp.Symbol, ...]
    params: tuple[sp.Symbol, ...]
    piston: sp.Expr
    piston_rate: sp.Expr
    knee_flexion: sp.Expr
    knee_flexion_rate: sp.Expr
    force: sp.Expr
    generalized_forces: sp.Matrix
    mass_matrix: sp.Matrix
    forcing: sp.Matrix
    damper_rates: sp.Matrix
    damper_jacobian_state: sp.Matrix
    damper_jacobian_drive: sp.Matrix
    damper_jacobian_voltage: sp.Matrix
    stored_energy: sp.Expr
    damper_power: sp.Expr
    alpha_rate_power: sp.Expr
    hip_torque: sp.Expr
    stop_forces: sp.Matrix
    stop_energy: sp.Expr

    @property
    def segments(self) -> int:
        return self.leg.segments

    @property
    def leg_state(self) -> tuple[sp.Symbol, ...]:
        return self.leg.symbols.state

    @property
    def damper_state(self) -> tuple[sp.Symbol, ...]:
        return self.damper.symbols.state

    @property
    def voltage(self) -> sp.Symbol:
        return self.damper.symbols.voltage

    def state_jacobian_of_distal_forcing(self) -> sp.Matrix:
        """``d(forcing_r - M_r qdd)/d state`` for r = 2..N with qdd held (shape (N-1, 2N+3)).

        Built from the smooth derivatives of M, F_leg and the damper force F
        (c1 ydot + k1 (x - x0) has no Abs), so it is valid at z = 0.
        """
        qdd = sp.Matrix(self.leg.symbols.qdd)
        residual = self.forcing - self.mass_matrix * qdd
        return residual[1:, :].jacobian(sp.Matrix(self.state))

    def damper_rates_state_jacobian(self) -> sp.Matrix:
        """``d(ydot, zdot, udot)/d state`` (shape (3, 2N+3)), by the chain rule through x and xdot."""
        leg_state = sp.Matrix(self.leg_state)
        dx = sp.Matrix([self.piston]).jacobian(leg_state)
        dxdot = sp.Matrix([self.piston_rate]).jacobian(leg_state)
        jd = self.damper_jacobian_drive
        leg_part = jd[:, 0] * dx + jd[:, 1] * dxdot
        return leg_part.row_join(self.damper_jacobian_state)


@cache
def derive_knee(segments: int = 2) -> KneeModel:
    """Build the combined leg + knee-damper model.

    Parameters
    ----------
    segments : int
        Leg segments N >= 2 (the damper sits between segments 1 and 2).

    Returns
    -------
    KneeModel

    >>> model = derive_knee(2)
    >>> model.generalized_forces[0] + model.generalized_forces[1]
    0
    >>> model.piston
    moment_arm*(-theta1 + theta2) + x_mid
    """
    validate.integer("segments (the knee needs a thigh and a shank)", segments, minimum=2, error=ParameterError)
    leg = derive_leg(segments)
    damper = derive_damper()
    ls, ds = leg.symbols, damper.symbols
    mount = {e.name: symbol(e) for e in layout.KNEE_MOUNT}
    a, x_mid = mount["moment_arm"], mount["x_mid"]
    symbols = KneeSymbols(moment_arm=a, x_mid=x_mid, hip=ls.qdd[0])

    piston = x_mid + a * (ls.q[1] - ls.q[0])
    piston_rate = a * (ls.qd[1] - ls.qd[0])
    x_sym, xdot_sym = ds.drive
    drive = {x_sym: piston, xdot_sym: piston_rate}

    def mounted(expr):
        return expr.subs(drive) if isinstance(expr, sp.Basic) else expr

    force = mounted(damper.force)
    q_forces = [a * force, -a * force] + [sp.Integer(0)] * (segments - 2)
    generalized_forces = sp.Matrix(q_forces)
    stop_forces, stop_energy = _extension_stop(leg, mount)
    forcing = leg.forcing + generalized_forces + stop_forces

    damper_rates = damper.state_derivative.subs(drive)
    jin = damper.jacobian_input.subs(drive)
    stored = mounted(damper.stored_energy)
    alpha_b, area = ds.param("alpha_b"), ds.param("A")
    z = ds.state[1]
    udot = damper.state_derivative[2]
    alpha_rate_power = (alpha_b * udot) * z**2 / (2 * area)
    qdd = sp.Matrix(ls.qdd)
    hip_torque = (leg.mass_matrix[0, :] * qdd)[0, 0] - (forcing[0] - ls.tau[0])
    return KneeModel(
        leg=leg,
        damper=damper,
        symbols=symbols,
        state=(*ls.state, *ds.state),
        params=(*ls.params, *ds.params, *mount.values()),
        piston=piston,
        piston_rate=piston_rate,
        knee_flexion=ls.q[0] - ls.q[1],
        knee_flexion_rate=ls.qd[0] - ls.qd[1],
        force=force,
        generalized_forces=generalized_forces,
        mass_matrix=leg.mass_matrix,
        forcing=forcing,
        damper_rates=damper_rates,
        damper_jacobian_state=damper.jacobian_state.subs(drive),
        damper_jacobian_drive=jin[:, 0:2],
        damper_jacobian_voltage=jin[:, 2:3],
        stored_energy=stored,
        damper_power=force * piston_rate,
        alpha_rate_power=alpha_rate_power,
        hip_torque=hip_torque,
        stop_forces=stop_forces,
        stop_energy=stop_energy,
    )


def _extension_stop(leg: LegModel, mount: dict[str, sp.Symbol]) -> tuple[sp.Matrix, sp.Expr]:
    """``(Q_stop, V_stop)`` of the knee's extension stop (see the module docstring)."""
    ls = leg.symbols
    return extension_stop(ls.q[0] - ls.q[1], ls.q, ls.qd, mount)


def extension_stop(flexion: sp.Expr, coordinates, rates, mount: dict[str, sp.Symbol]) -> tuple[sp.Matrix, sp.Expr]:
    """``(Q_stop, V_stop)``: the extension stop's generalized forces on ``coordinates`` and its potential [J].

    Parameters
    ----------
    flexion : Expr
        Knee flexion [rad] as a function of the coordinates (its rate follows by the chain rule).
    coordinates, rates : sequence of Symbol
        The generalized coordinates and their rates.
    mount : dict of str to Symbol
        The symbols of :data:`~prosthesis_sym.model.layout.KNEE_MOUNT` by name.

    The stop is a smooth unilateral spring-damper on the penetration ``p = stop_angle - flexion`` (the
    module docstring); ``Q = -dV/dq - dD/dqd``.
    """
    k, c, eps, angle = (mount[n] for n in ("stop_stiffness", "stop_damping", "stop_smoothing", "stop_angle"))
    u = sp.Dummy("u", real=True)
    positive_part = (u + sp.sqrt(u**2 + eps**2)) / 2
    penetration = angle - flexion
    # Differentiated as an integral with a variable limit (Leibniz: the integrand at the limit), so the
    # forces are k s(p) dp/dq rather than the derivative of the asinh closed form; the energy is the closed form.
    energy = k * sp.Integral(positive_part, (u, 0, penetration))
    flexion_rate = sum((sp.diff(flexion, q) * qd for q, qd in zip(coordinates, rates)), sp.Integer(0))
    dissipation = c * sp.diff(positive_part, u).subs(u, penetration) * flexion_rate**2 / 2
    forces = sp.Matrix([-sp.diff(energy, q).doit() - sp.diff(dissipation, qd) for q, qd in zip(coordinates, rates)])
    return forces.applyfunc(sp.factor_terms), energy.doit()
