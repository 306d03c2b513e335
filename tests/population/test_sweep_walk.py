"""``prosthesis-sym sweep --walk`` on a small population (seed 1, 6 subjects): the files, the fractions of the
summary against the per-subject table, the worst subjects, a subject's row against ``simulate_walk`` itself, and
the options it refuses (one line, exit status 2, no cluster started)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from prosthesis_sym.figures import clipped_texts
from prosthesis_sym.parameters import walking_subject
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.population.walk_results import WALK_FIGURES, WORST, walk_figures
from prosthesis_sym.population.walking import COLUMN_KEYS, GAIT_TARGETS, WALK_STRIDES, WalkSweepContext
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import SAFE_STANCE_KNEE, simulate_walk, walk_metrics

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

SUBJECTS = 6


@pytest.fixture(scope="module")
def walk_sweep(tmp_path_factory):
    """One ``sweep --walk`` run, its folder, its table and its summary (about 10 s on 2 workers)."""
    from prosthesis_sym.cli import main

    out = tmp_path_factory.mktemp("walk") / "sweep"
    code = main(["sweep", "--walk", "--subjects", str(SUBJECTS), "--seed", "1", "--workers", "2", "--out", str(out)])
    assert code == 0
    return out, pd.read_parquet(out / "results.parquet"), json.loads((out / "summary.json").read_text())


def test_the_walk_sweep_writes_its_table_summary_and_figures(walk_sweep):
    out, df, summary = walk_sweep
    names = ["results.parquet", "results.csv", "summary.json", "summary.txt", "sample.csv"]
    names += [f"{f}.png" for f in WALK_FIGURES]
    assert all((out / n).is_file() and (out / n).stat().st_size > 0 for n in names)
    assert len(df) == SUBJECTS and list(df["subject"]) == list(range(SUBJECTS)) and df["error"].isna().all()
    assert summary["kind"] == "walk" and summary["subjects"] == SUBJECTS and summary["errors"] == 0
    drawn = sample_population(PopulationSpec(subjects=SUBJECTS, seed=1))
    assert np.array_equal(df["height_m"].to_numpy(), [s.height_m for s in drawn])
    assert not any(c.startswith("leg_") for c in df.columns)  # the swing model's leg is not the walking subject's
    figures = walk_figures(df, WalkSweepContext())
    assert list(figures) == list(WALK_FIGURES)
    assert all(clipped_texts(fig) == [] for fig in figures.values())


def test_the_fractions_are_those_of_the_per_subject_table(walk_sweep):
    """Each verdict is recomputed from its primitive columns, and each fraction of the summary from the table."""
    out, df, summary = walk_sweep
    text = (out / "summary.txt").read_text()
    for key in COLUMN_KEYS.values():
        walks = (
            ~df[f"{key}_fell"].astype(bool)
            & (df[f"{key}_complete_strides"] == WALK_STRIDES)
            & (df[f"{key}_max_stance_knee_deg"] <= SAFE_STANCE_KNEE)
        )
        assert walks.tolist() == df[f"{key}_walks"].astype(bool).tolist(), key
        within = walks & np.logical_and.reduce([df[f"{key}_target_{t}"].astype(bool) for t in GAIT_TARGETS])
        assert within.tolist() == df[f"{key}_within_targets"].astype(bool).tolist(), key
        assert summary["walks"][key] == pytest.approx(walks.mean(), abs=0)
        assert summary["within_targets"][key] == pytest.approx(within.mean(), abs=0)
        assert summary["fell"][key] == pytest.approx(df[f"{key}_fell"].astype(bool).mean(), abs=0)
        name = summary["controller_names"][key]
        line = next(line for line in text.splitlines() if line.strip().startswith(f"{name} ({key})"))
        assert f"{100 * walks.mean():.1f} %" in line
    fault = ~df["fault_fell"].astype(bool) & (df["fault_stance_knee_deg"] <= SAFE_STANCE_KNEE)
    assert fault.tolist() == df["fault_walks"].astype(bool).tolist()
    assert summary["fault"]["still_walks"] == pytest.approx(fault.mean(), abs=0)
    # The phase-aware knee walks this population: a sweep that walks nobody would pass the checks above too.
    assert summary["walks"]["semi_active"] == 1.0 and summary["fault"]["still_walks"] == 1.0
    # the fault holds the paper damper's default, the 0 V the safe-voltage rule picked on this foot
    assert summary["walk"]["safe_voltage_V"] == 0.0 and "holds its safe voltage, 0 V)" in text


def test_the_worst_subjects_are_ranked_by_the_stance_knee_with_their_draws(walk_sweep):
    _, df, summary = walk_sweep
    worst = summary["worst"]
    assert len(worst) == min(WORST, SUBJECTS)
    knees = [w["semi_active_max_stance_knee_deg"] for w in worst]
    assert knees == sorted(knees, reverse=True)
    assert knees[0] == df["semi_active_max_stance_knee_deg"].max()
    row = df.set_index("subject").loc[worst[0]["subject"]]
    for col in ("height_m", "body_mass_kg", "damper_factor_c0a", "damper_factor_gamma_beta"):
        assert worst[0][col] == row[col]


def test_a_subjects_row_is_simulate_walks_walk_of_that_subject(walk_sweep):
    """Subject 0 walked by the reference (the Python loop and controller) gives the row's metrics exactly."""
    _, df, _ = walk_sweep
    subject = sample_population(PopulationSpec(subjects=1, seed=1))[0]
    params = walking_subject(subject.height_m, subject.body_mass_kg, damper=subject.damper())
    m = walk_metrics(simulate_walk(params, "semi-active", WALK_STRIDES))
    row = df.iloc[0]
    assert row["semi_active_knee_rms_deg"] == m.knee_rms_deg
    assert row["semi_active_swing_peak_deg"] == m.swing_peak_deg
    assert row["semi_active_stride_time"] == m.stride_time


@pytest.mark.parametrize(
    "args, words",
    [
        (["--redesign"], "--redesign"),
        (["--robust"], "--robust"),
        (["--swing", "--no-margins"], "--swing, --no-margins"),
        (["--params", "paper.toml"], "--params"),
        (["--nonlinear", "cvodes"], "--nonlinear"),
        (["--subjects", "0"], "number of subjects"),
    ],
)
def test_walk_with_an_option_it_cannot_honour_is_one_line_and_status_2(cli, tmp_path, monkeypatch, args, words):
    import prosthesis_sym.population.engine as engine

    monkeypatch.setattr(engine, "open_client", lambda *a, **k: pytest.fail("a cluster started"))
    result = cli("sweep", "--walk", "--out", str(tmp_path / "out"), *args)
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
    assert "Traceback" not in result.err
    assert not (tmp_path / "out").exists()
