"""Profile likelihood: the ends it finds on profiles of known shape, and on the bench test's records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prosthesis_sym.identify.profile import (
    LEVEL,
    MAX_REFITS,
    QUADRATIC_TOLERANCE,
    ROOT_TOLERANCE,
    profile_end,
    with_profile,
)
from prosthesis_sym.identify.statistics import Z95, Estimate

BEST, VARIANCE, ESTIMATE, STD = 50.0, 0.25, 2.0, 0.1


def _estimate() -> Estimate:
    return Estimate("A", ESTIMATE, STD, ESTIMATE - Z95 * STD, ESTIMATE + Z95 * STD, True)


def _profile_of(root):
    """``S(v)`` whose signed root statistic is ``root(v)``, counting its calls."""
    calls = []

    def profile(v: float) -> float:
        calls.append(v)
        return BEST + VARIANCE * root(v) ** 2

    return profile, calls


@pytest.mark.parametrize("side", [-1, 1])
def test_a_quadratic_profile_keeps_the_gauss_newton_end_after_one_refit(side):
    profile, calls = _profile_of(lambda v: (v - ESTIMATE) / STD)
    start = ESTIMATE + side * Z95 * STD
    end = profile_end(profile, ESTIMATE, start, side * math.inf, BEST, VARIANCE)
    assert end is not None and end.quadratic and end.value == start and len(calls) == 1
    assert with_profile(_estimate(), end, None) == _estimate()


@pytest.mark.parametrize("side", [-1, 1])
def test_a_curved_profile_finds_the_end_where_the_statistic_is_the_chi_square_quantile(side):
    # r(v) = (exp(k (v - theta)) - 1) / (k sigma): quadratic near theta, skewed away from it
    k = 4.0
    profile, calls = _profile_of(lambda v: math.expm1(k * (v - ESTIMATE)) / (k * STD))
    start = ESTIMATE + side * Z95 * STD
    end = profile_end(profile, ESTIMATE, start, side * math.inf, BEST, VARIANCE)
    exact = ESTIMATE + math.log1p(side * Z95 * k * STD) / k
    assert end is not None and not end.quadratic and not end.at_bound
    assert abs(math.sqrt(end.statistic) - Z95) <= ROOT_TOLERANCE * Z95
    slope = math.exp(k * (exact - ESTIMATE)) / STD  # dr/dv at the end: the end's error from r's tolerance
    assert abs(end.value - exact) <= 1.01 * ROOT_TOLERANCE * Z95 / slope
    assert len(calls) == end.refits <= MAX_REFITS
    # the Gauss-Newton end was off by more than the tolerance: the test case is not quadratic
    assert abs((math.expm1(k * side * Z95 * STD) / (k * STD)) ** 2 / LEVEL - 1) > QUADRATIC_TOLERANCE


def test_a_profile_that_stays_low_up_to_the_bound_ends_at_the_bound():
    profile, _ = _profile_of(lambda v: 0.3 * (v - ESTIMATE) / STD)
    bound = ESTIMATE + 2 * Z95 * STD
    end = profile_end(profile, ESTIMATE, ESTIMATE + Z95 * STD, bound, BEST, VARIANCE)
    assert end is not None and end.at_bound and end.value == bound
    changed = with_profile(_estimate(), None, end)
    assert changed.high == bound and changed.interval == "profile" and changed.identifiable


def test_a_profile_that_does_not_rise_leaves_the_parameter_poorly_identifiable():
    profile, _ = _profile_of(lambda v: 0.2 * math.tanh((v - ESTIMATE) / STD))  # flattens out below Z95
    end = profile_end(profile, ESTIMATE, ESTIMATE - Z95 * STD, -math.inf, BEST, VARIANCE)
    assert end is not None and end.value == -math.inf
    changed = with_profile(_estimate(), end, None)
    assert not changed.identifiable and "profile likelihood" in changed.reason


def test_a_failed_refit_keeps_the_gauss_newton_end():
    end = profile_end(lambda v: math.nan, ESTIMATE, ESTIMATE + Z95 * STD, math.inf, BEST, VARIANCE)
    assert end is None
    assert with_profile(_estimate(), None, end) == _estimate()


@pytest.fixture(scope="module")
def bench_seed0():
    from benchmarks.row_identify import bench_record
    from prosthesis_sym.cli.experiments import prior_parameters
    from prosthesis_sym.identify.records import with_noise

    truth = prior_parameters(None, None, None)
    return with_noise(bench_record(truth), 0.01, 0, ["force_N"]), truth


def test_bench_profile_ends_hold_the_chi_square_quantile_when_refitted(bench_seed0):
    """The defining property, checked by refits of a problem built afresh from the fit's own parameters: at a
    profiled end, the parameter held there and everything else refitted, the statistic is Z95^2."""
    from prosthesis_sym.identify import bench

    record, truth = bench_seed0
    fit = bench.fit_bench(record, truth, profile=True)
    assert fit.profile_refits > 0
    profiled = [e for e in fit.statistics.estimates if e.interval == "profile"]
    assert "A" in [e.name for e in profiled]  # A's profile is skewed on this record (4.5 and 3.3 at its GN ends)
    free = [e.name for e in fit.statistics.estimates]
    problem = bench._Problem(record, fit.params, free)
    initial = np.concatenate([s / problem.state_scale for s in fit.initial_states])
    theta, initial, _ = problem.solve(problem.theta0.copy(), initial)
    r = problem.residuals(np.concatenate([theta, initial]))
    best = float(r @ r)
    variance = best / (r.size - len(free) - initial.size)
    refitted = 0
    for e in profiled:
        i = free.index(e.name)
        for value in (e.low, e.high):
            if value in (e.value - Z95 * e.std, e.value + Z95 * e.std):
                continue  # this end was quadratic: the Gauss-Newton end, kept
            refitted += 1
            held = theta.copy()
            held[i] = value / problem.scale[i]
            t, s0, _ = problem.solve(held, initial, [e.name])
            r = problem.residuals(np.concatenate([t, s0]))
            statistic = (float(r @ r) - best) / variance
            assert abs(math.sqrt(statistic) - Z95) <= 2 * ROOT_TOLERANCE * Z95, (e.name, value, statistic)
    assert refitted >= len(profiled)  # every profiled parameter has an end that is not the Gauss-Newton one


def test_a_profile_whose_end_the_secant_does_not_find_is_unbounded():
    # r rises like a 20th root: each secant step undershoots, and MAX_REFITS steps do not reach Z95
    profile, calls = _profile_of(lambda v: 0.05 * math.copysign(abs((v - ESTIMATE) / STD) ** 0.05, v - ESTIMATE))
    end = profile_end(profile, ESTIMATE, ESTIMATE + Z95 * STD, math.inf, BEST, VARIANCE)
    assert end is not None and end.value == math.inf and len(calls) == MAX_REFITS


def test_a_secant_step_back_past_the_estimate_keeps_the_gauss_newton_end():
    # nearly flat above Z95 on the way in: the second secant step lands below the estimate
    profile, calls = _profile_of(lambda v: 3.0 if v > ESTIMATE + 1.5 * STD else 2.99)
    end = profile_end(profile, ESTIMATE, ESTIMATE + Z95 * STD, math.inf, BEST, VARIANCE)
    assert end is None and len(calls) == 2
