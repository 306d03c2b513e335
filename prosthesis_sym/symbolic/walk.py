"""The loaded leg: the body, thigh, shank and foot on the ground, derived by Euler-Lagrange from its energies.

The swing model (:mod:`.knee`) hangs the leg from a hip that follows its
reference; here the leg carries the body. Planar, with the generalized
coordinates of :data:`~prosthesis_sym.model.layout.WALK_COORDINATES`::

    q = (hip_x, hip_y, theta1, theta2, theta3)

- a point mass ``m0 = body_mass - (m1 + m2 + m3)`` at the hip for the rest of
  the body (the trunk, the arms and the other leg), which does not rotate:
  the wearer holds the pelvis upright;
- the thigh (residual limb and socket) and the shank (pylon), each a mass at
  its CoM with its moment of inertia, at absolute angles from the downward
  vertical (forward positive, as the swing model): the knee is at
  ``hip + l1 d(theta1)``, the ankle at ``knee + l2 d(theta2)``, with
  ``d(theta) = (sin theta, -cos theta)``;
- the foot, a rigid body at the ankle whose sole makes the angle ``theta3``
  with the horizontal (toes up positive); its CoM is a point given in the
  foot's frame ``(forward, up) = ((cos theta3, sin theta3), (-sin theta3,
  cos theta3))`` relative to the ankle. Its sole is a roll-over shape: an arc
  of radius ``R = rollover_radius`` whose lowest point, with the sole level,
  is ``(rollover_x, sole_y)`` in that frame, from the heel at ``heel_x`` to
  the ball at ``ball_x`` (the points ``heel`` and ``ball`` are its ends).

Energies and dissipation, from which the equations follow
(``d/dt dL/dqd - dL/dq + dD/dqd = Q``, ``L = T - V``):

- T: the body's translation, each segment's CoM speed and rotation;
- V: gravity, the prosthetic foot's ankle spring ``k_a (psi - psi_0)^2 / 2``
  on the ankle angle ``psi = theta3 - theta2`` (a passive foot), and the
  knee's extension stop (:func:`.knee.extension_stop`, the swing model's);
- D: the knee's joint friction ``beta_k phidot^2 / 2`` on the flexion rate
  ``phidot`` (``phi = theta1 - theta2``), the ankle's damping
  ``c_a psidot^2 / 2`` and the stop's damping.

Generalized forces through virtual power (``Q = sum J_P^T F_P``):

- the wearer's hip torque ``tau_hip`` on the thigh (input ``u``);
- an external force on the body at the hip, ``(force_x, force_y)``: the other
  leg's ground reaction and whatever support the simulation reports;
- the MR damper across the knee (:mod:`.damper`, mounted as in
  :mod:`.knee`: piston ``x = x_mid + a (theta2 - theta1)``, so
  ``Q_theta1 = a F``, ``Q_theta2 = -a F``), or, for the ideal actuator, a knee
  torque ``tau_knee`` on the shank with its reaction on the thigh, or the rotary
  MR knee (:mod:`.rotary_knee`, a multi-plate brake on the knee's axis): its
  torque ``tau_knee(phidot, i)`` acting as the ideal actuator's does (on the
  shank, its reaction on the thigh), with the coil current ``i`` one more state
  (``L(i) di/dt = v - R i``, the command the coil voltage ``v``);
- the ground, a compliant contact at the sole's lowest point (Hunt-Crossley
  with a cubic spring, as gait2d; Ackermann and van den Bogert 2010): with the
  penetration ``d = s(-y_P)`` of the contact point at height ``y_P``, ``s``
  the smooth positive part of :func:`smooth_positive`,

      F_n = k_c d^3 (1 - b_c ydot_P),    F_t = -mu F_n tanh(xdot_P / v_s).

  The foot rolls on its arc: the lowest point of the circle of centre
  ``C = ankle + rollover_x forward + (sole_y + R) up`` is ``C - R (0, 1)``,
  the arc's point at the angle ``theta3`` from the sole's lowest point; past
  the arc's ends (a foot tilted more than its heel's angle
  ``asin((rollover_x - heel_x) / R)`` at heel strike, or than its ball's
  toward toe-off) the contact stays at the end, so the angle is ``theta3``
  clamped smoothly to the arc (:func:`smooth_positive` over
  :data:`ROLLOVER_SMOOTHING`). The force acts on the foot's material point
  there (its velocity ``v_C + omega3 x (P - C)`` for the damping and the
  friction, its Jacobian for the generalized forces) and the point moves
  along the sole as the foot rolls: the centre of pressure goes from heel to
  ball through stance, which two point contacts cannot do. On the arc the
  normal force does no work through the point's motion along the sole (the
  point is the lowest); within the clamp's smoothing of an end it is not quite
  the lowest, a lever of at most ``R eps / 2`` (4 mm at R = 0.39 m).

  Swing and stance are one set of equations: in the air ``d`` is of the order
  of ``eps^2 / |y_P|`` and the force vanishes (below 1e-12 N a centimetre up).

The pylon's load cell (what the controller senses) measures the axial force
the shank transmits to the foot at the ankle, compression positive: with the
foot's Newton equation, ``F_shank->foot = m3 a_foot - m3 g - F_ground``
projected on the shank's axis ``d(theta2)``; it needs the accelerations, which
the generated function solves for (``M qdd = F``, never a symbolic inverse).

SymPy only (no CasADi).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache

import sympy as sp

from .. import validate
from ..errors import ParameterError
from ..model import layout
from .damper import derive_damper
from .knee import extension_stop
from .leg import symbol
from .rotary_knee import derive_rotary_knee

__all__ = ["WalkModel", "derive_walk", "smooth_positive", "ACTUATORS", "POINTS", "ROLLOVER_SMOOTHING"]

ACTUATORS = ("damper", "torque", "rotary")
"""What drives the knee: the MR damper (``walk_mr_*``), an ideal torque actuator (``walk_torque_*``) or the rotary
MR knee (``walk_rotary_*``)."""

POINTS = ("hip", "thigh_com", "knee", "shank_com", "ankle", "foot_com", "heel", "ball", "contact")
"""The named points of :attr:`WalkModel.points`, proximal to distal, then the sole's: ``heel`` and ``ball`` its
ends, ``contact`` the point on which the foot rests (its lowest, clamped to the arc)."""

ROLLOVER_SMOOTHING = 0.02
"""Width [rad] of the smooth clamp of the sole's contact angle to the arc's ends (1.1 deg)."""


def smooth_positive(u: sp.Expr, eps: sp.Expr) -> sp.Expr:
    """``(u + sqrt(u^2 + eps^2)) / 2``: max(u, 0) as eps -> 0, infinitely differentiable (the stop's ramp too)."""
    return (u + sp.sqrt(u**2 + eps**2)) / 2


@dataclass(frozen=True)
class WalkModel:
    """The loaded leg's equations, ``M(q) qdd = forcing``, with its outputs.

    Attributes
    ----------
    actuator : {"damper", "torque", "rotary"}
    q, qd, qdd : tuple of Symbol
        Coordinates [m, m, rad, rad, rad], rates and accelerations.
    state : tuple of Symbol
        ``(hip_x, hip_vx, ..., theta3, omega3)`` then, with the damper, ``(y, z, u)``, with the rotary knee the
        coil current ``coil_current`` [A] (:func:`~prosthesis_sym.model.layout.walk_actuator_state`).
    inputs : tuple of Symbol
        ``(tau_hip, force_x, force_y)`` [N m, N, N].
    command : Symbol
        The knee's command: the coil voltage v [V] (damper, rotary) or ``tau_knee`` [N m] (torque).
    params : tuple of Symbol
        In the order of :func:`~prosthesis_sym.model.layout.walk_actuator_parameters`: the walk parameters, then,
        for the rotary knee, :data:`~prosthesis_sym.model.layout.ROTARY_KNEE_PARAMETERS`.
    points : dict of str to Matrix, shape(2, 1)
        Positions [m] of :data:`POINTS`.
    kinetic_energy, potential_energy, dissipation : Expr
        T [J]; V [J] (gravity and the ankle spring; the stop's potential is in the output ``V``); D [W] (half the
        power the knee's friction and the ankle's damping dissipate; the stop's damping is in its forces).
    mass_matrix : Matrix, shape(5, 5)
        M(q) [kg, kg m, kg m^2 by entry].
    rigid_bias : Matrix, shape(5, 1)
        ``h(q, qd)`` of the rigid bodies alone (Coriolis, centrifugal, gravity): ``M qdd + h = 0`` for the
        free, unforced, undamped body (what Pinocchio calls the nonlinear effects).
    forcing : Matrix, shape(5, 1)
        Everything on the right of ``M qdd = forcing`` [N, N m].
    damper_rates : Matrix, shape(k, 1)
        The knee actuator's own state rates: ``(ydot, zdot, udot)`` with the piston driven by the knee (damper),
        ``di/dt`` [A/s] of the coil (rotary), none (torque).
    outputs : dict of str to Expr
        The entries of :data:`~prosthesis_sym.model.layout.WALK_OUTPUTS`, in terms of the state, the inputs, the
        command, the parameters and ``qdd`` (the axial load). The actuator's five entries are, for the damper,
        its torque on the shank ``tau_d = -a F``, the force ``F``, the stored energy ``S``, the power into it
        ``P = F xdot`` and the alpha term ``P_alpha``; for the rotary knee ``tau_d`` is the brake's torque on the
        shank (``tau_knee``, extending while the knee flexes), ``P = tau_knee phidot`` the mechanical power into
        the brake (>= 0: dissipated in the fluid and the seals), and ``F = S = P_alpha = 0`` (no piston, no
        stored energy: the passivity margin ``W - (S - S0) + R`` is then the brake's dissipated work); for the
        torque actuator all five are 0.
    """

    actuator: str
    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    state: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    command: sp.Symbol
    params: tuple[sp.Symbol, ...]
    points: Mapping[str, sp.Matrix]
    kinetic_energy: sp.Expr
    potential_energy: sp.Expr
    dissipation: sp.Expr
    mass_matrix: sp.Matrix
    rigid_bias: sp.Matrix
    forcing: sp.Matrix
    damper_rates: sp.Matrix
    outputs: Mapping[str, sp.Expr]

    def param(self, name: str) -> sp.Symbol:
        """The parameter symbol called ``name`` (an entry of :func:`~prosthesis_sym.model.layout.walk_parameters`)."""
        return self.params[layout.walk_actuator_parameters(self.actuator).index(name)]


def _simplified(expr: sp.Expr) -> sp.Expr:
    """Fold products of sines and cosines of the segment angles into ``cos(a - b)`` forms (small expressions)."""
    return sp.trigsimp(sp.expand(expr))


def _time_derivative(expr: sp.Expr, q, qd, qdd) -> sp.Expr:
    """d/dt of an expression in ``(q, qd)``, by the chain rule on plain symbols."""
    return sum((sp.diff(expr, a) * b + sp.diff(expr, b) * c for a, b, c in zip(q, qd, qdd)), sp.Integer(0))


@cache
def derive_walk(actuator: str = "damper") -> WalkModel:
    """Derive the loaded leg (see the module docstring).

    Parameters
    ----------
    actuator : {"damper", "torque", "rotary"}
        The MR damper across the knee (state with the damper's ``(y, z, u)``, command the coil voltage), an
        ideal knee torque actuator (command ``tau_knee``) or the rotary MR knee (state with the coil current,
        command the coil voltage; the knee torque and the coil are :func:`.rotary_knee.derive_rotary_knee`'s,
        its symbols renamed to the walk's: its rate is the flexion rate ``omega1 - omega2``).

    Returns
    -------
    WalkModel

    >>> model = derive_walk("torque")
    >>> model.mass_matrix[0, 0] == model.param("body_mass")
    True
    >>> model.mass_matrix.is_symmetric()
    True
    """
    validate.one_of("actuator", actuator, ACTUATORS, error=ParameterError)
    coordinates = tuple(symbol(e) for e in layout.WALK_COORDINATES)
    rigid_state = tuple(symbol(e) for e in layout.walk_torque_state())
    q, qd = rigid_state[0::2], rigid_state[1::2]
    qdd = tuple(sp.Symbol(f"d{rate}", real=True) for rate in qd)
    assert q == coordinates
    entries = layout.walk_actuator_parameters(actuator)
    params = tuple(symbol(e) for e in entries)
    p = dict(zip(entries.names, params))
    tau_hip, force_x, force_y = inputs = tuple(symbol(e) for e in layout.WALK_INPUT)
    hip_x, hip_y, th1, th2, th3 = q
    w1, w2, w3 = qd[2:]
    g = p["g"]

    def down(theta):
        return sp.Matrix([sp.sin(theta), -sp.cos(theta)])

    forward = sp.Matrix([sp.cos(th3), sp.sin(th3)])
    up = sp.Matrix([-sp.sin(th3), sp.cos(th3)])
    hip = sp.Matrix([hip_x, hip_y])
    knee = hip + p["l1"] * down(th1)
    ankle = knee + p["l2"] * down(th2)

    # The sole: an arc of radius R about the centre (rollover_x, sole_y + R) of the foot's frame; its point at the
    # angle a from the lowest is centre + R (-sin a, -cos a), a = asin((rollover_x - x) / R) at abscissa x.
    radius = p["rollover_radius"]
    centre_x, centre_y = p["rollover_x"], p["sole_y"] + radius

    def on_sole(angle: sp.Expr) -> sp.Matrix:
        return ankle + (centre_x - radius * sp.sin(angle)) * forward + (centre_y - radius * sp.cos(angle)) * up

    heel_angle = sp.asin((centre_x - p["heel_x"]) / radius)
    ball_angle = sp.asin((centre_x - p["ball_x"]) / radius)
    smoothing = sp.Float(ROLLOVER_SMOOTHING)
    contact_angle = (
        ball_angle + smooth_positive(th3 - ball_angle, smoothing) - smooth_positive(th3 - heel_angle, smoothing)
    )
    frozen = sp.Dummy("a", real=True)  # the contact's angle held fixed: the foot's material point there
    material = on_sole(frozen)

    points = {
        "hip": hip,
        "thigh_com": hip + p["r1"] * down(th1),
        "knee": knee,
        "shank_com": knee + p["r2"] * down(th2),
        "ankle": ankle,
        "foot_com": ankle + p["foot_com_x"] * forward + p["foot_com_y"] * up,
        "heel": on_sole(heel_angle),
        "ball": on_sole(ball_angle),
        "contact": material.subs(frozen, contact_angle),
    }
    m1, m2, m3 = p["m1"], p["m2"], p["m3"]
    body = p["body_mass"] - (m1 + m2 + m3)
    masses = {"hip": body, "thigh_com": m1, "shank_com": m2, "foot_com": m3}
    inertias = {w1: p["I1"], w2: p["I2"], w3: p["I3"]}

    # T = qd^T M qd / 2, M = sum m J^T J + diag(I): each entry of J^T J simplified on its own (small expressions).
    qvec = sp.Matrix(q)
    n = len(q)
    mass_matrix = sp.zeros(n, n)
    for name, mass in masses.items():
        jac = points[name].jacobian(qvec)
        for i in range(n):
            for j in range(i, n):
                term = jac[:, i].dot(jac[:, j])
                if term != 0:
                    mass_matrix[i, j] += mass * _simplified(term)
    for i, rate in enumerate(qd):
        if rate in inertias:
            mass_matrix[i, i] += inertias[rate]
    for i in range(n):
        for j in range(i):
            mass_matrix[i, j] = mass_matrix[j, i]
    qdvec = sp.Matrix(qd)
    kinetic = sp.expand((qdvec.T * mass_matrix * qdvec)[0, 0] / 2)

    mount = {e.name: p[e.name] for e in layout.KNEE_MOUNT}
    flexion = th1 - th2
    flexion_rate = w1 - w2
    stop_forces, stop_energy = extension_stop(flexion, q, qd, mount)
    ankle_angle = th3 - th2
    gravity = g * sum((mass * points[name][1] for name, mass in masses.items()), sp.Integer(0))
    ankle_energy = p["ankle_stiffness"] * (ankle_angle - p["ankle_neutral"]) ** 2 / 2
    potential = sp.expand(gravity) + ankle_energy  # the stop enters as its forces (they carry its damping)
    dissipation = (p["knee_friction"] * flexion_rate**2 + p["ankle_damping"] * (w3 - w2) ** 2) / 2

    # Contact at the sole's lowest point: the force on the foot's material point there, through its Jacobian.
    contact_jacobian = material.jacobian(qvec).subs(frozen, contact_angle)
    contact_velocity = contact_jacobian * qdvec
    depth = smooth_positive(-points["contact"][1], p["contact_smoothing"])
    normal = p["contact_stiffness"] * depth**3 * (1 - p["contact_damping"] * contact_velocity[1])
    tangential = -p["friction_coefficient"] * normal * sp.tanh(contact_velocity[0] / p["friction_speed"])
    ground_force = sp.Matrix([tangential, normal])
    contact_forces = contact_jacobian.T * ground_force

    applied = sp.Matrix([force_x, force_y, tau_hip, 0, 0])
    damper_rates = sp.zeros(0, 1)
    state = rigid_state
    if actuator == "damper":
        damper = derive_damper()
        ds = damper.symbols
        command = ds.voltage
        piston = mount["x_mid"] + mount["moment_arm"] * (th2 - th1)
        piston_rate = mount["moment_arm"] * (w2 - w1)
        drive = dict(zip(ds.drive, (piston, piston_rate)))
        rename = {old: p[name] for old, name in zip(ds.params, layout.DAMPER_PARAMETERS.names)}
        damper_force = damper.force.subs(drive).subs(rename)
        knee_forces = sp.Matrix([0, 0, mount["moment_arm"] * damper_force, -mount["moment_arm"] * damper_force, 0])
        damper_rates = damper.state_derivative.subs(drive).subs(rename)
        state = (*rigid_state, *ds.state)
        udot = damper_rates[2]
        z = ds.state[1]
        damper_outputs = {
            "tau_d": knee_forces[3],
            "F": damper_force,
            "S": damper.stored_energy.subs(drive).subs(rename),
            "P": damper_force * piston_rate,
            "P_alpha": p["alpha_b"] * udot * z**2 / (2 * p["A"]),
        }
    elif actuator == "rotary":
        brake = derive_rotary_knee()
        rs = brake.symbols
        command = symbol(layout.ROTARY_KNEE_VOLTAGE.entries[0])
        current = symbol(layout.WALK_COIL.entries[0])
        rename = {
            rs.rate: flexion_rate,
            rs.current: current,
            rs.voltage: command,
            **{old: p[name] for old, name in zip(rs.params, layout.ROTARY_KNEE_PARAMETERS.names)},
        }
        brake_torque = brake.knee_torque.xreplace(rename)
        knee_forces = sp.Matrix([0, 0, -brake_torque, brake_torque, 0])
        damper_rates = sp.Matrix([brake.current_rate.xreplace(rename)])
        state = (*rigid_state, current)
        damper_outputs = {
            "tau_d": brake_torque,
            "F": sp.Integer(0),
            "S": sp.Integer(0),
            "P": brake_torque * flexion_rate,
            "P_alpha": sp.Integer(0),
        }
    else:
        command = symbol(layout.WALK_KNEE_TORQUE.entries[0])
        knee_forces = sp.Matrix([0, 0, -command, command, 0])
        damper_outputs = {
            "tau_d": sp.Integer(0),
            "F": sp.Integer(0),
            "S": sp.Integer(0),
            "P": sp.Integer(0),
            "P_alpha": sp.Integer(0),
        }

    lagrangian = kinetic - potential
    residuals = []
    rigid = []
    for j in range(n):
        dl_dqd = sp.diff(lagrangian, qd[j])
        residual = _time_derivative(dl_dqd, q, qd, qdd) - sp.diff(lagrangian, q[j]) + sp.diff(dissipation, qd[j])
        residuals.append(sp.expand(residual))
        rigid_l = kinetic - gravity
        rigid_dl = sp.diff(rigid_l, qd[j])
        rigid.append(sp.expand(_time_derivative(rigid_dl, q, qd, qdd) - sp.diff(rigid_l, q[j])))
    equations = sp.Matrix(residuals)
    zero_acc = {a: 0 for a in qdd}
    forcing = (
        (-equations.subs(zero_acc)).applyfunc(sp.factor_terms) + applied + knee_forces + stop_forces + contact_forces
    )
    rigid_bias = sp.Matrix(rigid).subs(zero_acc)

    # The load cell: the force the shank applies to the foot at the ankle, along the shank's axis.
    foot_velocity = points["foot_com"].jacobian(qvec) * qdvec
    foot_acceleration = foot_velocity.applyfunc(lambda e: _time_derivative(e, q, qd, qdd))
    shank_on_foot = m3 * foot_acceleration - sp.Matrix([0, -m3 * g]) - ground_force
    axial_load = (shank_on_foot.T * down(th2))[0, 0]
    grf = ground_force
    knee_total = knee_forces[3] + stop_forces[3] + p["knee_friction"] * flexion_rate
    outputs = {
        "phi": flexion,
        "phidot": flexion_rate,
        "axial_load": axial_load,
        "grf_x": grf[0],
        "grf_y": grf[1],
        "heel_y": points["heel"][1],
        "ball_y": points["ball"][1],
        "contact_x": (points["contact"] - ankle).dot(forward),
        "contact_vx": contact_velocity[0],
        "ankle_angle": ankle_angle,
        "tau_knee_total": knee_total,
        **damper_outputs,
        "tau_stop": stop_forces[3],
        "T": kinetic,
        "V": potential + stop_energy,
    }
    missing = set(layout.WALK_OUTPUTS.names) ^ set(outputs)
    if missing:  # the layout is the contract: a renamed output must not be dropped in silence
        raise AssertionError(f"walk outputs and layout.WALK_OUTPUTS differ in {sorted(missing)}")
    return WalkModel(
        actuator=actuator,
        q=q,
        qd=qd,
        qdd=qdd,
        state=state,
        inputs=inputs,
        command=command,
        params=params,
        points=points,
        kinetic_energy=kinetic,
        potential_energy=potential,
        dissipation=dissipation,
        mass_matrix=mass_matrix,
        rigid_bias=rigid_bias,
        forcing=forcing,
        damper_rates=damper_rates,
        outputs={k: outputs[k] for k in layout.WALK_OUTPUTS.names},
    )
