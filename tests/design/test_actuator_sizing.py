"""The rotary knee's sizing: the controller mapped in torque terms, the search on a tiny grid, bad geometry."""

from __future__ import annotations

import math

import pytest

from prosthesis_sym.design import actuator
from prosthesis_sym.design.actuator import (
    BISECTION_TOLERANCE,
    VOLTAGE_FIELDS,
    SizingCase,
    SizingGrid,
    candidate_knee,
    map_voltages,
    mapped_config,
    size_knee,
    steady_yield_torque,
    subject_voltages,
    voltage_for_torque,
    yield_torque,
)
from prosthesis_sym.design.walk_margins import TARGET_SCALES
from prosthesis_sym.errors import ParameterError
from prosthesis_sym.parameters import rotary_knee_preset, walking_subject
from prosthesis_sym.simulate.walk.simulation import WALK_TARGET_BOUNDS, knee_controller_config, knee_voltage_max

REFERENCE = rotary_knee_preset()
SMALLER = candidate_knee(REFERENCE, surfaces=12.0, r_outer=0.040, turns=80.0)
WEAK = candidate_knee(REFERENCE, surfaces=4.0, r_inner=0.02, r_outer=0.03)


def _config(knee):
    import dataclasses

    return knee_controller_config(dataclasses.replace(walking_subject(), rotary_knee=knee))


def test_yield_torque_from_the_generated_torque_is_the_symbolic_one():
    from prosthesis_sym.symbolic.rotary_knee import rotary_knee_figures

    figures = rotary_knee_figures(REFERENCE.vector(), REFERENCE.current_max)
    assert yield_torque(REFERENCE, REFERENCE.current_max) == pytest.approx(figures.yield_torque_max, rel=1e-9)
    assert yield_torque(REFERENCE, 0.0) == 0.0


@pytest.mark.parametrize("candidate", [SMALLER, WEAK], ids=["smaller", "weak"])
def test_the_mapped_voltage_gives_the_candidate_the_reference_yield_torque(candidate):
    config = _config(REFERENCE)
    voltages, saturated = map_voltages(REFERENCE, candidate, config)
    v_max = knee_voltage_max(mapped_config_subject(candidate))
    for name in VOLTAGE_FIELDS:
        wanted = steady_yield_torque(REFERENCE, getattr(config, name))
        v = voltages[name]
        if name in saturated:
            assert v == v_max and steady_yield_torque(candidate, v_max) < wanted
            continue
        # the bisection brackets the voltage to its tolerance: the torque one tolerance either side brackets the wanted
        low = steady_yield_torque(candidate, max(v - BISECTION_TOLERANCE, 0.0))
        high = steady_yield_torque(candidate, v + BISECTION_TOLERANCE)
        assert low <= wanted <= high, name
        assert steady_yield_torque(candidate, v) == pytest.approx(wanted, rel=1e-6), name


def mapped_config_subject(knee):
    import dataclasses

    return dataclasses.replace(walking_subject(), rotary_knee=knee)


def test_a_weak_knee_saturates_at_its_largest_voltage_and_a_strong_one_does_not():
    config = _config(REFERENCE)
    _, weak = map_voltages(REFERENCE, WEAK, config)
    _, same = map_voltages(REFERENCE, REFERENCE, config)
    assert "v_max" in weak
    assert same == ()


def test_the_reference_mapped_to_itself_keeps_its_voltages():
    config = _config(REFERENCE)
    voltages, _ = map_voltages(REFERENCE, REFERENCE, config)
    for name in VOLTAGE_FIELDS:
        assert voltages[name] == pytest.approx(getattr(config, name), abs=1e-6), name
    mapped = mapped_config(mapped_config_subject(REFERENCE), voltages)
    assert mapped.swing_brake_start == config.swing_brake_start and mapped.body_weight == config.body_weight


def test_each_subject_maps_its_own_fitted_settings():
    """subject_voltages maps the reference's configuration on that subject (the settings fitted to the wearer): the
    reference mapped to itself gives back each subject's own voltages, and a light and a heavy subject, whose fitted
    stance resistances differ, get different voltages on the same candidate."""
    import dataclasses

    light, heavy = walking_subject(1.6, 55.0), walking_subject(1.93, 128.0)
    for subject in (light, heavy):
        own = knee_controller_config(dataclasses.replace(subject, rotary_knee=REFERENCE))
        voltages, saturated = subject_voltages(REFERENCE, REFERENCE, subject)
        assert saturated == ()
        for name in VOLTAGE_FIELDS:
            assert voltages[name] == pytest.approx(getattr(own, name), abs=1e-6), name
    on_light = subject_voltages(REFERENCE, SMALLER, light)[0]
    on_heavy = subject_voltages(REFERENCE, SMALLER, heavy)[0]
    assert abs(on_light["v_stance_flexion"] - on_heavy["v_stance_flexion"]) > 0.1


def test_voltage_for_a_torque_refuses_a_negative_torque():
    with pytest.raises(ValueError):
        voltage_for_torque(REFERENCE, -1.0)


@pytest.mark.parametrize(
    "geometry",
    [
        {"surfaces": 0.0},
        {"surfaces": 2.5},
        {"r_inner": 0.05},
        {"gap": -1e-4},
        {"gap": math.nan},
        {"turns": math.nan},
        {"plate_thickness": 1e-3},
    ],
    ids=["zero-plates", "half-plate", "inner-above-outer", "negative-gap", "nan-gap", "nan-turns", "not-sized"],
)
def test_a_geometry_that_is_no_knee_is_refused(geometry):
    with pytest.raises(ParameterError):
        candidate_knee(REFERENCE, **geometry)


def test_an_unknown_preset_is_refused():
    with pytest.raises(ParameterError):
        size_knee(SizingGrid(surfaces=(8.0,)), SizingCase(((1.77, 80.0),), (1.0,), 5), preset="nope")


@pytest.fixture(scope="module")
def tiny():
    grid = SizingGrid(surfaces=(4.0, 12.0, 20.0), r_inner=(0.020,), r_outer=(0.045,), gap=(1e-4,), turns=(56.0,))
    return size_knee(grid, SizingCase(((1.77, 80.0),), (1.0, 1.15), 3), workers=1)


def test_the_search_on_a_tiny_grid_ranks_the_knees_by_mass(tiny):
    rotary = [c for c in tiny.candidates if c.knee is not None]
    assert len(rotary) == 1 + tiny.grid.size()
    masses = [c.mass for c in rotary]
    assert masses == sorted(masses)
    assert tiny.candidates[-1].label == "paper damper" and tiny.candidates[-1].mass is None
    feasible = [c for c in rotary if c.meets]
    assert tiny.chosen is (feasible[0] if feasible else None)


def test_the_search_rejects_by_the_constraints_and_walks_the_others(tiny):
    for c in tiny.candidates:
        if c.knee is None:
            continue
        if c.rejected is None:
            assert c.walks is not None
            assert c.free_swing_torque <= actuator.FREE_SWING_TORQUE_MAX
            assert c.yield_torque_max >= tiny.stance_torque_need
        else:
            assert c.walks is None
    # 4 surfaces cannot give the stance's torque
    assert any(c.rejected is not None for c in tiny.candidates)


def test_every_walked_knee_has_a_margin_on_every_target(tiny):
    for c in tiny.candidates:
        if c.walks is None:
            continue
        names = {t.name for t in c.walks.margins}
        assert set(WALK_TARGET_BOUNDS) <= names
        assert {"hold_deg", "weak_hip_0v_buckles_deg", "weak_hip_held_deg", "falls", "swing_peak_deg at 115 %"} <= names
        assert all(t.scale == TARGET_SCALES[t.name.split(" at ")[0]] for t in c.walks.margins)


def test_the_paper_damper_misses_targets_and_has_no_coil_power(tiny):
    paper = tiny.candidates[-1]
    assert not paper.meets and paper.missed()
    assert paper.walks.coil_power_peak is None
    rotary = [c for c in tiny.candidates if c.walks is not None and c.knee is not None]
    assert all(c.walks.coil_power_peak >= c.walks.coil_power_mean > 0.0 for c in rotary)


def test_the_result_as_json_is_finite(tiny):
    import json

    text = json.dumps(tiny.as_dict(), allow_nan=False)
    data = json.loads(text)
    assert data["search"] == "full grid" and len(data["candidates"]) == len(tiny.candidates)


def test_the_sizing_figure_keeps_its_text_inside(tiny, tmp_path):
    from prosthesis_sym.design.actuator_figures import sizing_figure, write_sizing
    from prosthesis_sym.figures import clipped_texts

    assert clipped_texts(sizing_figure(tiny)) == []
    paths = write_sizing(tiny, tmp_path)
    assert [p.name for p in paths] == ["sizing.png"] and paths[0].stat().st_size > 0


def test_the_sizing_figure_names_the_paper_dampers_margin_when_its_line_is_on_the_floor(tiny):
    """The paper's damper's line is drawn at max(its worst margin, FLOOR); on the floor its legend says where it
    really is, so that the line is not read as its margin."""
    from prosthesis_sym.design.actuator_figures import FLOOR, sizing_figure

    paper = next(c for c in tiny.candidates if c.label == "paper damper")
    worst = paper.worst[0]
    labels = [t.get_text() for t in sizing_figure(tiny).axes[0].get_legend().get_texts()]
    expected = "paper's damper" if worst >= FLOOR else f"paper's damper (at {worst:.1f}, on the floor)"
    assert expected in labels, (worst, labels)


def test_the_margin_of_a_target_is_the_worst_of_its_subjects(tiny):
    for c in tiny.candidates:
        if c.walks is None:
            continue
        assert [name for name, _ in c.walks.by_subject] == ["1.77 m/80 kg"]
        for _, own in c.walks.by_subject:
            mine = {t.name: t.margin for t in own}
            for t in c.walks.margins:
                if math.isfinite(t.margin) and math.isfinite(mine[t.name]):
                    assert t.margin <= mine[t.name]
