"""The fitting session (``design/walk_fitting.py``): a wearer the schedule fits walks once on the schedule's
settings; a wearer it misses gets settings moved until the walk meets every gait target, settings that give that
walk again when walked on their own; the session is deterministic for its seed, keeps its lowest score when it
finds no walk that meets them all, and refuses what it cannot fit."""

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


def test_a_short_session_is_deterministic_and_keeps_its_lowest_score():
    params = _subject(MISSED_BY_THE_SCHEDULE)
    start_score = settings_score(fit_walk_settings(params, 1).walk)
    a, b = (fit_walk_settings(params, 4, seed=7) for _ in range(2))
    assert dict(a.settings) == dict(b.settings) and a.walks == b.walks == 4 and a.score == b.score
    assert not a.met and a.score <= start_score
    assert a.moved == (a.score < start_score)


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
