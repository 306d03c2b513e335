"""The fitting session: the rotary knee's walking settings adjusted on the wearer's own walk.

A prosthetist does not stop at the settings a table gives for the wearer's build: the wearer walks, and the
resistances and thresholds are adjusted until the gait looks right. The schedule
(:data:`~prosthesis_sym.simulate.walk.schedule.ROTARY_WALK_SCHEDULE`, settings tuned at 25 wearers and blended
between them) is where the session starts; :func:`fit_walk_settings` is the session: the wearer walks on the
scheduled settings (:func:`~prosthesis_sym.simulate.walk.simulate_walk_c`, ten strides, the controller's C), and
while the walk misses a target of :data:`~prosthesis_sym.simulate.walk.GAIT_TARGETS` (the gait targets of one
walk, judged by :func:`~prosthesis_sym.simulate.walk.within_gait_targets`) other settings are tried, at most
:data:`FITTING_WALKS` settings in all (the start's included).

The candidates: first the settings of the schedule's nodes around the wearer (up to four, the nearest first, one
equal to the start left out: :func:`~prosthesis_sym.simulate.walk.schedule.rotary_walk_neighbours`; neighbouring
nodes' settings do not always lie in one basin, and a wearer between them may walk on one node's and not on their
blend), then a seeded local random search, the one ``scripts/tune_walk_controller.py`` runs without its draws from
the whole box: each candidate moves about half of the nine settings from the search's centre by a normal step of
:data:`FITTING_STEP` of :data:`SETTINGS_BOX`'s width (clipped to the box). The score is
:func:`~.walk_margins.missed` of the walk's margins (:func:`~.walk_margins.walk_margins`) with a margin of
:data:`FITTING_MARGIN`, passivity and the support left out (reported, not asked), a fall :data:`FALL`.

Each candidate walks :data:`SCREEN_STRIDES` strides first, and a score is only ever compared with a score of a walk
of the same length (the two differ by a few hundredths):

- the search's centre moves to a candidate whose short walk scores lower than the centre's (the start's short walk
  is the first strides of its full walk, :meth:`~prosthesis_sym.simulate.walk.WalkRun.first_strides`);
- a candidate that meets every target on its short walk is walked in full and judged there (the full walk goes on
  from the short one's last heel strike, :func:`~prosthesis_sym.simulate.walk.c_loop.walk_further`: the same walk
  to the bit as walked from the start, half the strides); the session ends at the first full walk that meets every
  gait target;
- a session that finds none keeps, of the settings walked in full (the start, the candidates that met on their short
  walk, and at the end the search's last centre), the one whose full walk scores lowest, and says so (``met``
  False): the scheduled settings when none scored lower.

The session stops at the first walk that meets every target, however thinly: the margin ranks the candidates while
they miss, it does not choose between walks that meet.

What this is and is not: the settings are chosen on the same deterministic walk that is then judged, as a
fitting session judges the gait it watches. It is not a second check of the settings on another walk; the
population's summary reports the schedule's verdict beside the fitted one. The session asks nothing of the
comparisons (0 V, the weak hip, other cadences), which need other walks.

Measured on the 53 of the first 200 subjects of the walking population (seed 1) whose scheduled settings miss a
gait target, 40 settings tried at most: the random search alone, every walk in full, fixed 41 of them in 10 290
strides walked; this session (the nodes first, the short walks) fixes 44 in 5 225, after 2 to 38 tries (4 625
since neither the start's short walk nor a full walk's first strides are walked twice: the same sessions).

No SymPy, no CasADi: the walks are the compiled C loop's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .. import validate
from ..control.walk import WalkControllerConfig
from ..errors import InputError, SpecificationError
from ..parameters import ParameterSet
from ..simulate.walk.c_loop import WalkRecord, record_walk, simulate_walk_c, walk_further
from ..simulate.walk.schedule import SETTING_NAMES, rotary_walk_neighbours, rotary_walk_settings
from ..simulate.walk.simulation import (
    WalkMetrics,
    WalkRun,
    Wearer,
    default_safe_voltage,
    rotary_walk_config,
    walk_metrics,
    within_gait_targets,
)
from .walk_margins import missed, walk_margins

__all__ = [
    "SETTINGS_BOX",
    "FITTING_WALKS",
    "MAX_FITTING_WALKS",
    "FITTING_STEP",
    "SCREEN_STRIDES",
    "FITTING_MARGIN",
    "FALL",
    "REPORTED_ONLY",
    "FittedSettings",
    "fit_walk_settings",
    "settings_score",
]

SETTINGS_BOX: Mapping[str, tuple[float, float]] = MappingProxyType(
    {
        "v_stance_flexion": (0.0, 1.0),
        "v_stance_extension": (0.0, 1.0),
        "v_preswing": (0.0, 0.15),
        "swing_brake_start": (30.0, 65.0),
        "swing_brake_full": (50.0, 120.0),
        "v_terminal": (0.0, 1.0),
        "terminal_start": (5.0, 80.0),
        "load_fraction": (0.4, 0.9),
        "unload_fraction": (0.2, 0.7),
    }
)
"""The box the settings move in, in the units of :data:`~prosthesis_sym.simulate.walk.schedule.ROTARY_WALK_SETTINGS`
(fractions of v_max, degrees, fractions of the body weight): the box ``scripts/tune_walk_controller.py`` searched
the schedule's nodes in. The voltages span the whole of [0, v_max] and the swing brake's full angle reaches past
any swing (a gentler ramp): the nodes searched in a narrower box (voltages to 0.6 and 0.5 of v_max, the full angle
to 95 deg) ended on its bounds."""

FITTING_WALKS = 40
"""Settings a fitting session tries at most, the scheduled settings included (``sweep --walk --fitting-walks``):
the sessions of the 1000 walking subjects that fixed a wearer took 2 to 40 tries (docs/sweeps.md has the
measurement)."""

MAX_FITTING_WALKS = 10_000
"""The most settings a session may be given to try (``--fitting-walks``): about 10 minutes of one core."""

FITTING_STEP = 0.03
"""The normal step of a moved setting, as a fraction of its :data:`SETTINGS_BOX` width: a local search, since the
scheduled settings are near. 0.06 and 0.015 each fixed 5 of 6 that 0.03 had left (at 100 walks)."""

SCREEN_STRIDES = 5
"""Strides of a candidate's first walk: the targets read on strides 4 and 5 (the largest stride-to-stride change is
the one from stride 4 to 5, where the start's transient is largest); a candidate that meets them all there is
walked on in full and judged on that walk. A short walk costs half a full one."""

FITTING_MARGIN = 0.2
"""The margin :func:`~.walk_margins.missed` asks of each target while the session searches (the schedule's nodes
were tuned at the same margin): a candidate that meets a target by a hair scores worse than one inside it."""

FALL = 50.0
"""The score of a walk that falls (``scripts/tune_walk_controller.py``'s)."""

REPORTED_ONLY = ("support_rms_bw", "passivity_j")
"""Margins the session's score leaves out: the support's and passivity are reported by the sweep, not asked of a
walk (:data:`~prosthesis_sym.simulate.walk.GAIT_TARGETS`)."""


@dataclass(frozen=True)
class FittedSettings:
    """What a fitting session (:func:`fit_walk_settings`) ended with.

    Attributes
    ----------
    settings : Mapping
        The settings kept, in the units of :data:`~prosthesis_sym.simulate.walk.schedule.ROTARY_WALK_SETTINGS`.
    walk : WalkRun
        The walk on ``settings``.
    met : bool
        That walk meets every target of :data:`~prosthesis_sym.simulate.walk.GAIT_TARGETS`.
    start_met : bool
        The walk on the starting (scheduled) settings did.
    moved : bool
        The kept settings are not the start's (a candidate scored lower, or met every target).
    walks : int
        Settings the session tried, the start's included (1: the schedule met every target). A tried setting is
        walked once short, and again in full when it met every target there; settings the controller's
        configuration check refuses are counted and not walked.
    score : float
        :func:`settings_score` of the kept walk (0 with every target met by the margin).
    strides_walked : int
        Strides the session walked (its cost: the start's full walk unless it was given, each candidate's short
        walk, the strides the full walks add to them).
    """

    settings: Mapping[str, float]
    walk: WalkRun
    met: bool
    start_met: bool
    moved: bool
    walks: int
    score: float
    strides_walked: int = 0


def settings_score(run: WalkRun, margin: float = FITTING_MARGIN, metrics: WalkMetrics | None = None) -> float:
    """The session's score of one walk [-]: :data:`FALL` for a fall, else the summed misses of its gait margins in
    units of their scales with ``margin`` (:func:`~.walk_margins.missed`, :data:`REPORTED_ONLY` left out).
    ``metrics``: the walk's :func:`~prosthesis_sym.simulate.walk.walk_metrics` when already computed."""
    metrics = walk_metrics(run) if metrics is None else metrics
    if metrics.fell:
        return FALL
    return missed(walk_margins(metrics, run), REPORTED_ONLY, margin)


def fit_walk_settings(
    params: ParameterSet,
    walks: int = FITTING_WALKS,
    seed: int = 0,
    strides: int = 10,
    start: Mapping[str, float] | None = None,
    start_walk: WalkRun | None = None,
    precision: str = "double",
    cadence: float = 1.0,
    wearer: Wearer | None = None,
    safe_voltage: float | None = None,
) -> FittedSettings:
    """The fitting session of the module docstring for the rotary-knee subject ``params``.

    Parameters
    ----------
    params : ParameterSet
        A walking subject on a rotary knee (``params.rotary_knee``).
    walks : int
        Settings tried at most, the start's included (>= 1; 1 walks the start only).
    seed : int
        Seed of the moves (the sweep gives each subject its index): the session is deterministic.
    strides : int
        Strides of the walk a verdict is read on (the targets read the strides after the third).
    start : Mapping, optional
        The settings the session starts from (default: the schedule's at the subject,
        :func:`~prosthesis_sym.simulate.walk.schedule.rotary_walk_settings`, and then the nodes around it,
        :func:`~prosthesis_sym.simulate.walk.schedule.rotary_walk_neighbours`; with ``start`` given, no nodes).
    start_walk : WalkRun, optional
        The walk of ``strides`` strides on ``start`` if already walked (the sweep's), so that it is not walked
        again; the same walk :func:`~prosthesis_sym.simulate.walk.simulate_walk_c` gives.
    precision : {"double", "float"}
        The controller's arithmetic in every walk (:func:`~prosthesis_sym.simulate.walk.simulate_walk_c`).
    cadence : float
        The wearer's cadence in every walk, a fraction of Winter's (the session fits the walk it watches).
    wearer : Wearer, optional
        The wearer's hip and support in every walk (default :class:`~prosthesis_sym.simulate.walk.Wearer`).
    safe_voltage : float, optional
        The controller's safe voltage [V] in every walk (default
        :func:`~prosthesis_sym.simulate.walk.simulation.default_safe_voltage`), as the walks judged after it hold.

    Raises
    ------
    InputError
        ``walks`` or ``seed`` out of range, a subject without a rotary knee, starting settings its controller
        refuses.
    """
    walks = validate.integer("fitting walks", walks, minimum=1, maximum=MAX_FITTING_WALKS, error=InputError)
    seed = validate.integer("fitting seed", seed, minimum=0, maximum=2**32 - 1, error=InputError)
    if params.rotary_knee is None:
        raise InputError(f"{params.source}: a fitting session needs a rotary knee ([knee] actuator)")
    safe = default_safe_voltage(params) if safe_voltage is None else float(safe_voltage)
    names = list(SETTING_NAMES)
    low = np.array([SETTINGS_BOX[n][0] for n in names])
    high = np.array([SETTINGS_BOX[n][1] for n in names])
    screen = min(SCREEN_STRIDES, strides)
    walked = [0]  # strides walked

    def configured(settings: Mapping[str, float]) -> WalkControllerConfig | None:
        try:
            return rotary_walk_config(params, settings, safe)
        except SpecificationError:  # the controller's own check refuses it (the brake's angles crossed, ...)
            return None

    def judged(run: WalkRun, length: int) -> tuple[WalkRun, bool, float]:
        metrics = walk_metrics(run)
        return run, within_gait_targets(run, metrics, length), settings_score(run, metrics=metrics)

    def walk_short(config: WalkControllerConfig) -> tuple[tuple[WalkRun, bool, float], WalkRecord]:
        """A candidate's short walk (its full walk when ``screen`` is ``strides``), kept at its last heel strike so
        that its full walk goes on from there."""
        walked[0] += screen
        run, record = record_walk(params, screen, config, precision, cadence, wearer)
        return judged(run, screen), record

    def walk_on(record: WalkRecord) -> tuple[WalkRun, bool, float]:
        """The full walk of a short one: its strides after the short walk's (all of them when it did not end at a
        heel strike), the same walk to the bit as walked from the start."""
        walked[0] += strides - screen if record.reached else strides
        return judged(walk_further(record, strides), strides)

    nodes: list[dict[str, float]] = []
    if start is None:
        start, nodes = rotary_walk_settings(params), list(rotary_walk_neighbours(params))
    start = {name: float(start[name]) for name in names}
    start_config = configured(start)
    if start_config is None:
        raise InputError(f"{params.source}: the controller refuses the fitting session's starting settings")
    if start_walk is None:
        walked[0] += strides
        start_walk = simulate_walk_c(
            params, "semi-active", strides, cadence, wearer, config=start_config, precision=precision
        )
    run, start_met, score = judged(start_walk, strides)
    # the lowest score of a full walk (the kept settings), and the search's centre with its short walk's score
    best = FittedSettings(MappingProxyType(start), run, start_met, start_met, False, 1, score)
    tried = 1
    if start_met or walks == 1:
        return dataclasses.replace(best, strides_walked=walked[0])
    nodes = [node for node in nodes if node != start]
    rng = np.random.default_rng(seed)
    x = np.array([start[n] for n in names], dtype=float)
    # the start's short walk is the one its full walk begins with (WalkRun.first_strides): not walked again
    centre_score = settings_score(run.first_strides(screen)) if screen < strides else score
    centre: tuple[dict[str, float], WalkRecord] | None = None  # None: the start, walked in full
    while tried < walks:
        tried += 1
        if nodes:
            node = nodes.pop(0)
            y = np.array([node[n] for n in names], dtype=float)
        else:
            move = rng.random(x.size) < 0.5
            y = np.clip(x + rng.normal(0.0, FITTING_STEP, x.size) * (high - low) * move, low, high)
        settings = {name: float(v) for name, v in zip(names, y)}
        config = configured(settings)
        if config is None:
            continue
        (short, met, short_score), record = walk_short(config)
        full = None
        if met and screen < strides:  # met on the short walk: the verdict is the whole walk's
            full, met, full_score = walk_on(record)
        elif screen == strides:
            full, full_score = short, short_score
        if full is not None and (met or full_score < best.score):
            best = FittedSettings(MappingProxyType(settings), full, met, False, True, tried, full_score)
            if met:
                break
        if short_score < centre_score:
            x, centre_score = y, short_score
            centre = None if full is not None else (settings, record)
    if not best.met and centre is not None:
        # the search's centre was walked short only: its full walk is a candidate for the kept settings too
        settings, record = centre
        full, met, full_score = walk_on(record)
        if met or full_score < best.score:
            best = FittedSettings(MappingProxyType(settings), full, met, False, True, tried, full_score)
    return dataclasses.replace(best, walks=tried, strides_walked=walked[0])
