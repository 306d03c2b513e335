"""The walk on the rotary MR knee: the Python stepper and the C loop walk the same walk, the semi-active knee walks
ten strides without a fall, the brake only dissipates, the fixed step resolves it, the command line selects it.

The C loop and ``simulate_walk`` perform the same floating-point operations in the same order (as for the paper's
damper, ``tests/simulate/test_walk_c_loop.py``), so their comparison is of the bytes, with no tolerance. A subject
other than the default (1.6 m, 70 kg, a brake off its preset's plates and coil) so that nothing the default hides
passes by accident.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from prosthesis_sym.cli import main
from prosthesis_sym.model import layout
from prosthesis_sym.parameters import rotary_knee_preset, walking_subject, with_knee
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import RK4_SUBSTEPS, simulate_walk, walk_metrics
from prosthesis_sym.simulate.walk.c_loop import simulate_walk_c
from prosthesis_sym.simulate.walk.simulation import (
    Wearer,
    coil_resistance,
    knee_controller_config,
    knee_voltage_max,
    rotary_walk_config,
)

from .test_walk_c_loop import assert_same_walk

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

COIL = layout.walk_rotary_state().index("coil_current")


@pytest.fixture(scope="module")
def subject():
    brake = dataclasses.replace(rotary_knee_preset(), surfaces=18.0, r_outer=0.044, turns=60.0, name="perturbed")
    return walking_subject(1.6, 70.0, rotary_knee=brake)


@pytest.fixture(scope="module")
def default_rotary():
    return with_knee(walking_subject(), "rotary")


@pytest.fixture(scope="module")
def semi_run(default_rotary):
    return simulate_walk(default_rotary, "semi-active", 10)


@pytest.mark.parametrize("controller", ["semi-active", "passive-0", "passive-max"])
def test_the_c_loop_walks_the_python_steppers_rotary_walk_to_the_bit(subject, controller):
    python = simulate_walk(subject, controller, 3)
    assert python.actuator == "rotary"
    assert_same_walk(simulate_walk_c(subject, controller, 3), python)


def test_the_coil_starts_at_the_steady_current_of_the_first_command(subject):
    run = simulate_walk(subject, "passive-max", 1)
    volts = knee_voltage_max(subject)
    assert run.state[0, COIL] == volts / coil_resistance(subject)
    assert run.state[0, COIL] == pytest.approx(subject.rotary_knee.current_max, rel=1e-12)  # R i_max held


def test_the_voltage_controllers_drive_the_coil_within_the_drivers_current(subject):
    """The controllers' largest voltage is the one whose steady current is the driver's current_max, so from any
    current below it the coil current stays below it (to the RK4's rounding)."""
    assert knee_controller_config(subject).v_max == knee_voltage_max(subject)
    assert knee_voltage_max(subject) <= subject.rotary_knee.voltage_max
    run = simulate_walk(subject, "semi-active", 3)
    assert np.all(run.voltage <= knee_voltage_max(subject)) and np.all(run.voltage >= 0.0)
    assert np.max(run.state[:, COIL]) <= subject.rotary_knee.current_max * (1 + 1e-9)


def test_ten_semi_active_strides_on_the_rotary_knee_walk_without_a_fall(semi_run):
    m = walk_metrics(semi_run)
    assert not semi_run.fell and len(semi_run.heel_strikes) == 11
    assert semi_run.actuator == "rotary"
    assert np.max(semi_run.state[:, COIL]) > 0.5  # A: the controller did drive the coil (0.92 A at most here)
    assert m.passive


def test_the_brake_only_dissipates(semi_run):
    """``P = tau_knee phidot`` is the power into the brake: >= 0 at every sample (its torque has the sign of the
    knee rate, so the power it gives the leg, ``-P``, is never positive), and its integral W never decreases."""
    power = semi_run.output("P")
    torque, rate = semi_run.output("tau_d"), semi_run.output("phidot")
    assert np.all(power >= 0.0)
    assert np.array_equal(power == 0.0, torque * rate == 0.0)
    assert np.all(np.diff(semi_run.work) >= 0.0)
    assert np.all(semi_run.output("S") == 0.0) and np.all(semi_run.alpha_term == 0.0)


def test_the_fixed_step_agrees_with_an_eight_times_finer_step(default_rotary):
    """The semi-active walk's knee angle at every sample with RK4_SUBSTEPS and with 8 times as many (the
    docstring of RK4_SUBSTEPS: 0.01 deg measured; the damper's test allows 0.5 deg against a 4 times finer step)."""
    coarse = simulate_walk(default_rotary, "semi-active", 2)
    fine = simulate_walk(default_rotary, "semi-active", 2, substeps=8 * RK4_SUBSTEPS)
    n = min(coarse.time.size, fine.time.size)
    assert coarse.heel_strikes == pytest.approx(fine.heel_strikes, abs=2 * coarse.Ts)
    assert np.max(np.abs(np.degrees(coarse.knee_flexion[:n] - fine.knee_flexion[:n]))) < 0.5


def test_the_ideal_torque_actuator_stays_the_torque_model_with_a_rotary_knee(subject):
    run = simulate_walk(subject, "torque", 1)
    assert run.actuator == "torque" and run.state.shape[1] == layout.walk_torque_state().size


def _rotary_file(tmp_path, extra: str = "") -> str:
    path = tmp_path / "rotary.toml"
    path.write_text('[knee]\nactuator = "rotary"\n' + extra)
    return str(path)


def test_simulate_walk_walks_the_params_files_rotary_knee_and_says_so(tmp_path, capsys):
    argv = ["simulate", "walk", "--controller", "passive-0", "--strides", "1", "--json", "-"]
    assert main([*argv, "--params", _rotary_file(tmp_path)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["knee"]["actuator"] == "rotary" and data["knee"]["name"] == "rotary"
    assert main([*argv, "--knee", "rotary"]) == 0
    assert json.loads(capsys.readouterr().out)["knee"] == data["knee"]
    assert main([*argv]) == 0
    assert json.loads(capsys.readouterr().out)["knee"]["actuator"] == "paper"
    assert main(["simulate", "walk", "--controller", "passive-0", "--strides", "1", "--knee", "rotary"]) == 0
    assert "rotary MR knee rotary (coil" in capsys.readouterr().out


def test_knee_paper_walks_the_damper_whatever_the_file_says(tmp_path, capsys):
    argv = ["simulate", "walk", "--controller", "passive-0", "--strides", "1", "--json", "-", "--knee", "paper"]
    assert main([*argv, "--params", _rotary_file(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["knee"]["actuator"] == "paper"


@pytest.mark.parametrize(
    "extra, message",
    [
        ("[knee.rotary]\nsurfaces = 0.0\n", "surfaces"),
        ("[knee.rotary]\nsurfaces = 2.5\n", "surfaces must be a whole number"),
        ("[knee.rotary]\nr_inner = 0.05\n", "r_inner = 0.05 m must be less than r_outer"),
        ("[knee.rotary]\ngap = -1e-4\n", "gap"),
        ("[knee.rotary]\nplates = 20\n", "unknown key(s) in [knee.rotary]: plates"),
    ],
)
def test_a_bad_rotary_knee_in_the_params_file_is_one_line_and_status_2(extra, message, tmp_path, capsys):
    assert main(["simulate", "walk", "--params", _rotary_file(tmp_path, extra), "--strides", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_an_unknown_knee_is_one_line_and_status_2(capsys):
    with pytest.raises(SystemExit) as exit_:  # argparse's choices: its exit, through the one-line parser
        main(["simulate", "walk", "--knee", "hydraulic"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--knee" in err[0], err


def test_the_rotary_knee_walks_under_its_own_settings_not_the_paper_dampers():
    """knee_controller_config gives the default subject's rotary knee ROTARY_WALK_SETTINGS, in their units (fractions of v_max,
    degrees, fractions of the weight); the paper's damper keeps the controller's defaults, but for the safe voltage
    the rule picked for it (0 V, :data:`SAFE_VOLTAGE_FRACTIONS`)."""
    from prosthesis_sym.control.walk import walk_controller_config
    from prosthesis_sym.simulate.walk.schedule import ROTARY_WALK_SETTINGS

    rotary = with_knee(walking_subject(), "rotary")
    config = knee_controller_config(rotary)
    v_max = knee_voltage_max(rotary)
    assert config.v_max == v_max
    assert config.v_stance_flexion == ROTARY_WALK_SETTINGS["v_stance_flexion"] * v_max
    assert config.swing_brake_start == np.radians(ROTARY_WALK_SETTINGS["swing_brake_start"])
    assert config.load_fraction == ROTARY_WALK_SETTINGS["load_fraction"]
    paper = walking_subject()
    assert knee_controller_config(paper) == walk_controller_config(
        paper.damper, paper.walking.body_mass, paper.leg.g, safe_voltage=0.0
    )


def test_least_by_scan_finds_the_lower_of_two_minima_a_golden_section_misses():
    """The tuned constant voltage's search: on a cost with a narrow minimum near 0 V and a wide one at 60 % of
    v_max (the rotary knee's shape on the two-point foot: it walked best near a twentieth of v_max), the scan finds the narrow one's
    bracket and the golden section its minimum."""
    from prosthesis_sym.simulate.walk.simulation import least_by_scan

    def cost(v):
        return min(1.0 + (v - 0.35) ** 2, 3.0 + 0.1 * (v - 4.4) ** 2)

    found = least_by_scan(cost, 7.4, iterations=30)
    assert abs(found - 0.35) < 1e-3
    assert cost(found) < 3.0


def test_the_tuned_constant_voltage_is_one_whose_walk_takes_every_stride(monkeypatch):
    """A voltage whose walk stops striding costs more than any that walks every stride, however small its knee
    RMS over the strides it took (the rotary knee's least RMS was 0.515 V, a walk standing still after two strides).
    The walks here are stand-ins: below 3 V a walk stops after two strides with an RMS of 5 deg; at and above,
    it takes every stride with an RMS growing from 10 deg; the search must pick 3 V's neighbourhood, not 0."""
    from types import SimpleNamespace

    from prosthesis_sym.simulate.walk import simulation

    def walk(params, controller, strides, cadence, wearer):
        v = controller.voltage
        kept = strides if v >= 3.0 else 2
        return SimpleNamespace(complete_strides=kept, rms=5.0 if v < 3.0 else 10.0 + v)

    monkeypatch.setattr(simulation, "simulate_walk", walk)
    monkeypatch.setattr(
        simulation, "walk_metrics", lambda run, first: SimpleNamespace(fell=False, knee_rms_deg=run.rms)
    )
    monkeypatch.setattr(simulation, "knee_voltage_max", lambda params: 7.4)
    found = simulation.tuned_constant_voltage(None, simulation.Wearer(), strides=5)
    assert 3.0 <= found < 3.0 + 0.125 * 7.4


def test_the_controller_search_script_scores_the_present_settings_first(capsys):
    """scripts/tune_walk_controller.py starts from the wearer's scheduled settings (ROTARY_WALK_SETTINGS for the
    default subject) and reports their score and the best."""
    import importlib.util

    from prosthesis_sym.runtime.functions import PROJECT_ROOT

    spec = importlib.util.spec_from_file_location("tune", PROJECT_ROOT / "scripts" / "tune_walk_controller.py")
    tune = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tune)
    assert tune.main(["--evaluations", "1"]) == 0
    out = capsys.readouterr().out
    start = float(out.split("start: score ")[1].split()[0])
    best = float(out.split("best score ")[1].split()[0])
    assert best == start and 0.0 <= start < 5.0, out


def test_the_controller_search_leaves_an_ignored_target_out_and_refuses_an_unknown_one_or_a_bad_margin(capsys):
    """``--ignore 'swing_peak_deg at 85 %'`` scores the present settings by every target but the swing at 85 %
    cadence, which the 1.6 m, 55 kg subject (on its settings from the schedule) misses: the score falls by that
    miss in units of its scale, measured here by its own walk; ``--ignore vgrf_rms_bw`` by the vGRF RMS's miss (0 when
    met) and ``'swing_peak_deg at 115 %'`` is accepted; an unknown target, or a margin outside [0, 1], is one line and
    exit status 2."""
    import importlib.util

    from prosthesis_sym.design.walk_margins import normalized, swing_margin, walk_margins
    from prosthesis_sym.runtime.functions import PROJECT_ROOT
    from prosthesis_sym.simulate.walk.schedule import rotary_walk_settings

    spec = importlib.util.spec_from_file_location("tune", PROJECT_ROOT / "scripts" / "tune_walk_controller.py")
    tune = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tune)

    def start(*extra: str) -> float:
        assert tune.main(["--evaluations", "1", "--height", "1.6", "--mass", "55", *extra]) == 0
        return float(capsys.readouterr().out.split("start: score ")[1].split()[0])

    params = with_knee(walking_subject(1.6, 55.0), "rotary")
    config = rotary_walk_config(params, rotary_walk_settings(params))
    slow = walk_metrics(simulate_walk_c(params, "semi-active", 10, 0.85, Wearer(800.0), config=config))
    miss = -normalized(swing_margin(slow, 0.85))
    assert miss > 0.0, slow.swing_peak_deg
    whole, without_slow = start(), start("--ignore", "swing_peak_deg at 85 %")
    assert whole - without_slow == pytest.approx(miss, abs=2e-3)  # the scores print to 3 decimals
    run = simulate_walk_c(params, "semi-active", 10, 1.0, Wearer(800.0), config=config)
    rms = next(t for t in walk_margins(walk_metrics(run), run) if t.name == "vgrf_rms_bw")
    assert whole - start("--ignore", "vgrf_rms_bw") == pytest.approx(max(0.0, -normalized(rms)), abs=2e-3)
    start("--ignore", "swing_peak_deg at 115 %")
    for option, value in (("--ignore", "nope"), ("--margin", "2"), ("--margin", "nan")):
        assert tune.main(["--evaluations", "1", option, value]) == 2
        err = capsys.readouterr().err.strip()
        assert option in err and "\n" not in err


def test_the_controller_searchs_margin_prices_shallow_targets_below_a_miss():
    """``--margin m``: a target met by less than m of its scales costs half of what it lacks, a missed one its
    miss and half of m, so that no depth elsewhere pays for a miss of the same size; the loading and the passivity
    are asked only to be met; without a margin the score is the misses alone."""
    import importlib.util

    from prosthesis_sym.design.walk_margins import TargetMargin
    from prosthesis_sym.runtime.functions import PROJECT_ROOT

    spec = importlib.util.spec_from_file_location("tune", PROJECT_ROOT / "scripts" / "tune_walk_controller.py")
    tune = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tune)
    deep = TargetMargin("swing_peak_deg", "deg", 2.0, 5.0)  # 0.4 scales inside
    shallow = TargetMargin("heel_strike_knee_deg", "deg", 0.1, 2.0)  # 0.05 scales inside
    miss = TargetMargin("knee_rms_deg", "deg", -0.3, 1.0)  # 0.3 scales outside
    loading = TargetMargin("loading_pct", "%", 0.0, 1.0)  # met, on the end of its range
    assert tune.missed([deep, shallow, miss, loading]) == pytest.approx(0.3, abs=1e-15)
    got = tune.missed([deep, shallow, miss, loading], margin=0.2)
    assert got == pytest.approx(0.3 + 0.5 * (0.2 - 0.05) + 0.5 * 0.2, abs=1e-15)
    assert tune.missed([deep, shallow, loading], margin=0.2) < tune.missed([deep, miss, loading], margin=0.2)
    assert tune.missed([shallow], margin=0.2, ignore=frozenset({"heel_strike_knee_deg"})) == 0.0
    from prosthesis_sym.simulate.walk.schedule import SETTING_NAMES

    assert tuple(tune.BOX) == SETTING_NAMES  # the search's box spans every setting a schedule holds


def test_a_walk_that_stopped_striding_says_so_and_its_header_names_the_strides_its_metrics_read(cli):
    """The brake held at Vmax stops the 1.7 m, 70 kg subject after two strides: the header reads strides 1 to 2
    (what walk_metrics reads of a shorter walk), and a line under the table says the walk stopped and when."""
    result = cli(
        "simulate", "walk", "--knee", "rotary", "--controller", "passive-max", "--height", "1.7", "--mass", "70"
    )
    assert result.code == 0, result.err
    text = result.out
    assert "metrics over strides 1 to 2 of 10" in text
    assert (
        "passive Vmax: stopped striding after 2 of 10 strides (no heel strike in the 2 wearer strides after "
        "t = 1.925 s); its metrics: strides 1 to 2" in text
    )
    assert "stopped striding" not in cli("simulate", "walk", "--knee", "rotary", "--controller", "semi-active").out
