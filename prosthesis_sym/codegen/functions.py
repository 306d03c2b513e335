"""The queue of generated functions: each one built from a symbolic model, named, documented.

Function names and argument orders are public API:

- ``leg_ode(x, u, p) -> xdot``
- ``leg_jacobians(x, u, p) -> (A, B)``
- ``leg_mass_matrix(q, p) -> M``
- ``leg_energy(x, p) -> (T, V)``
- ``leg_rk4_step(x, u, p, h) -> x_next`` (fixed-step RK4, for embedded use)
- ``damper_ode(s, xd, v, p) -> sdot``
- ``damper_force(s, xd, v, p) -> F``
- ``damper_jacobians(s, xd, v, p) -> (J_s, J_in)``
- ``knee_mr_ode(x, hip, v, p) -> xdot`` (leg + MR damper at the knee, hip prescribed)
- ``knee_mr_jacobian(x, hip, v, p) -> (J_x, J_hip, J_v)`` (its Jacobians, valid at z = 0)
- ``knee_mr_outputs(x, v, p) -> y`` (knee angle, piston, damper force and torque, energies)
- ``knee_torque_ode(x, hip, tau, p) -> xdot`` (leg with an ideal knee torque, hip prescribed)

Every SymPy expression is translated with :mod:`.translate`; nothing here
retypes a model equation. The leg's accelerations are ``solve(M, F)`` inside
the function (never a symbolic inverse), and its Jacobians are assembled from
the SymPy derivatives of M and F: ``M dqdd/dx = dF/dx - d(M qdd)/dx``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import casadi as ca
import sympy as sp

from ..parameters import DamperParams, LegParams
from ..symbolic.leg import LegModel, derive_leg
from .translate import SXTranslator

__all__ = ["Arg", "FunctionSpec", "leg_functions", "damper_functions", "knee_functions", "all_functions",
           "ODE_FUNCTIONS", "KNEE_OUTPUTS"]


@dataclass(frozen=True)
class Arg:
    """One named input or output: its name, shape, and what its entries are (with units)."""

    name: str
    shape: tuple[int, int]
    entries: tuple[str, ...]
    description: str

    def as_dict(self) -> dict:
        return {"name": self.name, "shape": list(self.shape), "entries": list(self.entries),
                "description": self.description}


@dataclass(frozen=True)
class FunctionSpec:
    """A generated function: its signature and the CasADi Function built from the symbolic model."""

    name: str
    inputs: tuple[Arg, ...]
    outputs: tuple[Arg, ...]
    doc: str
    function: ca.Function

    def as_dict(self) -> dict:
        return {"name": self.name, "doc": self.doc,
                "inputs": [a.as_dict() for a in self.inputs],
                "outputs": [a.as_dict() for a in self.outputs]}


ODE_FUNCTIONS = ("leg_ode", "damper_ode", "knee_torque_ode")
"""Functions whose Jacobian is generated alongside (``jac_<name>``), for implicit integrators."""


def _col(name: str, entries: tuple[str, ...], description: str) -> Arg:
    return Arg(name, (len(entries), 1), entries, description)


def _sym(name: str, n: int) -> ca.SX:
    return ca.SX.sym(name, n)


def _units_leg_state(model: LegModel) -> tuple[str, ...]:
    return tuple(f"{name} [rad]" if name.startswith("theta") else f"{name} [rad/s]"
                 for name in model.state_names)


_LEG_PARAM_UNITS = {"m": "kg", "l": "m", "r": "m", "I": "kg m^2", "beta": "N m s/rad", "g": "m/s^2"}


def _leg_param_entries(n: int) -> tuple[str, ...]:
    out = []
    for name in LegParams.names(n):
        key = name.rstrip("0123456789")
        out.append(f"{name} [{_LEG_PARAM_UNITS[key]}]")
    return tuple(out)


def _make(name, inputs, outputs, sx_in, sx_out, doc) -> FunctionSpec:
    func = ca.Function(name, list(sx_in), list(sx_out), [a.name for a in inputs], [a.name for a in outputs])
    return FunctionSpec(name, tuple(inputs), tuple(outputs), doc, func)


def leg_functions(segments: int = 2) -> list[FunctionSpec]:
    """The leg's generated functions for an N-segment chain."""
    model = derive_leg(segments)
    s = model.symbols
    n = segments
    x, u, p = _sym("x", 2 * n), _sym("u", n), _sym("p", len(s.params))
    table = {sym: x[i] for i, sym in enumerate(s.state)}
    table.update({sym: u[i] for i, sym in enumerate(s.tau)})
    table.update({sym: p[i] for i, sym in enumerate(s.params)})
    qdd_syms = [ca.SX.sym(str(a)) for a in s.qdd]
    table_acc = {**table, **dict(zip(s.qdd, qdd_syms))}
    translate = SXTranslator(table_acc)

    mass = translate(model.mass_matrix)
    forcing = translate(model.forcing)
    qdd = ca.solve(mass, forcing)
    xdot = ca.vertcat(*[e for i in range(n) for e in (x[2 * i + 1], qdd[i])])

    # Jacobians from the SymPy derivatives of M and F (through M, never M^-1 symbolically).
    state = sp.Matrix(s.state)
    residual = model.forcing - model.mass_matrix * sp.Matrix(s.qdd)
    dres_dx = translate(residual.jacobian(state))
    dres_du = translate(model.forcing.jacobian(sp.Matrix(s.tau)))
    dres_dx = ca.substitute(dres_dx, ca.vertcat(*qdd_syms), qdd)
    dqdd_dx = ca.solve(mass, dres_dx)
    dqdd_du = ca.solve(mass, dres_du)
    a_rows, b_rows = [], []
    for i in range(n):
        unit = ca.SX(1, 2 * n)
        unit[0, 2 * i + 1] = 1
        a_rows += [unit, dqdd_dx[i, :]]
        b_rows += [ca.SX(1, n), dqdd_du[i, :]]
    jac_a = ca.vertcat(*a_rows)
    jac_b = ca.vertcat(*b_rows)

    kinetic = translate(model.kinetic_energy)
    potential = translate(model.potential_energy)

    state_arg = _col("x", _units_leg_state(model), "leg state: absolute angles and rates, interleaved")
    input_arg = _col("u", tuple(f"{t} [N m]" for t in model.input_names),
                     "generalized forces on the absolute angles (u[1] is the knee torque tau2)")
    param_arg = _col("p", _leg_param_entries(n), "leg parameters, in the order of LegParams.names")
    xdot_arg = _col("xdot", tuple(f"d{e.split(' ')[0]}/dt" for e in state_arg.entries), "state derivative")
    q = _sym("q", n)
    q_table = {sym: q[i] for i, sym in enumerate(s.q)}
    q_table.update({sym: p[i] for i, sym in enumerate(s.params)})
    mass_q = SXTranslator(q_table)(model.mass_matrix)

    h = _sym("h", 1)
    k1 = xdot
    ode = ca.Function("ode", [x, u, p], [xdot])
    k2 = ode(x + h / 2 * k1, u, p)
    k3 = ode(x + h / 2 * k2, u, p)
    k4 = ode(x + h * k3, u, p)
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    return [
        _make("leg_ode", (state_arg, input_arg, param_arg), (xdot_arg,), (x, u, p), (xdot,),
              "Explicit first-order leg dynamics: qdd solves M(q) qdd = F(q, qd, u)."),
        _make("leg_jacobians", (state_arg, input_arg, param_arg),
              (Arg("A", (2 * n, 2 * n), (), "d xdot / d x"), Arg("B", (2 * n, n), (), "d xdot / d u")),
              (x, u, p), (jac_a, jac_b),
              "Jacobians of leg_ode, assembled from the symbolic derivatives of M and F."),
        _make("leg_mass_matrix",
              (_col("q", tuple(f"{t} [rad]" for t in map(str, s.q)), "absolute angles"), param_arg),
              (Arg("M", (n, n), (), "mass matrix [kg m^2]"),), (q, p), (mass_q,),
              "Mass matrix M(q)."),
        _make("leg_energy", (state_arg, param_arg),
              (Arg("T", (1, 1), ("T [J]",), "kinetic energy"), Arg("V", (1, 1), ("V [J]",), "potential energy")),
              (x, p), (kinetic, potential), "Kinetic and potential energy."),
        _make("leg_rk4_step", (state_arg, input_arg, param_arg, _col("h", ("h [s]",), "step size")),
              (_col("x_next", state_arg.entries, "state after one RK4 step with u held"),),
              (x, u, p, h), (x_next,), "One classical fixed-step RK4 step of leg_ode (embedded use)."),
    ]


def damper_functions() -> list[FunctionSpec]:
    """The MR damper's generated functions (modified Bouc-Wen)."""
    from ..symbolic.damper import derive_damper

    model = derive_damper()
    sy = model.symbols
    s, xd, v, p = _sym("s", 3), _sym("xd", 2), _sym("v", 1), _sym("p", len(sy.params))
    table = {sym: s[i] for i, sym in enumerate(sy.state)}
    table.update({sym: xd[i] for i, sym in enumerate(sy.drive)})
    table[sy.voltage] = v[0]
    table.update({sym: p[i] for i, sym in enumerate(sy.params)})
    translate = SXTranslator(table)
    sdot = translate(model.state_derivative)
    force = translate(model.force)
    jac_s = translate(model.jacobian_state)
    jac_in = translate(model.jacobian_input)

    units = {"c0a": "N s/m", "c0b": "N s/(m V)", "c1a": "N s/m", "c1b": "N s/(m V)", "alpha_a": "N/m",
             "alpha_b": "N/(m V)", "k0": "N/m", "k1": "N/m", "x0": "m", "gamma": "1/m^2",
             "beta": "1/m^2", "A": "-", "n": "-", "eta": "1/s"}
    state_arg = _col("s", ("y [m]", "z [m]", "u [V]"),
                     "damper state: internal displacement, hysteretic variable, filtered voltage")
    drive_arg = _col("xd", ("x [m]", "xdot [m/s]"), "piston displacement and rate")
    volt_arg = _col("v", ("v [V]",), "commanded coil voltage")
    param_arg = _col("p", tuple(f"{k} [{units[k]}]" for k in DamperParams.names()),
                     "damper parameters, in the order of DamperParams.names")
    ins = (state_arg, drive_arg, volt_arg, param_arg)
    return [
        _make("damper_ode", ins, (_col("sdot", ("dy/dt", "dz/dt", "du/dt"), "state derivative"),),
              (s, xd, v, p), (sdot,), "Modified Bouc-Wen damper dynamics (Spencer et al. 1997)."),
        _make("damper_force", ins, (_col("F", ("F [N]",), "damper force on the piston"),),
              (s, xd, v, p), (force,), "Damper force F = c1 ydot + k1 (x - x0)."),
        _make("damper_jacobians", ins,
              (Arg("J_s", (3, 3), (), "d sdot / d s"), Arg("J_in", (3, 3), (), "d sdot / d (x, xdot, v)")),
              (s, xd, v, p), (jac_s, jac_in), "Symbolic Jacobians of damper_ode."),
    ]


_DAMPER_UNITS = {"c0a": "N s/m", "c0b": "N s/(m V)", "c1a": "N s/m", "c1b": "N s/(m V)", "alpha_a": "N/m",
                 "alpha_b": "N/(m V)", "k0": "N/m", "k1": "N/m", "x0": "m", "gamma": "1/m^2",
                 "beta": "1/m^2", "A": "-", "n": "-", "eta": "1/s"}

KNEE_OUTPUTS = ("phi [rad]", "phidot [rad/s]", "x [m]", "xdot [m/s]", "F [N]", "tau_d [N m]", "S [J]",
                "P [W]", "P_alpha [W]")
"""Entries of ``knee_mr_outputs``: knee flexion theta1 - theta2 and its rate, piston displacement
and rate, damper force on the piston, damper torque on the shank Q2 = -a F, stored energy S,
power into the damper F xdot, and (d alpha/dt) z^2/(2A) (MODEL.md section 5)."""


def knee_functions(segments: int = 2) -> list[FunctionSpec]:
    """The knee functions: the leg with the MR damper across the knee, the hip by prescribed motion.

    The prescribed thigh acceleration alpha1 (input ``hip``) replaces the
    hip's equation of motion; the distal rows ``M_rr qdd_r = F_r + Q_r - M_r1
    alpha1`` are solved inside the function. The Jacobian uses the damper's
    z = 0-safe derivatives and ``M_rr dqdd_r/dx = d(F - M qdd)_r/dx``.
    """
    from ..symbolic.knee import KNEE_PARAM_NAMES, derive_knee

    model = derive_knee(segments)
    leg = model.leg
    ls = leg.symbols
    n = segments
    nx = 2 * n + 3
    x, hip, v, p = _sym("x", nx), _sym("hip", 1), _sym("v", 1), _sym("p", len(model.params))
    qdd = [ca.SX.sym(str(a)) for a in ls.qdd]
    table = {sym: x[i] for i, sym in enumerate(model.state)}
    table[model.voltage] = v[0]
    table.update({sym: p[i] for i, sym in enumerate(model.params)})
    table.update(dict(zip(ls.qdd, qdd)))
    table.update({t: ca.SX(0) for t in ls.tau})  # no actuator: the damper is the only knee force
    translate = SXTranslator(table)

    mass = translate(model.mass_matrix)
    forcing = translate(model.forcing)
    rhs_r = forcing[1:] - mass[1:, 0] * hip[0]
    qdd_r = ca.solve(mass[1:, 1:], rhs_r)
    qdd_all = ca.vertcat(hip[0], qdd_r)
    rates = translate(model.damper_rates)
    xdot = ca.vertcat(*[e for i in range(n) for e in (x[2 * i + 1], qdd_all[i])], rates)

    dres = translate(model.state_jacobian_of_distal_forcing())
    dres = ca.substitute(dres, ca.vertcat(*qdd), qdd_all)
    dqdd_r = ca.solve(mass[1:, 1:], dres)
    rows = []
    for i in range(n):
        unit = ca.SX(1, nx)
        unit[0, 2 * i + 1] = 1
        rows.append(unit)
        rows.append(ca.SX(1, nx) if i == 0 else dqdd_r[i - 1, :])
    jac = ca.densify(ca.vertcat(*rows, translate(model.damper_rates_state_jacobian())))
    dqdd_r_hip = ca.solve(mass[1:, 1:], -mass[1:, 0])
    hip_rows = [ca.SX(1) if i == 0 else dqdd_r_hip[i - 1] for i in range(n)]
    jac_hip = ca.densify(ca.vertcat(*[e for i in range(n) for e in (ca.SX(1, 1), hip_rows[i])],
                                    ca.SX(3, 1)))
    # The voltage enters only the coil filter: F depends on the filtered u, not on v.
    jac_v = ca.densify(ca.vertcat(ca.SX(2 * n, 1), translate(model.damper_jacobian_voltage)))

    outputs = translate(sp.Matrix([model.knee_flexion, model.knee_flexion_rate, model.piston, model.piston_rate,
                                   model.force, model.generalized_forces[1], model.stored_energy,
                                   model.damper_power, model.alpha_rate_power]))

    leg_entries = _units_leg_state(leg)
    state_arg = _col("x", (*leg_entries, "y [m]", "z [m]", "u [V]"),
                     "leg state (absolute angles and rates, interleaved), then the damper state")
    hip_arg = _col("hip", ("alpha1 [rad/s^2]",),
                   "prescribed thigh angular acceleration: the hip follows the thigh trajectory exactly")
    volt_arg = _col("v", ("v [V]",), "commanded coil voltage")
    param_arg = _col("p", (*_leg_param_entries(n), *(f"{k} [{_DAMPER_UNITS[k]}]" for k in DamperParams.names()),
                           *(f"{k} [m]" for k in KNEE_PARAM_NAMES)),
                     "leg parameters (LegParams.names), damper parameters (DamperParams.names), "
                     "moment_arm, x_mid (KneeMount)")
    xdot_arg = _col("xdot", tuple(f"d{e.split(' ')[0]}/dt" for e in state_arg.entries), "state derivative")
    ins = (state_arg, hip_arg, volt_arg, param_arg)

    xt, tau = _sym("x", 2 * n), _sym("tau", n - 1)
    pl = _sym("p", len(ls.params))
    t_table = {sym: xt[i] for i, sym in enumerate(ls.state)}
    t_table.update({sym: pl[i] for i, sym in enumerate(ls.params)})
    t_table.update(dict(zip(ls.qdd, qdd)))
    t_table[ls.tau[0]] = ca.SX(0)  # the hip torque is whatever the prescribed motion takes
    t_table.update({sym: tau[i] for i, sym in enumerate(ls.tau[1:])})
    t_translate = SXTranslator(t_table)
    t_mass = t_translate(leg.mass_matrix)
    t_forcing = t_translate(leg.forcing)
    t_qdd = ca.vertcat(hip[0], ca.solve(t_mass[1:, 1:], t_forcing[1:] - t_mass[1:, 0] * hip[0]))
    t_xdot = ca.vertcat(*[e for i in range(n) for e in (xt[2 * i + 1], t_qdd[i])])
    t_state = _col("x", leg_entries, "leg state: absolute angles and rates, interleaved")
    t_tau = _col("tau", tuple(f"{t} [N m]" for t in map(str, ls.tau[1:])),
                 "ideal actuator torques on the distal angles (tau[0] is the knee torque tau2)")
    t_param = _col("p", _leg_param_entries(n), "leg parameters, in the order of LegParams.names")
    return [
        _make("knee_mr_ode", ins, (xdot_arg,), (x, hip, v, p), (xdot,),
              "Leg with the MR damper across the knee (Q1 = a F, Q2 = -a F), hip by prescribed acceleration."),
        _make("knee_mr_jacobian", ins,
              (Arg("J_x", (nx, nx), (), "d xdot / d x"), Arg("J_hip", (nx, 1), (), "d xdot / d hip"),
               Arg("J_v", (nx, 1), (), "d xdot / d v")),
              (x, hip, v, p), (jac, jac_hip, jac_v),
              "Jacobians of knee_mr_ode from the symbolic derivatives (valid at z = 0)."),
        _make("knee_mr_outputs", (state_arg, volt_arg, param_arg), (_col("y", KNEE_OUTPUTS, "knee outputs"),),
              (x, v, p), (outputs,),
              "Knee flexion, piston motion, damper force and torque on the shank, energy terms."),
        _make("knee_torque_ode", (t_state, hip_arg, t_tau, t_param),
              (_col("xdot", tuple(f"d{e.split(' ')[0]}/dt" for e in leg_entries), "state derivative"),),
              (xt, hip, tau, pl), (t_xdot,),
              "Leg with an ideal knee torque actuator, hip by prescribed acceleration (the PI benchmark)."),
    ]


FUNCTION_GROUPS: dict[str, Callable[[], list[FunctionSpec]]] = {
    "leg": leg_functions,
    "damper": damper_functions,
    "knee": knee_functions,
}


def all_functions(segments: int = 2) -> list[FunctionSpec]:
    """Every generated function, in the order of the manifest and the C file."""
    return [*leg_functions(segments), *damper_functions(), *knee_functions(segments)]
