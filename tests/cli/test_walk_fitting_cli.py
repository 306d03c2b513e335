"""``prosthesis-sym simulate walk --fitting-walks N``: a wearer the rotary knee's schedule misses is fitted before
the walks, and every semi-active walk (the targets' other hips and cadences too) is on the settings the session
kept; a wearer the schedule fits keeps the schedule's settings; a session on a knee without settings, on too few
strides, with a bad budget or with ``--faults`` is one line and exit status 2."""

from __future__ import annotations

import json

import pytest

from prosthesis_sym.design.walk_fitting import fit_walk_settings
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import simulate_walk_c, walk_metrics
from prosthesis_sym.simulate.walk.simulation import default_safe_voltage, rotary_walk_config

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

MISSED_BY_THE_SCHEDULE = 3
"""Subject 3 of the walking population's seed 1 (1.551 m, 78.4 kg): its knee lands more than 5 deg flexed on the
schedule's settings (``tests/design/test_walk_fitting.py``)."""


@pytest.fixture(scope="module")
def wearer():
    subject = sample_population(PopulationSpec(subjects=MISSED_BY_THE_SCHEDULE + 1, seed=1))[MISSED_BY_THE_SCHEDULE]
    params = with_knee(walking_subject(subject.height_m, subject.body_mass_kg), "rotary")
    return subject, params


def test_a_wearer_the_schedule_misses_walks_and_is_judged_on_the_settings_the_session_kept(cli, wearer):
    subject, params = wearer
    args = ["--height", repr(subject.height_m), "--mass", repr(subject.body_mass_kg), "--knee", "rotary"]
    result = cli(
        "simulate", "walk", *args, "--controller", "semi-active", "--fitting-walks", "40", "--targets", "--json", "-"
    )
    assert result.code == 0, result.err
    data = json.loads(result.out)
    fitting = data["fitting"]
    assert fitting["moved"] and fitting["met"] and not fitting["scheduled_met"]
    assert fitting["settings"] == fit_walk_settings(params, 40, seed=0).settings
    config = rotary_walk_config(params, fitting["settings"], default_safe_voltage(params))
    kept = walk_metrics(simulate_walk_c(params, "semi-active", 10, config=config))
    assert data["metrics"]["semi-active"] == json.loads(json.dumps(kept.as_dict()))
    slower = walk_metrics(simulate_walk_c(params, "semi-active", 10, cadence=0.85, config=config))
    row = next(t for t in data["targets"] if "85 % cadence" in t["name"])
    assert row["measured"].startswith(f"{slower.swing_peak_deg:.1f} deg")


def test_a_wearer_the_schedule_fits_keeps_the_schedules_settings(cli):
    result = cli("simulate", "walk", "--knee", "rotary", "--controller", "semi-active", "--fitting-walks", "40")
    assert result.code == 0, result.err
    lines = [line for line in result.out.splitlines() if line.startswith(("fitting session", "  settings:"))]
    assert "the schedule's settings meet every per-walk target: kept" in lines[0]
    assert "(schedule" not in lines[1] and "v_stance_flexion 0.37 Vmax" in lines[1]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--fitting-walks", "3"], "--fitting-walks fits the rotary knee's settings to the wearer: it needs --knee"),
        (["--knee", "rotary", "--fitting-walks", "-1"], "--fitting-walks"),
        (["--knee", "rotary", "--fitting-walks", "3", "--strides", "4"], "--fitting-walks needs --strides 5 or more"),
        (["--knee", "rotary", "--faults", "--fitting-walks", "3"], "--faults cannot be combined with --fitting-walks"),
    ],
)
def test_a_bad_fitting_session_is_one_line_and_status_2(cli, args, words):
    result = cli("simulate", "walk", *args)
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
    assert "Traceback" not in result.err
