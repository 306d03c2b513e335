"""Runtime: the generated functions in real integrators agree with an independent scipy solution."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from prosthesis_sym.parameters import leg_preset
from prosthesis_sym.runtime import functions as rt_functions
from prosthesis_sym.simulate.leg import LegStepper, linear_model, simulate_free, simulate_rk4
from prosthesis_sym.symbolic.leg import derive_leg

from ..conftest import PAPER_A, PAPER_B


@pytest.fixture(scope="module")
def scipy_free_response():
    """The paper's free response, solved by scipy from the SymPy model (not the generated code)."""
    model = derive_leg(2)
    s = model.symbols
    args = (s.q, s.qd, s.params)
    mass = sp.lambdify(args, model.mass_matrix, "numpy")
    forcing = sp.lambdify(args, model.forcing.subs({t: 0 for t in s.tau}), "numpy")
    p = leg_preset().vector()

    def rhs(_, y):
        q, qd = y[[0, 2]], y[[1, 3]]
        qdd = np.linalg.solve(np.array(mass(q, qd, p), float), np.array(forcing(q, qd, p), float).ravel())
        return [qd[0], qdd[0], qd[1], qdd[1]]

    grid = np.linspace(0, 10, 1001)
    sol = solve_ivp(rhs, (0, 10), [0.349, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=grid)
    return grid, sol.y.T


def test_cvodes_free_response_agrees_with_scipy_within_1e_6_rad(scipy_free_response):
    grid, reference = scipy_free_response
    result = simulate_free(leg_preset(), [0.349, 0, 0, 0], duration=10.0, dt=0.01)
    np.testing.assert_allclose(result.time, grid)
    assert np.max(np.abs(result.state[:, [0, 2]] - reference[:, [0, 2]])) < 1e-6


def test_generated_rk4_at_1_ms_agrees_with_scipy_within_1e_4_rad(scipy_free_response):
    grid, reference = scipy_free_response
    result = simulate_rk4(leg_preset(), [0.349, 0, 0, 0], duration=10.0, h=1e-3)
    assert np.max(np.abs(result.state[::10][:, [0, 2]] - reference[:, [0, 2]])) < 1e-4


def test_rk4_with_a_coarse_step_is_measurably_worse(scipy_free_response):
    """The 1e-4 check above can fail: at 50 ms steps the same comparison exceeds it."""
    grid, reference = scipy_free_response
    coarse = simulate_rk4(leg_preset(), [0.349, 0, 0, 0], duration=10.0, h=5e-2)
    assert np.max(np.abs(coarse.state[:, [0, 2]] - reference[::5][:, [0, 2]])) > 1e-4


def test_linear_model_from_generated_jacobians_reproduces_the_paper():
    lin = linear_model(leg_preset())
    np.testing.assert_array_equal(np.round(lin.A, 4), PAPER_A)
    np.testing.assert_array_equal(np.round(lin.B.ravel(), 4), PAPER_B)


def test_stepper_holds_the_input_over_one_sample():
    leg = leg_preset()
    stepper = LegStepper(leg, 0.05)
    x = np.array([0.2, 0.0, -0.1, 0.3])
    one = stepper.step(x, [0.0, 2.0])
    grid = simulate_free(leg, x, duration=0.05, dt=0.05, u=[0.0, 2.0])
    np.testing.assert_allclose(one, grid.state[-1], atol=1e-8)


def test_simulate_leg_cli_writes_json_and_figures(cli, tmp_path):
    result = cli("simulate", "leg", "--duration", "2", "--json", "--plot", str(tmp_path))
    assert result.code == 0, result.err
    data = json.loads(result.out)
    assert data["theta1"][0] == pytest.approx(0.349) and len(data["time"]) == 201
    for name in ("leg_hip_angle.png", "leg_knee_angle.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (tmp_path / name).stat().st_size > 10_000


@pytest.mark.parametrize(
    "args, message",
    [
        (["--duration", "0"], "--duration must be positive"),
        (["--dt", "-1"], "--dt must be in"),
        (["--theta1", "nan"], "expected a number in ASCII digits"),
    ],
)
def test_simulate_leg_bad_input_is_one_line_status_2(cli, args, message):
    result = cli("simulate", "leg", *args)
    assert result.code == 2 and len(result.err_lines) == 1
    assert message in result.err


def test_without_a_compiler_the_serialized_functions_are_used_and_a_warning_said_once(monkeypatch, caplog):
    monkeypatch.setattr(rt_functions, "find_compiler", lambda: None)
    rt_functions.load_function.cache_clear()
    rt_functions._warn_no_compiler.cache_clear()
    try:
        with caplog.at_level(logging.WARNING, logger="prosthesis_sym.runtime.functions"):
            f = rt_functions.load_function("leg_ode")
            rt_functions.load_function("leg_energy")
        assert f.class_name() != "External"
        assert sum("no C compiler found" in r.message for r in caplog.records) == 1
    finally:
        rt_functions.load_function.cache_clear()
