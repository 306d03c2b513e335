"""A pendulum fit whose solve stops at IPOPT's iteration limit: restarted, or shown to be at a minimum, or refused.

The check of a stalled iterate (:func:`~prosthesis_sym.identify.pendulum._stalled_at_minimum`) must tell a
minimum from an iterate that is not one; a fit the checks and the restarts cannot recover fails in one line; and
the end-to-end sweep's subject 110, whose fit stopped at the limit before (docs/identify.md), now reports
estimates whose intervals hold its true leg.
"""

from __future__ import annotations

import numpy as np
import pytest

from prosthesis_sym.errors import ResultError
from prosthesis_sym.identify import pendulum
from prosthesis_sym.identify.pendulum import _Problem, _stalled_at_minimum, fit_pendulum, with_values
from prosthesis_sym.identify.records import pendulum_record, with_noise
from prosthesis_sym.identify.statistics import fit_statistics
from prosthesis_sym.parameters import KneeMount, ParameterSet, device_leg
from prosthesis_sym.population import identified as end_to_end
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.simulate.pendulum import pendulum_runs

FREE = ("r2", "I2", "alpha_a")


@pytest.fixture(scope="module")
def short_problem():
    """A 1 s record at 0 and 2 V of a device 3 % off the prior in r2, 5 % in I2, 1 % noise; its problem over
    :data:`FREE`, and the start."""
    from prosthesis_sym.cli.experiments import prior_parameters

    prior = prior_parameters(None, None, None)
    truth = with_values(
        prior, {"r2": prior.leg.r[1] * 1.03, "I2": prior.leg.inertia[1] * 0.95, "alpha_a": 15000.0}, "truth"
    )
    record = with_noise(pendulum_record(pendulum_runs(truth, (0.0, 2.0), duration=1.0)), 0.01, 4, ["knee_angle_rad"])
    return prior, record


def _solved(prior, record, iterations, monkeypatch, start=1.0):
    """The problem over FREE solved with at most ``iterations`` IPOPT iterations from ``start`` times the prior's
    parameters (the states simulated there): the solve's stats and the check's verdict."""
    monkeypatch.setattr(pendulum, "MAX_ITERATIONS", iterations)
    problem = _Problem(record, prior, FREE)
    releases = np.array([run.signals["knee_angle_rad"][0] for run in record.runs])
    theta0 = start * problem.theta0
    states0 = problem.guess(with_values(prior, dict(zip(FREE, theta0 * problem.scale)), "start"), releases)
    theta, releases, states, stats = problem.solve(theta0, releases, states0)
    residuals, jacobian = problem.jacobian(theta, releases, states)
    names = [*FREE, *(f"release{run.number}" for run in record.runs)]
    values = np.concatenate([theta * problem.scale, releases])
    statistics = fit_statistics(names, values, jacobian, residuals)
    estimates = dict(zip(FREE, theta * problem.scale))
    params = with_values(prior, estimates, "fit")
    return stats, _stalled_at_minimum(problem, params, theta, releases, residuals, jacobian, statistics)


def test_a_converged_iterate_passes_the_stall_check(short_problem, monkeypatch):
    stats, verdict = _solved(*short_problem, 100, monkeypatch)
    assert stats["success"]
    assert verdict is not None and "at a minimum" in verdict


def test_an_iterate_short_of_the_minimum_fails_the_stall_check(short_problem, monkeypatch):
    stats, verdict = _solved(*short_problem, 2, monkeypatch, start=1.2)
    assert stats["return_status"] == "Maximum_Iterations_Exceeded"
    assert verdict is None


def test_a_fit_that_cannot_converge_after_its_restarts_fails_in_one_line(short_problem, monkeypatch):
    monkeypatch.setattr(pendulum, "MAX_ITERATIONS", 1)
    prior, record = short_problem
    far = with_values(prior, {"r2": prior.leg.r[1] * 1.2, "I2": prior.leg.inertia[1] * 1.3}, "a far prior")
    with pytest.raises(ResultError, match="nor from two restarts") as info:
        fit_pendulum(record, far, candidates=FREE)
    assert "\n" not in str(info.value)


def test_the_sweep_subject_whose_fit_stalled_at_the_kink_now_reports_estimates_holding_its_truth():
    """Subject 110 of seed 1: its first solve stops at the iteration limit where the hysteresis switches branch
    inside a sample interval; the fit now reports estimates, and the truth lies inside their intervals."""
    subject = sample_population(PopulationSpec(subjects=111, seed=1))[110]
    device = end_to_end.subject_device(subject)
    truth, _ = end_to_end.true_leg(subject, 1)
    true_params = ParameterSet(truth, subject.damper(), KneeMount(), source="true", device=device)
    prior = ParameterSet(
        device_leg(subject.height_m, subject.body_mass_kg, device),
        subject.nominal_damper,
        KneeMount(),
        source="prior",
        device=device,
    )
    record = end_to_end.pendulum_record(true_params, 0.01, end_to_end.true_leg_seed(1, 110, end_to_end.NOISE_STREAM))
    fit = fit_pendulum(record, prior)
    true_values = truth.as_dict()
    leg_estimates = [e for e in fit.statistics.estimates if e.name in ("r2", "I2")]
    assert {e.name for e in leg_estimates} == {"r2", "I2"}
    for e in leg_estimates:
        assert e.low <= true_values[e.name] <= e.high, (e.name, e.low, true_values[e.name], e.high)


def test_a_scouted_subset_goes_on_to_the_minimum_one_uninterrupted_solve_reaches(short_problem, monkeypatch):
    """A subset's first solve stops after SCOUT_ITERATIONS; when every parameter is identifiable there, the same
    solve goes on from its iterate, and the fit ends where one solve of up to MAX_ITERATIONS ends (to a thousandth
    of each standard error)."""
    prior, record = short_problem
    monkeypatch.setattr(pendulum, "SCOUT_ITERATIONS", 2)
    scouted = fit_pendulum(record, prior, candidates=FREE, uncertainty=None)
    monkeypatch.setattr(pendulum, "SCOUT_ITERATIONS", pendulum.MAX_ITERATIONS)
    single = fit_pendulum(record, prior, candidates=FREE, uncertainty=None)
    assert scouted.convergence == single.convergence == "converged"
    assert scouted.iterations > 2
    for a, b in zip(scouted.statistics.estimates, single.statistics.estimates, strict=True):
        assert a.name == b.name
        assert abs(a.value - b.value) <= 1e-3 * b.std, (a.name, a.value, b.value, b.std)
