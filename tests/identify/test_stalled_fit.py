"""A pendulum fit whose solve stops at IPOPT's iteration limit: restarted, or shown to be at a minimum, or refused.

The check of a stalled iterate (:func:`~prosthesis_sym.identify.pendulum._stalled_at_minimum`) must tell a
minimum from an iterate that is not one; a fit the checks and the restarts cannot recover fails in one line; and
the end-to-end sweep's subject 110, whose fit stopped at the limit before (docs/identify.md), now reports
estimates whose intervals hold its true leg.
"""

from __future__ import annotations

import math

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
    return stats, _stalled_at_minimum(
        problem, params, theta, releases, residuals, jacobian, statistics, int(stats["iter_count"])
    )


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
    _assert_holds_its_truth(*_end_to_end_fit(110))


def _end_to_end_fit(index: int):
    """The end-to-end sweep's subject ``index`` of seed 1 (``sweep --redesign --identify``): its pendulum record's fit
    from the nominal device, and its true leg."""
    subject = sample_population(PopulationSpec(subjects=index + 1, seed=1))[index]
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
    noise_seed = end_to_end.true_leg_seed(1, index, end_to_end.NOISE_STREAM)
    return fit_pendulum(end_to_end.pendulum_record(true_params, 0.01, noise_seed), prior), truth


def _assert_holds_its_truth(fit, truth) -> None:
    """r2 and I2 identified, the true leg's values inside their intervals."""
    true_values = truth.as_dict()
    leg_estimates = [e for e in fit.statistics.estimates if e.name in ("r2", "I2")]
    assert {e.name for e in leg_estimates} == {"r2", "I2"}
    for e in leg_estimates:
        assert e.low <= true_values[e.name] <= e.high, (e.name, e.low, true_values[e.name], e.high)


def _recorded_fit(record, prior, monkeypatch, candidates=FREE, **constants):
    """fit_pendulum over ``candidates`` with the module's ``constants`` set, and each solve's (scout, iterations,
    status)."""
    for name, value in constants.items():
        monkeypatch.setattr(pendulum, name, value)
    solves = []
    solve = _Problem.solve

    def recorded(self, *args, **kwargs):
        out = solve(self, *args, **kwargs)
        solves.append((kwargs.get("scout", False), out[3]["iter_count"], out[3]["return_status"]))
        return out

    monkeypatch.setattr(_Problem, "solve", recorded)
    fit = fit_pendulum(record, prior, candidates=candidates, uncertainty=None)
    monkeypatch.setattr(_Problem, "solve", solve)
    return fit, solves


@pytest.fixture(scope="module")
def uninterrupted(short_problem):
    """The fit over FREE with scouts as long as a full solve: one solve, converged."""
    prior, record = short_problem
    with pytest.MonkeyPatch.context() as monkeypatch:
        fit, solves = _recorded_fit(record, prior, monkeypatch, SCOUT_ITERATIONS=pendulum.MAX_ITERATIONS)
    assert len(solves) == 1 and solves[0][2] == "Solve_Succeeded", solves
    return fit


@pytest.mark.parametrize(
    "step, judged",
    [
        (0.0, "not near its minimum: a full solve starts from the scout's iterate"),
        (math.inf, "every parameter identifiable there"),
    ],
)
def test_a_scout_stopped_early_hands_its_iterate_to_a_full_solve_that_ends_at_the_uninterrupted_minimum(
    short_problem, uninterrupted, monkeypatch, step, judged
):
    """A scout stopped after 2 iterations, whichever way its iterate is judged (SCOUT_STEP 0: never near its minimum;
    inf: always, and every parameter of FREE identifiable, but not at a minimum: STALL_STEP 0), is followed by one
    full solve, and the fit ends where one uninterrupted solve ends (to a thousandth of each standard error)."""
    prior, record = short_problem
    fit, solves = _recorded_fit(record, prior, monkeypatch, SCOUT_ITERATIONS=2, SCOUT_STEP=step, STALL_STEP=0.0)
    assert solves[0] == (True, 2, "Maximum_Iterations_Exceeded"), judged
    assert [scout for scout, _, _ in solves[1:]] == [False] and solves[1][2] == "Solve_Succeeded", solves
    assert fit.convergence == "converged" and fit.iterations == 2 + solves[1][1]
    for a, b in zip(fit.statistics.estimates, uninterrupted.statistics.estimates, strict=True):
        assert a.name == b.name
        assert abs(a.value - b.value) <= 1e-3 * b.std, (a.name, a.value, b.value, b.std)


def test_a_scout_whose_collocation_jacobian_is_singular_hands_its_iterate_to_a_full_solve(
    short_problem, uninterrupted, monkeypatch
):
    """SuperLU's singular factor at a scout's iterate (no covariance there): a full solve starts from it; at a full
    solve's estimates the same failure is a one-line ResultError."""
    prior, record = short_problem
    jacobian = _Problem.jacobian
    calls = []

    def singular_once(self, *args):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("Factor is exactly singular")
        return jacobian(self, *args)

    monkeypatch.setattr(_Problem, "jacobian", singular_once)
    fit, solves = _recorded_fit(record, prior, monkeypatch, SCOUT_ITERATIONS=2)
    assert [scout for scout, _, _ in solves] == [True, False]
    for a, b in zip(fit.statistics.estimates, uninterrupted.statistics.estimates, strict=True):
        assert abs(a.value - b.value) <= 1e-3 * b.std, (a.name, a.value, b.value, b.std)

    def always_singular(self, *args):
        raise RuntimeError("Factor is exactly singular")

    monkeypatch.setattr(_Problem, "jacobian", always_singular)
    with pytest.raises(ResultError, match="singular at its last iterate") as info:
        fit_pendulum(record, prior, candidates=FREE, uncertainty=None)
    assert "\n" not in str(info.value)


def test_a_scout_drops_a_parameter_only_from_an_iterate_near_its_minimum(short_problem, monkeypatch):
    """With c0b a candidate too (a pendulum record never determines it): a scout trusted at any iterate (SCOUT_STEP
    inf) drops it right after its 2 iterations; one never trusted (SCOUT_STEP 0, and no interval wide enough to be
    beyond doubt: DECISIVE_HALF_WIDTH inf) hands its iterate to a full solve, which converges before c0b is dropped.
    Both end with c0b dropped and at the same estimates."""
    prior, record = short_problem
    candidates = (*FREE, "c0b")
    trusted, trusted_solves = _recorded_fit(
        record, prior, monkeypatch, candidates, SCOUT_ITERATIONS=2, SCOUT_STEP=math.inf
    )
    gated, gated_solves = _recorded_fit(
        record, prior, monkeypatch, candidates, SCOUT_ITERATIONS=2, SCOUT_STEP=0.0, DECISIVE_HALF_WIDTH=math.inf
    )
    assert [e.name for e in trusted.poorly_identifiable] == [e.name for e in gated.poorly_identifiable] == ["c0b"]
    assert [scout for scout, _, _ in trusted_solves[:2]] == [True, True], trusted_solves  # dropped at the scout
    assert [scout for scout, _, _ in gated_solves[:3]] == [True, False, True], gated_solves  # after a full solve
    assert gated_solves[1][2] == "Solve_Succeeded"
    for a, b in zip(trusted.statistics.estimates, gated.statistics.estimates, strict=True):
        assert abs(a.value - b.value) <= 1e-3 * b.std, (a.name, a.value, b.value, b.std)


def test_a_scout_far_from_its_minimum_drops_a_parameter_whose_interval_is_beyond_doubt(short_problem, monkeypatch):
    """A scout never near its minimum (SCOUT_STEP 0) still drops c0b right after its 2 iterations: its interval there
    is wider than DECISIVE_HALF_WIDTH times its scale. The fit ends where the gated one (a full solve before the
    drop) ends. With the limit above that width, the scout hands its iterate to a full solve instead."""
    prior, record = short_problem
    candidates = (*FREE, "c0b")
    decisive, solves = _recorded_fit(record, prior, monkeypatch, candidates, SCOUT_ITERATIONS=2, SCOUT_STEP=0.0)
    assert [scout for scout, _, _ in solves[:2]] == [True, True], solves  # dropped at the scout
    (dropped,) = decisive.poorly_identifiable
    assert dropped.name == "c0b" and dropped.relative_half_width > pendulum.DECISIVE_HALF_WIDTH
    assert dropped.reason.endswith("at a scout's iterate"), dropped.reason
    _, above = _recorded_fit(
        record,
        prior,
        monkeypatch,
        candidates,
        SCOUT_ITERATIONS=2,
        SCOUT_STEP=0.0,
        DECISIVE_HALF_WIDTH=2 * dropped.relative_half_width,
    )
    assert above[1][0] is False, above  # a full solve, not a scout's drop
    gated, _ = _recorded_fit(
        record, prior, monkeypatch, candidates, SCOUT_ITERATIONS=2, SCOUT_STEP=0.0, DECISIVE_HALF_WIDTH=math.inf
    )
    for a, b in zip(decisive.statistics.estimates, gated.statistics.estimates, strict=True):
        assert abs(a.value - b.value) <= 1e-3 * b.std, (a.name, a.value, b.value, b.std)


def test_a_drop_at_a_scout_that_leaves_no_parameter_fails_in_one_line(short_problem, monkeypatch):
    """c0b alone, its scout never near its minimum (SCOUT_STEP 0): dropped as beyond doubt, nothing is left to fit."""
    prior, record = short_problem
    monkeypatch.setattr(pendulum, "SCOUT_ITERATIONS", 2)
    monkeypatch.setattr(pendulum, "SCOUT_STEP", 0.0)
    with pytest.raises(ResultError, match="no parameter is identifiable") as info:
        fit_pendulum(record, prior, candidates=("c0b",), uncertainty=None)
    assert "\n" not in str(info.value)


def test_with_the_profile_a_scout_at_a_minimum_hands_its_iterate_to_a_full_solve(
    short_problem, uninterrupted, monkeypatch
):
    """The profile's refits start from a converged optimum: the same scout as below is followed by a full solve, and
    the fit says it converged."""
    prior, record = short_problem
    short = uninterrupted.iterations - 1
    monkeypatch.setattr(pendulum, "SCOUT_ITERATIONS", short)
    solves = []
    solve = _Problem.solve

    def recorded(self, *args, **kwargs):
        out = solve(self, *args, **kwargs)
        solves.append((kwargs.get("scout", False), kwargs.get("iterations")))
        return out

    monkeypatch.setattr(_Problem, "solve", recorded)
    fit = fit_pendulum(record, prior, candidates=FREE, uncertainty=None, profile=True)
    assert solves[:2] == [(True, None), (False, None)], solves  # then the profile's refits
    assert fit.convergence == "converged", fit.convergence


def test_a_scout_stopped_at_a_minimum_with_every_parameter_identifiable_ends_the_fit(
    short_problem, uninterrupted, monkeypatch
):
    """A scout one iteration short of the uninterrupted solve's convergence is at its minimum (the Gauss-Newton step
    within STALL_STEP of each standard error, the simulated record agreeing): no full solve follows, the fit says
    how it ended, and its estimates lie within STALL_STEP standard errors of the uninterrupted ones."""
    prior, record = short_problem
    short = uninterrupted.iterations - 1
    fit, solves = _recorded_fit(record, prior, monkeypatch, SCOUT_ITERATIONS=short)
    assert solves == [(True, short, "Maximum_Iterations_Exceeded")], solves
    assert fit.convergence.startswith(f"a scout stopped at {short} IPOPT iterations at a minimum"), fit.convergence
    for a, b in zip(fit.statistics.estimates, uninterrupted.statistics.estimates, strict=True):
        assert abs(a.value - b.value) <= pendulum.STALL_STEP * b.std, (a.name, a.value, b.value, b.std)


def _failing_solves(monkeypatch, failures: int, far: bool = False):
    """Make the first ``failures`` solves report IPOPT's restoration failure (their iterates kept, or with ``far``
    the first one's r2 moved past its plausible range); returns the list of each solve's scout flag."""
    solve = _Problem.solve
    calls: list[bool] = []

    def failing(self, *args, **kwargs):
        theta, releases, states, stats = solve(self, *args, **kwargs)
        calls.append(kwargs.get("scout", False))
        if len(calls) <= failures:
            stats = {**stats, "success": False, "return_status": "Restoration_Failed"}
            if far and len(calls) == 1:
                theta = theta.copy()
                theta[self.free.index("r2")] *= 100.0
        return theta, releases, states, stats

    monkeypatch.setattr(_Problem, "solve", failing)
    return calls


@pytest.mark.parametrize("far, start", [(False, "the stalled estimates"), (True, "the prior")])
def test_a_solve_failed_in_ipopts_restoration_restarts_and_the_fit_ends_at_the_uninterrupted_minimum(
    short_problem, uninterrupted, monkeypatch, far, start
):
    """The first solve reports Restoration_Failed: the fit restarts from its estimates (from the prior when those are
    no device: r2 past its range), with the states CVODES simulates there, and ends where one uninterrupted solve
    ends (to a thousandth of each standard error), saying it restarted."""
    prior, record = short_problem
    calls = _failing_solves(monkeypatch, 1, far)
    fit = fit_pendulum(record, prior, candidates=FREE, uncertainty=None)
    assert calls[:2] == [True, False], calls  # the scout failed; a full solve restarted
    assert fit.convergence == f"converged from a restart at {start} (a solve had failed: IPOPT Restoration_Failed)"
    for a, b in zip(fit.statistics.estimates, uninterrupted.statistics.estimates, strict=True):
        assert abs(a.value - b.value) <= 1e-3 * b.std, (a.name, a.value, b.value, b.std)


def test_a_fit_whose_solves_keep_failing_in_restoration_fails_in_one_line_after_its_two_restarts(
    short_problem, monkeypatch
):
    prior, record = short_problem
    calls = _failing_solves(monkeypatch, 10)
    with pytest.raises(ResultError, match=r"did not converge \(IPOPT: Restoration_Failed\)") as info:
        fit_pendulum(record, prior, candidates=FREE, uncertainty=None)
    assert len(calls) == 3 and "\n" not in str(info.value)  # the solve and its two restarts


def test_the_sweep_subject_whose_full_solve_once_failed_in_restoration_reports_estimates_holding_its_truth():
    """Subject 64 of seed 1: the full solve after its scout, every candidate free, failed in IPOPT's restoration
    phase and the fit failed (one of six in the 1000); then it restarted. Since a scout drops a parameter whose
    interval is beyond doubt (DECISIVE_HALF_WIDTH) that full solve is not run at all (the restart is tested above,
    on solves made to fail); the fit converges, and the truth lies inside the intervals of r2 and I2."""
    fit, truth = _end_to_end_fit(64)
    assert fit.convergence == "converged", fit.convergence
    _assert_holds_its_truth(fit, truth)
