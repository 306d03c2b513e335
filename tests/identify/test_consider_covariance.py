"""The fixed parameters' uncertainty in the intervals (consider covariance): exact on a linear fit, the device's
tolerances as a covariance, and a pendulum fit on a device's prior carrying them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from prosthesis_sym.identify.pendulum import device_uncertainty, fit_pendulum
from prosthesis_sym.identify.records import pendulum_record, with_noise
from prosthesis_sym.identify.statistics import MAX_CORRELATION, MAX_RELATIVE_HALF_WIDTH, fit_statistics, with_consider
from prosthesis_sym.model import layout
from prosthesis_sym.parameters import DAMPER_TOLERANCE_GROUPS, KneeMount, ParameterSet, device_leg, device_preset
from prosthesis_sym.simulate.pendulum import pendulum_runs

KNEE = layout.knee_parameters(2)


def test_on_a_linear_fit_the_consider_term_is_the_spread_of_refits_over_the_fixed_parameters_error():
    """y = a t + b + c s with c held at 0: the estimate of (a, b) moves exactly linearly with c's error, so the
    added covariance must equal the covariance of the refits over c's draws (computed here by refitting)."""
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 1.0, 200)
    s = np.sin(3.0 * t)
    design = np.column_stack([t, np.ones_like(t)])
    y = 2.0 * t + 0.5 + 1e-3 * rng.standard_normal(t.size)
    estimate, *_ = np.linalg.lstsq(design, y, rcond=None)
    residuals = design @ estimate - y
    noise_only = fit_statistics(["a", "b"], estimate, design, residuals)
    sigma_c = 3.0  # enough to leave b undetermined: the verdict must follow the sum, not the noise
    considered = with_consider(noise_only, design, s[:, None], np.array([[sigma_c**2]]))
    shift = np.linalg.lstsq(design, s, rcond=None)[0]  # d estimate / d c
    noise_cov = np.diag([e.std for e in noise_only.estimates]) @ noise_only.correlation
    noise_cov = noise_cov @ np.diag([e.std for e in noise_only.estimates])
    expected = noise_cov + sigma_c**2 * np.outer(shift, shift)
    got = np.diag([e.std for e in considered.estimates])
    got = got @ considered.correlation @ got
    assert np.allclose(got, expected, rtol=1e-9, atol=0.0)
    assert [e.identifiable for e in noise_only.estimates] == [True, True]
    assert not all(e.identifiable for e in considered.estimates)
    correlated = abs(considered.correlation[0, 1]) > MAX_CORRELATION
    for before, after in zip(noise_only.estimates, considered.estimates):
        assert after.value == before.value
        # judged on the sum: its interval and its correlation
        assert after.identifiable == (after.relative_half_width <= MAX_RELATIVE_HALF_WIDTH and not correlated)
        assert after.high - after.low >= before.high - before.low


def test_a_fixed_parameter_the_residuals_do_not_see_adds_nothing():
    rng = np.random.default_rng(1)
    design = rng.standard_normal((50, 2))
    residuals = 1e-2 * rng.standard_normal(50)
    stats = fit_statistics(["a", "b"], np.array([1.0, 2.0]), design, residuals)
    same = with_consider(stats, design, np.zeros((50, 1)), np.array([[4.0]]))
    assert [e.std for e in same.estimates] == pytest.approx([e.std for e in stats.estimates], rel=1e-12)


def test_device_tolerances_become_uniform_variances_with_gamma_and_beta_one_factor():
    device = device_preset()
    params = ParameterSet(device_leg(1.77, 80.0, device), device.damper, KneeMount(), device=device)
    u = device_uncertainty(params)
    assert u is not None
    values = dict(zip(u.names, np.sqrt(np.diag(u.covariance))))
    assert values["m2"] == pytest.approx(device.tolerance.shank_mass * params.leg.m[1] / np.sqrt(3.0))
    assert values["c1a"] == pytest.approx(device.tolerance.damper * device.damper.c1a / np.sqrt(3.0))
    g, b = u.names.index("gamma"), u.names.index("beta")
    assert u.covariance[g, b] == pytest.approx(np.sqrt(u.covariance[g, g] * u.covariance[b, b]))
    assert set(u.names) == {"m2", "r2", "I2", "beta2", *(n for group in DAMPER_TOLERANCE_GROUPS for n in group)}
    assert device_uncertainty(dataclasses.replace(params, device=None)) is None


def device_fits_prior() -> ParameterSet:
    device = device_preset()
    return ParameterSet(device_leg(1.77, 80.0, device), device.damper, KneeMount(), device=device)


@pytest.fixture(scope="module")
def device_fits():
    """One short record of a device whose damper is 8 % stiffer than its file says, fitted twice from the
    device's prior: with its tolerances considered and without."""
    prior = device_fits_prior()
    truth = dataclasses.replace(prior, damper=dataclasses.replace(prior.damper, k0=prior.damper.k0 * 1.08))
    runs = pendulum_runs(truth, (0.0, 1.0, 2.0), duration=1.5)
    record = pendulum_record(runs)
    record = with_noise(record, 0.01, 0, ["knee_angle_rad"])
    return fit_pendulum(record, prior), fit_pendulum(record, prior, uncertainty=None)


def test_a_device_prior_considers_what_it_holds_fixed_and_its_intervals_hold_the_truth(device_fits):
    """The truth differs from the prior only in a fixed term (k0): the noise-only intervals are narrow around
    estimates it moved; those that consider the device's tolerances must hold the truth, and each estimate kept
    is determined on their sum."""
    considered, plain = device_fits
    assert plain.considered == ()
    prior = device_fits_prior()
    u = device_uncertainty(prior)
    assert u is not None
    estimated = {e.name for e in considered.statistics.estimates}
    assert set(considered.considered) == set(u.names) - estimated
    truth = dict(zip(KNEE.names, prior.knee_vector()))
    for e in considered.statistics.estimates:
        assert e.identifiable and e.relative_half_width <= MAX_RELATIVE_HALF_WIDTH
        assert e.low <= truth[e.name] <= e.high, (e.name, e.low, truth[e.name], e.high)
