"""``walk_<tag>_rates`` is ``walk_<tag>_ode`` and ``walk_<tag>_power`` in one function, to the bit.

The fixed-step loops (``simulate/walk/templates/walk_rk4.c``) call ``walk_<tag>_rates`` at every RK4 stage: the
ODE's ``xdot`` and the knee's power terms with their common subexpressions (the knee's torque, the solve's
pivots) computed once, by CasADi's ``cse``. Common subexpression elimination only merges identical operations on
identical operands, so each entry is the same double as the two functions give; these tests check it at the
states along real walks (every 7th sample of two strides, the foot on the ground and in the air) with random
inputs and commands, in the serialized SX functions and in the compiled C. ``tests/symbolic/test_walk_model.py`` checks all three against SymPy.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from prosthesis_sym.model import layout
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.runtime.functions import load_function
from prosthesis_sym.simulate.walk.c_loop import simulate_walk_c
from prosthesis_sym.simulate.walk.simulation import simulate_walk, walk_model_vector

BACKENDS = ("serialized", "compiled") if find_compiler() else ("serialized",)
KNEES = {"mr": "paper", "rotary": "rotary", "torque": "paper"}
GRF_Y = layout.WALK_OUTPUTS.index("grf_y")
"""The generated tag of each loaded-leg model, and the knee preset its walk is on."""


@cache
def walk_points(tag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(x, u, command, p)`` rows: every 7th sample of a two-stride walk of the default subject, with inputs
    drawn at random (seed 5) and commands over the knee's range (the paper damper's 2.25 V, the rotary knee's
    7.4 V, the ideal actuator's +-60 N m)."""
    params = with_knee(walking_subject(1.77, 80.0), KNEES[tag])
    run = simulate_walk(params, "torque", 2) if tag == "torque" else simulate_walk_c(params, "semi-active", 2)
    p = np.asarray(walk_model_vector(params, "rotary" if tag == "rotary" else "damper"))
    x = np.asarray(run.state)[::7]
    rng = np.random.default_rng(5)
    u = rng.normal(0.0, 60.0, (len(x), 3))
    command = rng.uniform(*{"torque": (-60.0, 60.0), "mr": (0.0, 2.25), "rotary": (0.0, 7.4)}[tag], len(x))
    return x, u, command, p


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("tag", sorted(KNEES))
def test_rates_are_the_ode_and_the_power_to_the_bit(tag, backend):
    """At every point, ``walk_<tag>_rates``' outputs equal ``walk_<tag>_ode``'s xdot and (but for the torque
    actuator) ``walk_<tag>_power``'s terms exactly (``array_equal``, no tolerance)."""
    rates, ode = load_function(f"walk_{tag}_rates", backend), load_function(f"walk_{tag}_ode", backend)
    power = None if tag == "torque" else load_function(f"walk_{tag}_power", backend)
    x, u, command, p = walk_points(tag)
    outputs = load_function(f"walk_{tag}_outputs", "serialized")
    grf = np.array([float(outputs(x[k], u[k], command[k], p)[GRF_Y]) for k in range(len(x))])
    assert len(x) > 200 and (grf > 100.0).any() and (grf < 1e-3).any(), "points on the ground and in the air"
    for k in range(len(x)):
        got = rates(x[k], u[k], command[k], p)
        got = got if isinstance(got, tuple) else (got,)
        assert np.array_equal(np.array(got[0]).ravel(), np.array(ode(x[k], u[k], command[k], p)).ravel()), (tag, k)
        if power is not None:
            assert np.array_equal(np.array(got[1]).ravel(), np.array(power(x[k], command[k], p)).ravel()), (tag, k)


def test_rates_compute_fewer_operations_than_the_ode_and_the_power():
    """The point of the function: fewer SX instructions than the two it replaces (the loops' cost per stage)."""
    for tag in ("mr", "rotary"):
        rates, ode, power = (load_function(f"walk_{tag}_{n}", "serialized") for n in ("rates", "ode", "power"))
        assert rates.n_instructions() < ode.n_instructions() + power.n_instructions()
