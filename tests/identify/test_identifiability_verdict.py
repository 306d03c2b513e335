"""The identifiability verdict: an interval judged against the parameter's prior value, so that whether a parameter
is kept does not depend on where the noise put its estimate (docs/identify.md, "The verdict judged against the
prior")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prosthesis_sym.cli.experiments import prior_parameters
from prosthesis_sym.identify.pendulum import candidate_scale, fit_pendulum
from prosthesis_sym.identify.records import pendulum_record, with_noise
from prosthesis_sym.identify.statistics import MAX_RELATIVE_HALF_WIDTH, Z95, fit_statistics, with_consider
from prosthesis_sym.model import layout
from prosthesis_sym.simulate.pendulum import pendulum_runs


def _one_parameter(std: float, samples: int = 400):
    """A Jacobian column and residuals whose least-squares standard error is ``std`` exactly."""
    rng = np.random.default_rng(0)
    residuals = rng.standard_normal(samples)
    sigma2 = residuals @ residuals / (samples - 1)
    column = np.full((samples, 1), math.sqrt(sigma2 / samples) / std)
    return column, residuals


@pytest.mark.parametrize("value", [0.7, 1.0, 1.3])
def test_the_verdict_against_the_scale_is_the_same_wherever_the_estimate_falls(value):
    # std 0.2: the 95 % half width 0.39 is under 50 % of the scale 1, but over 50 % of an estimate of 0.7
    jacobian, residuals = _one_parameter(0.2)
    (judged,) = fit_statistics(["p"], np.array([value]), jacobian, residuals, scales=[1.0]).estimates
    assert judged.std == pytest.approx(0.2, rel=1e-12)
    assert judged.scale == 1.0 and judged.reference == 1.0
    assert judged.relative_half_width == pytest.approx(Z95 * 0.2, rel=1e-12)
    assert judged.identifiable
    (by_estimate,) = fit_statistics(["p"], np.array([value]), jacobian, residuals).estimates
    assert math.isnan(by_estimate.scale)
    assert by_estimate.identifiable == (Z95 * 0.2 <= MAX_RELATIVE_HALF_WIDTH * value)


def test_a_consider_covariance_judges_against_the_same_scale():
    jacobian, residuals = _one_parameter(0.2)
    rng = np.random.default_rng(1)
    consider = rng.standard_normal((jacobian.shape[0], 1))
    noise = fit_statistics(["p"], np.array([0.7]), jacobian, residuals, scales=[1.0])
    (total,) = with_consider(noise, jacobian, consider, np.array([[4.0]])).estimates
    assert total.scale == 1.0
    assert total.std > noise.estimates[0].std
    assert total.identifiable == (Z95 * total.std <= MAX_RELATIVE_HALF_WIDTH * 1.0)


def test_pendulum_fit_keeps_beta2_on_a_record_where_its_estimate_falls_low():
    # seed 0 of the default record: beta2's estimate 0.13 against the truth 0.175, its half width +-0.07, which
    # is +-53 % of the estimate (the rule judged against the estimate dropped it) and +-40 % of the prior
    prior = prior_parameters(None, None, None)
    record = with_noise(pendulum_record(pendulum_runs(prior)), 0.01, 0, ["knee_angle_rad"])
    fit = fit_pendulum(record, prior)
    truth = dict(zip(layout.knee_parameters(2).names, prior.knee_vector()))["beta2"]
    beta2 = fit.statistics.estimate("beta2")
    assert beta2.identifiable
    assert beta2.scale == candidate_scale(prior, "beta2") == truth
    assert beta2.relative_half_width <= MAX_RELATIVE_HALF_WIDTH < (beta2.high - beta2.low) / 2 / beta2.value
    assert beta2.low <= truth <= beta2.high
    for e in fit.statistics.estimates:
        assert e.scale == candidate_scale(prior, e.name), e.name
