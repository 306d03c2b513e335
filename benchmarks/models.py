"""The models every benchmark row evaluates, for this toolkit and for the peers.

- The reference: the SymPy model of :mod:`prosthesis_sym.symbolic`, evaluated
  with mpmath at 30 digits (``M qdd = F`` solved numerically, never inverted
  symbolically), from :mod:`prosthesis_sym.symbolic.reference` (the same
  30-digit evaluation the tests compare the generated functions with).
- The lambdify peers: ``sympy.lambdify`` of the explicit state derivative
  (``M.LUsolve(F)``, affordable for the 2-segment leg) with ``math`` (one
  point) or ``numpy`` (arrays), with ``cse=True``.
- The PyDy peer: the same chain built with ``sympy.physics.mechanics.KanesMethod``
  (state ``(q, u)`` stacked, not interleaved) and PyDy's cython backend.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from functools import cache

import numpy as np
import sympy as sp

from prosthesis_sym.parameters import damper_preset, leg_preset
from prosthesis_sym.symbolic.damper import derive_damper
from prosthesis_sym.symbolic.leg import derive_leg
from prosthesis_sym.symbolic.reference import damper_state_derivative, leg_state_derivative

__all__ = [
    "leg_points",
    "leg_parameters",
    "damper_points",
    "leg_reference",
    "damper_reference",
    "leg_lambdified",
    "damper_lambdified",
    "pydy_leg",
    "PydyLeg",
    "relative_error",
]


def relative_error(value, reference) -> float:
    """max |value - reference| / max(1, max |reference|) over every entry."""
    value, reference = np.asarray(value, float), np.asarray(reference, float)
    return float(np.max(np.abs(value - reference)) / max(1.0, float(np.max(np.abs(reference)))))


def leg_points(count: int, segments: int = 2, seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random states (angles in [-1, 1] rad, rates in [-3, 3] rad/s), torques in [-5, 5] N m, paper parameters."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (count, 2 * segments))
    x[:, 1::2] *= 3.0
    u = rng.uniform(-5.0, 5.0, (count, segments))
    return x, u, leg_parameters(segments)


def leg_parameters(segments: int) -> np.ndarray:
    """The paper's leg (2 or 3 segments); longer chains repeat a shank-like segment."""
    if segments in (2, 3):
        return np.array(leg_preset("paper", segments).vector())
    n = segments
    return np.array([4.0] * n + [0.4] * (n - 1) + [0.2] * n + [0.05] * n + [0.3] * n + [9.81])


def damper_points(count: int, seed: int = 11) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random damper states, piston motions and voltages in the range of the 1.5 V cycle."""
    rng = np.random.default_rng(seed)
    s = np.column_stack(
        [rng.uniform(-0.015, 0.015, count), rng.uniform(-2e-3, 2e-3, count), rng.uniform(0.0, 2.25, count)]
    )
    xd = np.column_stack([rng.uniform(-0.015, 0.015, count), rng.uniform(-0.25, 0.25, count)])
    v = rng.uniform(0.0, 2.25, (count, 1))
    return s, xd, v, np.array(damper_preset().vector())


def leg_reference(x, u, p, segments: int = 2) -> np.ndarray:
    """xdot at each row of ``x``, ``u`` from the SymPy model at 30 digits
    (:func:`prosthesis_sym.symbolic.reference.leg_state_derivative`, shared with the tests)."""
    return leg_state_derivative(x, u, p, segments)


def damper_reference(s, xd, v, p) -> np.ndarray:
    """sdot at each row from the SymPy damper model at 30 digits
    (:func:`prosthesis_sym.symbolic.reference.damper_state_derivative`)."""
    return damper_state_derivative(s, xd, v, p)


@cache
def _explicit_leg(segments: int):
    model = derive_leg(segments)
    s = model.symbols
    qdd = model.mass_matrix.LUsolve(model.forcing)
    xdot = [e for i in range(segments) for e in (s.qd[i], qdd[i])]
    return model, xdot


def leg_lambdified(module: str, segments: int = 2):
    """``f(x, u, p) -> xdot`` from ``sympy.lambdify`` with ``cse=True`` (``module``: "math" or "numpy").

    With "math" the arguments are sequences of floats (one point); with
    "numpy", arrays of shape ``(n, size)`` are passed column by column and the
    result has shape ``(size, n)``.
    """
    model, xdot = _explicit_leg(segments)
    s = model.symbols
    return sp.lambdify([list(s.state), list(s.tau), list(s.params)], xdot, module, cse=True)


def damper_lambdified(module: str):
    """``f(s, xd, v, p) -> sdot`` from ``sympy.lambdify`` with ``cse=True``."""
    model = derive_damper()
    sy = model.symbols
    return sp.lambdify(
        [list(sy.state), list(sy.drive), [sy.voltage], list(sy.params)], list(model.state_derivative), module, cse=True
    )


def damper_force_lambdified(module: str):
    model = derive_damper()
    sy = model.symbols
    return sp.lambdify([list(sy.state), list(sy.drive), [sy.voltage], list(sy.params)], model.force, module, cse=True)


@dataclass
class PydyLeg:
    """PyDy's cython ODE function of the N-segment chain, with the time each stage took [s]."""

    segments: int
    rhs: object
    derivation_s: float
    generation_s: float

    def __call__(self, x, u, p):
        """xdot in this toolkit's interleaved order, for one point."""
        n = self.segments
        stacked = np.concatenate([x[0::2], x[1::2]])
        out = self.rhs(stacked, 0.0, u, p)
        res = np.empty(2 * n)
        res[0::2], res[1::2] = out[:n], out[n:]
        return res


def pydy_leg(segments: int = 2, tmp_dir: str | None = None) -> PydyLeg:
    """Derive the chain with KanesMethod and build PyDy's cython ``rhs(x, t, r, p)``.

    The chain is this toolkit's: absolute angles from the downward vertical,
    point masses at the CoMs plus inertias, torques and friction
    ``tau_i - beta_i omega_i`` on each absolute angle, parameters in the order
    of ``LegParams.names``.
    """
    from pydy.codegen.ode_function_generators import generate_ode_function
    from sympy.physics.mechanics import KanesMethod, Point, ReferenceFrame, RigidBody, dynamicsymbols, inertia

    t0 = time.perf_counter()
    n = segments
    q = dynamicsymbols(f"q1:{n + 1}")
    w = dynamicsymbols(f"w1:{n + 1}")
    tau = dynamicsymbols(f"tau1:{n + 1}")
    m = sp.symbols(f"m1:{n + 1}")
    l = sp.symbols(f"l1:{n}")
    r = sp.symbols(f"r1:{n + 1}")
    inertias = sp.symbols(f"I1:{n + 1}")
    beta = sp.symbols(f"beta1:{n + 1}")
    g = sp.Symbol("g")
    world = ReferenceFrame("N")
    joint = Point("O")
    joint.set_vel(world, 0)
    bodies, loads = [], []
    for i in range(n):
        frame = world.orientnew(f"B{i}", "Axis", [q[i], world.z])
        frame.set_ang_vel(world, w[i] * world.z)
        com = joint.locatenew(f"C{i}", r[i] * (sp.sin(q[i]) * world.x - sp.cos(q[i]) * world.y))
        com.v2pt_theory(joint, world, frame)
        bodies.append(RigidBody(f"S{i}", com, frame, m[i], (inertia(frame, 0, 0, inertias[i]), com)))
        loads.append((com, -m[i] * g * world.y))
        loads.append((frame, (tau[i] - beta[i] * w[i]) * world.z))
        if i < n - 1:
            nxt = joint.locatenew(f"J{i + 1}", l[i] * (sp.sin(q[i]) * world.x - sp.cos(q[i]) * world.y))
            nxt.v2pt_theory(joint, world, frame)
            joint = nxt
    kane = KanesMethod(world, q_ind=q, u_ind=w, kd_eqs=[qi.diff() - wi for qi, wi in zip(q, w)])
    kane.kanes_equations(bodies, loads)
    mass, forcing = kane.mass_matrix_full, kane.forcing_full
    t1 = time.perf_counter()
    constants = [*m, *l, *r, *inertias, *beta, g]
    with tempfile.TemporaryDirectory() as tmp:
        rhs = generate_ode_function(
            forcing, q, w, constants, mass_matrix=mass, specifieds=tau, generator="cython", tmp_dir=tmp_dir or tmp
        )
    t2 = time.perf_counter()
    return PydyLeg(n, rhs, t1 - t0, t2 - t1)
