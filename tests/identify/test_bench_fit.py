"""Identification from a synthetic damper bench test: the loops reproduced, the truth in its intervals, the
poorly identifiable parameters named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prosthesis_sym.cli import main
from prosthesis_sym.identify.bench import CANDIDATES, fit_bench
from prosthesis_sym.identify.pendulum import with_values
from prosthesis_sym.identify.records import read_record
from prosthesis_sym.parameters import load_parameters

TRUTH = {"c0a": 2850.0, "c0b": 385.0, "c1a": 27000.0, "k0": 4900.0}
"""The true damper differs from the prior (the paper's) in its viscous terms and its stiffness at large
velocity, by 5 to 10 %. The hysteresis's own parameters (alpha, A, gamma, beta, n, k1, x0) stay the prior's:
some of them are determined only as a combination (z scaled by any factor, with alpha, A, gamma and beta
rescaled, gives the same force), and the one kept at its prior value fixes the others' scale."""


def _record(tmp_path_factory, noise: float, voltages: str):
    """The record ``simulate bench`` writes of the true damper (the paper's 1.5 cm, 2.5 Hz; seed 0)."""
    folder = tmp_path_factory.mktemp("bench")
    params = folder / "truth.toml"
    params.write_text("[damper]\n" + "".join(f"{name} = {value!r}\n" for name, value in TRUTH.items()))
    path = folder / "bench.csv"
    argv = ["simulate", "bench", "--csv", str(path), "--params", str(params), "--voltages", voltages]
    assert main([*argv, "--noise", str(noise), "--seed", "0"]) == 0
    return read_record(path, "bench")


@pytest.fixture(scope="module")
def prior():
    return load_parameters(None)


@pytest.fixture(scope="module")
def truth(prior):
    return with_values(prior, TRUTH, "truth").damper.as_dict()


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return _record(tmp_path_factory, 0.0, "0,0.75,1.5,2.25")


@pytest.fixture(scope="module")
def fit(tmp_path_factory, prior):
    return fit_bench(_record(tmp_path_factory, 0.01, "0,0.75,1.5,2.25"), prior)


def test_fit_reproduces_the_loops_within_two_percent_of_the_peak_force(fit, clean):
    # the target, against the loop itself: the record's noise alone is 1 % of the file's force range,
    # about 2 % of the largest peak, so the recorded-minus-fitted RMS measures the noise, not the fit
    for run, predicted in zip(clean.runs, fit.predicted):
        true = run.signals["force_N"]
        assert np.sqrt(np.mean((predicted - true) ** 2)) < 0.02 * np.max(np.abs(true)), run.voltage


def test_residuals_are_at_the_noise_level(fit):
    sigma = 0.01 * np.ptp(np.concatenate(fit.measured))
    assert 0.9 * sigma < fit.statistics.residual_rms < 1.1 * sigma


def test_identified_parameters_contain_the_truth_in_their_intervals(fit, truth):
    names = {e.name for e in fit.statistics.estimates}
    assert set(TRUTH) <= names
    for e in fit.statistics.estimates:
        assert e.identifiable
        assert e.low <= truth[e.name] <= e.high, (e.name, e.low, truth[e.name], e.high)


def test_poorly_identifiable_parameters_are_named_with_their_reasons_and_kept_at_the_prior(fit, prior):
    poor = {e.name: e for e in fit.poorly_identifiable}
    assert poor, "a bench record at four voltages does not determine every modified Bouc-Wen parameter"
    assert set(poor) | {e.name for e in fit.statistics.estimates} == set(CANDIDATES)
    assert not set(poor) & {e.name for e in fit.statistics.estimates}
    # the scale of z: alpha_a, alpha_b, A, gamma and beta together have a direction of no change in the force
    assert set(poor) & {"alpha_a", "alpha_b", "A", "gamma", "beta"}
    for name, e in poor.items():
        assert e.reason
        assert getattr(fit.params.damper, name) == getattr(prior.damper, name)


def test_noise_free_record_recovers_the_truth_to_its_discretization(tmp_path_factory, prior, truth):
    fit = fit_bench(_record(tmp_path_factory, 0.0, "0,2.25"), prior)
    stats = fit.statistics
    # Without noise the residual is the collocation's error on the sample grid (the loop's reversals are
    # resolved to ~1e-5 of the peak force). To first order it moves each estimate by (J^+ r)_i, at most
    # sqrt((J^T J)^-1_ii) |r| = std_i sqrt(N - P) (Cauchy-Schwarz; std_i is the fit's own, from that residual).
    bound = math.sqrt(stats.samples - len(stats.estimates))
    peak = max(np.max(np.abs(m)) for m in fit.measured)
    assert stats.residual_rms < 1e-4 * peak
    for e in stats.estimates:
        assert abs(e.value - truth[e.name]) <= bound * e.std, (e.name, e.value, truth[e.name], e.std)


def test_each_parameter_is_judged_against_its_prior_value(fit, prior):
    # the verdict's scale is the prior's value (every candidate of the paper's damper is non-zero), so whether a
    # parameter is kept does not depend on where the noise put its estimate (docs/identify.md)
    values = prior.damper.as_dict()
    for e in fit.statistics.estimates:
        assert e.scale == values[e.name], e.name
    for e in fit.poorly_identifiable:
        assert e.scale == values[e.name], e.name
