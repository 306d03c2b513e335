"""The walking simulation: the loaded leg over whole gait cycles, its controllers, its command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from prosthesis_sym.cli import main
from prosthesis_sym.control.program import python_source
from prosthesis_sym.control.walk import (
    STATES,
    walk_controller_config,
    walk_controller_step,
    walk_initial_state,
    walk_step_program,
)
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.simulate.walk import (
    FIRST_STEADY_STRIDE,
    RK4_SUBSTEPS,
    Wearer,
    knee_controller_config,
    simulate_walk,
    stride_cycles,
    walk_metrics,
)
from prosthesis_sym.simulate.walk.reference import walking_reference, walking_speed

pytestmark = pytest.mark.compiler


@pytest.fixture(scope="module")
def subject():
    return walking_subject()


@pytest.fixture(scope="module")
def semi_run(subject):
    return simulate_walk(subject, "semi-active", 6)


def test_the_controller_senses_only_what_a_knee_can():
    program = walk_step_program()
    assert program.inputs == ("phi", "phidot", "load")
    refs = set()

    def walk(expr):
        from prosthesis_sym.control.program import Op, Ref

        if isinstance(expr, Ref):
            refs.add((expr.space, expr.name))
        elif isinstance(expr, Op):
            for a in expr.args:
                walk(a)

    from prosthesis_sym.control.program import Let, Require, Result

    for st in program.statements:
        if isinstance(st, Let):
            walk(st.expr)
        elif isinstance(st, Require):
            walk(st.condition)
        elif isinstance(st, Result):
            for e in (*st.outputs.values(), *st.memory):
                walk(e)
    assert {name for space, name in refs if space == "in"} == {"phi", "phidot", "load"}


def test_the_python_controller_is_printed_from_its_program():
    source = python_source(walk_step_program())
    from prosthesis_sym.control import walk as module

    step = module._compiled(False)[1]
    assert step.__code__.co_filename.startswith("<walking controller step")
    assert "def step(cfg, mem, phi, phidot, load):" in source


def test_a_gait_cycle_of_sensed_values_visits_every_state_in_order(subject):
    config = walk_controller_config(subject.damper, subject.walk.body_mass, subject.leg.g)
    weight = config.body_weight
    # heel strike, weight acceptance, extension, unloading, toe-off, swing flexion, swing extension, heel strike
    samples = [
        (0.05, 1.0, 0.3 * weight),
        (0.2, 0.5, 1.1 * weight),
        (0.25, -0.8, 1.0 * weight),
        (0.1, -0.5, 0.45 * weight),
        (0.5, 3.0, 0.02 * weight),
        (1.0, 2.0, 0.0),
        (0.9, -4.0, 0.0),
        (0.1, -2.0, 0.0),
        (0.05, -1.0, 0.3 * weight),
    ]
    state, seen = walk_initial_state(), []
    for phi, rate, load in samples:
        state, out = walk_controller_step(config, state, phi, rate, load)
        assert not out.fault
        seen.append(STATES[out.state])
    assert seen == [
        "stance flexion",
        "stance flexion",
        "stance extension",
        "pre-swing",
        "swing flexion",
        "swing flexion",
        "swing extension",
        "swing extension",
        "stance flexion",
    ]


def test_a_fault_holds_the_safe_voltage_until_reset(subject):
    config = walk_controller_config(subject.damper, subject.walk.body_mass, subject.leg.g, safe_voltage=1.5)
    state, out = walk_controller_step(config, walk_initial_state(), math.nan, 0.0, 0.0)
    assert out.fault and out.voltage == 1.5
    state, out = walk_controller_step(config, state, 0.1, 0.0, 100.0)
    assert out.fault and out.voltage == 1.5
    _, out = walk_controller_step(config, walk_initial_state(), 0.1, 0.0, 100.0)
    assert not out.fault


def test_the_reference_path_is_periodic_and_the_speed_follows_the_leg():
    ref = walking_reference(0.434, 0.435)
    t = np.array([0.0, ref.stride_time])
    x, y = ref.body_path(t)
    assert y[1] == pytest.approx(y[0], abs=1e-12)
    assert x[1] - x[0] == pytest.approx(ref.speed * ref.stride_time, rel=1e-12)
    assert walking_speed(0.5, 0.5) > walking_speed(0.4, 0.4) > 0.0
    fast = walking_reference(0.434, 0.435, cadence=1.15)
    assert fast.speed == pytest.approx(1.15 * ref.speed, rel=1e-12)


def test_the_walk_settles_into_a_passive_limit_cycle(semi_run):
    m = walk_metrics(semi_run)
    assert not semi_run.fell and len(semi_run.heel_strikes) == 7
    assert m.passive
    assert np.all(semi_run.passivity_margin >= -1e-6)
    assert m.stride_change_deg <= 1.0
    # every stride has one toe-off between its heel strikes
    for a, b in zip(semi_run.heel_strikes[:-1], semi_run.heel_strikes[1:]):
        assert sum(a < t < b for t in semi_run.toe_offs) == 1


def test_the_wearer_waits_for_the_prosthesis_and_never_runs_ahead(semi_run):
    strides = np.diff(semi_run.heel_strikes)
    assert np.all(strides >= semi_run.reference.stride_time - semi_run.Ts)


def test_the_fixed_step_agrees_with_a_four_times_finer_step(subject):
    coarse = simulate_walk(subject, "passive-0", 2)
    fine = simulate_walk(subject, "passive-0", 2, substeps=4 * RK4_SUBSTEPS)
    n = min(coarse.time.size, fine.time.size)
    assert coarse.heel_strikes == pytest.approx(fine.heel_strikes, abs=2 * coarse.Ts)
    assert np.max(np.abs(np.degrees(coarse.knee_flexion[:n] - fine.knee_flexion[:n]))) < 0.5


def test_stride_cycles_run_from_heel_strike_to_heel_strike(semi_run):
    cycles = stride_cycles(semi_run, semi_run.vgrf)
    assert cycles.shape == (6, 101)
    assert np.all(cycles[:, 0] < 0.2)  # the foot just landed
    assert np.all(np.max(cycles, axis=1) > 0.8)


def test_a_weak_hip_flexes_the_limp_knee_more(subject):
    """With no current the rotary knee yields under the weight, and a hip that holds the thigh less lets it flex
    further (on the paper's damper the stance is the hip's and the ground's either way: 18 to 19 deg at both hips)."""
    limp = with_knee(subject, "rotary")
    strong = walk_metrics(simulate_walk(limp, "passive-0", FIRST_STEADY_STRIDE + 1))
    weak = walk_metrics(simulate_walk(limp, "passive-0", FIRST_STEADY_STRIDE + 1, wearer=Wearer(300.0)))
    assert weak.max_stance_knee_deg > strong.max_stance_knee_deg + 5.0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--strides", "0"], "--strides must be at least 1"),
        (["--strides", "31"], "--strides must be at most 30"),
        (["--cadence", "-1"], "--cadence must be in"),
        (["--cadence", "nan"], "--cadence must be finite"),
        (["--cadence", "1e30"], "--cadence must be in"),
        (["--hip-stiffness", "1e308"], "--hip-stiffness must be in"),
        (["--height", "9"], "--height must be in"),
        (["--format", "svg"], "--format svg needs --plot"),
    ],
)
def test_bad_input_to_simulate_walk_is_one_line_and_status_2(argv, message, capsys):
    assert main(["simulate", "walk", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_params_file_with_a_leg_table_is_refused(tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text("[leg]\nm1 = 8.0\n")
    assert main(["simulate", "walk", "--params", str(path)]) == 2
    assert "the leg is scaled from --height and --mass" in capsys.readouterr().err


@pytest.mark.parametrize(
    "table, message",
    [
        ("[walk]\nrollover_x = 0.2\n", "the sole's lowest point rollover_x = 0.2 m must lie between its heel"),
        ("[walk]\nrollover_x = -0.1\n", "must lie between its heel"),
        ("[walk]\nrollover_radius = 0.1\n", "rollover_radius = 0.1 m must exceed the sole's reach"),
        ("[walk]\nrollover_radius = 0.0\n", "rollover_radius"),
        ("[walk]\nrollover_radius = nan\n", "rollover_radius"),
        ("[walk]\nheel_y = -0.07\n", "unknown key(s) in [walk]: heel_y"),
    ],
)
def test_a_sole_that_is_no_arc_from_heel_to_ball_is_refused(table, message, tmp_path, capsys):
    """The roll-over sole's lowest point lies between its heel and its ball, and its radius reaches both ends; the
    two-point foot's ``heel_y`` is no longer a key."""
    path = tmp_path / "p.toml"
    path.write_text(table)
    assert main(["simulate", "walk", "--params", str(path), "--strides", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


@pytest.mark.parametrize(
    "table, message",
    [
        ("[controller]\nsafe_voltage = 9.0\n", "safe_voltage = 9 V: walking controller configuration refused"),
        ("[controller]\nsafe_voltage = -0.1\n", "lies outside [0, v_max]"),
        ("[controller]\nsafe_voltage = nan\n", "must be finite"),
        ("[controller]\nsafe_voltage = '1'\n", "must be a number"),
        ("[controller]\nvoltage = 1.0\n", "unknown key(s) in [controller]: voltage"),
        ("controller = 1.0\n", "controller must be a table"),
    ],
)
def test_a_safe_voltage_outside_0_vmax_in_the_params_file_is_refused(table, message, tmp_path, capsys):
    path = tmp_path / "p.toml"
    path.write_text(table)
    assert main(["simulate", "walk", "--params", str(path), "--strides", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_the_params_files_safe_voltage_is_what_the_controller_holds_after_a_fault(tmp_path):
    from prosthesis_sym.parameters import load_walking_parameters
    from prosthesis_sym.simulate.walk import controller_from_settings

    path = tmp_path / "p.toml"
    path.write_text("[controller]\nsafe_voltage = 1.25\n")
    params, settings = load_walking_parameters(path)
    config = controller_from_settings(params, settings)
    assert config is not None and config.safe_voltage == 1.25
    run = simulate_walk(params, "semi-active", 5, config=config, fault_at=50.0)
    after = run.time >= run.fault_time
    assert after.any() and np.all(run.voltage[after] == 1.25)
    path.write_text("")
    assert load_walking_parameters(path)[1] is None  # without the table: the default configuration


def test_the_json_has_every_run_and_its_metrics(capsys):
    assert main(["simulate", "walk", "--controller", "passive-0", "--strides", "1", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    run = data["runs"]["passive-0"]
    assert set(run) >= {
        "t",
        "knee_flexion_rad",
        "vgrf_bw",
        "hip_height_m",
        "voltage",
        "state",
        "heel_strikes",
        "toe_offs",
    }
    assert len(run["t"]) == len(run["knee_flexion_rad"]) == len(run["vgrf_bw"]) == len(run["state"])
    assert run["heel_strikes"][0] == 0.0 and len(run["heel_strikes"]) == 2
    assert data["metrics"]["passive-0"]["passive"] is True


def test_the_figures_are_drawn_and_nothing_runs_off_them(tmp_path, monkeypatch):
    from prosthesis_sym import figures
    from prosthesis_sym.simulate.walk.figures import FIGURE_FILES, walk_figures

    clipped = []
    real_save = figures.save_figure

    def save(fig, path, fmt=None, dpi=figures.DPI):
        clipped.extend(figures.clipped_texts(fig))
        return real_save(fig, path, fmt, dpi)

    monkeypatch.setattr(figures, "save_figure", save)
    subject = walking_subject()
    runs = [simulate_walk(subject, c, 1) for c in ("semi-active", "constant", "passive-0", "passive-max", "torque")]
    paths = walk_figures(runs, tmp_path)  # every controller: the legend's widest
    assert [p.name for p in paths] == list(FIGURE_FILES)
    assert all(p.stat().st_size > 10_000 for p in paths)
    assert clipped == []


@pytest.mark.parametrize("knee, fraction", [("paper", 0.0), ("rotary", 0.0)])
def test_the_default_safe_voltage_is_what_the_rule_gives_for_the_default_subject(subject, knee, fraction):
    """The rule over every fault point and both hips picks each knee's default (SAFE_VOLTAGE_FRACTIONS of its
    v_max): 0 V on the paper's damper, which holds every stance after a fault at 0 V, and 0 V on the rotary knee,
    where no current holds as many stances after the faults (a current held through a swing locks the knee flexed
    and the next stance buckles or falls)."""
    from prosthesis_sym.control.walk import SAFE_VOLTAGE_FRACTIONS
    from prosthesis_sym.simulate.walk import default_safe_voltage, knee_voltage_max
    from prosthesis_sym.simulate.walk.faults import safe_voltage_rule

    params = with_knee(subject, knee)
    assert SAFE_VOLTAGE_FRACTIONS[knee] == fraction
    assert knee_controller_config(params).safe_voltage == default_safe_voltage(params)
    assert default_safe_voltage(params) == fraction * knee_voltage_max(params)
    assert safe_voltage_rule(params, Wearer()) == default_safe_voltage(params)


def test_when_no_voltage_holds_every_stance_the_rule_picks_the_one_holding_the_most():
    """:func:`pick_safe_voltage`: the smallest voltage whose every stance holds; when none does, the one holding the
    most stances, then the shallowest worst stance, then the smallest voltage. Four of the rotary knee's stances:
    2.77 V holds one of them, 0 V three, their worst 67.824 and 67.838 deg: 0 V (by the worst stance alone, 2.77 V).
    A fall (inf) is the worst stance, and a stance that is not a number counts as one; lists of stances that do not
    pair with the voltages are refused."""
    from prosthesis_sym.simulate.walk.faults import pick_safe_voltage

    inf = float("inf")
    assert pick_safe_voltage([0.0, 1.0, 2.0], [[30.0, 10.0], [20.0, 24.0], [5.0, 6.0]]) == 1.0
    assert pick_safe_voltage([0.0, 2.77], [[21.2, 67.838, 17.0, 23.7], [13.1, 67.824, 46.2, 61.8]]) == 0.0
    assert pick_safe_voltage([0.0, 1.0], [[30.0, 10.0], [40.0, 12.0]]) == 0.0  # equal holds: shallower worst
    assert pick_safe_voltage([0.0, 1.0], [[30.0, 10.0], [30.0, 11.0]]) == 0.0  # all equal: the smallest
    assert pick_safe_voltage([0.0, 1.0], [[inf, 10.0, 12.0], [60.0, 50.0, 12.0]]) == 0.0  # holds two, one falls
    assert pick_safe_voltage([0.0, 1.0], [[inf, 30.0], [60.0, 30.0]]) == 1.0  # equal holds: the fall is worst
    assert pick_safe_voltage([0.0, 1.0], [[float("nan"), 30.0], [60.0, 30.0]]) == 1.0  # NaN: a fall
    for volts, stances in (([0.0, 1.0], [[10.0]]), ([], []), ([0.0], [[]]), ([0.0, 1.0], [[30.0, 10.0], [40.0]])):
        with pytest.raises(ValueError):
            pick_safe_voltage(volts, stances)


def test_the_knees_safe_voltage_fraction_reaches_its_configuration(subject, monkeypatch):
    """Both knees' fractions are 0 today, as a configuration built without a safe voltage holds: a fraction that is
    not 0 (monkeypatched) must reach the configuration every walk and sweep builds (``knee_controller_config``, its
    default ``default_safe_voltage``, which the walk sweep's summary states), or the rule's pick would be lost and
    nothing would notice."""
    from prosthesis_sym.control.walk import SAFE_VOLTAGE_FRACTIONS
    from prosthesis_sym.simulate.walk import default_safe_voltage, knee_voltage_max

    for knee in ("paper", "rotary"):
        monkeypatch.setitem(SAFE_VOLTAGE_FRACTIONS, knee, 0.375)
        params = with_knee(subject, knee)
        assert knee_controller_config(params).safe_voltage == 0.375 * knee_voltage_max(params)
        assert default_safe_voltage(params) == 0.375 * knee_voltage_max(params)


@pytest.mark.parametrize("fault_at", [0.0, 80.0])
def test_a_fault_at_heel_strike_or_in_mid_swing_keeps_the_next_stance_under_25_deg(subject, fault_at):
    from prosthesis_sym.simulate.walk import SAFE_STANCE_KNEE, stance_after

    run = simulate_walk(subject, "semi-active", FIRST_STEADY_STRIDE + 2, fault_at=fault_at)
    assert run.fault_time is not None and run.fault_time >= run.heel_strikes[FIRST_STEADY_STRIDE]
    peak, fell = stance_after(run)
    assert not fell and peak < SAFE_STANCE_KNEE
    after = run.time >= run.fault_time
    assert np.all(run.voltage[after] == run.voltage[after][0])  # the fault holds one voltage


@pytest.mark.parametrize("height, mass", [(1.77, 80.0), (1.55, 52.0), (1.95, 118.0)])
def test_the_walk_starts_with_the_soles_lowest_point_on_the_ground(height, mass):
    """``initial_state`` puts the sole's contact on the ground: the model's vertical ground reaction there is at
    most the contact law's ``k_c (eps_c / 2 + 3 R eps^2 / 8)^3`` (the smooth depth at zero, plus the most by which
    :func:`sole_height`'s exact clamp and the model's smooth one differ in height), and a millimetre lower at least
    ``k_c (1 mm - 3 R eps^2 / 8)^3``."""
    from prosthesis_sym.model import layout
    from prosthesis_sym.runtime.functions import load_function
    from prosthesis_sym.simulate.walk import walking_reference
    from prosthesis_sym.simulate.walk.simulation import initial_state
    from prosthesis_sym.symbolic.walk import ROLLOVER_SMOOTHING

    params = walking_subject(height, mass)
    body = params.walking
    reference = walking_reference(params.leg.l[0], params.leg.l[1])
    x0, _ = initial_state(params, reference, "torque", 0.0)
    outputs = load_function("walk_torque_outputs", "serialized")
    p = params.walk_vector()
    slack = 3 * body.rollover_radius * ROLLOVER_SMOOTHING**2 / 8
    k = body.contact_stiffness
    touching = float(np.array(outputs(x0, [0, 0, 0], 0.0, p)).ravel()[layout.WALK_OUTPUTS.index("grf_y")])
    assert 0.0 <= touching <= k * (body.contact_smoothing / 2 + slack) ** 3
    lower = x0.copy()
    lower[layout.walk_torque_state().index("hip_y")] -= 1e-3
    pressed = float(np.array(outputs(lower, [0, 0, 0], 0.0, p)).ravel()[layout.WALK_OUTPUTS.index("grf_y")])
    assert pressed >= k * (1e-3 - slack) ** 3


def _legend_styles(fig) -> dict[str, str]:
    """Each entry of the figure's legends: its text -> its line's style."""
    return {
        text.get_text(): handle.get_linestyle()
        for legend in fig.legends
        for text, handle in zip(legend.get_texts(), legend.legend_handles, strict=True)
    }


def test_a_walk_that_repeats_another_to_the_bit_is_drawn_dashed_and_named_after_it(tmp_path, monkeypatch):
    """A tuned constant voltage of 0 V walks the passive 0 V walk: drawn solid, the later curve would hide the
    earlier one, so the later is dashed and its legend names the walk it repeats."""
    import dataclasses

    from prosthesis_sym import figures
    from prosthesis_sym.simulate.walk.figures import FIGURE_NAMES, SHORT_NAMES, _same_walks, walk_figures

    subject = walking_subject()
    semi, zero, vmax, torque = (
        simulate_walk(subject, c, 1) for c in ("semi-active", "passive-0", "passive-max", "torque")
    )
    constant = dataclasses.replace(zero, controller="constant")
    assert _same_walks([semi, constant, zero]) == {"passive-0": "constant"}
    assert _same_walks([semi, zero, vmax, torque]) == {}
    assert (
        _same_walks([dataclasses.replace(semi, fault_time=1.0), dataclasses.replace(semi, controller="constant")]) == {}
    )

    legends, clipped = [], []
    real_save = figures.save_figure

    def save(fig, path, fmt=None, dpi=figures.DPI):
        clipped.extend(figures.clipped_texts(fig))
        legends.append(_legend_styles(fig))
        return real_save(fig, path, fmt, dpi)

    monkeypatch.setattr(figures, "save_figure", save)
    walk_figures([semi, constant, zero, vmax, torque], tmp_path)  # every controller and the longest label
    assert len(legends) == 4  # knee, vGRF, voltage, body
    for legend in legends:
        assert legend[f"{FIGURE_NAMES['passive-0']} (= {SHORT_NAMES['constant']})"] == "--"
        assert legend[FIGURE_NAMES["constant"]] == "-" and legend[FIGURE_NAMES["semi-active"]] == "-"
    assert clipped == []


def test_a_faulted_walk_that_repeats_another_is_dashed_in_the_fault_figure_too(tmp_path, monkeypatch):
    import dataclasses

    from prosthesis_sym import figures
    from prosthesis_sym.simulate.walk.figures import FAULT_FIGURE, FIGURE_NAMES, SHORT_NAMES, walk_figures

    faulted = simulate_walk(walking_subject(), "semi-active", 2, fault_at=50.0, fault_stride=1)
    copy = dataclasses.replace(faulted, controller="constant")
    styles = {}
    real_save = figures.save_figure

    def save(fig, path, fmt=None, dpi=figures.DPI):
        if path.name == FAULT_FIGURE:
            styles.update(_legend_styles(fig))
        return real_save(fig, path, fmt, dpi)

    monkeypatch.setattr(figures, "save_figure", save)
    paths = walk_figures([faulted, copy], tmp_path)
    assert paths[-1].name == FAULT_FIGURE
    assert styles[FIGURE_NAMES["semi-active"]] == "-"
    assert styles[f"{FIGURE_NAMES['constant']} (= {SHORT_NAMES['semi-active']})"] == "--"
