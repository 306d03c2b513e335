"""``prosthesis-sym sweep --walk --knee rotary`` on two subjects: every subject walks on the rotary MR knee under its
own controller settings (a row is ``simulate_walk``'s walk of that subject on that knee), the knee is named in the
summary and its text, each wearer's fitting session is in its row (a wearer the schedule misses walks, and faults,
on the settings its session kept), and a bad ``--knee`` or ``--fitting-walks``, or a step sweep's option (a 0
given counts), is one line and exit status 2 before any cluster starts."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from prosthesis_sym.design.walk_fitting import FITTING_WALKS
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.population.walking import WALK_STRIDES, WalkSweepContext, walk_row
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import (
    SETTING_NAMES,
    rotary_walk_settings,
    simulate_walk,
    stance_after,
    walk_and_fault,
    walk_metrics,
)
from prosthesis_sym.simulate.walk.simulation import default_safe_voltage, rotary_walk_config

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

SUBJECTS = 2


@pytest.fixture(scope="module")
def rotary_sweep(tmp_path_factory):
    """One ``sweep --walk --knee rotary`` run of two subjects on one worker, its table and summary."""
    from prosthesis_sym.cli import main

    out = tmp_path_factory.mktemp("walk_rotary") / "sweep"
    args = ["sweep", "--walk", "--knee", "rotary", "--subjects", str(SUBJECTS), "--workers", "1"]
    code = main([*args, "--no-figures", "--out", str(out)])
    assert code == 0
    return out, pd.read_parquet(out / "results.parquet"), json.loads((out / "summary.json").read_text())


def test_the_walk_sweep_names_the_rotary_knee_in_its_summary(rotary_sweep):
    out, df, summary = rotary_sweep
    assert summary["walk"]["knee"] == "rotary" and summary["subjects"] == SUBJECTS and summary["errors"] == 0
    assert "the knee: rotary, the rotary MR knee's preset" in (out / "summary.txt").read_text()
    assert df["error"].isna().all()
    # the fault's safe voltage is the rotary knee's default, not the paper damper's quarter of its v_max
    assert summary["walk"]["safe_voltage_V"] == 0.0
    assert "holds its safe voltage, 0 V)" in (out / "summary.txt").read_text()


def test_a_subjects_row_is_its_walk_on_the_rotary_knee(rotary_sweep):
    """Subject 1 on the rotary knee, walked by the reference (the Python loop and controller), gives the row's
    metrics exactly; on the paper's damper it walks otherwise (the row is not the damper's)."""
    _, df, _ = rotary_sweep
    subject = sample_population(PopulationSpec(subjects=SUBJECTS, seed=1))[1]
    params = walking_subject(subject.height_m, subject.body_mass_kg, damper=subject.damper())
    m = walk_metrics(simulate_walk(with_knee(params, "rotary"), "semi-active", WALK_STRIDES))
    row = df.iloc[1]
    assert row["semi_active_knee_rms_deg"] == m.knee_rms_deg
    assert row["semi_active_swing_peak_deg"] == m.swing_peak_deg
    assert row["semi_active_stride_time"] == m.stride_time
    paper = walk_row(subject, WalkSweepContext())
    assert paper["semi_active_knee_rms_deg"] != row["semi_active_knee_rms_deg"]


def test_an_unknown_knee_is_refused_by_the_context():
    with pytest.raises(ValueError, match="knee must be one of"):
        WalkSweepContext(knee="hydraulic")


@pytest.mark.parametrize("walks", [-1, 2.5, True])
def test_a_bad_fitting_session_is_refused_by_the_context(walks):
    with pytest.raises(ValueError, match="fitting_walks must be an integer >= 0"):
        WalkSweepContext(knee="rotary", fitting_walks=walks)


def test_the_rows_record_each_wearers_fitting_session(rotary_sweep):
    """Subjects 0 and 1 meet every gait target on the schedule's settings: one walk each, nothing moved, the kept
    settings the schedule's; the summary says how many walks the sessions took."""
    _, df, summary = rotary_sweep
    assert df["semi_active_fitting_walks"].tolist() == [1, 1]
    assert not df["semi_active_settings_moved"].any()
    assert (df["semi_active_scheduled_within_targets"] == df["semi_active_within_targets"]).all()
    subject = sample_population(PopulationSpec(subjects=SUBJECTS, seed=1))[1]
    params = with_knee(walking_subject(subject.height_m, subject.body_mass_kg, damper=subject.damper()), "rotary")
    for name, value in rotary_walk_settings(params).items():
        assert df.iloc[1][f"semi_active_setting_{name}"] == value
    assert summary["walk"]["fitting_walks"] == FITTING_WALKS
    assert summary["fitting"]["settings_moved"] == 0 and summary["fitting"]["settings_tried"] == SUBJECTS


def test_a_wearer_the_schedule_misses_walks_and_faults_on_the_fitted_settings():
    """Subject 3 misses the heel strike on the schedule's settings; its row is the walk on the settings its session
    kept (within every gait target), and the fault is walked on those settings too."""
    subject = sample_population(PopulationSpec(subjects=4, seed=1))[3]
    row = walk_row(subject, WalkSweepContext(knee="rotary"))
    assert row["error"] is None
    assert not row["semi_active_scheduled_within_targets"] and row["semi_active_settings_moved"]
    assert row["semi_active_within_targets"] and 1 < row["semi_active_fitting_walks"] <= FITTING_WALKS
    params = with_knee(walking_subject(subject.height_m, subject.body_mass_kg, damper=subject.damper()), "rotary")
    settings = {name: row[f"semi_active_setting_{name}"] for name in SETTING_NAMES}
    config = rotary_walk_config(params, settings, default_safe_voltage(params))
    branch = walk_and_fault(params, WALK_STRIDES, config=config)
    assert row["semi_active_knee_rms_deg"] == walk_metrics(branch.walk).knee_rms_deg
    assert row["fault_stance_knee_deg"] == stance_after(branch.fault)[0]
    unfitted = walk_row(subject, WalkSweepContext(knee="rotary", fitting_walks=0))
    assert not unfitted["semi_active_within_targets"] and "semi_active_fitting_walks" not in unfitted


@pytest.mark.parametrize(
    "args, words",
    [
        (["--walk", "--knee", "hydraulic"], "--knee: invalid choice: 'hydraulic'"),
        (["--knee", "rotary"], "--knee rotary chooses the knee the walking subjects walk on: it needs --walk"),
        (["--walk", "--fitting-walks", "3"], "--fitting-walks fits the rotary knee's settings to each wearer"),
        (["--walk", "--knee", "rotary", "--fitting-walks", "-1"], "--fitting-walks"),
        (["--walk", "--train-seed", "0"], "--walk cannot be combined with --train-seed"),  # a 0 is given too
        (["--walk", "--redesign"], "--walk cannot be combined with --redesign"),
    ],
)
def test_a_bad_knee_is_one_line_and_status_2(cli, tmp_path, monkeypatch, args, words):
    import prosthesis_sym.population.engine as engine

    monkeypatch.setattr(engine, "open_client", lambda *a, **k: pytest.fail("a cluster started"))
    result = cli("sweep", "--out", str(tmp_path / "out"), *args)
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
    assert "Traceback" not in result.err
    assert not (tmp_path / "out").exists()
