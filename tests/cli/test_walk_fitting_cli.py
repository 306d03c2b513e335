"""``prosthesis-sym simulate walk --fitting-walks N``: a wearer the rotary knee's schedule misses is fitted before
the walks, and every semi-active walk (the targets' other hips and cadences too) is on the settings the session
kept; a wearer the schedule fits keeps the schedule's settings; ``--write-settings`` writes the kept settings as a
``[controller]`` table that ``--params`` reads back into the same walk, to the bit; a session or a settings file
on a knee without settings, on too few strides, with a bad budget, for a controller it does not set or with
``--faults`` (a 0 given counts), and a ``[controller]`` table the controller refuses, are one line and exit status 2."""

from __future__ import annotations

import json

import pytest

from prosthesis_sym.design.walk_fitting import fit_walk_settings
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import simulate_walk_c, walk_metrics
from prosthesis_sym.simulate.walk.simulation import (
    WEAK_HIP_STIFFNESS,
    Wearer,
    default_safe_voltage,
    rotary_walk_config,
)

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


def test_a_wearer_the_schedule_misses_walks_and_is_judged_on_the_settings_the_session_kept(cli, wearer, tmp_path):
    subject, params = wearer
    args = ["--height", repr(subject.height_m), "--mass", repr(subject.body_mass_kg), "--knee", "rotary"]
    settings = tmp_path / "fitted.toml"
    session = ["--fitting-walks", "40", "--targets", "--write-settings", str(settings)]
    result = cli("simulate", "walk", *args, "--controller", "semi-active", *session, "--json", "-")
    assert result.code == 0, result.err
    data = json.loads(result.out)
    fitting = data["fitting"]
    assert fitting["moved"] and fitting["met"] and not fitting["start_met"] and fitting["start"] == "schedule"
    assert fitting["settings"] == fit_walk_settings(params, 40, seed=0).settings
    config = rotary_walk_config(params, fitting["settings"], default_safe_voltage(params))
    weak = Wearer(WEAK_HIP_STIFFNESS)
    kept = walk_metrics(simulate_walk_c(params, "semi-active", 10, config=config))
    assert data["metrics"]["semi-active"] == json.loads(json.dumps(kept.as_dict()))
    # the targets' own walks, on the kept settings: each row tells them from the schedule's, to its printed digit
    rows = {t["name"]: t["measured"] for t in data["targets"]}
    for name, kwargs, metric in [
        ("semi-active at 115 % cadence: swing peak", {"cadence": 1.15}, "swing_peak_deg"),
        (f"weak hip ({WEAK_HIP_STIFFNESS:g} N m/rad): semi-active", {"wearer": weak}, "max_stance_knee_deg"),
    ]:
        fitted = getattr(walk_metrics(simulate_walk_c(params, "semi-active", 10, config=config, **kwargs)), metric)
        scheduled = getattr(walk_metrics(simulate_walk_c(params, "semi-active", 10, **kwargs)), metric)
        assert rows[name].startswith(f"{fitted:.1f} deg") and f"{fitted:.1f}" != f"{scheduled:.1f}", name
    again = cli("simulate", "walk", *args, "--controller", "semi-active", "--params", str(settings), "--json", "-")
    assert again.code == 0, again.err
    assert json.loads(again.out)["runs"]["semi-active"] == data["runs"]["semi-active"]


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
        (["--knee", "rotary", "--fitting-walks", "-1"], "--fitting-walks must be at least 0"),
        (["--knee", "rotary", "--fitting-walks", "99999"], "--fitting-walks must be at most 10000"),
        (["--knee", "rotary", "--controller", "passive-0", "--fitting-walks", "3"], "--controller passive-0 does not"),
        (["--knee", "rotary", "--faults", "--fitting-walks", "0"], "--faults cannot be combined with --fitting-walks"),
        (["--knee", "rotary", "--faults", "--fault-at", "0"], "--faults cannot be combined with --fault-at"),
        (["--knee", "rotary", "--fitting-walks", "3", "--strides", "4"], "--fitting-walks needs --strides 5 or more"),
        (["--knee", "rotary", "--faults", "--fitting-walks", "3"], "--faults cannot be combined with --fitting-walks"),
        (["--write-settings", "{tmp}/s.toml"], "--write-settings writes the rotary knee's walking settings: it needs"),
        (
            ["--knee", "rotary", "--faults", "--write-settings", "{tmp}/s.toml"],
            "cannot be combined with --write-settings",
        ),
        (
            ["--params", "{tmp}/rotary.toml"],
            "the rotary knee's walking settings, and this subject's knee is the paper's",
        ),
        (
            ["--knee", "rotary", "--params", "{tmp}/crossed.toml"],
            "[controller] swing_brake_start = 80, swing_brake_full = 60",
        ),
        (
            ["--knee", "rotary", "--params", "{tmp}/unknown.toml"],
            "unknown key(s) in [controller]: v_swing; allowed: safe_voltage",
        ),
    ],
)
def test_a_bad_fitting_session_or_settings_file_is_one_line_and_status_2(cli, tmp_path, args, words):
    (tmp_path / "rotary.toml").write_text("[controller]\nv_terminal = 0.4\n")
    (tmp_path / "crossed.toml").write_text("[controller]\nswing_brake_start = 80\nswing_brake_full = 60\n")
    (tmp_path / "unknown.toml").write_text("[controller]\nv_swing = 0.4\n")
    result = cli("simulate", "walk", *(a.replace("{tmp}", str(tmp_path)) for a in args))
    assert result.code == 2
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
    assert "Traceback" not in result.err
    assert not (tmp_path / "s.toml").exists()


def test_the_targets_are_read_on_walks_at_winters_cadence_whatever_cadence_the_table_walks(cli):
    """The table's walks at another cadence, or faulted, are not the targets' nominal walks: the targets walk their
    own (the stance and swing of the nominal rows are the semi-active knee's at Winter's cadence)."""
    result = cli(
        "simulate",
        "walk",
        "--knee",
        "rotary",
        "--controller",
        "semi-active",
        "--cadence",
        "0.9",
        "--targets",
        "--json",
        "-",
    )
    assert result.code == 0, result.err
    data = json.loads(result.out)
    params = with_knee(walking_subject(1.77, 80.0), "rotary")
    nominal = walk_metrics(simulate_walk_c(params, "semi-active", 10))
    slower = data["metrics"]["semi-active"]["swing_peak_deg"]
    row = next(t for t in data["targets"] if t["name"] == "semi-active: swing flexion peak")
    assert (
        row["measured"].startswith(f"{nominal.swing_peak_deg:.1f} deg")
        and f"{slower:.1f}" != f"{nominal.swing_peak_deg:.1f}"
    )
