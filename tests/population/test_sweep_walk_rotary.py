"""``prosthesis-sym sweep --walk --knee rotary`` on two subjects: every subject walks on the rotary MR knee under its
own controller settings (a row is ``simulate_walk``'s walk of that subject on that knee), the knee is named in the
summary and its text, and a bad ``--knee`` is one line and exit status 2 before any cluster starts."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.population.walking import WALK_STRIDES, WalkSweepContext, walk_row
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import simulate_walk, walk_metrics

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


@pytest.mark.parametrize(
    "args, words",
    [
        (["--walk", "--knee", "hydraulic"], "--knee: invalid choice: 'hydraulic'"),
        (["--knee", "rotary"], "--knee rotary chooses the knee the walking subjects walk on: it needs --walk"),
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
