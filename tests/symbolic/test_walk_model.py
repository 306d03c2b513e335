"""The loaded leg's derivation, checked: mass matrix, energy, two rigid-body libraries, SymPy.

- The mass matrix is symmetric (symbolically) and positive definite (at plausible states, certified against the
  rounding of M itself).
- Energy: the power balance ``d(T + V)/dt = Q_nc . qd`` holds identically (SymPy), and with no contact, damping
  or torque an integration conserves ``T + V`` to within what the integrator's tolerance allows.
- The mass matrix and the bias forces are Pinocchio's and MuJoCo's for the same planar floating chain.
- Every generated walking function equals the SymPy model at 30 digits, to a few units of roundoff times the
  point's conditioning (:mod:`tests.roundoff`).
- The contact, the load cell, the damper's power and the ideal knee torque do what the docstrings say.

Tolerances are never a fixed number: each is a bound from the unit roundoff ``u = 2**-53`` and a conditioning
(:func:`tests.roundoff.running_error`, the running error bound of the expression the generated code evaluates) or
from the integrator's tolerance; each test's docstring states its formula. Random points come from fixed seeds.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import mpmath
import numpy as np
import pytest
import sympy as sp

from prosthesis_sym.model import layout
from prosthesis_sym.parameters import rotary_knee_preset, walking_subject
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.runtime.functions import load_function, manifest
from prosthesis_sym.symbolic.walk import ROLLOVER_SMOOTHING, derive_walk

from ..roundoff import UNIT_ROUNDOFF as U
from ..roundoff import running_error, solve_error

pytestmark = pytest.mark.slow  # about 14 s of one core, 8 s of it SymPy deriving the two models once

PARAMS = layout.walk_parameters()
OUT = layout.WALK_OUTPUTS
NQ = layout.WALK_COORDINATES.size
BACKENDS = ("serialized", "compiled") if find_compiler() else ("serialized",)
SUBJECTS = ((1.77, 80.0), (1.55, 52.0), (1.95, 118.0))
"""(height [m], body mass [kg]): the paper's subject, a small light one and a tall heavy one."""
ULPS = 4
"""A few units of roundoff: the slack on a first-order bound (a worst case; measured at most 0.54 of it)."""


def walk_vector(height: float = 1.77, body_mass: float = 80.0, **overrides: float) -> np.ndarray:
    """``p`` of the walking functions for a subject, with entries of :func:`~layout.walk_parameters` replaced."""
    p = np.array(walking_subject(height, body_mass).walk_vector())
    for name, value in overrides.items():
        p[PARAMS.index(name)] = value
    return p


def named(p: np.ndarray) -> dict[str, float]:
    return dict(zip(PARAMS.names, (float(v) for v in p)))


def sole_point(v: dict[str, float], abscissa: float) -> tuple[float, float]:
    """The sole's point at ``abscissa`` [m] ahead of the ankle, ``(forward, up)`` in the foot's frame: the arc's
    height there from the circle's equation (not from the model)."""
    radius, x0 = v["rollover_radius"], v["rollover_x"]
    return abscissa, v["sole_y"] + radius - np.sqrt(radius**2 - (abscissa - x0) ** 2)


def point_height(p: np.ndarray, x: np.ndarray, point: str) -> np.ndarray:
    """Height [m] of the sole's heel or ball end from the module docstring's geometry (not from the model)."""
    v = named(p)
    x = np.atleast_2d(x)
    ankle = x[:, 2] - v["l1"] * np.cos(x[:, 4]) - v["l2"] * np.cos(x[:, 6])
    fx, fy = sole_point(v, v[f"{point}_x"])
    return ankle + fx * np.sin(x[:, 8]) + fy * np.cos(x[:, 8])


def lowest_sole_height(p: np.ndarray, x: np.ndarray, samples: int = 20001) -> np.ndarray:
    """Height [m] of the sole's lowest point: the minimum over ``samples`` points of the arc from heel to ball,
    evenly spaced in abscissa, by brute force (not the model's clamped angle)."""
    v = named(p)
    x = np.atleast_2d(x)
    ankle = x[:, 2] - v["l1"] * np.cos(x[:, 4]) - v["l2"] * np.cos(x[:, 6])
    fx, fy = sole_point(v, np.linspace(v["heel_x"], v["ball_x"], samples))
    return ankle + np.min(np.outer(np.sin(x[:, 8]), fx) + np.outer(np.cos(x[:, 8]), fy), axis=1)


def plausible_states(rng: np.random.Generator, count: int, p: np.ndarray, ground: str = "stance") -> np.ndarray:
    """Rigid states ``(hip_x, hip_vx, ..., theta3, omega3)`` within the ranges of gait and somewhat beyond.

    Thigh -0.6 to 0.9 rad, knee flexion -0.05 (on the stop) to 1.2 rad, ankle -0.4 to 0.4 rad; hip speeds to
    2 m/s, segment rates to 8 rad/s. ``ground``: "stance" puts the sole's lowest point within 2 cm of the
    ground (in it or above it, so that the contact works); "air" puts the hip 1 m high.
    """
    th1 = rng.uniform(-0.6, 0.9, count)
    th2 = th1 - rng.uniform(-0.05, 1.2, count)
    th3 = th2 + rng.uniform(-0.4, 0.4, count)
    x = np.column_stack(
        [
            rng.uniform(-1, 1, count),
            rng.uniform(-2, 2, count),
            np.zeros(count),
            rng.uniform(-1, 1, count),
            th1,
            rng.uniform(-8, 8, count),
            th2,
            rng.uniform(-8, 8, count),
            th3,
            rng.uniform(-8, 8, count),
        ]
    )
    x[:, 2] = -lowest_sole_height(p, x) + (rng.uniform(-0.02, 0.02, count) if ground == "stance" else 1.0)
    return x


@cache
def model(actuator: str = "torque"):
    return derive_walk(actuator)


@cache
def function(name: str, backend: str) -> ca.Function:
    return load_function(name, backend)


def symbol_values(m, x: np.ndarray, p: np.ndarray, u=None, command=None) -> dict[sp.Symbol, np.ndarray]:
    """Arrays of the model's symbols at N points (x: N rows of the state; p: one vector or N rows)."""
    x = np.atleast_2d(x)
    count = len(x)
    p = np.broadcast_to(p, (count, len(m.params)))
    values = {s: x[:, i] for i, s in enumerate(m.state[: x.shape[1]])}
    values.update({s: p[:, i] for i, s in enumerate(m.params)})
    if u is not None:
        values.update({s: np.broadcast_to(u, (count, 3))[:, i] for i, s in enumerate(m.inputs)})
        values[m.command] = np.broadcast_to(command, (count,))
    return values


def rigid_errors(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``E`` of ``walk_mass_matrix`` (N, 5, 5) and of ``walk_bias`` (N, 5) at the points (tests.roundoff)."""
    m = model("torque")
    values = symbol_values(m, x, p)
    mass = running_error(list(m.mass_matrix), values)
    bias = running_error(list(m.rigid_bias), values)
    return (np.stack([e for _, e in mass], axis=1).reshape(-1, NQ, NQ), np.stack([e for _, e in bias], axis=1))


# --------------------------------------------------------------------------- 1. the mass matrix


def docstring_points(m) -> dict[str, sp.Matrix]:
    """The named points of the module docstring of :mod:`prosthesis_sym.symbolic.walk`, written here from it."""
    p = {s.name: s for s in m.params}
    hip_x, hip_y, th1, th2, th3 = m.q

    def down(angle):
        return sp.Matrix([sp.sin(angle), -sp.cos(angle)])

    hip = sp.Matrix([hip_x, hip_y])
    knee = hip + p["l1"] * down(th1)
    ankle = knee + p["l2"] * down(th2)
    forward, up = sp.Matrix([sp.cos(th3), sp.sin(th3)]), sp.Matrix([-sp.sin(th3), sp.cos(th3)])
    points = {"hip": hip, "thigh_com": hip + p["r1"] * down(th1), "shank_com": knee + p["r2"] * down(th2)}
    points["foot_com"] = ankle + p["foot_com_x"] * forward + p["foot_com_y"] * up
    radius, x0 = p["rollover_radius"], p["rollover_x"]
    centre = ankle + x0 * forward + (p["sole_y"] + radius) * up
    points["centre"] = centre
    for name in ("heel", "ball"):  # the arc's ends: the circle's height at their abscissa
        x = p[f"{name}_x"]
        points[name] = ankle + x * forward + (p["sole_y"] + radius - sp.sqrt(radius**2 - (x - x0) ** 2)) * up
    # the lowest point of the circle is straight below its centre; clamped to the arc, smoothly
    heel, ball = sp.asin((x0 - p["heel_x"]) / radius), sp.asin((x0 - p["ball_x"]) / radius)
    eps = sp.Float(ROLLOVER_SMOOTHING)

    def ramp(u):
        return (u + sp.sqrt(u**2 + eps**2)) / 2

    angle = ball + ramp(th3 - ball) - ramp(th3 - heel)
    points["contact"] = centre - radius * sp.sin(angle) * forward - radius * sp.cos(angle) * up
    return points


def test_mass_matrix_is_symmetric_and_the_hessian_of_the_docstrings_kinetic_energy():
    """M = M^T entry by entry, and M is the Hessian in qd of ``T = m0 |v_hip|^2 / 2 + sum (m_k |v_k|^2 +
    I_k omega_k^2) / 2`` written here from the docstring (body mass ``m0 = body_mass - m1 - m2 - m3`` at the hip,
    which does not rotate), after expanding the model's ``cos(a - b)`` forms and ``sin^2 = 1 - cos^2``."""
    m = model("torque")
    assert m.mass_matrix.is_symmetric()
    assert (m.mass_matrix - m.mass_matrix.T).applyfunc(sp.expand) == sp.zeros(NQ, NQ)
    p = {s.name: s for s in m.params}
    points, qd = docstring_points(m), sp.Matrix(m.qd)
    masses = {
        "hip": p["body_mass"] - p["m1"] - p["m2"] - p["m3"],
        "thigh_com": p["m1"],
        "shank_com": p["m2"],
        "foot_com": p["m3"],
    }
    velocities = {name: points[name].jacobian(sp.Matrix(m.q)) * qd for name in masses}
    kinetic = sum((mass * velocities[name].dot(velocities[name]) / 2 for name, mass in masses.items()), sp.Integer(0))
    kinetic += sum((p[f"I{k}"] * m.qd[k + 1] ** 2 / 2 for k in (1, 2, 3)), sp.Integer(0))
    pythagoras = {sp.sin(angle) ** 2: 1 - sp.cos(angle) ** 2 for angle in m.q[2:]}

    def reduced(e):
        return sp.expand(sp.expand(sp.expand_trig(e)).subs(pythagoras))

    assert (sp.hessian(kinetic, m.qd) - m.mass_matrix).applyfunc(reduced) == sp.zeros(NQ, NQ)


def test_mass_matrix_is_positive_definite_at_plausible_states():
    """At every point ``lambda_min(M) > u (||E_M||_F + n ||M||_2)``: by Weyl's inequality no matrix within the
    rounding of M (|dM| <= u E_M, :func:`rigid_errors`) or of the eigenvalue solver (n u ||M||) is singular, so the
    exact M there is positive definite, not only the computed one; Cholesky succeeds too."""
    rng = np.random.default_rng(21)
    for height, mass in SUBJECTS:
        p = walk_vector(height, mass)
        x = plausible_states(rng, 200, p)
        # beyond gait: any angles, the property holds everywhere
        x[:40, 4:10:2] = rng.uniform(-np.pi, np.pi, (40, 3))
        errors, _ = rigid_errors(x, p)
        for backend in BACKENDS:
            f = function("walk_mass_matrix", backend)
            for xk, ek in zip(x, errors):
                mk = np.array(f(xk[0::2], p))
                assert np.array_equal(mk, mk.T)
                np.linalg.cholesky(mk)
                eig = np.linalg.eigvalsh(mk)
                assert eig[0] > U * (np.linalg.norm(ek) + NQ * eig[-1]), (xk, eig)


# --------------------------------------------------------------------------- 2. energy


def _contact_power(m, qd: sp.Matrix) -> sp.Expr:
    """F . v at the sole's contact, from the module docstring's contact law (written here, not taken from the
    model): v the foot's material point there, ``v_C + omega3 x (P - C)`` (C the arc's centre, fixed in the foot)."""
    p = {s.name: s for s in m.params}
    points = docstring_points(m)
    point, centre = points["contact"], points["centre"]
    arm = point - centre
    v = centre.jacobian(sp.Matrix(m.q)) * qd + m.qd[4] * sp.Matrix([-arm[1], arm[0]])
    below = -point[1]
    depth = (below + sp.sqrt(below**2 + p["contact_smoothing"] ** 2)) / 2  # s(-y), the smooth positive part
    normal = p["contact_stiffness"] * depth**3 * (1 - p["contact_damping"] * v[1])
    return normal * v[1] - p["friction_coefficient"] * normal * sp.tanh(v[0] / p["friction_speed"]) * v[0]


def test_power_balance_holds_identically():
    """``d(T + V)/dt - qd . (M qdd - forcing) = P_nc`` for all q, qd, qdd (SymPy, exact), with everything on.

    ``P_nc`` is written here from the docstring: the hip torque and the force at the hip, the knee torque
    (``tau_knee (omega2 - omega1)``), the knee friction and the ankle damping (``-2 D``), the stop's damping
    (``-c_s s'(p) phidot^2``) and the contact (``F . v`` at the sole's contact point, v the foot's material point's
    velocity there). ``V`` is the output (gravity, the ankle
    spring, the stop). The contact's cubes and tanh are replaced by symbols before expanding (they enter both
    sides as the same factors; expanding them costs 10 s), and what is left, the derivative of the stop's
    ``asinh`` closed form over the stop's force, cancels over a common denominator (``eps > 0``).
    """
    m = model("torque")
    p = {s.name: s for s in m.params}
    q, qd, qdd = m.q, sp.Matrix(m.qd), sp.Matrix(m.qdd)
    energy = m.outputs["T"] + m.outputs["V"]
    energy_rate = sum(
        (sp.diff(energy, a) * b + sp.diff(energy, b) * c for a, b, c in zip(q, m.qd, m.qdd)), sp.Integer(0)
    )
    tau_hip, force_x, force_y = m.inputs
    w1, w2, w3 = m.qd[2:]
    flexion_rate = w1 - w2
    stop = sp.Symbol("penetration", real=True)
    positive_part = (stop + sp.sqrt(stop**2 + p["stop_smoothing"] ** 2)) / 2
    slope = sp.diff(positive_part, stop).subs(stop, p["stop_angle"] - (q[2] - q[3]))
    nonconservative = (
        force_x * m.qd[0]
        + force_y * m.qd[1]
        + tau_hip * w1
        + m.command * (w2 - w1)
        - p["knee_friction"] * flexion_rate**2
        - p["ankle_damping"] * (w3 - w2) ** 2
        - p["stop_damping"] * slope * flexion_rate**2
        + _contact_power(m, qd)
    )
    balance = energy_rate - (qd.T * (m.mass_matrix * qdd - m.forcing))[0, 0] - nonconservative
    opaque = {a for a in balance.atoms(sp.Pow) if a.exp == 3} | balance.atoms(sp.tanh)
    # the model and this test write the contact's depth and slip in different forms: one symbol per value
    dummies: dict[sp.Expr, sp.Dummy] = {}
    for a in opaque:
        dummies.setdefault(sp.expand(a.func(*(sp.expand(arg) for arg in a.args))), sp.Dummy())
    assert len(dummies) == 2  # the sole's contact: depth**3 and tanh, one of each in the model and here
    rest = sp.expand(
        balance.xreplace({a: dummies[sp.expand(a.func(*(sp.expand(arg) for arg in a.args)))] for a in opaque})
    )
    assert sp.cancel(rest) == 0


def _energy_in_flight(rtol: float, states: np.ndarray, p: np.ndarray, duration: float = 1.0):
    """Integrate walk_torque_ode with no input (CVODES on the serialized SX function); return, per state, the
    largest change of T + V and the bound ``max_t sum_i |dE/dx_i| (rtol |x_i| + atol)``."""
    ode, outputs = function("walk_torque_ode", "serialized"), function("walk_torque_outputs", "serialized")
    x = ca.SX.sym("x", 2 * NQ)
    none, no_torque = ca.DM.zeros(3), ca.DM.zeros(1)
    y = outputs(x, none, no_torque, p)
    energy = y[OUT.index("T")] + y[OUT.index("V")]
    evaluate = ca.Function("energy", [x], [energy, ca.jacobian(energy, x)])
    atol = rtol / 10
    grid = np.linspace(0.0, duration, 41)[1:]
    flow = ca.integrator(
        "flight",
        "cvodes",
        {"x": x, "ode": ode(x, none, no_torque, p)},
        0.0,
        grid,
        {"reltol": rtol, "abstol": atol, "max_num_steps": 100000},
    )
    results = []
    for x0 in states:
        path = np.column_stack([x0, np.array(flow(x0=x0)["xf"])])
        e, grad = zip(*(evaluate(path[:, j]) for j in range(path.shape[1])))
        e = np.array([float(v) for v in e])
        bound = max(float(np.abs(np.array(g)).ravel() @ (rtol * np.abs(path[:, j]) + atol)) for j, g in enumerate(grad))
        y = np.array([np.array(outputs(path[:, j], none, no_torque, p)).ravel() for j in range(path.shape[1])])
        results.append(
            {
                "drift": float(np.max(np.abs(e - e[0]))),
                "bound": bound,
                "lowest": float(np.min(lowest_sole_height(p, path.T))),
                "stop": float(np.max(np.abs(y[:, OUT.index("tau_stop")]))),
            }
        )
    return results


def test_energy_is_conserved_in_flight_without_contact_damping_or_torques():
    """T + V (outputs T and V: kinetic; gravity, ankle spring, stop) is constant over 1 s from random states with
    no inputs, no knee friction, ankle or stop damping, the foot more than 1 m above the ground throughout
    (contact below 1e-20 N); one of them drives the knee into its extension stop.

    Tolerance, from CVODES's: it keeps each step's local error within ``rtol |x_i| + atol`` (weighted RMS norm
    <= 1), so a state error moves the energy by ``sum_i |dE/dx_i| (rtol |x_i| + atol)`` per unit of local error;
    the global error over the run is a modest multiple K of the local one. K = 10 (measured 1.5 to 3.3 at rtol
    1e-11: drifts of 2e-7 to 4e-7 J on 8e3 J). That the drift is the integrator's and not the model's is shown
    by its proportionality to the tolerance: a thousandfold looser tolerance drifts at least 30 times more
    (measured 210 to 350), where a non-conservative model would drift the same at any tolerance (a knee friction
    of 1e-4 N m s/rad drifts 2e-3 to 4e-3 J, 1500 to 3000 times the tolerance).
    """
    rng = np.random.default_rng(2021)
    p = walk_vector(knee_friction=0.0, ankle_damping=0.0, stop_damping=0.0)
    states = plausible_states(rng, 3, p, ground="air")
    states[:, 2] = 10.0  # free fall for 1 s drops it 5 m at most
    states[-1, 6], states[-1, 7] = states[-1, 4], states[-1, 5] + 6.0  # the knee straight, extending into the stop
    precise = _energy_in_flight(1e-11, states, p)
    for run in precise:
        assert run["lowest"] > 1.0  # contact below 1e-20 N throughout
        assert run["drift"] <= 10 * run["bound"], run
    assert precise[-1]["stop"] > 10.0  # N m: the stop's spring did work
    loose = _energy_in_flight(1e-8, states[:1], p)
    assert loose[0]["drift"] >= 30 * precise[0]["drift"]


# --------------------------------------------------------------------------- 3. two rigid-body libraries

TO_ABSOLUTE = np.array([[-1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 1, 1, 0], [0, 0, 1, 1, 1]], float)
"""T of ``q = T r + c`` from the libraries' joint coordinates r to this toolkit's q (``c = 0``).

The libraries' chains live in their x-z plane with revolute joints about y (as :mod:`benchmarks.peers`): a
rotation by ``a`` about y carries the hanging ``(0, 0, -r)`` to ``(-r sin a, 0, -r cos a)``, so their x is this
toolkit's backward (``hip_x = -r_x``, ``hip_y = r_z``) and the same angle turns a segment the same way: the
thigh's joint angle is theta1, the knee's theta2 - theta1, the ankle's theta3 - theta2 (a point ``(a, b)`` in
the foot's (forward, up) frame is ``(-a, 0, b)`` in the library's foot frame). At r = 0 both are the straight
hanging leg with the sole level: c = 0.
"""
FROM_ABSOLUTE = np.linalg.inv(TO_ABSOLUTE)


def to_absolute(mass_r: np.ndarray, bias_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A library's ``M_r``, ``h_r`` in this toolkit's coordinates.

    With ``q = T r + c`` (T constant): ``qd = T rd``, ``qdd = T rdd``. The kinetic energy is the same number,
    ``rd^T M_r rd = qd^T M_q qd = rd^T T^T M_q T rd`` for every rd, so ``M_r = T^T M_q T`` and
    ``M_q = T^-T M_r T^-1``. Generalized forces do the same virtual power, ``Q_r . rd = Q_q . qd``, so
    ``Q_r = T^T Q_q``; then ``M_r rdd + h_r = Q_r`` reads ``T^T M_q qdd + h_r = T^T Q_q``, i.e.
    ``M_q qdd + T^-T h_r = Q_q``: ``h_q = T^-T h_r``. The state goes the other way: ``r = T^-1 (q - c)``,
    ``rd = T^-1 qd``.
    """
    return FROM_ABSOLUTE.T @ mass_r @ FROM_ABSOLUTE, FROM_ABSOLUTE.T @ bias_r


def _segments(p: np.ndarray) -> dict[str, float]:
    """The chain's numbers: the leg's through :func:`benchmarks.peers.split_parameters`, the body's by name."""
    peers = pytest.importorskip("benchmarks.peers")
    leg_size = layout.leg_parameters(layout.WALK_LEG_SEGMENTS).size
    leg = peers.split_parameters(p[:leg_size], layout.WALK_LEG_SEGMENTS)
    v = named(p)
    return {
        "body": v["body_mass"] - float(np.sum(leg["m"])),
        "m": leg["m"],
        "l": leg["l"],
        "r": leg["r"],
        "I": leg["I"],
        "g": leg["g"],
        "foot_com": (-v["foot_com_x"], v["foot_com_y"]),
    }


def pinocchio_chain(p: np.ndarray):
    """``(M_r, h_r)`` of the chain in Pinocchio at ``(r, rd)``: prismatic x and z joints (the body's mass on the
    second, the first massless), then revolute joints about y at the hip, knee and ankle with the segments' CoMs
    and inertias, as :func:`benchmarks.peers.pinocchio_leg` builds the swing leg."""
    pin = pytest.importorskip("pinocchio")
    s = _segments(p)
    chain = pin.Model()
    slide = chain.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "hip_x")
    parent = chain.addJoint(slide, pin.JointModelPZ(), pin.SE3.Identity(), "hip_y")
    chain.appendBodyToJoint(parent, pin.Inertia(s["body"], np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity())
    coms = [
        np.array([0.0, 0.0, -s["r"][0]]),
        np.array([0.0, 0.0, -s["r"][1]]),
        np.array([s["foot_com"][0], 0.0, s["foot_com"][1]]),
    ]
    for i, name in enumerate(("hip", "knee", "ankle")):
        offset = np.zeros(3) if i == 0 else np.array([0.0, 0.0, -s["l"][i - 1]])
        parent = chain.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), offset), name)
        chain.appendBodyToJoint(
            parent, pin.Inertia(float(s["m"][i]), coms[i], np.eye(3) * s["I"][i]), pin.SE3.Identity()
        )
    chain.gravity.linear = np.array([0.0, 0.0, -s["g"]])
    data = chain.createData()

    def evaluate(r, rd):
        return np.array(pin.crba(chain, data, r)), np.array(pin.nonLinearEffects(chain, data, r, rd))

    return evaluate


def mujoco_chain(p: np.ndarray):
    """``(M_r, h_r)`` of the chain in MuJoCo (``mj_fullM`` and ``qfrc_bias`` after ``mj_forward``): one body with
    two slide joints carries the body's mass (MuJoCo refuses a massless moving body; its rotational inertia, which
    no slide moves, is 1), then hinges about y as :func:`benchmarks.peers.mjcf`, contacts off."""
    mujoco = pytest.importorskip("mujoco")
    s = _segments(p)

    def num(v) -> str:
        return repr(float(v))  # shortest round-trip text: MJCF gets the same doubles

    coms = [f"0 0 {num(-s['r'][0])}", f"0 0 {num(-s['r'][1])}", f"{num(s['foot_com'][0])} 0 {num(s['foot_com'][1])}"]
    body = ""
    for i, name in reversed(list(enumerate(("hip", "knee", "ankle")))):
        pos = "0 0 0" if i == 0 else f"0 0 {num(-s['l'][i - 1])}"
        inertia = " ".join([num(s["I"][i])] * 3)
        body = (
            f'<body name="{name}" pos="{pos}"><joint name="{name}" type="hinge" axis="0 1 0"/>'
            f'<inertial pos="{coms[i]}" mass="{num(s["m"][i])}" diaginertia="{inertia}"/>{body}</body>'
        )
    xml = (
        f'<mujoco><option gravity="0 0 {num(-s["g"])}"><flag contact="disable"/></option><worldbody>'
        f'<body name="pelvis"><joint name="hip_x" type="slide" axis="1 0 0"/>'
        f'<joint name="hip_y" type="slide" axis="0 0 1"/>'
        f'<inertial pos="0 0 0" mass="{num(s["body"])}" diaginertia="1 1 1"/>{body}</body>'
        f"</worldbody></mujoco>"
    )
    chain = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(chain)

    def evaluate(r, rd):
        data.qpos[:], data.qvel[:] = r, rd
        mujoco.mj_forward(chain, data)
        mass = np.zeros((NQ, NQ))
        mujoco.mj_fullM(chain, data, mass)
        return mass, data.qfrc_bias.copy()

    return evaluate


PEERS = {"pinocchio": pinocchio_chain, "mujoco": mujoco_chain}


PEER_ULPS = 16
"""Roundings per entry on either side of the peer comparison, each at most u times the scale (the libraries
compose rotations and spatial transforms through three joints: tens of operations; measured at most 1.8)."""


def library_scale(p: np.ndarray, rd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Magnitudes the libraries' recursions carry, in their coordinates: ``(S_M, S_h)`` [kg, kg m, kg m^2; N, N m].

    Every lever is taken as the leg's length L (hip to the farthest contact point), every acceleration as
    ``a = g + L (sum |rd_rot|)^2`` (gravity and the centripetal acceleration of a point L from the hip, the
    farthest segment turning at most at the sum of the joint rates):

        S_M[i, j] = sum over bodies k moved by joints i and j of m_k lever_i lever_j (+ I_k for two hinges),
        S_h[i]    = sum over bodies k moved by joint i of m_k lever_i a,

    with ``lever = 1`` for a slide, L for a hinge. This is where MuJoCo's rounding lives: it holds every body's
    inertia at the tree's centre of mass (about the hip), so the foot's 0.05 kg m^2 about the ankle is the
    difference of terms ~ m3 L^2 ~ 1 kg m^2 (Pinocchio, in joint frames, stays well inside it).
    """
    s, v = _segments(p), named(p)
    reach = max(np.hypot(*sole_point(v, v[f"{end}_x"])) for end in ("heel", "ball", "rollover"))
    length = float(s["l"][0] + s["l"][1] + reach)
    masses, inertias = [s["body"], *s["m"]], [0.0, *s["I"]]
    moved = [range(4), range(4), range(1, 4), range(2, 4), range(3, 4)]  # bodies each joint moves
    lever = [1.0, 1.0, length, length, length]
    hinge = [False, False, True, True, True]
    mass = np.array(
        [
            [
                sum(
                    masses[k] * lever[i] * lever[j] + (inertias[k] if hinge[i] and hinge[j] else 0.0)
                    for k in set(moved[i]) & set(moved[j])
                )
                for j in range(NQ)
            ]
            for i in range(NQ)
        ]
    )
    acceleration = s["g"] + length * float(np.sum(np.abs(rd[2:]))) ** 2
    bias = np.array([sum(masses[k] for k in moved[i]) * lever[i] * acceleration for i in range(NQ)])
    return mass, bias


@pytest.mark.parametrize("peer", sorted(PEERS))
def test_mass_matrix_and_bias_equal_a_rigid_body_library(peer):
    """walk_mass_matrix and walk_bias equal the library's ``T^-T M_r T^-1`` and ``T^-T h_r`` (:func:`to_absolute`).

    Tolerance, entry by entry::

        |M_q - M_lib| <= PEER_ULPS u (E_M + |T^-T| S_M |T^-1|),    |h_q - h_lib| <= PEER_ULPS u (E_h + |T^-T| S_h)

    ``E`` is the running error bound of the generated expression (:func:`rigid_errors`: the toolkit's side, with
    its cancellations); ``S`` the magnitudes the library's recursions carry (:func:`library_scale`: its side),
    carried through the change of coordinates, which adds and subtracts its entries. Relative to each entry's
    own scale ``sqrt(M_ii M_jj)`` that is ~1e-14 (measured: 1e-15 Pinocchio, 1e-14 MuJoCo), far inside the
    issue's 1e-10.
    """
    rng = np.random.default_rng(16)
    absolute = np.abs(FROM_ABSOLUTE)
    for height, mass in SUBJECTS:
        p = walk_vector(height, mass)
        library = PEERS[peer](p)
        x = plausible_states(rng, 20, p)
        mass_errors, bias_errors = rigid_errors(x, p)
        for xk, em, eh in zip(x, mass_errors, bias_errors):
            r, rd = FROM_ABSOLUTE @ xk[0::2], FROM_ABSOLUTE @ xk[1::2]
            expected_mass, expected_bias = to_absolute(*library(r, rd))
            scale_mass, scale_bias = library_scale(p, rd)
            mass_tolerance = PEER_ULPS * U * (em + absolute.T @ scale_mass @ absolute)
            bias_tolerance = PEER_ULPS * U * (eh + absolute.T @ scale_bias)
            for backend in BACKENDS:
                got_mass = np.array(function("walk_mass_matrix", backend)(xk[0::2], p))
                got_bias = np.array(function("walk_bias", backend)(xk, p)).ravel()
                assert np.all(np.abs(got_mass - expected_mass) <= mass_tolerance), (peer, backend, xk)
                assert np.all(np.abs(got_bias - expected_bias) <= bias_tolerance), (peer, backend, xk)


# --------------------------------------------------------------------------- 4. generated functions and SymPy


@cache
def _mp_model(actuator: str):
    """The SymPy model as one mpmath function of ``(state, inputs, command, params, qdd)``: the entries of M, the
    forcing, the rigid bias, the damper rates (none of which depends on qdd) and the outputs (the axial load
    does)."""
    m = model(actuator)
    exprs = [*m.mass_matrix, *m.forcing, *m.rigid_bias, *m.damper_rates, *(m.outputs[n] for n in OUT.names)]
    return sp.lambdify([*m.state, *m.inputs, m.command, *m.params, *m.qdd], exprs, "mpmath", cse=True)


DIGITS = 30


@cache
def _reference_points(actuator: str):
    """Random points and, at each, the 30-digit values and running error bounds ``E`` of what the generated
    functions compute: ``M``, ``h``, ``xdot`` and the outputs (whose axial load carries the solved ``qdd``'s E).

    Returns
    -------
    dict
        ``x, u, command, p`` (N rows each) and, per quantity, ``(value, E)`` arrays.
    """
    rng = np.random.default_rng({"damper": 24, "torque": 7, "rotary": 11}[actuator])
    m = model(actuator)
    count = 16
    p = np.array([walk_vector(*SUBJECTS[k % len(SUBJECTS)]) for k in range(count)])
    if actuator == "rotary":  # the brake's parameters: the preset's, each scaled by 0.8 to 1.25
        brake = np.array(rotary_knee_preset().vector())
        p = np.column_stack([p, brake * np.exp(rng.uniform(np.log(0.8), np.log(1.25), (count, brake.size)))])
    x = np.vstack([plausible_states(rng, 1, p[k], "stance" if k % 4 else "air") for k in range(count)])
    if actuator == "damper":  # the damper's state: y near the piston, z away from 0 (|z|**(n-1)), u in range
        piston = p[:, PARAMS.index("x_mid")] + p[:, PARAMS.index("moment_arm")] * (x[:, 6] - x[:, 4])
        sign = rng.choice([-1.0, 1.0], count)
        x = np.column_stack(
            [
                x,
                piston + rng.uniform(-2e-3, 2e-3, count),
                sign * rng.uniform(1e-5, 2e-3, count),
                rng.uniform(0.0, 2.25, count),
            ]
        )
        command = rng.uniform(0.0, 2.25, count)
    elif actuator == "rotary":  # the coil current through its linear range into the housing's saturation
        x = np.column_stack([x, rng.uniform(0.0, 6.0, count)])
        command = rng.uniform(0.0, 24.0, count)
    else:
        command = rng.uniform(-60.0, 60.0, count)
    u = np.column_stack([rng.uniform(-80, 80, count), rng.uniform(-300, 300, count), rng.uniform(-300, 900, count)])
    evaluate = _mp_model(actuator)
    sizes = {"mass": NQ * NQ, "forcing": NQ, "bias": NQ, "rates": len(m.damper_rates), "outputs": OUT.size}
    exact = {key: [] for key in (*sizes, "qdd")}
    with mpmath.workdps(DIGITS):
        for k in range(count):
            args = [mpmath.mpf(float(v)) for v in (*x[k], *u[k], command[k], *p[k])]
            first = evaluate(*args, *[mpmath.mpf(0)] * NQ)
            mass = mpmath.matrix(NQ, NQ)
            for i in range(NQ * NQ):
                mass[i // NQ, i % NQ] = first[i]
            qdd = mpmath.lu_solve(mass, mpmath.matrix(first[NQ * NQ : NQ * NQ + NQ]))
            values, start = evaluate(*args, *qdd), 0
            for key, size in sizes.items():
                exact[key].append(np.array([float(v) for v in values[start : start + size]]))
                start += size
            exact["qdd"].append(np.array([float(a) for a in qdd]))
    exact = {key: np.array(v).reshape(count, -1) for key, v in exact.items()}
    exact["mass"] = exact["mass"].reshape(count, NQ, NQ)
    assert np.max(exact["outputs"][:, OUT.index("grf_y")]) > 100.0  # N: the contact is exercised
    values = symbol_values(m, x, p, u, command)
    bound = {
        key: np.column_stack([e for _, e in running_error(list(exprs), values)] or [np.zeros((count, 0))])
        for key, exprs in (
            ("mass", m.mass_matrix),
            ("forcing", m.forcing),
            ("bias", m.rigid_bias),
            ("rates", m.damper_rates),
        )
    }  # (the torque model has no damper rates)
    qdd_error = np.array(
        [
            solve_error(exact["mass"][k], bound["mass"][k].reshape(NQ, NQ), bound["forcing"][k], exact["qdd"][k])
            for k in range(count)
        ]
    )
    values.update({a: exact["qdd"][:, i] for i, a in enumerate(m.qdd)})
    outputs = running_error(
        [m.outputs[n] for n in OUT.names], values, {a: qdd_error[:, i] for i, a in enumerate(m.qdd)}
    )
    bound["outputs"] = np.stack([e for _, e in outputs], axis=1)
    xdot = np.empty((count, len(m.state)))
    xdot_error = np.zeros_like(xdot)
    xdot[:, 0 : 2 * NQ : 2], xdot[:, 1 : 2 * NQ : 2] = x[:, 1 : 2 * NQ : 2], exact["qdd"]
    xdot_error[:, 1 : 2 * NQ : 2] = qdd_error
    xdot[:, 2 * NQ :], xdot_error[:, 2 * NQ :] = exact["rates"], bound["rates"]
    power = [OUT.index("P"), OUT.index("P_alpha")]
    return {
        "x": x,
        "u": u,
        "command": command,
        "p": p,
        "ode": (xdot, xdot_error),
        "outputs": (exact["outputs"], bound["outputs"]),
        "power": (exact["outputs"][:, power], bound["outputs"][:, power]),
        # walk_<tag>_rates: xdot, then (but for the torque actuator) the power terms
        "rates": (
            (xdot, xdot_error)
            if actuator == "torque"
            else (np.hstack([xdot, exact["outputs"][:, power]]), np.hstack([xdot_error, bound["outputs"][:, power]]))
        ),
        "mass_matrix": (exact["mass"].reshape(count, -1), bound["mass"]),
        "bias": (exact["bias"], bound["bias"]),
    }


WALK_FUNCTIONS = {  # generated name: (actuator, reference key, arguments of point k)
    "walk_torque_ode": ("torque", "ode", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_torque_outputs": ("torque", "outputs", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_mr_ode": ("damper", "ode", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_mr_outputs": ("damper", "outputs", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_mr_power": ("damper", "power", lambda r, k: (r["x"][k], r["command"][k], r["p"][k])),
    "walk_rotary_ode": ("rotary", "ode", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_rotary_outputs": ("rotary", "outputs", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_rotary_power": ("rotary", "power", lambda r, k: (r["x"][k], r["command"][k], r["p"][k])),
    "walk_torque_rates": ("torque", "rates", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_mr_rates": ("damper", "rates", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_rotary_rates": ("rotary", "rates", lambda r, k: (r["x"][k], r["u"][k], r["command"][k], r["p"][k])),
    "walk_mass_matrix": ("torque", "mass_matrix", lambda r, k: (r["x"][k][0 : 2 * NQ : 2], r["p"][k])),
    "walk_bias": ("torque", "bias", lambda r, k: (r["x"][k][: 2 * NQ], r["p"][k])),
}


def test_every_generated_walk_function_is_checked_here():
    """test_codegen.py checks the leg, damper and knee functions against SymPy; the walking ones are here."""
    walk = {f["name"] for f in manifest()["functions"] if f["name"].startswith("walk_")}
    assert walk == set(WALK_FUNCTIONS)


@pytest.mark.parametrize("name", sorted(WALK_FUNCTIONS))
def test_walk_functions_agree_with_sympy_at_30_digits(name):
    """``|f - f_exact| <= ULPS u (E + |f_exact|)`` at every entry: E is the running error bound of the expression
    the generated code evaluates (tests.roundoff), through the solve of ``M qdd = F`` for the accelerations
    (:func:`tests.roundoff.solve_error`), and ``|f_exact|`` the reference's own rounding to a double. Points: 16
    per model, three subjects, most with the foot in or near the ground (contact on), a quarter in the air."""
    actuator, key, arguments = WALK_FUNCTIONS[name]
    reference = _reference_points(actuator)
    exact, error = reference[key]
    for backend in BACKENDS:
        f = function(name, backend)
        for k in range(len(exact)):
            out = f(*arguments(reference, k))
            got = np.concatenate([np.array(o).ravel() for o in (out if isinstance(out, tuple) else (out,))])
            assert np.all(np.abs(got - exact[k]) <= ULPS * U * (error[k] + np.abs(exact[k]))), (
                name,
                backend,
                k,
                np.max(np.abs(got - exact[k]) / (U * (error[k] + np.abs(exact[k])))),
            )


# --------------------------------------------------------------------------- 5. contact, load cell, damper, knee


def contact_angle(v: dict[str, float], theta3: np.ndarray) -> np.ndarray:
    """The sole's contact angle [rad] from the module docstring (numpy, not the model): ``theta3`` clamped smoothly
    to the arc's ends, ``asin((rollover_x - end_x) / R)``."""
    radius, x0 = v["rollover_radius"], v["rollover_x"]
    heel, ball = np.arcsin((x0 - v["heel_x"]) / radius), np.arcsin((x0 - v["ball_x"]) / radius)

    def ramp(u):
        return (u + np.sqrt(u**2 + ROLLOVER_SMOOTHING**2)) / 2

    return ball + ramp(theta3 - ball) - ramp(theta3 - heel)


def contact_height(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Height [m] of the sole's contact point from the module docstring (numpy, not the model): the circle's
    point at :func:`contact_angle` from its lowest."""
    v = named(p)
    x = np.atleast_2d(x)
    radius, x0 = v["rollover_radius"], v["rollover_x"]
    angle = contact_angle(v, x[:, 8])
    fx, fy = x0 - radius * np.sin(angle), v["sole_y"] + radius - radius * np.cos(angle)
    ankle = x[:, 2] - v["l1"] * np.cos(x[:, 4]) - v["l2"] * np.cos(x[:, 6])
    return ankle + fx * np.sin(x[:, 8]) + fy * np.cos(x[:, 8])


def _grounded_states(rng: np.random.Generator, count: int, p: np.ndarray, height: float) -> np.ndarray:
    """Random leg states with the sole's contact point ``height`` [m] above the ground (negative: in it)."""
    x = plausible_states(rng, count, p)
    x[:, 2] += height - contact_height(p, x)
    return x


def test_sole_contact_is_the_arcs_lowest_point_and_its_end_past_it():
    """The contact's height (the docstring's clamped angle, :func:`contact_height`) is the lowest of 20001 points
    of the arc from heel to ball (brute force, :func:`lowest_sole_height`), over random sole angles from -0.6 to
    0.6 rad (both ends reached: the heel's angle is 0.22 rad, the ball's -0.33). Within ``3 R eps^2 / 8``
    plus the sampling's ``R (dtheta)^2 / 8``, ``eps`` the clamp's smoothing: at an end the smooth clamp stops
    ``eps / 2`` short of it (``R eps^2 / 8`` higher); a tilt ``t`` past it leaves the angle ``eps^2 / (4 t)``
    short, which raises the point by ``R sin(t) eps^2 / (4 t) <= R eps^2 / 4``. The model's outputs agree: its
    heel and ball are the arc's ends (``heel_y``, ``ball_y`` against the circle's equation) and its centre of
    pressure ``contact_x`` is the clamped angle's abscissa ``rollover_x - R sin(angle)``, between them."""
    rng = np.random.default_rng(11)
    f = function("walk_torque_outputs", "serialized")
    for height, mass in SUBJECTS:
        p = walk_vector(height, mass)
        v = named(p)
        x = plausible_states(rng, 200, p)
        x[:, 8] = rng.uniform(-0.6, 0.6, 200)
        radius = v["rollover_radius"]
        span = np.arcsin((v["ball_x"] - v["heel_x"]) / radius)
        # even steps in abscissa are steps in angle of at most 1 / cos(0.33) of span / 20000: a factor 2 covers it
        sampling = 2 * radius * (span / 20000) ** 2 / 8 + 1e-15
        found, brute = contact_height(p, x), lowest_sole_height(p, x)
        assert np.all(found - brute >= -sampling) and np.all(found - brute <= 3 * radius * ROLLOVER_SMOOTHING**2 / 8)
        for xk in x[:40]:
            y = np.array(f(xk, [0, 0, 0], 0.0, p)).ravel()
            assert y[OUT.index("heel_y")] == pytest.approx(point_height(p, xk, "heel")[0], abs=1e-12)
            assert y[OUT.index("ball_y")] == pytest.approx(point_height(p, xk, "ball")[0], abs=1e-12)
            abscissa = v["rollover_x"] - radius * np.sin(contact_angle(v, xk[8]))
            assert y[OUT.index("contact_x")] == pytest.approx(abscissa, abs=1e-12)
            assert v["heel_x"] - 1e-12 <= y[OUT.index("contact_x")] <= v["ball_x"] + 1e-12


def test_contact_force_vanishes_a_centimetre_above_the_ground_and_is_the_cubic_spring_in_it():
    """1 cm up, at the plausible states' speeds, |grf| < 1e-9 N (the docstring: below 1e-12 N). 1 cm down at rest,
    the sole's one contact pushes ``k_c d^3`` with the smooth depth ``d = (1 cm + sqrt((1 cm)^2 + eps^2)) / 2``, no
    friction (to 1e-12 relative: a few roundings of the cube, and the point's height, ~1 m, rounded to ~1e-16 m
    against a 1 cm depth)."""
    rng = np.random.default_rng(5)
    for height, mass in SUBJECTS:
        p = walk_vector(height, mass)
        v = named(p)
        air = _grounded_states(rng, 50, p, 0.01)
        ground = _grounded_states(rng, 5, p, -0.01)
        ground[:, 1::2] = 0.0
        depth = (0.01 + np.sqrt(0.01**2 + v["contact_smoothing"] ** 2)) / 2
        for name, extra in (("walk_torque_outputs", ()), ("walk_mr_outputs", (0.0, 0.0, 0.0))):
            f = function(name, "serialized")
            for xk in air:
                y = np.array(f(np.concatenate([xk, extra]), [0, 0, 0], 0.0, p)).ravel()
                assert abs(y[OUT.index("grf_x")]) < 1e-9 and abs(y[OUT.index("grf_y")]) < 1e-9
            for xk in ground:
                y = np.array(f(np.concatenate([xk, extra]), [0, 0, 0], 0.0, p)).ravel()
                assert y[OUT.index("grf_x")] == 0.0
                assert y[OUT.index("grf_y")] == pytest.approx(v["contact_stiffness"] * depth**3, rel=1e-12)


def test_standing_leg_load_cell_reads_the_weight_it_carries_less_the_foot():
    """Standing still, the pylon's axial load is ``(W_leg - m3 g) cos theta2``: the share of the body weight the
    leg carries (the body weight less the support ``force_y`` that stands for the other leg, 40 %) less the
    foot's own weight, along the shank's axis (theta2 a few hundredths of a radian).

    The posture: a short simulation with damping (PD hip and ideal knee toward a slightly flexed leg, a damper on
    the body's motion; none of them acts at rest but the PDs' steady torques), then Newton on the static
    equations ``qdd(q, qd = 0) = 0`` for (hip_y, theta1, theta2, theta3) at the settled hip_x. Tolerance: the
    accelerations left by Newton, below 1e-10 m/s^2, move the load by less than ``M_total |qdd|`` ~ 1e-8 N;
    1e-9 body weights (8e-7 N) bounds it and the load's own rounding (~u 1e3 N).
    """
    ode, outputs = function("walk_torque_ode", "serialized"), function("walk_torque_outputs", "serialized")
    p = walk_vector()
    v = named(p)
    weight = v["body_mass"] * v["g"]
    support = 0.4 * weight
    x = ca.SX.sym("x", 2 * NQ)
    hip_vx, hip_vy, th1, w1, th2, w2 = (x[i] for i in (1, 3, 4, 5, 6, 7))
    tau_hip = -800.0 * (th1 - 0.05) - 80.0 * w1
    tau_knee = 400.0 * (th1 - th2 - 0.1) + 20.0 * (w1 - w2)
    u = ca.vertcat(tau_hip, -200.0 * hip_vx, support - 800.0 * hip_vy)
    rhs = ode(x, u, tau_knee, p)
    x0 = np.array([0.0, 0.0, 0.0, 0.0, 0.05, 0.0, -0.05, 0.0, 0.0, 0.0])
    x0[2] = 0.015 - lowest_sole_height(p, x0)[0]  # the sole 1.5 cm above the ground: the settling lands it
    settle = ca.integrator("settle", "cvodes", {"x": x, "ode": rhs}, 0.0, 2.0, {"reltol": 1e-9, "abstol": 1e-11})
    settled = np.array(settle(x0=x0)["xf"]).ravel()
    assert np.max(np.abs(settled[1::2])) < 0.05  # near rest: the basin of a stable posture
    z = ca.SX.sym("z", 4)
    static = ca.vertcat(settled[0], 0, z[0], 0, z[1], 0, z[2], 0, z[3], 0)
    equations = ca.substitute(rhs, x, static)[[3, 5, 7, 9]]
    newton_step = ca.Function("newton", [z], [ca.solve(ca.jacobian(equations, z), equations)])
    guess = settled[2::2]
    for _ in range(6):  # quadratic convergence from the settled posture: 0.3, 6e-3, 3e-8, 4e-13 m/s^2
        guess = guess - np.array(newton_step(guess)).ravel()
    posture = np.array(ca.Function("s", [z], [static])(guess)).ravel()
    residual = np.array(ca.Function("r", [x], [rhs])(posture)).ravel()
    assert np.max(np.abs(residual)) < 1e-10  # every acceleration (hip_x's too) and every rate
    inputs, knee = ca.Function("drive", [x], [u, tau_knee])(posture)
    y = np.array(outputs(posture, inputs, knee, p)).ravel()
    carried = weight - support
    assert y[OUT.index("grf_y")] == pytest.approx(carried, abs=1e-9 * weight)
    assert abs(y[OUT.index("grf_x")]) < 1e-9 * weight
    assert y[OUT.index("axial_load")] == pytest.approx(
        (carried - v["m3"] * v["g"]) * np.cos(posture[6]), abs=1e-9 * weight
    )
    assert abs(posture[6]) > 1e-3  # the shank leans: the cos is exercised


def test_damper_power_is_its_force_times_the_piston_rate():
    """``P = F xdot`` with the piston's ``xdot = a (omega2 - omega1) = -a phidot`` (outputs F, phidot and P of
    walk_mr_outputs and of walk_mr_power), and the damper's torque on the shank ``tau_d = -a F``. Tolerance:
    ``8 u |P|``, the few roundings by which two products of the same rounded factors may differ."""
    reference = _reference_points("damper")
    a = reference["p"][:, PARAMS.index("moment_arm")]
    for backend in BACKENDS:
        outputs, power = function("walk_mr_outputs", backend), function("walk_mr_power", backend)
        for k in range(len(a)):
            x, u, v, p = reference["x"][k], reference["u"][k], reference["command"][k], reference["p"][k]
            y = np.array(outputs(x, u, v, p)).ravel()
            force, rate = y[OUT.index("F")], -a[k] * y[OUT.index("phidot")]
            assert abs(y[OUT.index("P")] - force * rate) <= 8 * U * abs(force * rate)
            assert float(np.array(power(x, v, p)).ravel()[0]) == pytest.approx(force * rate, rel=8 * U, abs=0)
            assert abs(y[OUT.index("tau_d")] + a[k] * force) <= 4 * U * abs(a[k] * force)
            assert abs(force * rate) > 0


def test_ideal_knee_torque_acts_equal_and_opposite_on_shank_and_thigh():
    """``M (qdd(tau) - qdd(0)) = (0, 0, -tau, tau, 0)``: the ideal actuator's torque on the shank, its reaction
    on the thigh, nothing on the body. Tolerance: ``ULPS u |M| (E_qdd(tau) + E_qdd(0)) + n u |M| |dqdd|``, the
    two solves' bounds (tests.roundoff.solve_error) carried through M, and the product's own rounding."""
    reference = _reference_points("torque")
    m = model("torque")
    mass_f, ode = function("walk_mass_matrix", "serialized"), function("walk_torque_ode", "serialized")
    for k in range(len(reference["x"])):
        x, u, tau, p = reference["x"][k], reference["u"][k], reference["command"][k], reference["p"][k]
        mass = np.array(mass_f(x[0::2], p))
        accelerations, errors = [], []
        for torque in (tau, 0.0):
            values = symbol_values(m, x, p, u, torque)
            e_mass = np.array([e[0] for _, e in running_error(list(m.mass_matrix), values)]).reshape(NQ, NQ)
            e_forcing = np.array([e[0] for _, e in running_error(list(m.forcing), values)])
            qdd = np.array(ode(x, u, torque, p)).ravel()[1::2]
            accelerations.append(qdd)
            errors.append(solve_error(mass, e_mass, e_forcing, qdd))
        change = accelerations[0] - accelerations[1]
        forces = mass @ change
        expected = np.array([0.0, 0.0, -tau, tau, 0.0])
        tolerance = ULPS * U * np.abs(mass) @ (errors[0] + errors[1]) + NQ * U * np.abs(mass) @ np.abs(change)
        assert np.all(np.abs(forces - expected) <= tolerance), (k, forces - expected, tolerance)
