"""Design on an identified leg: the fit file read back and checked, the tested prosthesis in the leg, and a family
drawn from what the test left unknown (the identified parameters within their confidence ellipsoid)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import chi2

from prosthesis_sym.design.family import (
    RESIDUAL_THIGH,
    IdentifiedTolerance,
    LegTolerance,
    SegmentTolerance,
    check_tolerance,
    identified_tolerance,
    perturbed_legs,
)
from prosthesis_sym.errors import InputError
from prosthesis_sym.identify.fitfile import identified_from_mapping, with_identified
from prosthesis_sym.parameters import KneeMount, ParameterSet, damper_preset, scaled_leg

STD = {"r2": 0.0005, "I2": 0.0008, "c0a": 150.0}
RHO = -0.6  # r2 / I2, as a pendulum's fit gives (it sees m2 r2 and I2 + m2 r2^2)


def _fit_mapping(height=1.77, mass=80.0, shift=0.004):
    """A fit file as ``identify`` writes it, of a shank whose r2 and I2 differ from the table's by ``shift``."""
    leg = scaled_leg(height, mass, with_inertia=True).as_dict()
    leg["r2"] += shift
    leg["I2"] += shift
    damper = damper_preset().as_dict()
    damper["c0a"] = 2500.0
    values = {"r2": leg["r2"], "I2": leg["I2"], "c0a": damper["c0a"]}
    corr = [[1.0, RHO, 0.2], [RHO, 1.0, -0.1], [0.2, -0.1, 1.0]]
    return {
        "leg": {"preset": "paper", "segments": 2, **leg},
        "damper": {"preset": "paper", **damper},
        "knee": dict(zip(KneeMount.names(), KneeMount().vector())),
        "identified": {
            "experiment": "pendulum",
            "record": "rec.csv",
            "samples": 903,
            "residual_rms": 0.018,
            "seconds": 2.5,
            "parameters": list(values),
            "poorly_identifiable": ["beta2"],
            "correlation": corr,
            "estimates": {
                n: {"value": v, "std": STD[n], "low": v - 1.96 * STD[n], "high": v + 1.96 * STD[n], "unit": "-"}
                for n, v in values.items()
            },
        },
    }


def _toml(data: dict, prefix: str = "") -> str:
    """A TOML text of nested tables of numbers, strings and lists (json.dumps writes each value TOML reads)."""
    lines, tables = [], []
    for key, value in data.items():
        (tables if isinstance(value, dict) else lines).append((key, value))
    text = (f"[{prefix}]\n" if prefix and lines else "") + "".join(f"{k} = {json.dumps(v)}\n" for k, v in lines)
    return text + "".join(_toml(v, f"{prefix}.{k}" if prefix else k) for k, v in tables)


@pytest.fixture()
def fit():
    return identified_from_mapping(_fit_mapping(), "fit.toml")


def _subject(height=1.77, mass=80.0):
    leg = scaled_leg(height, mass, with_inertia=True)
    return ParameterSet(leg=leg, damper=damper_preset(), knee=KneeMount(), source=leg.name)


def test_the_fit_file_reads_back_with_its_covariance(fit):
    assert fit.names == ("r2", "I2", "c0a")
    assert fit.leg_names() == ("r2", "I2")
    cov = fit.covariance(("r2", "I2"))
    assert cov[0, 1] == pytest.approx(RHO * STD["r2"] * STD["I2"], rel=1e-15)
    assert cov[1, 1] == pytest.approx(STD["I2"] ** 2, rel=1e-15)
    assert "pendulum test rec.csv (fit.toml): r2, I2, c0a identified" == fit.describe()


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d.pop("identified"), "no [identified] table"),
        (lambda d: d["identified"].update(weight=1), "unknown key(s) in [identified]: weight"),
        (lambda d: d["identified"].update(experiment="treadmill"), "experiment must be one of"),
        (lambda d: d["identified"]["estimates"]["r2"].update(std=-1.0), "std must be positive"),
        (lambda d: d["identified"]["estimates"]["r2"].update(std=float("nan")), "must be a finite number"),
        (lambda d: d["leg"].update(r2=0.3), "is not the value of the parameter tables"),
        (lambda d: d["identified"].update(parameters=["r2", "I2", "zeta"]), "not of the knee model: zeta"),
        (lambda d: d["identified"]["correlation"].pop(), "must be a 3 x 3 matrix"),
        (lambda d: d["identified"]["correlation"][0].__setitem__(1, 0.5), "symmetric"),
        # symmetric, unit diagonal, each entry in [-1, 1], and still no covariance has it
        (
            lambda d: d["identified"].update(correlation=[[1, 0.9, -0.9], [0.9, 1, 0.9], [-0.9, 0.9, 1]]),
            "not positive semidefinite",
        ),
    ],
)
def test_a_fit_file_that_no_fit_wrote_is_refused_with_the_reason(edit, words):
    data = _fit_mapping()
    edit(data)
    with pytest.raises(InputError, match="fit.toml") as err:
        identified_from_mapping(data, "fit.toml")
    assert words in str(err.value)


def test_the_tested_prosthesis_replaces_the_shank_and_damper_and_the_thigh_stays_the_subjects(fit):
    subject = _subject(1.93, 128.0)  # another subject than the fit's leg: its thigh stays, the shank is the fit's
    params = with_identified(subject, fit)
    tested = fit.params.leg
    assert params.leg.m[0] == subject.leg.m[0] and params.leg.r[0] == subject.leg.r[0]
    assert params.leg.inertia[0] == subject.leg.inertia[0] and params.leg.l == subject.leg.l
    assert params.leg.m[1] == tested.m[1] and params.leg.r[1] == fit.value_of("r2")
    assert params.leg.inertia[1] == fit.value_of("I2") and params.leg.beta[1] == tested.beta[1]
    assert params.damper.c0a == fit.value_of("c0a")


def _ellipsoid(fit, cov_scale=1.0):
    names = fit.leg_names()
    cov = fit.covariance(names) * cov_scale
    return IdentifiedTolerance(
        names, tuple(fit.value_of(n) for n in names), tuple(map(tuple, cov)), "(identified from the test)"
    )


def test_the_identified_parameters_are_drawn_within_their_ellipsoid_with_the_measured_correlation(fit):
    leg = with_identified(_subject(), fit).leg
    ellipsoid = _ellipsoid(fit)
    family = perturbed_legs(leg, identified_tolerance(ellipsoid, legs=1000))
    x = np.array([[p.leg.r[1], p.leg.inertia[1]] for p in family])
    d = x - np.array(ellipsoid.values)
    cov = np.asarray(ellipsoid.covariance)
    mahalanobis = np.einsum("ij,jk,ik->i", d, np.linalg.inv(cov), d)
    bound = chi2.ppf(0.95, 2)
    assert np.all(mahalanobis <= bound * (1 + 1e-12))
    assert np.max(mahalanobis) > 0.95 * bound  # 1000 draws reach the boundary (P(r^2 < 0.95) ^ 1000 ~ 1e-22)
    # Uniform in the ellipsoid x_hat + A u, |u| <= 1 in 2-D: covariance A A^T / 4 = chi2 S / 4. The sample
    # correlation's standard error is (1 - rho^2) / sqrt(1000) = 0.02.
    sample = np.corrcoef(x.T)[0, 1]
    assert abs(sample - RHO) < 0.08
    assert np.cov(x.T) == pytest.approx(bound * cov / 4, rel=0.15)


def test_the_identified_draws_replace_only_their_own_factors(fit):
    """The segments' uniform draws come first from each leg's generator, so every factor the test did not
    identify is the one the same family without the test draws."""
    leg = with_identified(_subject(), fit).leg
    with_test = perturbed_legs(leg, identified_tolerance(_ellipsoid(fit), legs=20))
    without = perturbed_legs(leg, identified_tolerance(None, legs=20))
    for a, b in zip(with_test, without):
        assert a.mass == b.mass and a.friction == b.friction
        assert a.com[0] == b.com[0] and a.inertia[0] == b.inertia[0]
        assert a.com[1] != b.com[1] and a.inertia[1] != b.inertia[1]


def test_the_family_names_each_source_and_the_ellipsoids_reach():
    fit = identified_from_mapping(_fit_mapping(), "fit.toml")
    text = identified_tolerance(_ellipsoid(fit)).describe()
    assert text.startswith(RESIDUAL_THIGH.describe())
    assert "shank (the fitted prosthesis, weighed: the default device tolerances)" in text
    # r2's extreme in the ellipsoid: sqrt(chi2_2(0.95)) = 2.448 standard deviations
    reach = 100 * 2.4477 * STD["r2"] / fit.value_of("r2")
    assert f"r2, I2 (identified from the test): within the fit's 95 % confidence ellipsoid (r2 +-{reach:.2g} %" in text


def test_an_ellipsoid_that_reaches_a_non_physical_leg_is_refused(fit):
    leg = with_identified(_subject(), fit).leg
    huge = _ellipsoid(fit, cov_scale=(fit.value_of("I2") / STD["I2"]) ** 2)  # I2's std as large as I2
    with pytest.raises(InputError, match="leaves the physical range"):
        check_tolerance(leg, identified_tolerance(huge))


def test_a_leg_that_does_not_hold_the_estimates_is_refused(fit):
    with pytest.raises(InputError, match="is not the identified estimate"):
        perturbed_legs(_subject().leg, identified_tolerance(_ellipsoid(fit)))
    with pytest.raises(InputError, match="needs each segment's own ranges"):
        LegTolerance(identified=_ellipsoid(fit))
    with pytest.raises(InputError, match="not a parameter the family perturbs"):
        IdentifiedTolerance(("l1",), (0.4,), ((1e-6,),), "x")
    assert isinstance(RESIDUAL_THIGH, SegmentTolerance)


def test_design_on_an_identified_leg_reports_the_fit_and_the_family_it_drew(cli, tmp_path):
    path = tmp_path / "fit.toml"
    path.write_text(_toml(_fit_mapping()))
    result = cli("design", "--height", "1.77", "--mass", "80", "--identified", str(path), "--legs", "6", "--json", "-")
    assert result.code == 0, result.err
    report = json.loads(result.out)
    assert report["subject"]["identified"]["parameters"] == ["r2", "I2", "c0a"]
    drawn = report["perturbed_legs"]["tolerance"]["identified"]
    assert drawn["names"] == ["r2", "I2"] and drawn["confidence"] == 0.95
    assert drawn["source"] == f"(identified from the pendulum test rec.csv ({path}))"
    assert [seg["source"] for seg in report["perturbed_legs"]["tolerance"]["segments"]] == [
        RESIDUAL_THIGH.source,
        "shank (the fitted prosthesis, weighed: the default device tolerances)",
    ]


@pytest.mark.parametrize(
    "content, words",
    [
        (b"a = " + b"[" * 100_000, "nested deeper than 16"),
        (b"# " + b"x" * (2**20 + 10), "larger than 1 MiB"),
        (b"[identified]\rnames = []\n", "a carriage return without a line feed"),
        (b"\xff\xfe", "not UTF-8"),
    ],
    ids=["deep", "large", "lone cr", "not utf-8"],
)
def test_an_identified_file_is_read_within_the_bounds_of_every_toml_file(cli, tmp_path, content, words):
    path = tmp_path / "fit.toml"
    path.write_bytes(content)
    result = cli("design", "--height", "1.77", "--mass", "80", "--identified", str(path))
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err


@pytest.mark.parametrize(
    "extra, words",
    [
        (("--identified", "MISSING"), "identified file not found"),
        (("--family", "identified"), "--family identified needs --identified FILE"),
        (("--identified", "FIT", "--mass-tolerance", "0.1"), "--mass-tolerance set the table family's ranges"),
        (("--identified", "FIT", "--family", "device"), "--family device needs a device"),
    ],
)
def test_an_identified_design_that_cannot_apply_is_one_line_and_status_2(cli, tmp_path, extra, words):
    path = tmp_path / "fit.toml"
    path.write_text(_toml(_fit_mapping()))
    names = {"FIT": str(path), "MISSING": str(tmp_path / "none.toml")}
    result = cli("design", "--height", "1.77", "--mass", "80", *(names.get(a, a) for a in extra))
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
