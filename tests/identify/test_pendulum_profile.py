"""The pendulum fit's profile likelihood (``fit_pendulum(..., profile=True)``, ``identify --profile``).

On seed 36 of the default record (the default device, 1 % noise) the Gauss-Newton interval of ``alpha_b`` misses
the truth while the likelihood-ratio statistic at the truth is inside the chi-square quantile (docs/identify.md):
the profile must find the end where an independent refit puts the statistic at 3.84, keep the quadratic ends,
and add a fixed parameter's uncertainty to a profiled end as the consider covariance adds it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from prosthesis_sym.cli.experiments import prior_parameters
from prosthesis_sym.identify.pendulum import PendulumFit, Uncertainty, _Problem, _with_consider, fit_pendulum
from prosthesis_sym.identify.profile import LEVEL, QUADRATIC_TOLERANCE, ROOT_TOLERANCE, ProfileEnd
from prosthesis_sym.identify.records import pendulum_record, with_noise
from prosthesis_sym.identify.statistics import Z95
from prosthesis_sym.model import layout
from prosthesis_sym.simulate.pendulum import pendulum_runs

SEED = 36
CONSIDERED = "c1a"
"""A damper parameter the fit never estimates, given a 1 % standard deviation for the consider test."""


@pytest.fixture(scope="module")
def truth():
    return prior_parameters(None, None, None)


@pytest.fixture(scope="module")
def record(truth):
    return with_noise(pendulum_record(pendulum_runs(truth)), 0.01, SEED, ["knee_angle_rad"])


@pytest.fixture(scope="module")
def fits(truth, record) -> tuple[PendulumFit, PendulumFit]:
    """The fit without and with the profile, both given the fixed parameters' values."""
    return fit_pendulum(record, truth, uncertainty=None), fit_pendulum(record, truth, uncertainty=None, profile=True)


def _least_squares(problem: _Problem, record, theta, fixed=()) -> float:
    """The residual sum of squares [rad^2] of a full solve from ``theta`` (scaled) with ``fixed`` held."""
    releases = np.array([run.signals["knee_angle_rad"][0] for run in record.runs])
    t, r, w, stats = problem.solve(theta, releases, problem.states_guess, fixed)
    assert stats["success"], stats["return_status"]
    residuals, _ = problem.jacobian(t, r, w)
    return float(residuals @ residuals)


def test_a_profiled_end_is_where_an_independent_refit_puts_the_likelihood_ratio_at_the_chi_square_quantile(
    fits, record, truth
):
    plain, profiled = fits
    names = [e.name for e in profiled.statistics.estimates]
    assert names == [e.name for e in plain.statistics.estimates]  # the same subset
    curved = [e for e in profiled.statistics.estimates if e.interval == "profile"]
    assert [e.name for e in curved] == ["alpha_b"], [(e.name, e.interval) for e in profiled.statistics.estimates]
    assert profiled.profile_refits >= 2 * len(names)  # a refit at each Gauss-Newton end at least
    problem = _Problem(record, profiled.params, names)  # started at the estimates: solves from close by
    best = _least_squares(problem, record, problem.theta0)
    variance = best / (profiled.statistics.samples - len(names) - len(record.runs))
    gauss_newton = plain.statistics.estimate("alpha_b")
    i = names.index("alpha_b")
    for end, gn_end in ((curved[0].low, gauss_newton.low), (curved[0].high, gauss_newton.high)):
        theta = problem.theta0.copy()
        theta[i] = end / problem.scale[i]
        statistic = (_least_squares(problem, record, theta, ["alpha_b"]) - best) / variance
        # the secant's tolerance on the signed root, and IPOPT's on the refit (1e-10 of the sum: far below it)
        assert abs(math.sqrt(statistic) - Z95) <= ROOT_TOLERANCE * Z95 * 1.05, (end, statistic)
        assert end != gn_end
    # the quadratic model's end was not the likelihood's: at the Gauss-Newton end the statistic was off by more
    # than the tolerance (the reason the end moved), and the truth lies inside the profile's interval only
    theta = problem.theta0.copy()
    theta[i] = gauss_newton.high / problem.scale[i]
    statistic = (_least_squares(problem, record, theta, ["alpha_b"]) - best) / variance
    assert abs(statistic / LEVEL - 1) > QUADRATIC_TOLERANCE
    true_alpha_b = dict(zip(layout.knee_parameters(2).names, truth.knee_vector()))["alpha_b"]
    assert not gauss_newton.low <= true_alpha_b <= gauss_newton.high
    assert curved[0].low <= true_alpha_b <= curved[0].high


def test_the_quadratic_ends_and_everything_but_the_intervals_stay_the_gauss_newton_fits(fits):
    plain, profiled = fits
    for a, b in zip(plain.statistics.estimates, profiled.statistics.estimates):
        assert (a.name, a.value, a.std, a.identifiable) == (b.name, b.value, b.std, b.identifiable)
        if b.interval == "gauss-newton":
            assert (a.low, a.high) == (b.low, b.high), a.name
    np.testing.assert_array_equal(plain.statistics.correlation, profiled.statistics.correlation)
    assert [e.name for e in plain.poorly_identifiable] == [e.name for e in profiled.poorly_identifiable]
    assert plain.profile_refits == 0


def test_a_fixed_parameters_uncertainty_is_added_to_a_profiled_end_in_quadrature(truth, record):
    value = truth.damper.as_dict()[CONSIDERED]
    uncertainty = Uncertainty((CONSIDERED,), np.array([[(0.01 * value) ** 2]]), "a test's 1 %")
    considered = fit_pendulum(record, truth, uncertainty=uncertainty, profile=True)
    assert considered.considered == (CONSIDERED,)
    # the consider covariance judges the subset on the sum, so it may keep fewer: the noise's profile of the
    # same subset is the fit of just those candidates, given the fixed values
    subset = [e.name for e in considered.statistics.estimates]
    noise_only = fit_pendulum(record, truth, candidates=subset, uncertainty=None, profile=True)
    assert [e.name for e in noise_only.statistics.estimates] == subset
    noise = noise_only.statistics.estimate("alpha_b")
    total = considered.statistics.estimate("alpha_b")
    assert total.interval == noise.interval == "profile"
    assert total.value == pytest.approx(noise.value, rel=1e-7)  # the same minimum, to IPOPT's tolerance
    extra = total.std**2 - noise.std**2
    assert extra > 0
    for a, b in ((total.low, noise.low), (total.high, noise.high)):
        # the same noise profile, searched from the same Gauss-Newton end: the same refits, to IPOPT's tolerance
        assert (a - total.value) ** 2 == pytest.approx((b - noise.value) ** 2 + Z95**2 * extra, rel=1e-6)


@pytest.mark.parametrize(
    "end",
    [
        None,
        ProfileEnd(1.3, LEVEL, 1, quadratic=True),
        ProfileEnd(2.0, 1.0, 3, at_bound=True),
        ProfileEnd(math.inf, 0.5, 6),
    ],
    ids=["no end", "quadratic", "at the bound", "unbounded"],
)
def test_the_consider_variance_leaves_ends_that_are_not_profiled_roots_as_they_are(end):
    assert _with_consider(end, 1.0, 0.04) is end


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_the_consider_variance_moves_a_profiled_root_away_from_the_estimate(side):
    end = ProfileEnd(1.0 + side * 0.3, LEVEL, 3)
    moved = _with_consider(end, 1.0, 0.04)
    assert moved == dataclasses.replace(end, value=1.0 + side * math.sqrt(0.3**2 + Z95**2 * 0.04))
    assert _with_consider(end, 1.0, 0.0) is end


def test_a_profile_refit_below_the_optimum_restarts_the_fit_at_the_lower_minimum(truth):
    # seed 26: IPOPT stops at a local minimum (I2 4 % above the truth); the profile's refit of I2 at its
    # Gauss-Newton end lies 14 below it in the statistic, and the fit solves again from there
    record = with_noise(pendulum_record(pendulum_runs(truth)), 0.01, 26, ["knee_angle_rad"])
    plain = fit_pendulum(record, truth, uncertainty=None)
    profiled = fit_pendulum(record, truth, uncertainty=None, profile=True)
    samples = plain.statistics.samples
    assert samples == profiled.statistics.samples
    statistic = (
        samples
        * (profiled.statistics.residual_rms**2 - plain.statistics.residual_rms**2)
        / plain.statistics.residual_rms**2
    )  # (S' - S) / (S / N): the lower minimum's likelihood ratio against the first, about -14 * (N - P) / N
    assert statistic < -10
    true_i2 = truth.leg.inertia[1]
    assert abs(profiled.statistics.estimate("I2").value - true_i2) < abs(
        plain.statistics.estimate("I2").value - true_i2
    )
    assert [e.name for e in profiled.statistics.estimates] == [e.name for e in plain.statistics.estimates]
