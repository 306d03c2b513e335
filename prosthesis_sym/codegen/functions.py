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
- ``walk_mr_ode(x, u, v, p) -> xdot`` (the loaded leg on the ground with the MR knee, :mod:`..symbolic.walk`)
- ``walk_mr_outputs(x, u, v, p) -> y`` (knee, load cell, ground reaction, damper and energy terms)
- ``walk_mr_power(x, v, p) -> (P, P_alpha)`` (the damper's power terms, for the passivity quadratures)
- ``walk_torque_ode(x, u, tau, p) -> xdot`` and ``walk_torque_outputs(x, u, tau, p) -> y`` (ideal knee actuator)
- ``walk_rotary_ode(x, u, v, p) -> xdot``, ``walk_rotary_outputs(x, u, v, p) -> y`` and
  ``walk_rotary_power(x, v, p) -> (P, P_alpha)`` (the rotary MR knee, its coil current the last state)
- ``walk_<tag>_rates(x, u, v, p) -> (xdot, power)`` (``(x, u, tau, p) -> xdot`` for the torque actuator): the
  ODE and the power above in one function, common subexpressions once (the fixed-step loops' right-hand side)
- ``walk_mass_matrix(q, p) -> M`` and ``walk_bias(x, p) -> h`` (the rigid bodies: ``M qdd + h = 0`` unforced)
- ``rotary_knee_torque(phidot, i, p) -> tau_knee`` (the multi-plate MR brake, :mod:`..symbolic.rotary_knee`)
- ``rotary_knee_coil(i, v, p) -> didt`` (its coil: ``L(i) di/dt = v - R i``)
- ``rotary_knee_power(i, p) -> P_coil`` and ``rotary_knee_mass(p) -> mass``

Every SymPy expression is translated with :mod:`.translate`; nothing here
retypes a model equation. Argument sizes and their entries (names with units)
come from :mod:`prosthesis_sym.model.layout`. The leg's accelerations are ``solve(M, F)`` inside
the function (never a symbolic inverse), and its Jacobians are assembled from
the SymPy derivatives of M and F: ``M dqdd/dx = dF/dx - d(M qdd)/dx``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import sympy as sp

from ..model import layout
from ..symbolic.damper import derive_damper
from ..symbolic.knee import derive_knee
from ..symbolic.leg import derive_leg
from ..symbolic.rotary_knee import derive_rotary_knee
from ..symbolic.walk import derive_walk
from .translate import SXTranslator

__all__ = [
    "Arg",
    "FunctionSpec",
    "leg_functions",
    "damper_functions",
    "knee_functions",
    "walk_functions",
    "rotary_knee_functions",
    "all_functions",
    "ODE_FUNCTIONS",
]


@dataclass(frozen=True)
class Arg:
    """One named input or output: its name, shape, and what its entries are (with units)."""

    name: str
    shape: tuple[int, int]
    entries: tuple[str, ...]
    description: str

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "shape": list(self.shape),
            "entries": list(self.entries),
            "description": self.description,
        }


@dataclass(frozen=True)
class FunctionSpec:
    """A generated function: its signature and the CasADi Function built from the symbolic model."""

    name: str
    inputs: tuple[Arg, ...]
    outputs: tuple[Arg, ...]
    doc: str
    function: ca.Function

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "doc": self.doc,
            "inputs": [a.as_dict() for a in self.inputs],
            "outputs": [a.as_dict() for a in self.outputs],
        }


ODE_FUNCTIONS = ("leg_ode", "damper_ode", "knee_torque_ode")
"""Functions whose Jacobian is generated alongside (``jac_<name>``), for implicit integrators."""


def _col(name: str, entries: tuple[str, ...], description: str) -> Arg:
    return Arg(name, (len(entries), 1), entries, description)


def _arg(name: str, vector: layout.Layout, description: str) -> Arg:
    """A column argument whose entries are the labels (``name [unit]``) of a layout."""
    return _col(name, vector.labels, description)


def _rates(name: str, vector: layout.Layout, description: str) -> Arg:
    """The time derivative of a layout: entries ``d<name>/dt``."""
    return _col(name, tuple(f"d{n}/dt" for n in vector.names), description)


def _sym(name: str, n: int) -> ca.SX:
    return ca.SX.sym(name, n)


def _bind(symbols, sx: ca.SX) -> dict:
    """``{symbol: sx[i]}`` for the i-th symbol of a sequence."""
    return {sym: sx[i] for i, sym in enumerate(symbols)}


def _make(name, inputs, outputs, sx_in, sx_out, doc) -> FunctionSpec:
    func = ca.Function(name, list(sx_in), list(sx_out), [a.name for a in inputs], [a.name for a in outputs])
    return FunctionSpec(name, tuple(inputs), tuple(outputs), doc, func)


def leg_functions(segments: int = 2) -> list[FunctionSpec]:
    """The leg's generated functions for an N-segment chain."""
    model = derive_leg(segments)
    s = model.symbols
    n = segments
    states, inputs, params = layout.leg_state(n), layout.leg_input(n), layout.leg_parameters(n)
    x, u, p = _sym("x", states.size), _sym("u", inputs.size), _sym("p", params.size)
    table = {**_bind(s.state, x), **_bind(s.tau, u), **_bind(s.params, p)}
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

    state_arg = _arg("x", states, "leg state: absolute angles and rates, interleaved")
    input_arg = _arg("u", inputs, "generalized forces on the absolute angles (u[1] is the knee torque tau2)")
    param_arg = _arg("p", params, "leg parameters, in the order of LegParams.names")
    xdot_arg = _rates("xdot", states, "state derivative")
    angles = layout.Layout("angles", states.entries[0::2])
    q = _sym("q", angles.size)
    mass_q = SXTranslator({**_bind(s.q, q), **_bind(s.params, p)})(model.mass_matrix)

    h = _sym("h", 1)
    k1 = xdot
    ode = ca.Function("ode", [x, u, p], [xdot])
    k2 = ode(x + h / 2 * k1, u, p)
    k3 = ode(x + h / 2 * k2, u, p)
    k4 = ode(x + h * k3, u, p)
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    return [
        _make(
            "leg_ode",
            (state_arg, input_arg, param_arg),
            (xdot_arg,),
            (x, u, p),
            (xdot,),
            "Explicit first-order leg dynamics: qdd solves M(q) qdd = F(q, qd, u).",
        ),
        _make(
            "leg_jacobians",
            (state_arg, input_arg, param_arg),
            (Arg("A", (2 * n, 2 * n), (), "d xdot / d x"), Arg("B", (2 * n, n), (), "d xdot / d u")),
            (x, u, p),
            (jac_a, jac_b),
            "Jacobians of leg_ode, assembled from the symbolic derivatives of M and F.",
        ),
        _make(
            "leg_mass_matrix",
            (_arg("q", angles, "absolute angles"), param_arg),
            (Arg("M", (n, n), (), "mass matrix [kg m^2]"),),
            (q, p),
            (mass_q,),
            "Mass matrix M(q).",
        ),
        _make(
            "leg_energy",
            (state_arg, param_arg),
            (Arg("T", (1, 1), ("T [J]",), "kinetic energy"), Arg("V", (1, 1), ("V [J]",), "potential energy")),
            (x, p),
            (kinetic, potential),
            "Kinetic and potential energy.",
        ),
        _make(
            "leg_rk4_step",
            (state_arg, input_arg, param_arg, _col("h", ("h [s]",), "step size")),
            (_col("x_next", state_arg.entries, "state after one RK4 step with u held"),),
            (x, u, p, h),
            (x_next,),
            "One classical fixed-step RK4 step of leg_ode (embedded use).",
        ),
    ]


def damper_functions() -> list[FunctionSpec]:
    """The MR damper's generated functions (modified Bouc-Wen)."""
    model = derive_damper()
    sy = model.symbols
    s, xd, v, p = (
        _sym("s", layout.DAMPER_STATE.size),
        _sym("xd", layout.DAMPER_DRIVE.size),
        _sym("v", layout.DAMPER_VOLTAGE.size),
        _sym("p", layout.DAMPER_PARAMETERS.size),
    )
    table = {**_bind(sy.state, s), **_bind(sy.drive, xd), **_bind((sy.voltage,), v), **_bind(sy.params, p)}
    translate = SXTranslator(table)
    sdot = translate(model.state_derivative)
    force = translate(model.force)
    jac_s = translate(model.jacobian_state)
    jac_in = translate(model.jacobian_input)

    state_arg = _arg(
        "s", layout.DAMPER_STATE, "damper state: internal displacement, hysteretic variable, filtered voltage"
    )
    drive_arg = _arg("xd", layout.DAMPER_DRIVE, "piston displacement and rate")
    volt_arg = _arg("v", layout.DAMPER_VOLTAGE, "commanded coil voltage")
    param_arg = _arg("p", layout.DAMPER_PARAMETERS, "damper parameters, in the order of DamperParams.names")
    ins = (state_arg, drive_arg, volt_arg, param_arg)
    return [
        _make(
            "damper_ode",
            ins,
            (_rates("sdot", layout.DAMPER_STATE, "state derivative"),),
            (s, xd, v, p),
            (sdot,),
            "Modified Bouc-Wen damper dynamics (Spencer et al. 1997).",
        ),
        _make(
            "damper_force",
            ins,
            (_arg("F", _FORCE, "damper force on the piston"),),
            (s, xd, v, p),
            (force,),
            "Damper force F = c1 ydot + k1 (x - x0).",
        ),
        _make(
            "damper_jacobians",
            ins,
            (Arg("J_s", (3, 3), (), "d sdot / d s"), Arg("J_in", (3, 3), (), "d sdot / d (x, xdot, v)")),
            (s, xd, v, p),
            (jac_s, jac_in),
            "Symbolic Jacobians of damper_ode.",
        ),
    ]


_FORCE = layout.DAMPER_FORCE


def _knee_mr_functions(segments: int, qdd: list[ca.SX]) -> list[FunctionSpec]:
    """``knee_mr_ode``, ``knee_mr_jacobian`` and ``knee_mr_outputs``: the leg with the MR damper at the knee."""
    model = derive_knee(segments)
    ls = model.leg.symbols
    n = segments
    states, params = layout.knee_state(n), layout.knee_parameters(n)
    nx = states.size
    x, hip, v, p = (
        _sym("x", nx),
        _sym("hip", layout.KNEE_HIP.size),
        _sym("v", layout.DAMPER_VOLTAGE.size),
        _sym("p", params.size),
    )
    table = {**_bind(model.state, x), **_bind((model.voltage,), v), **_bind(model.params, p), **dict(zip(ls.qdd, qdd))}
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
    jac_hip = ca.densify(
        ca.vertcat(*[e for i in range(n) for e in (ca.SX(1, 1), hip_rows[i])], ca.SX(layout.DAMPER_STATE.size, 1))
    )
    # The voltage enters only the coil filter: F depends on the filtered u, not on v.
    jac_v = ca.densify(ca.vertcat(ca.SX(2 * n, 1), translate(model.damper_jacobian_voltage)))

    by_output = {
        "phi": model.knee_flexion,
        "phidot": model.knee_flexion_rate,
        "x": model.piston,
        "xdot": model.piston_rate,
        "F": model.force,
        "tau_d": model.generalized_forces[1],
        "S": model.stored_energy,
        "P": model.damper_power,
        "P_alpha": model.alpha_rate_power,
        "tau_stop": model.stop_forces[1],
    }
    outputs = translate(sp.Matrix([by_output[name] for name in layout.KNEE_OUTPUTS.names]))

    state_arg = _arg("x", states, "leg state (absolute angles and rates, interleaved), then the damper state")
    ins = (
        state_arg,
        _hip_arg(),
        _arg("v", layout.DAMPER_VOLTAGE, "commanded coil voltage"),
        _arg(
            "p",
            params,
            "leg parameters (LegParams.names), damper parameters (DamperParams.names), "
            "mounting and extension stop (KneeMount.names)",
        ),
    )
    return [
        _make(
            "knee_mr_ode",
            ins,
            (_rates("xdot", states, "state derivative"),),
            (x, hip, v, p),
            (xdot,),
            "Leg with the MR damper across the knee (Q1 = a F, Q2 = -a F), hip by prescribed acceleration.",
        ),
        _make(
            "knee_mr_jacobian",
            ins,
            (
                Arg("J_x", (nx, nx), (), "d xdot / d x"),
                Arg("J_hip", (nx, 1), (), "d xdot / d hip"),
                Arg("J_v", (nx, 1), (), "d xdot / d v"),
            ),
            (x, hip, v, p),
            (jac, jac_hip, jac_v),
            "Jacobians of knee_mr_ode from the symbolic derivatives (valid at z = 0).",
        ),
        _make(
            "knee_mr_outputs",
            (state_arg, ins[2], ins[3]),
            (_arg("y", layout.KNEE_OUTPUTS, "knee outputs"),),
            (x, v, p),
            (outputs,),
            "Knee flexion, piston motion, damper force and torque on the shank, energy terms.",
        ),
    ]


def _hip_arg() -> Arg:
    return _arg(
        "hip", layout.KNEE_HIP, "prescribed thigh angular acceleration: the hip follows the thigh trajectory exactly"
    )


def _knee_torque_function(segments: int, qdd: list[ca.SX]) -> FunctionSpec:
    """``knee_torque_ode``: the leg with an ideal knee torque actuator and the extension stop, the hip prescribed.

    It takes the knee's whole parameter vector (the damper's entries unused), like the MR knee's functions.
    """
    model = derive_knee(segments)
    leg = model.leg
    ls = leg.symbols
    n = segments
    states, torques, params = layout.leg_state(n), layout.knee_torque_input(n), layout.knee_parameters(n)
    x, hip, tau, p = (
        _sym("x", states.size),
        _sym("hip", layout.KNEE_HIP.size),
        _sym("tau", torques.size),
        _sym("p", params.size),
    )
    table = {**_bind(ls.state, x), **_bind(model.params, p), **dict(zip(ls.qdd, qdd))}
    table[ls.tau[0]] = ca.SX(0)  # the hip torque is whatever the prescribed motion takes
    table.update(_bind(ls.tau[1:], tau))
    translate = SXTranslator(table)
    mass = translate(leg.mass_matrix)
    forcing = translate(leg.forcing + model.stop_forces)
    acc = ca.vertcat(hip[0], ca.solve(mass[1:, 1:], forcing[1:] - mass[1:, 0] * hip[0]))
    xdot = ca.vertcat(*[e for i in range(n) for e in (x[2 * i + 1], acc[i])])
    ins = (
        _arg("x", states, "leg state: absolute angles and rates, interleaved"),
        _hip_arg(),
        _arg("tau", torques, "ideal actuator torques on the distal angles (tau[0] is the knee torque tau2)"),
        _arg("p", params, "knee parameters (leg, damper, mount and stop; the damper's unused here)"),
    )
    return _make(
        "knee_torque_ode",
        ins,
        (_rates("xdot", states, "state derivative"),),
        (x, hip, tau, p),
        (xdot,),
        "Leg with an ideal knee torque actuator and the extension stop, hip by prescribed acceleration "
        "(the PI benchmark).",
    )


def knee_functions(segments: int = 2) -> list[FunctionSpec]:
    """The knee functions: the leg with the MR damper across the knee, the hip by prescribed motion.

    The prescribed thigh acceleration alpha1 (input ``hip``) replaces the
    hip's equation of motion; the distal rows ``M_rr qdd_r = F_r + Q_r - M_r1
    alpha1`` are solved inside the function. The Jacobian uses the damper's
    z = 0-safe derivatives and ``M_rr dqdd_r/dx = d(F - M qdd)_r/dx``. Both
    functions share the acceleration placeholders ``qdd`` (substituted away).
    """
    qdd = [ca.SX.sym(name) for name in layout.leg_acceleration(segments).names]
    return [*_knee_mr_functions(segments, qdd), _knee_torque_function(segments, qdd)]


_WALK_TAGS = {"damper": "mr", "torque": "torque", "rotary": "rotary"}
"""The generated name of each knee actuator of the loaded leg: ``walk_<tag>_ode``."""

_WALK_KNEES = {
    "damper": (
        "the MR damper across the knee (Q1 = a F, Q2 = -a F)",
        ", then the damper state",
        "damper (DamperParams.names), knee mount (KneeMount.names)",
    ),
    "torque": (
        "an ideal knee torque actuator (tau_knee on the shank, its reaction on the thigh)",
        "",
        "damper (DamperParams.names), knee mount (KneeMount.names)",
    ),
    "rotary": (
        "the rotary MR knee (its brake torque tau_knee(phidot, i) on the shank, its reaction on the thigh; "
        "the coil L(i) di/dt = v - R i)",
        ", then the coil current",
        "damper (DamperParams.names, unused), knee mount (KneeMount.names), rotary knee (RotaryKneeParams.names)",
    ),
}
"""What each knee is, what its state adds, what its parameter vector holds after the leg, body and ground."""


def _walk_model_functions(actuator: str) -> list[FunctionSpec]:
    """``walk_<tag>_ode`` and ``walk_<tag>_outputs`` (and ``walk_<tag>_power`` for the damper and the rotary
    knee), and ``walk_<tag>_rates``, the ODE and the power in one function: the loaded leg with one knee
    actuator."""
    model = derive_walk(actuator)
    states = layout.walk_actuator_state(actuator)
    command_layout = layout.WALK_KNEE_TORQUE if actuator == "torque" else layout.DAMPER_VOLTAGE
    params = layout.walk_actuator_parameters(actuator)
    command_name = command_layout.names[0] if actuator == "torque" else "v"
    x, u, c, p = (
        _sym("x", states.size),
        _sym("u", layout.WALK_INPUT.size),
        _sym(command_name, 1),
        _sym("p", params.size),
    )
    qdd = [ca.SX.sym(str(a)) for a in model.qdd]
    translate = SXTranslator(
        {
            **_bind(model.state, x),
            **_bind(model.inputs, u),
            model.command: c[0],
            **_bind(model.params, p),
            **dict(zip(model.qdd, qdd)),
        }
    )
    acc = ca.solve(translate(model.mass_matrix), translate(model.forcing))
    rigid = [e for i in range(len(model.q)) for e in (x[2 * i + 1], acc[i])]
    xdot = ca.vertcat(*rigid, translate(model.damper_rates)) if model.damper_rates.rows else ca.vertcat(*rigid)
    outputs = translate(sp.Matrix([model.outputs[name] for name in layout.WALK_OUTPUTS.names]))
    outputs = ca.substitute(outputs, ca.vertcat(*qdd), acc)
    tag = _WALK_TAGS[actuator]
    what, state_extra, param_extra = _WALK_KNEES[actuator]
    ins = (
        _arg("x", states, "body and leg coordinates and rates, interleaved" + state_extra),
        _arg("u", layout.WALK_INPUT, "the wearer's hip torque and the external force on the body at the hip"),
        _arg(
            command_name,
            command_layout,
            "ideal knee actuator torque" if actuator == "torque" else "commanded coil voltage",
        ),
        _arg(
            "p",
            params,
            "walk parameters: 3-segment leg (LegParams.names), body and ground (WalkParams), " + param_extra,
        ),
    )
    xdot_arg = _rates("xdot", states, "state derivative")
    # the integrators' right-hand side (walk_<tag>_rates): xdot and the power terms in one function
    rates_out, rates_sx = [xdot_arg], [xdot]
    extra = []
    if actuator != "torque":
        power = translate(sp.Matrix([model.outputs["P"], model.outputs["P_alpha"]]))
        power_arg = _arg(
            "power",
            layout.Layout(f"{tag} power", tuple(layout.WALK_OUTPUTS.entry(n) for n in ("P", "P_alpha"))),
            "the knee's power terms, integrated for the passivity check",
        )
        extra.append(
            _make(
                f"walk_{tag}_power",
                (ins[0], ins[2], ins[3]),
                (power_arg,),
                (x, c, p),
                (power,),
                "Power into the damper F xdot and the alpha term (MODEL.md section 5), for quadratures."
                if actuator == "damper"
                else "Power into the rotary brake tau_knee phidot (dissipated) and 0 (no alpha term), for quadratures.",
            )
        )
        rates_out.append(power_arg)
        rates_sx.append(power)
    # their common subexpressions (the knee's torque, the solve's pivots) computed once by CasADi's cse: the same
    # operations on the same doubles as walk_<tag>_ode and walk_<tag>_power, so the same values to the bit
    # (tests/codegen/test_walk_rates.py)
    rates = _make(
        f"walk_{tag}_rates",
        ins,
        rates_out,
        (x, u, c, p),
        tuple(ca.cse(rates_sx)),
        f"walk_{tag}_ode's xdot"
        + ("" if actuator == "torque" else f" and walk_{tag}_power's power terms")
        + ", their common subexpressions computed once: the fixed-step integrators' right-hand side.",
    )
    return [
        _make(
            f"walk_{tag}_ode",
            ins,
            (xdot_arg,),
            (x, u, c, p),
            (xdot,),
            f"The loaded leg on the ground with {what}: qdd solves M(q) qdd = F (a compliant roll-over sole).",
        ),
        _make(
            f"walk_{tag}_outputs",
            ins,
            (_arg("y", layout.WALK_OUTPUTS, "walking outputs"),),
            (x, u, c, p),
            (outputs,),
            "Knee flexion and rate, the pylon's axial load (the load cell), the ground reaction, "
            "the sole's ends and its contact, knee actuator and energy terms.",
        ),
        *extra,
        rates,
    ]


def walk_functions() -> list[FunctionSpec]:
    """The loaded leg's functions (:mod:`prosthesis_sym.symbolic.walk`): MR and ideal knee, M and the rigid bias."""
    model = derive_walk("torque")
    rigid, params = layout.walk_torque_state(), layout.walk_parameters()
    x, p = _sym("x", rigid.size), _sym("p", params.size)
    q = _sym("q", layout.WALK_COORDINATES.size)
    mass = SXTranslator({**_bind(model.q, q), **_bind(model.params, p)})(model.mass_matrix)
    bias = SXTranslator({**_bind(model.state, x), **_bind(model.params, p)})(model.rigid_bias)
    nq = layout.WALK_COORDINATES.size
    param_arg = _arg("p", params, "walk parameters (as walk_mr_ode)")
    return [
        *_walk_model_functions("damper"),
        *_walk_model_functions("torque"),
        *_walk_model_functions("rotary"),
        _make(
            "walk_mass_matrix",
            (_arg("q", layout.WALK_COORDINATES, "body and leg coordinates"), param_arg),
            (Arg("M", (nq, nq), (), "mass matrix [kg, kg m, kg m^2 by entry]"),),
            (q, p),
            (mass,),
            "Mass matrix M(q) of the loaded leg's rigid bodies.",
        ),
        _make(
            "walk_bias",
            (_arg("x", rigid, "body and leg coordinates and rates, interleaved"), param_arg),
            (
                _arg(
                    "h",
                    layout.Layout(
                        "walk bias",
                        tuple(
                            layout.Entry(f"h_{e.name}", "N" if e.unit == "m" else "N m", f"bias force on {e.name}")
                            for e in layout.WALK_COORDINATES
                        ),
                    ),
                    "Coriolis, centrifugal and gravity forces",
                ),
            ),
            (x, p),
            (bias,),
            "Rigid-body bias h(q, qd): M qdd + h = 0 for the unforced, undamped bodies.",
        ),
    ]


def rotary_knee_functions() -> list[FunctionSpec]:
    """The rotary MR knee's functions: its torque ``(phidot, i, p)``, its coil ``(i, v, p)``, power and mass.

    The loaded leg takes the same torque as its knee torque ``tau_knee`` (same sign convention: extending the
    knee) with the coil current as one more state (``walk_rotary_*``).
    """
    model = derive_rotary_knee()
    sy = model.symbols
    params = layout.ROTARY_KNEE_PARAMETERS
    phidot, i, v, p = (
        _sym("phidot", layout.ROTARY_KNEE_RATE.size),
        _sym("i", layout.ROTARY_KNEE_CURRENT.size),
        _sym("v", layout.ROTARY_KNEE_VOLTAGE.size),
        _sym("p", params.size),
    )
    translate = SXTranslator({sy.rate: phidot[0], sy.current: i[0], sy.voltage: v[0], **_bind(sy.params, p)})
    rate_arg = _arg("phidot", layout.ROTARY_KNEE_RATE, "knee flexion rate")
    current_arg = _arg("i", layout.ROTARY_KNEE_CURRENT, "coil current")
    param_arg = _arg("p", params, "rotary knee parameters, in the order of RotaryKneeParams.names")
    return [
        _make(
            "rotary_knee_torque",
            (rate_arg, current_arg, param_arg),
            (_arg("tau_knee", layout.ROTARY_KNEE_TORQUE, "brake torque extending the knee"),),
            (phidot, i, p),
            (translate(model.knee_torque),),
            "Multi-plate MR brake: the Bingham shear stress (smooth yield, viscous) integrated over the plates, "
            "plus the seals' friction.",
        ),
        _make(
            "rotary_knee_coil",
            (current_arg, _arg("v", layout.ROTARY_KNEE_VOLTAGE, "voltage across the coil"), param_arg),
            (_rates("didt", layout.ROTARY_KNEE_CURRENT, "coil current derivative"),),
            (i, v, p),
            (translate(model.current_rate),),
            "Coil: L(i) di/dt = v - R i, L(i) the differential inductance of the saturating magnetic circuit.",
        ),
        _make(
            "rotary_knee_power",
            (current_arg, param_arg),
            (_arg("P_coil", layout.ROTARY_KNEE_POWER, "coil power"),),
            (i, p),
            (translate(model.coil_power),),
            "Power dissipated in the coil, R i^2.",
        ),
        _make(
            "rotary_knee_mass",
            (param_arg,),
            (_arg("mass", layout.ROTARY_KNEE_MASS, "mass estimate"),),
            (p,),
            (translate(model.mass),),
            "Mass estimate of the brake: plates, hub, housing, fluid and copper.",
        ),
    ]


FUNCTION_GROUPS: dict[str, Callable[[], list[FunctionSpec]]] = {
    "leg": leg_functions,
    "damper": damper_functions,
    "knee": knee_functions,
    "walk": walk_functions,
    "rotary_knee": rotary_knee_functions,
}


def all_functions(segments: int = 2) -> list[FunctionSpec]:
    """Every generated function, in the order of the manifest and the C file."""
    return [
        *leg_functions(segments),
        *damper_functions(),
        *knee_functions(segments),
        *walk_functions(),
        *rotary_knee_functions(),
    ]
