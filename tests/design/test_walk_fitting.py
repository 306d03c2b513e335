"""The fitting session (``design/walk_fitting.py``): a wearer the schedule fits walks once on the schedule's
settings; a wearer it misses gets settings moved until the walk meets every gait target, settings that give that
walk again when walked on their own; past the schedule's nodes the session is deterministic for its seed; one
that meets nothing keeps a full walk no worse than the schedule's; it walks in the precision it is given and
refuses what it cannot fit."""

from __future__ import annotations

import numpy as np
import pytest

from prosthesis_sym.design.walk_fitting import (
    FITTING_WALKS,
    SETTINGS_BOX,
    fit_walk_settings,
    settings_score,
)
from prosthesis_sym.errors import InputError
from prosthesis_sym.parameters import walking_subject, with_knee
from prosthesis_sym.population.sampling import PopulationSpec, sample_population
from prosthesis_sym.runtime.compiler import find_compiler
from prosthesis_sym.simulate.walk import (
    GAIT_TARGETS,
    ROTARY_WALK_SETTINGS,
    Wearer,
    rotary_walk_neighbours,
    rotary_walk_settings,
    simulate_walk_c,
    walk_metrics,
    walk_targets,
    within_gait_targets,
)
from prosthesis_sym.simulate.walk.simulation import default_safe_voltage, rotary_walk_config

pytestmark = [
    pytest.mark.compiler,
    pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine"),
]

MISSED_BY_THE_SCHEDULE = 3
"""Subject 3 of the walking population's seed 1 (1.551 m, 78.4 kg, BMI 32.6): on the schedule's settings its knee
lands more than 5 deg flexed (the heel-strike target missed, every other gait target met)."""


def _subject(index: int):
    subject = sample_population(PopulationSpec(subjects=index + 1, seed=1))[index]
    return with_knee(walking_subject(subject.height_m, subject.body_mass_kg, damper=subject.damper()), "rotary")


@pytest.fixture(scope="module")
def missed_wearer():
    params = _subject(MISSED_BY_THE_SCHEDULE)
    return params, fit_walk_settings(params, FITTING_WALKS, seed=MISSED_BY_THE_SCHEDULE)


def test_a_wearer_the_schedule_fits_walks_once_on_the_schedules_settings():
    params = with_knee(walking_subject(), "rotary")  # the default subject: the schedule's centre node
    fitted = fit_walk_settings(params)
    assert fitted.start_met and fitted.met and not fitted.moved and fitted.walks == 1
    assert dict(fitted.settings) == dict(ROTARY_WALK_SETTINGS)


def test_a_wearer_the_schedule_misses_gets_settings_that_meet_every_gait_target(missed_wearer):
    params, fitted = missed_wearer
    start = simulate_walk_c(params, "semi-active", 10, config=rotary_walk_config(params, rotary_walk_settings(params)))
    missed = [t for t in GAIT_TARGETS if not walk_targets(walk_metrics(start))[t].met]
    assert missed == ["heel_strike"]  # what the docstring of MISSED_BY_THE_SCHEDULE says
    assert not fitted.start_met and fitted.met and fitted.moved
    assert 1 < fitted.walks <= FITTING_WALKS
    assert fitted.settings != rotary_walk_settings(params)
    for name, value in fitted.settings.items():
        low, high = SETTINGS_BOX[name]
        assert low <= value <= high, name


def test_the_fitted_settings_walked_on_their_own_give_the_sessions_walk(missed_wearer):
    params, fitted = missed_wearer
    config = rotary_walk_config(params, fitted.settings, default_safe_voltage(params))
    again = simulate_walk_c(params, "semi-active", 10, config=config)
    np.testing.assert_array_equal(again.knee_flexion, fitted.walk.knee_flexion)
    assert within_gait_targets(again, walk_metrics(again), 10)
    assert settings_score(again) == fitted.score


HARD_TO_FIT = 56
"""Subject 56 of seed 1 (1.51 m, BMI 18.6): its swing peak stays short of 55 deg on every setting a session of 40
tries (the knee's drag), so a short session ends without a walk that meets every target."""


@pytest.fixture(scope="module")
def hard_wearer():
    params = _subject(HARD_TO_FIT)
    return params, [fit_walk_settings(params, 10, seed=7) for _ in range(2)]


def test_a_session_past_the_nodes_is_deterministic_for_its_seed(hard_wearer):
    params, (a, b) = hard_wearer
    assert a.walks == 10 > 1 + len(rotary_walk_neighbours(params))  # the seeded search has drawn candidates
    assert dict(a.settings) == dict(b.settings) and a.score == b.score and a.strides_walked == b.strides_walked
    np.testing.assert_array_equal(a.walk.knee_flexion, b.walk.knee_flexion)


def test_a_session_that_meets_nothing_keeps_a_full_walk_no_worse_than_the_start(hard_wearer):
    """The kept walk is a full one (ten strides, not a candidate's short walk), its score is the full walk's, and
    it scores no higher than the schedule's own walk: the session never hands back worse settings than it began
    with."""
    params, (fitted, _) = hard_wearer
    start = fit_walk_settings(params, 1)
    assert not fitted.met and not start.met
    assert fitted.walk.complete_strides == 10
    assert fitted.score == settings_score(fitted.walk) <= start.score
    assert fitted.moved == (dict(fitted.settings) != dict(start.settings))
    again = simulate_walk_c(params, "semi-active", 10, config=rotary_walk_config(params, fitted.settings))
    assert settings_score(again) == fitted.score


def test_the_session_walks_at_the_cadence_and_hip_it_is_given():
    params = with_knee(walking_subject(1.77, 80.0), "rotary")
    wearer = Wearer(hip_stiffness=600.0)
    fitted = fit_walk_settings(params, 1, cadence=0.9, wearer=wearer)
    config = rotary_walk_config(params, rotary_walk_settings(params), default_safe_voltage(params))
    want = simulate_walk_c(params, "semi-active", 10, 0.9, wearer, config=config)
    assert fitted.walk.state.tobytes() == want.state.tobytes() and fitted.walk.heel_strikes == want.heel_strikes
    assert fitted.walk.reference.cadence == 0.9 and fitted.walk.wearer == wearer


def test_the_session_walks_in_the_precision_it_is_given():
    params = with_knee(walking_subject(), "rotary")
    fitted = fit_walk_settings(params, 1, precision="float")
    device = simulate_walk_c(
        params, "semi-active", 10, config=rotary_walk_config(params, ROTARY_WALK_SETTINGS), precision="float"
    )
    np.testing.assert_array_equal(fitted.walk.knee_flexion, device.knee_flexion)


@pytest.mark.parametrize(
    "kwargs, words",
    [({"walks": 0}, "fitting walks"), ({"seed": -1}, "fitting seed"), ({"walks": 2.5}, "fitting walks")],
)
def test_a_bad_session_is_refused(kwargs, words):
    with pytest.raises(InputError, match=words):
        fit_walk_settings(with_knee(walking_subject(), "rotary"), **kwargs)


def test_the_papers_damper_has_no_settings_to_fit():
    with pytest.raises(InputError, match="needs a rotary knee"):
        fit_walk_settings(walking_subject())
