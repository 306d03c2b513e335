"""The end to end with a pendulum test (``sweep --redesign --identify``): the hidden true legs, one subject's whole
row, and the summary's fractions counted as documented."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json

import numpy as np
import pandas as pd
import pytest

from prosthesis_sym.cli import main
from prosthesis_sym.design.family import DEFAULT_FAMILY
from prosthesis_sym.errors import InputError
from prosthesis_sym.parameters import device_leg, device_preset
from prosthesis_sym.population.evaluate import IDENTIFY_CONTROLLERS, IdentifyOptions, evaluate_subject, nominal_context
from prosthesis_sym.population.identified import NOISE_STREAM, TRUE_LEG_STREAM, true_leg, true_leg_seed
from prosthesis_sym.population.identified_results import identified_lines, identified_summary, meets_on_true_leg
from prosthesis_sym.population.sampling import PopulationSpec, sample_population

DEVICE = device_preset()


def _subjects(n: int, seed: int = 1):
    return sample_population(PopulationSpec(subjects=n, seed=seed, device=DEVICE))


def test_true_legs_are_reproducible_per_subject_and_differ_between_subjects_and_seeds():
    a, b = _subjects(2)
    assert true_leg(a, 1) == true_leg(a, 1)
    # The draws' factors (the description), not only the legs they scale, differ.
    assert true_leg(a, 1)[1] != true_leg(b, 1)[1]
    assert true_leg(a, 1)[1] != true_leg(a, 2)[1]
    assert true_leg_seed(1, 0, TRUE_LEG_STREAM) != true_leg_seed(1, 0, NOISE_STREAM)


def test_true_legs_lie_within_the_residual_thighs_and_the_devices_tolerances():
    tol = DEVICE.tolerance
    for subject in _subjects(40, seed=5):
        nominal = device_leg(subject.height_m, subject.body_mass_kg, DEVICE)
        truth, _ = true_leg(subject, 5)
        ratio = {
            "m": np.divide(truth.m, nominal.m),
            "r": np.divide(truth.r, nominal.r),
            "I": np.divide(truth.inertia, nominal.inertia),
            "beta": np.divide(truth.beta, nominal.beta),
        }
        shank = {"m": tol.shank_mass, "r": tol.shank_com, "I": tol.shank_inertia, "beta": tol.knee_friction}
        thigh = {"m": 0.30, "r": 0.15, "I": 0.40, "beta": 0.5}  # RESIDUAL_THIGH
        for quantity, factors in ratio.items():
            assert abs(factors[1] - 1.0) <= shank[quantity] + 1e-12, quantity
            assert abs(factors[0] - 1.0) <= thigh[quantity] + 1e-12, quantity
        assert truth.l == nominal.l


def test_the_end_to_end_needs_the_per_subject_redesign():
    ctx = nominal_context()
    with pytest.raises(InputError, match="redesign"):
        dataclasses.replace(ctx, identify=IdentifyOptions())
    with pytest.raises(InputError):
        IdentifyOptions(noise=1.5)


def _row(meets: dict[str, bool | None], box: bool | None = True, converged: bool = True) -> dict:
    row: dict = {"subject": 0, "true_leg_box_has_design": box, "fit_converged": converged}
    for key, value in meets.items():
        if value is not None:
            row[f"{key}_lin_meets_specs"] = value
            row[f"{key}_nl_meets_specs"] = value
    return row


def test_summary_counts_the_three_fractions_and_the_identified_share_of_the_true_leg_successes():
    rows = [
        _row({"true_leg": True, "identified": True, "table_rule": False}),
        _row({"true_leg": True, "identified": False, "table_rule": True}),
        _row({"true_leg": True, "identified": None, "table_rule": False}, converged=False),  # the fit failed
        _row({"true_leg": False, "identified": True, "table_rule": False}, box=False),  # no design in the box
    ]
    summary = identified_summary(pd.DataFrame(rows))
    assert {k: v["subjects"] for k, v in summary["meets"].items()} == {"true_leg": 3, "identified": 2, "table_rule": 1}
    assert summary["true_leg_no_design_in_box"] == 1
    assert summary["of_true_leg_meeting"] == {"identified": pytest.approx(1 / 3), "table_rule": pytest.approx(1 / 3)}
    assert summary["target_met"] is False
    assert summary["fits"]["converged"] == 3
    text = "\n".join(identified_lines(summary, dict(IDENTIFY_CONTROLLERS)))
    assert "for 1 no design in the box meets it" in text and "missed" in text


def test_a_design_meets_on_the_true_leg_only_when_linear_and_nonlinear_both_do():
    df = pd.DataFrame(
        [
            {"k_lin_meets_specs": True, "k_nl_meets_specs": True},
            {"k_lin_meets_specs": True, "k_nl_meets_specs": False},
            {"k_lin_meets_specs": None, "k_nl_meets_specs": True},
        ]
    )
    assert meets_on_true_leg(df, "k").tolist() == [True, False, False]


@pytest.fixture(scope="module")
def one_subject(tmp_path_factory):
    """``sweep --redesign --identify`` of one subject, as a user runs it: its row (results.parquet), its summary
    (summary.json) and what it printed."""
    out = tmp_path_factory.mktemp("e2e") / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(io.StringIO()):
        code = main(
            ["sweep", "--redesign", "--identify", "--subjects", "1", "--workers", "1", "--no-figures"]
            + ["--out", str(out)]
        )
    assert code == 0
    row = pd.read_parquet(out / "results.parquet").iloc[0].to_dict()
    summary = json.loads((out / "summary.json").read_text())
    return row, summary, printed.getvalue()


def test_one_subject_is_identified_designed_three_ways_and_verified_on_its_true_leg(one_subject):
    row, summary, _ = one_subject
    assert row["error"] is None, row["error"]
    assert row["fit_converged"] and row["fit_cpu_s"] > 0
    subject = _subjects(1)[0]  # the sweep's subject 0 of seed 1, wearing the typical device
    truth, _ = true_leg(subject, 1)
    assert row["true_r2"] == truth.r[1] and row["true_I2"] == truth.inertia[1]
    assert row["height_m"] == subject.height_m and row["leg_m2"] == DEVICE.shank_mass
    assert set(row["fit_parameters"].split()) >= {"r2", "I2"}  # what a pendulum identifies of the shank
    for key in IDENTIFY_CONTROLLERS:
        for column in ("stable", "lin_meets_specs", "nl_meets_specs", "meets_specs", "box_has_design", "Kp"):
            assert f"{key}_{column}" in row, (key, column)
    # The true-leg design is judged on the leg it was designed for: its own verdict is the true leg's.
    assert row["true_leg_meets_specs"] == (row["true_leg_lin_meets_specs"] and row["true_leg_nl_meets_specs"])
    # The identified design went through the identified family, the Winter-scaled one through the table's;
    # the true-leg design through none.
    assert row["identified_perturbed_legs"] == DEFAULT_FAMILY
    assert row["table_rule_perturbed_legs"] == DEFAULT_FAMILY
    assert "true_leg_perturbed_legs" not in row or pd.isna(row["true_leg_perturbed_legs"])


def test_the_summary_of_an_identified_sweep_states_the_fractions(one_subject):
    row, summary, printed = one_subject
    assert summary["perturbed"] is None and summary["identify"]["subjects"] == 1
    assert set(summary["meets_specs"]) == {"pid", "pi", *IDENTIFY_CONTROLLERS}
    assert summary["population"]["device"]["name"] == "typical"
    assert "end to end" in printed
    met = summary["identify"]["meets"]["true_leg"]["subjects"]
    assert ("of the 1 whose true-leg design meets it" in printed) == bool(met)


def test_a_step_sweeps_evaluation_refuses_an_end_to_end_context():
    ctx = dataclasses.replace(nominal_context(redesign=True), identify=IdentifyOptions())
    with pytest.raises(ValueError, match="identified"):
        evaluate_subject(_subjects(1)[0], ctx)


def test_summary_counts_the_fits_recovered_by_a_restart_or_at_a_minimum():
    rows = [_row({"true_leg": True, "identified": True, "table_rule": False}) for _ in range(5)]
    rows[0]["fit_convergence"] = "converged"
    rows[1]["fit_convergence"] = "converged from a restart at the prior (a solve had stopped at 100 iterations)"
    rows[2]["fit_convergence"] = "stopped at 100 IPOPT iterations at a minimum: ..."
    rows[3]["fit_convergence"] = "a scout stopped at 10 IPOPT iterations at a minimum: ..."
    rows[4]["fit_converged"] = False  # failed: no convergence column
    summary = identified_summary(pd.DataFrame(rows))
    assert summary["fits"]["converged"] == 4
    fits = summary["fits"]
    assert (fits["restarted"], fits["stalled_at_minimum"], fits["scout_at_minimum"]) == (1, 1, 1)
    text = "\n".join(identified_lines(summary, dict(IDENTIFY_CONTROLLERS)))
    assert (
        "converged: 4 of 5 (1 after a restart, 1 stopped at the iteration limit at a minimum, "
        "1 ended at a scout at a minimum)" in text
    )
