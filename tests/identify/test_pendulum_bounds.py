"""The pendulum fit's bounds: each candidate's plausible range, and an estimate left at a bound judged poorly
identifiable (fixed and refitted) rather than reported or refused."""

from __future__ import annotations

import types

import numpy as np
import pytest

from prosthesis_sym.identify import pendulum
from prosthesis_sym.parameters import PLAUSIBLE


@pytest.mark.parametrize("name", pendulum.CANDIDATES)
def test_each_candidate_is_bounded_by_what_a_parameter_file_accepts(name):
    low, high = pendulum._bounds(name)
    key = {"beta2": "beta", "r2": "r", "I2": "inertia"}.get(name, name)
    assert low >= PLAUSIBLE[key].low and high == PLAUSIBLE[key].high
    assert low > 0 if name in ("r2", "c0a") else low == 0.0


def test_an_estimate_at_a_bound_is_named_with_the_end_it_sits_on():
    free = ("c0a", "alpha_b", "r2")
    scale = np.array([2000.0, 300.0, 0.25])
    bounds = np.array([pendulum._bounds(n) for n in free]) / scale[:, None]
    problem = types.SimpleNamespace(free=free, scale=scale, lbx=bounds[:, 0], ubx=np.minimum(bounds[:, 1], 1e3))
    theta = np.array([bounds[0, 0], 0.8, 1.0])  # c0a at 1 N s/m, the others inside
    assert [name for name, _ in pendulum._at_bound(problem, theta, free)] == ["c0a"]
    ((_, reason),) = pendulum._at_bound(problem, theta, free)
    assert "lower end" in reason and "N s/m" in reason
    theta[1] = 0.0  # alpha_b at zero
    assert [name for name, _ in pendulum._at_bound(problem, theta, free)] == ["c0a", "alpha_b"]
    theta[:] = 0.9
    assert pendulum._at_bound(problem, theta, free) == []
