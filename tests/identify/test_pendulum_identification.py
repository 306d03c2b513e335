"""Identification from a synthetic pendulum test: the truth recovered within its intervals, the file round-trips."""

from __future__ import annotations

import numpy as np
import pytest

from prosthesis_sym.cli.experiments import prior_parameters
from prosthesis_sym.identify.output import parameter_toml
from prosthesis_sym.identify.pendulum import fit_pendulum, with_values
from prosthesis_sym.identify.records import pendulum_record, read_record, record_csv, with_noise
from prosthesis_sym.identify.statistics import fit_statistics
from prosthesis_sym.model import layout
from prosthesis_sym.parameters import load_parameters
from prosthesis_sym.simulate.pendulum import pendulum_runs

KNEE = layout.knee_parameters(2)


def _record(params, noise, seed):
    runs = pendulum_runs(params)
    clean = pendulum_record(runs)
    return with_noise(clean, noise, seed, ["knee_angle_rad"])


@pytest.fixture(scope="module")
def prior():
    return prior_parameters(None, None, None)


@pytest.fixture(scope="module")
def truth(prior):
    """A device that differs from the prior in the damper's 0 V terms, its voltage growth and the shank."""
    return with_values(
        prior,
        {
            "c0a": 3000.0,
            "alpha_a": 15000.0,
            "alpha_b": 65000.0,
            "r2": prior.leg.r[1] * 1.03,
            "I2": prior.leg.inertia[1] * 0.95,
        },
        "truth",
    )


@pytest.fixture(scope="module")
def fit(prior, truth):
    return fit_pendulum(_record(truth, 0.01, 3), prior)


def test_identified_parameters_contain_the_truth_in_their_intervals(fit, truth):
    values = dict(zip(KNEE.names, truth.knee_vector()))
    assert {"r2", "I2", "c0a", "alpha_a", "alpha_b"} <= {e.name for e in fit.statistics.estimates}
    for e in fit.statistics.estimates:
        assert e.identifiable
        assert e.low <= values[e.name] <= e.high, (e.name, e.low, values[e.name], e.high)


def test_residuals_are_at_the_noise_level(fit):
    ranges = np.ptp(np.concatenate(fit.measured))
    # 1 % of the range is the noise's standard deviation: a fit explains all but the noise
    assert 0.9 * 0.01 * ranges < fit.statistics.residual_rms < 1.1 * 0.01 * ranges


def test_voltage_growth_of_the_viscous_term_is_reported_poorly_identifiable(fit):
    # at 1 and 2 V the releases are nearly the same: the hysteresis, not c0(u), brakes the shank
    poor = {e.name: e for e in fit.poorly_identifiable}
    assert "c0b" in poor and poor["c0b"].reason
    assert fit.params.damper.c0b == fit.prior["c0b"]


def test_noise_free_record_recovers_the_truth_to_the_discretization(prior, truth):
    fit = fit_pendulum(_record(truth, 0.0, 0), prior)
    values = dict(zip(KNEE.names, truth.knee_vector()))
    for e in fit.statistics.estimates:
        assert e.value == pytest.approx(values[e.name], rel=1e-3), e.name
    assert fit.statistics.residual_rms < 1e-5


def test_assembled_derivatives_are_casadis_own(prior):
    """The constraints' Jacobian and the Hessian of the Lagrangian assembled from the intervals' blocks equal
    CasADi's derivatives of the whole NLP (pattern and values), at a random point off the solution."""
    import casadi as ca

    from prosthesis_sym.identify.pendulum import CANDIDATES, _Problem

    runs = pendulum_runs(prior, (0.0, 2.0), duration=0.2)
    record = pendulum_record(runs)
    problem = _Problem(record, prior, CANDIDATES)
    x, f, g = problem.x, problem.f, problem.g
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.size1())
    own = ca.Function(
        "own", [x, lam_f, lam_g], [ca.jacobian(g, x), ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])]
    )
    rng = np.random.default_rng(0)
    point = np.concatenate([problem.theta0, [0.1, 0.2], problem.states_guess])
    point += 1e-3 * rng.standard_normal(point.size)
    multipliers = rng.standard_normal(g.size1())
    jacobian, hessian = own(point, 0.7, multipliers)
    assembled_jacobian = problem.jac_g(point, [])[1]
    assembled_hessian = problem.hess_lag(point, [], 0.7, multipliers)
    for mine, theirs in ((assembled_jacobian, jacobian), (assembled_hessian, hessian)):
        assert mine.sparsity() == theirs.sparsity()
        theirs_nz = np.array(theirs.nonzeros())
        assert np.abs(np.array(mine.nonzeros()) - theirs_nz).max() <= 1e-12 * np.abs(theirs_nz).max()


def test_written_parameter_file_round_trips_through_the_loader(fit, tmp_path):
    path = tmp_path / "fit.toml"
    path.write_text(parameter_toml(fit, "rec.csv"))
    loaded = load_parameters(path)
    assert loaded.knee_vector() == pytest.approx(fit.params.knee_vector(), rel=1e-15)
    import tomllib

    table = tomllib.loads(path.read_text())["identified"]
    assert table["parameters"] == [e.name for e in fit.statistics.estimates]
    for e in fit.statistics.estimates:
        assert (
            table["estimates"][e.name]["low"]
            <= table["estimates"][e.name]["value"]
            <= table["estimates"][e.name]["high"]
        )
    assert set(table["poor"]) == {e.name for e in fit.poorly_identifiable}


def test_record_csv_round_trips(tmp_path, truth):
    record = _record(truth, 0.01, 1)
    path = tmp_path / "rec.csv"
    path.write_text(record_csv(record))
    back = read_record(path, "pendulum")
    assert [r.voltage for r in back.runs] == [r.voltage for r in record.runs]
    for a, b in zip(back.runs, record.runs):
        assert np.allclose(a.signals["knee_angle_rad"], b.signals["knee_angle_rad"], rtol=1e-8, atol=1e-9)


def test_correlated_parameters_are_reported_not_identifiable():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((200, 1))
    jacobian = np.hstack([x, x * (1 + 1e-4), rng.standard_normal((200, 1))])
    stats = fit_statistics(["a", "b", "c"], np.array([1.0, 1.0, 1.0]), jacobian, 0.01 * rng.standard_normal(200))
    assert not stats.estimate("a").identifiable and "correlated with b" in stats.estimate("a").reason
    assert stats.estimate("c").identifiable


def test_fit_figure_is_drawn_and_nothing_runs_off_it(fit, tmp_path, monkeypatch):
    from prosthesis_sym import figures
    from prosthesis_sym.identify.figures import FIGURE_FILES, pendulum_figures

    clipped = []
    real_save = figures.save_figure

    def save(fig, path, fmt=None, dpi=figures.DPI):
        clipped.extend(figures.clipped_texts(fig))
        return real_save(fig, path, fmt, dpi)

    monkeypatch.setattr(figures, "save_figure", save)
    paths = pendulum_figures(fit, tmp_path, "record 'rec.csv'")
    assert [p.name for p in paths] == list(FIGURE_FILES) and all(p.stat().st_size > 0 for p in paths)
    assert clipped == []
