"""The walk's compiled RK4 (``simulate/walk/templates/walk_rk4.c``): over each sample it is classical RK4 of the
generated loaded leg with the wearer's inputs evaluated at every stage, as written here again in NumPy on the
serialized CasADi functions and the reference's own series (``fourier_series``, ``PeriodicSpline``), through a
heel strike (the wearer's stride restarting) and while the wearer waits for the foot (its phase held at 1).

The C evaluates the wearer's patterns (the series of time) once per distinct stage time and its Fourier series by
the angle-sum recurrence; NumPy takes cos and sin of each harmonic: the two agree to round-off, not to the bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prosthesis_sym.model import layout
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.runtime.functions import load_function
from prosthesis_sym.simulate.fourier import fourier_series
from prosthesis_sym.simulate.walk.reference import HARMONICS, PATH_HARMONICS, PeriodicSpline, walking_reference
from prosthesis_sym.simulate.walk.simulation import (
    RK4_SUBSTEPS,
    WALK_SAMPLE_TIME,
    Wearer,
    initial_state,
    knee_voltage_max,
    walk_model_vector,
    wearer_array,
)
from prosthesis_sym.simulate.walk.stepper import WALK_TAGS, WEARER_FIELDS, WalkStepper, WearerSeries

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

ROUND_OFF = 1e-11
"""Relative agreement asked of one sample (four RK4 steps): the two evaluate the same sums in a different order
(the recurrence against cos and sin of each harmonic, 1e-15 relative), which the ground's stiffness and the brake's
smooth yield amplify by a few decades over a sample; a wrong stage fails it (checked once by feeding the last stage
the middle stages' patterns)."""


def _wearer_inputs(wr: np.ndarray, x: np.ndarray, t: float, index: dict[str, int], knots: int) -> np.ndarray:
    """``(tau_hip, force_x, force_y, support_x, support_y, other_x, other_y)`` at time ``t`` [s], state ``x``."""
    head = dict(zip(WEARER_FIELDS, wr[: len(WEARER_FIELDS)]))
    sizes = (2 * HARMONICS + 1, 2 * PATH_HARMONICS + 1, 2 * PATH_HARMONICS + 1, 4 * knots, 4 * knots)
    thigh, path_x, path_y, other_x, other_y = np.split(wr[len(WEARER_FIELDS) :], np.cumsum(sizes)[:-1])
    omega, t0 = head["omega"], head["t0"]
    phase = min(max((t - t0) * omega / (2 * math.pi), 0.0), 1.0)
    held = phase >= 1.0
    tau = phase * 2 * math.pi / omega
    th, dth = (float(fourier_series(thigh, omega, t - t0, d)) for d in (0, 1))
    px, py = (float(fourier_series(c, omega, tau)) for c in (path_x, path_y))
    dpx, dpy = (0.0, 0.0) if held else (float(fourier_series(c, omega, tau, 1)) for c in (path_x, path_y))
    support_x = head["support_kx"] * (head["x0"] + head["speed"] * (t - t0) + px - x[index["hip_x"]]) + head[
        "support_dx"
    ] * (head["speed"] + dpx - x[index["hip_vx"]])
    support_y = head["support_ky"] * (head["y0"] + py - x[index["hip_y"]]) + head["support_dy"] * (
        dpy - x[index["hip_vy"]]
    )
    weight = head["weight"]
    leg_x = 0.0 if held else weight * float(PeriodicSpline(other_x.reshape(knots, 4))(phase))
    leg_y = weight if held else weight * float(PeriodicSpline(other_y.reshape(knots, 4))(phase))
    tau_hip = head["hip_stiffness"] * (th - x[index["theta1"]]) + head["hip_damping"] * (dth - x[index["omega1"]])
    return np.array([tau_hip, support_x + leg_x, support_y + leg_y, support_x, support_y, leg_x, leg_y])


def _rk4_sample(actuator: str, z: np.ndarray, wr, held: float, p, t0: float, h: float, steps: int, knots: int):
    tag = WALK_TAGS[actuator]
    ode, power = load_function(f"walk_{tag}_ode"), load_function(f"walk_{tag}_power")
    states = layout.walk_actuator_state(actuator)
    index = {n: states.index(n) for n in ("hip_x", "hip_vx", "hip_y", "hip_vy", "theta1", "omega1")}
    nx = states.size

    def f(z, t):
        x = z[:nx]
        u = _wearer_inputs(wr, x, t, index, knots)[:3]
        return np.concatenate([np.asarray(ode(x, u, held, p)).ravel(), np.asarray(power(x, held, p)).ravel()])

    for s in range(steps):
        t = t0 + s * h
        k1 = f(z, t)
        k2 = f(z + 0.5 * h * k1, t + 0.5 * h)
        k3 = f(z + 0.5 * h * k2, t + 0.5 * h)
        k4 = f(z + h * k3, t + h)
        z = z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return z, _wearer_inputs(wr, z[:nx], t0 + steps * h, index, knots)


@pytest.mark.parametrize("actuator", ["rotary", "damper"])
def test_the_compiled_rk4_is_classical_rk4_of_the_generated_leg_with_the_wearers_inputs_at_every_stage(actuator):
    params = walking_subject(1.75, 75.0)
    if actuator == "rotary":
        params = with_knee(params, "rotary")
    reference = walking_reference(params.leg.l[0], params.leg.l[1], 1.0)
    knots = reference.other_leg_x.knots
    stepper = WalkStepper(actuator, WearerSeries(HARMONICS, PATH_HARMONICS, knots))
    weight = params.walking.body_mass * params.leg.g
    x0, hip_height = initial_state(params, reference, actuator, 0.0)
    stepper.state[:] = 0.0
    stepper.state[: x0.size] = x0
    stepper.p[:] = walk_model_vector(params, actuator)
    stepper.wearer[:] = wearer_array(params, reference, Wearer(), hip_height, weight)
    stepper.held[0] = 0.3 * knee_voltage_max(params)  # a voltage held over the walk
    i_t0 = WEARER_FIELDS.index("t0")
    Ts, h = WALK_SAMPLE_TIME, WALK_SAMPLE_TIME / RK4_SUBSTEPS
    checked = {"walking": 0, "held": 0}
    for k in range(400):
        t = k * Ts
        if k == 150:  # a heel strike: the wearer's stride starts again
            stepper.wearer[i_t0] = t
        if k == 300:  # the wearer waits for the foot: its phase is held at 1 from here on
            stepper.wearer[i_t0] = t - 1.02 * reference.stride_time
        before = stepper.state.copy()
        want, inputs = _rk4_sample(
            actuator, before, stepper.wearer.copy(), stepper.held[0], stepper.p, t, h, RK4_SUBSTEPS, knots
        )
        got = stepper.advance(RK4_SUBSTEPS, h, t).copy()
        scale = np.maximum(np.abs(want - before) / h, 1.0) * h  # the sample's own change, or 1 per second
        assert np.all(np.abs(got - want) <= ROUND_OFF * scale + ROUND_OFF * np.abs(want)), (k, got - want)
        assert np.allclose(stepper.u, inputs, rtol=ROUND_OFF, atol=ROUND_OFF * weight), (k, stepper.u - inputs)
        checked["held" if k >= 300 else "walking"] += 1
    assert checked == {"walking": 300, "held": 100}
