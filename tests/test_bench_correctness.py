"""The correctness checks of `make bench`: every timed candidate agrees with the reference (no timing here)."""

from __future__ import annotations

import numpy as np
import pytest

from prosthesis_sym.runtime.functions import find_compiler

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")]

models = pytest.importorskip("benchmarks.models")
row_calls = pytest.importorskip("benchmarks.row_calls")
row_simulate = pytest.importorskip("benchmarks.row_simulate")


def test_reference_leg_matches_the_generated_leg_ode_at_30_digit_precision():
    from prosthesis_sym.runtime.functions import load_function

    x, u, p = models.leg_points(5)
    ref = models.leg_reference(x, u, p)
    got = np.array(load_function("leg_ode", "serialized").map(5)(x.T, u.T, p)).T
    assert models.relative_error(got, ref) < 1e-13


def _check(candidates, points, reference):
    errors = row_calls.check_candidates({k: c[1] for k, c in candidates.items()}, points, reference)
    assert all(err <= row_calls.TOLERANCE for err in errors.values())


def test_one_call_candidates_agree_with_the_reference():
    x, u, p = models.leg_points(8)
    _check(row_calls.leg_one_call_candidates(include_pydy=False), list(zip(x, u, [p] * 8)),
           models.leg_reference(x, u, p))
    s, xd, v, pd = models.damper_points(8)
    _check(row_calls.damper_one_call_candidates(), list(zip(s, xd, v, [pd] * 8)),
           models.damper_reference(s, xd, v, pd))


def test_pydy_peer_agrees_with_the_reference(tmp_path):
    pytest.importorskip("pydy")
    pytest.importorskip("Cython")
    leg = models.pydy_leg(2, tmp_dir=str(tmp_path))
    x, u, p = models.leg_points(5)
    got = np.array([leg(a, b, p) for a, b in zip(x, u)])
    assert models.relative_error(got, models.leg_reference(x, u, p)) < 1e-12


def test_batched_candidates_agree_with_the_reference():
    x, u, p = models.leg_points(500, seed=3)
    ref = models.leg_reference(x[::25], u[::25], p)
    for name, (_, f) in row_calls.leg_batched_candidates(500).items():
        assert models.relative_error(np.asarray(f(x, u, p))[::25], ref) <= row_calls.TOLERANCE, name


def test_simulation_candidates_reach_the_reference():
    duration = 1.0
    reference = row_simulate.leg_reference(duration)
    for name, (_, run) in row_simulate.leg_candidates(duration).items():
        err = np.max(np.abs(run() - reference))
        assert err < 1e-5, (name, err)


def test_gait_row_says_not_available_rather_than_a_number():
    row = row_simulate.gait_row()
    assert row["status"] == "not available yet" and row["entries"] == []
