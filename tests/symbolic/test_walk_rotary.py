"""The loaded leg on the rotary MR knee (``derive_walk("rotary")``), checked against its two parts.

- Its mass matrix and rigid bias are the ideal torque actuator's (the brake adds no body).
- Its forcing is the torque model's with ``tau_knee`` replaced by the rotary knee's derived torque at the knee's
  flexion rate and the coil current, symbolically; its extra state rate is the rotary knee's coil equation.
- Its outputs say what the model docstring says: ``tau_d`` the brake's torque, ``P = tau_d phidot``, the rest 0.
- The generated ``walk_rotary_outputs`` gives, as ``tau_d``, what the generated ``rotary_knee_torque`` gives at the
  same rate and current, and the brake's power into the knee is never positive.

The generated walking functions against SymPy at 30 digits are ``tests/symbolic/test_walk_model.py``'s.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import sympy as sp

from prosthesis_sym.model import layout
from prosthesis_sym.parameters import rotary_knee_preset, walking_subject
from prosthesis_sym.runtime.functions import load_function
from prosthesis_sym.symbolic.rotary_knee import derive_rotary_knee
from prosthesis_sym.symbolic.walk import derive_walk

from ..roundoff import UNIT_ROUNDOFF as U

pytestmark = pytest.mark.slow  # SymPy derives the two loaded legs once (about 10 s)

OUT = layout.WALK_OUTPUTS


@cache
def models():
    return derive_walk("torque"), derive_walk("rotary")


def brake_torque_in_walk_symbols() -> tuple[sp.Expr, sp.Expr]:
    """The rotary knee's torque and coil rate with its symbols replaced by the walk's, written here from the
    rotary knee's own model: rate ``omega1 - omega2``, current ``coil_current``, voltage ``v``."""
    torque, rotary = models()
    brake = derive_rotary_knee()
    s = brake.symbols
    omega1, omega2 = torque.qd[2], torque.qd[3]
    names = {sym.name: sym for sym in rotary.params}
    table = {
        s.rate: omega1 - omega2,
        s.current: rotary.state[-1],
        s.voltage: rotary.command,
        **{sym: names[sym.name] for sym in s.params},
    }
    return brake.knee_torque.xreplace(table), brake.current_rate.xreplace(table)


def test_the_rotary_legs_bodies_are_the_torque_models():
    torque, rotary = models()
    assert rotary.q == torque.q and rotary.qd == torque.qd
    assert sp.simplify(rotary.mass_matrix - torque.mass_matrix) == sp.zeros(5, 5)
    assert sp.simplify(rotary.rigid_bias - torque.rigid_bias) == sp.zeros(5, 1)
    assert rotary.state == (*torque.state, sp.Symbol("coil_current", real=True))
    assert rotary.params[: len(torque.params)] == torque.params
    assert [p.name for p in rotary.params[len(torque.params) :]] == list(layout.ROTARY_KNEE_PARAMETERS.names)


def test_the_knee_torque_term_is_the_rotary_knees_torque_and_the_coil_its_equation():
    torque, rotary = models()
    tau, rate = brake_torque_in_walk_symbols()
    expected = torque.forcing.xreplace({torque.command: tau})
    assert (rotary.forcing - expected).applyfunc(sp.expand) == sp.zeros(5, 1)
    assert rotary.damper_rates.shape == (1, 1) and sp.simplify(rotary.damper_rates[0] - rate) == 0
    assert rotary.forcing[2] - torque.forcing[2].xreplace({torque.command: 0}) != 0  # the reaction on the thigh


def test_the_rotary_outputs_are_the_brakes_torque_and_power():
    _, rotary = models()
    tau, _ = brake_torque_in_walk_symbols()
    out = rotary.outputs
    assert sp.simplify(out["tau_d"] - tau) == 0
    assert sp.simplify(out["P"] - tau * out["phidot"]) == 0
    assert out["F"] == 0 and out["S"] == 0 and out["P_alpha"] == 0
    stop_and_friction = out["tau_stop"] + rotary.param("knee_friction") * out["phidot"]
    assert sp.simplify(out["tau_knee_total"] - tau - stop_and_friction) == 0


def test_the_generated_walks_knee_torque_is_the_generated_rotary_knees_and_only_dissipates():
    """At random states, currents and brakes: ``tau_d`` of ``walk_rotary_outputs`` is ``rotary_knee_torque`` at
    the output's ``phidot`` and the state's current, within ``8 u |tau|`` (the two functions evaluate the same
    expression after a CSE each, a few roundings apart, the rate rounded once in each); ``P = tau phidot >= 0``
    and ``walk_rotary_power`` gives the same P."""
    rng = np.random.default_rng(3)
    outputs, power = load_function("walk_rotary_outputs"), load_function("walk_rotary_power")
    brake_torque = load_function("rotary_knee_torque")
    base = np.array(walking_subject().walk_vector())
    brake = np.array(rotary_knee_preset().vector())
    states = layout.walk_rotary_state()
    checked = 0
    for _ in range(40):
        q = brake * rng.uniform(0.8, 1.25, brake.size)
        p = np.concatenate([base, q])
        x = np.zeros(states.size)
        x[states.index("hip_y")] = 1.0  # in the air: the knee's torque alone is the question
        for name in ("theta1", "theta2", "theta3"):
            x[states.index(name)] = rng.uniform(-0.6, 0.6)
        for name in ("omega1", "omega2", "omega3"):
            x[states.index(name)] = rng.uniform(-8.0, 8.0)
        x[states.index("coil_current")] = rng.uniform(0.0, 6.0)
        v = rng.uniform(0.0, 24.0)
        y = np.array(outputs(x, np.zeros(3), v, p)).ravel()
        rate = y[OUT.index("phidot")]
        expected = float(brake_torque(rate, x[-1], q))
        tau = y[OUT.index("tau_d")]
        assert abs(tau - expected) <= 8 * U * abs(expected), (tau, expected)
        assert y[OUT.index("P")] >= 0.0 and np.sign(tau) == np.sign(rate)
        assert float(np.array(power(x, v, p)).ravel()[0]) == pytest.approx(y[OUT.index("P")], rel=8 * U, abs=0)
        assert float(np.array(power(x, v, p)).ravel()[1]) == 0.0
        checked += abs(tau) > 1.0
    assert checked > 20  # N m: most points carry a brake torque well above the seals'
