"""The rotary knee's settings fitted to the wearer (:mod:`prosthesis_sym.simulate.walk.schedule`): the nodes are
what was tuned, between them the settings are bilinear and inside the four corners, outside the grid they are the
edge's, and every wearer of the population's range gets a configuration the controller accepts.

No walks here: the walks with these settings are tested where the walk is (``test_walk_rotary.py``) and measured
by ``sweep --walk --knee rotary``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.population.sampling import DEFAULT_BMI_RANGE, DEFAULT_HEIGHT_RANGE
from prosthesis_sym.simulate.walk.schedule import (
    ROTARY_WALK_SCHEDULE,
    ROTARY_WALK_SETTINGS,
    SETTING_NAMES,
    SettingsSchedule,
    rotary_walk_settings,
    subject_stature,
)
from prosthesis_sym.simulate.walk.simulation import knee_controller_config, rotary_walk_config

SCHEDULE = ROTARY_WALK_SCHEDULE


def rotary(height: float, bmi: float):
    return with_knee(walking_subject(height, bmi * height**2), "rotary")


def test_the_default_subject_walks_on_the_tuned_settings_exactly():
    params = with_knee(walking_subject(), "rotary")
    assert rotary_walk_settings(params) == dict(ROTARY_WALK_SETTINGS)
    assert knee_controller_config(params) == rotary_walk_config(params, ROTARY_WALK_SETTINGS)


def test_a_winter_subjects_stature_is_the_height_it_was_scaled_from():
    for height in (1.5, 1.6180339, 1.77, 1.95):
        assert subject_stature(rotary(height, 22.0)) == pytest.approx(height, rel=4e-16, abs=0.0)


@pytest.mark.parametrize(("i", "j"), list(itertools.product(range(len(SCHEDULE.statures)), range(len(SCHEDULE.bmis)))))
def test_each_node_is_given_exactly_at_its_wearer(i, j):
    height, bmi = SCHEDULE.statures[i], SCHEDULE.bmis[j]
    assert rotary_walk_settings(rotary(height, bmi)) == dict(SCHEDULE.nodes[i][j])


def test_between_nodes_the_settings_are_scipys_linear_grid_interpolation_and_inside_their_corners():
    """Against scipy's ``RegularGridInterpolator`` (linear) on the same nodes, an interpolation written elsewhere, at
    points drawn across the grid, on the cells' shared edges, and a micrometre off an interior node; and within the
    smallest and largest node of the cell (a convex combination). A picometre off a node is the node itself
    (NODE_SNAP)."""
    from scipy.interpolate import RegularGridInterpolator

    rng = np.random.default_rng(3)
    heights, bmis = np.array(SCHEDULE.statures), np.array(SCHEDULE.bmis)
    points = list(zip(rng.uniform(heights[0], heights[-1], 40), rng.uniform(bmis[0], bmis[-1], 40)))
    points += [(heights[1], b) for b in rng.uniform(bmis[0], bmis[-1], 5)]  # the edge between two cells
    points += [(h, bmis[1]) for h in rng.uniform(heights[0], heights[-1], 5)]
    points += [(heights[1] + d, bmis[1] - d) for d in (1e-6, -1e-6)]
    for d in (1e-12, -1e-12):
        assert SCHEDULE.at(heights[1] + d, bmis[1] - d) == dict(SCHEDULE.nodes[1][1])
    for name in SETTING_NAMES:
        values = np.array([[node[name] for node in row] for row in SCHEDULE.nodes])
        oracle = RegularGridInterpolator((heights, bmis), values, method="linear")
        scale = float(np.max(np.abs(values))) or 1.0
        for h, b in points:
            got = SCHEDULE.at(float(h), float(b))[name]
            assert got == pytest.approx(float(oracle([h, b])[0]), rel=0.0, abs=1e-12 * scale), (name, h, b)
            i = min(int(np.searchsorted(heights, h, side="right")) - 1, len(heights) - 2)
            j = min(int(np.searchsorted(bmis, b, side="right")) - 1, len(bmis) - 2)
            corners = values[i : i + 2, j : j + 2]
            assert corners.min() - 1e-12 * scale <= got <= corners.max() + 1e-12 * scale


def test_a_setting_equal_at_a_cells_corners_is_that_value_exactly_between_them():
    """A convex combination of equal values is that value; summed in floating point it can miss it by an ulp, and a
    voltage of 1.0 of v_max at four corners became 1.0000000000000002, which the controller's check refused (a
    1.92 m, 94.6 kg wearer of the walking population). At 200 points of a schedule whose nodes hold the voltage
    range's top, its bottom, and values of no exact binary form, each setting is exactly its nodes' value (without
    the hold inside the corners' range, 24 of the points missed 1.0 and 79 missed 1/3)."""
    values = {name: 1.0 for name in SETTING_NAMES}
    values.update(v_preswing=0.0, swing_brake_start=0.1 * 3, terminal_start=1.0 / 3.0, load_fraction=0.7)
    axis = (1.5, 1.635, 1.77, 1.86, 1.95)
    bmis = (18.5, 22.0, 25.5, 30.25, 35.0)
    node = dict(values)
    flat = SettingsSchedule(axis, bmis, tuple(tuple(node for _ in bmis) for _ in axis))
    rng = np.random.default_rng(5)
    for h, b in zip(rng.uniform(axis[0], axis[-1], 200), rng.uniform(bmis[0], bmis[-1], 200)):
        assert flat.at(float(h), float(b)) == values, (h, b)


def test_the_grid_spans_the_populations_range():
    """The schedule's edges are the population's heights and body-mass indices, so no subject of a default sweep
    walks on clamped settings."""
    assert (SCHEDULE.statures[0], SCHEDULE.statures[-1]) == DEFAULT_HEIGHT_RANGE
    assert (SCHEDULE.bmis[0], SCHEDULE.bmis[-1]) == DEFAULT_BMI_RANGE


def test_beyond_the_grid_a_wearer_gets_the_edges_settings():
    assert SCHEDULE.at(2.2, 40.0) == dict(SCHEDULE.nodes[-1][-1])
    assert SCHEDULE.at(1.2, 15.0) == dict(SCHEDULE.nodes[0][0])
    assert SCHEDULE.at(2.2, SCHEDULE.bmis[1]) == dict(SCHEDULE.nodes[-1][1])
    middle = 0.5 * (SCHEDULE.bmis[0] + SCHEDULE.bmis[1])
    assert SCHEDULE.at(1.0, middle) == SCHEDULE.at(SCHEDULE.statures[0], middle)


def test_the_nodes_around_a_wearer_are_its_cells_corners_the_heaviest_first():
    """Between nodes: the four corners of the cell, each once, ordered by their weight in the blend (a wearer a
    quarter of the cell's stature and 0.4 of its body-mass index from the (1, 2) node has (1, 2) first and (2, 3)
    last); on a node, that node
    first; beyond the grid, the edge's cell; the settings a fitting session starts its candidates from."""
    h = SCHEDULE.statures[1] + 0.25 * (SCHEDULE.statures[2] - SCHEDULE.statures[1])
    b = SCHEDULE.bmis[2] + 0.4 * (SCHEDULE.bmis[3] - SCHEDULE.bmis[2])
    around = SCHEDULE.around(h, b)
    corners = [SCHEDULE.nodes[1][2], SCHEDULE.nodes[1][3], SCHEDULE.nodes[2][2], SCHEDULE.nodes[2][3]]
    assert around == tuple(dict(n) for n in corners)  # weights 0.45, 0.30, 0.15, 0.10
    assert SCHEDULE.around(SCHEDULE.statures[2], SCHEDULE.bmis[2])[0] == dict(SCHEDULE.nodes[2][2])
    last = SCHEDULE.around(2.2, 40.0)
    assert last == (dict(SCHEDULE.nodes[-1][-1]),)  # the corner cell clamped to one node
    edge = SCHEDULE.around(2.2, SCHEDULE.bmis[1] + 0.5 * (SCHEDULE.bmis[2] - SCHEDULE.bmis[1]))
    assert edge == (dict(SCHEDULE.nodes[-1][1]), dict(SCHEDULE.nodes[-1][2]))


def test_every_wearer_of_the_population_gets_a_configuration_the_controller_accepts():
    """The controller's configuration check (ordered brake angles and load thresholds, voltages within v_max) on
    a 7 x 7 grid over the population's heights and body-mass indices."""
    for height in np.linspace(*DEFAULT_HEIGHT_RANGE, 7):
        for bmi in np.linspace(*DEFAULT_BMI_RANGE, 7):
            params = rotary(float(height), float(bmi))
            config = knee_controller_config(params)
            assert 0.0 <= config.v_stance_flexion <= config.v_max
            assert config.swing_brake_start < config.swing_brake_full
            assert config.unload_fraction < config.load_fraction


def test_a_schedule_refuses_an_axis_out_of_order_a_missing_setting_and_a_point_that_is_not_finite():
    node = dict(ROTARY_WALK_SETTINGS)
    with pytest.raises(ValueError, match="increasing"):
        SettingsSchedule((1.8, 1.7), (20.0,), ((node,), (node,)))
    with pytest.raises(ValueError, match="one node per"):
        SettingsSchedule((1.7, 1.8), (20.0,), ((node,),))
    with pytest.raises(ValueError, match="exactly"):
        SettingsSchedule((1.7,), (20.0,), (({k: v for k, v in node.items() if k != "v_preswing"},),))
    with pytest.raises(ValueError, match="finite"):
        SCHEDULE.at(float("nan"), 20.0)
    with pytest.raises(ValueError, match="finite"):
        SettingsSchedule((1.7,), (20.0,), (({**node, "v_terminal": float("inf")},),))
