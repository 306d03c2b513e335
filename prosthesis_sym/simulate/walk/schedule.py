"""The rotary knee's walking settings for each wearer: tuned at nodes of stature and body-mass index, between them
interpolated.

A prosthetist fits a microprocessor knee to its wearer: the resistances and thresholds are set for the person's
weight and build, not once for everyone. The walking controller's settings (:data:`ROTARY_WALK_SETTINGS`, the
state machine's voltages, angles and load thresholds) were found by ``scripts/tune_walk_controller.py`` for the
default subject (1.77 m, 80 kg); the same search at other wearers finds other settings (the short wearers' nodes
resist the stance's flexion at about half the voltage, where the limp knee does not buckle, the heaviest wearer's
not at all, its stance held by the extension and terminal laws instead). :data:`ROTARY_WALK_SCHEDULE` holds the settings the
search found at the nodes of a grid over the population's range (:data:`~prosthesis_sym.population.sampling.
DEFAULT_HEIGHT_RANGE`, :data:`~prosthesis_sym.population.sampling.DEFAULT_BMI_RANGE`), and
:func:`rotary_walk_settings` gives a wearer the settings interpolated between the four nodes around it (bilinear
in stature and body-mass index, clamped to the grid's edges outside it: a wearer beyond the grid gets its edge's
settings, not an extrapolation). The default subject is the grid's centre node, so it walks on
:data:`ROTARY_WALK_SETTINGS` exactly.

Each setting is interpolated on its own. The controller's configuration check asks for ordered pairs (the swing
brake's start below its full angle, the unload threshold below the load one), and a convex combination of
ordered pairs is ordered, so every interpolated setting is a configuration the check accepts when the nodes are.

No SymPy, no CasADi: numbers and arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from ...errors import ParameterError
from ...parameters import PAPER_BMI, PAPER_HEIGHT, ParameterSet, subject_stature

__all__ = [
    "ROTARY_WALK_SETTINGS",
    "SettingsSchedule",
    "ROTARY_WALK_SCHEDULE",
    "rotary_walk_settings",
    "SETTING_NAMES",
    "NODE_SNAP",
]

SETTING_NAMES = (
    "v_stance_flexion",
    "v_stance_extension",
    "v_preswing",
    "swing_brake_start",
    "swing_brake_full",
    "v_terminal",
    "terminal_start",
    "load_fraction",
    "unload_fraction",
)
"""The settings a schedule holds, in the units of :data:`ROTARY_WALK_SETTINGS`."""

ROTARY_WALK_SETTINGS: Mapping[str, float] = MappingProxyType(
    {
        "v_stance_flexion": 0.148,
        "v_stance_extension": 0.199,
        "v_preswing": 0.0,
        "swing_brake_start": 49.9,
        "swing_brake_full": 75.1,
        "v_terminal": 0.191,
        "terminal_start": 25.3,
        "load_fraction": 0.689,
        "unload_fraction": 0.622,
    }
)
"""The walking controller's settings for the rotary knee at the default subject (1.77 m, 80 kg): voltages
(``v_*``) as fractions of the knee's :func:`~.simulation.knee_voltage_max`, angles in degrees, load thresholds as
fractions of the body weight (:class:`~prosthesis_sym.control.walk.WalkControllerConfig`'s fields); the centre
node of :data:`ROTARY_WALK_SCHEDULE`.

The same state machine as for the paper's damper, its thresholds set for a brake on the roll-over foot with its
ankle at rest 0.15 rad plantarflexed: the stance flexion is resisted at about 0.15 of the voltage (a yielding knee,
16.5 deg of stance flexion, where the limp knee buckles to 45 deg), the stance extension at a fifth (the knee stays
off its stop in terminal stance), the pre-swing is free, the swing brake rises from 50 to 75 deg, and the terminal
damping acts over the last 25 deg. Found by ``scripts/tune_walk_controller.py`` (a seeded search over these nine
settings on the default subject, scored by how far each walking target of :func:`~.simulation.walking_targets` is
missed, with ``--margin 0.2`` by how far each is met by less than a fifth of its scale; its docstring gives the
commands and the result)."""

NODE_SNAP = 1e-9
"""A wearer this close to a node's stature [m] or body-mass index [kg/m^2] gets that node's settings exactly (the
stature recovered from the leg's lengths, :func:`subject_stature`, differs from the one it was scaled from by
rounding)."""


@dataclass(frozen=True)
class SettingsSchedule:
    """Settings at the nodes of a grid over stature and body-mass index, bilinear between them.

    Attributes
    ----------
    statures : tuple of float [m]
        The grid's statures, increasing.
    bmis : tuple of float [kg/m^2]
        The grid's body-mass indices, increasing.
    nodes : tuple of tuple of Mapping
        ``nodes[i][j]``: the settings (every name of :data:`SETTING_NAMES`) at ``statures[i]`` and ``bmis[j]``.
    """

    statures: tuple[float, ...]
    bmis: tuple[float, ...]
    nodes: tuple[tuple[Mapping[str, float], ...], ...]

    def __post_init__(self) -> None:
        for name, axis in (("statures", self.statures), ("bmis", self.bmis)):
            if len(axis) < 1 or any(not math.isfinite(v) for v in axis) or any(b <= a for a, b in zip(axis, axis[1:])):
                raise ValueError(f"a schedule's {name} must be finite and increasing, got {axis}")
        if len(self.nodes) != len(self.statures) or any(len(row) != len(self.bmis) for row in self.nodes):
            raise ValueError("a schedule needs one node per stature and body-mass index")
        for row in self.nodes:
            for node in row:
                if set(node) != set(SETTING_NAMES):
                    raise ValueError(f"a schedule's node must hold exactly {', '.join(SETTING_NAMES)}")
                if not all(math.isfinite(v) for v in node.values()):
                    raise ValueError(f"a schedule's settings must be finite, got {dict(node)}")

    def at(self, stature: float, bmi: float) -> dict[str, float]:
        """The settings [units of :data:`ROTARY_WALK_SETTINGS`] at ``stature`` [m] and ``bmi`` [kg/m^2]: bilinear
        between the four nodes around the point, clamped to the grid's edges."""
        i, s = _cell(self.statures, stature)
        j, t = _cell(self.bmis, bmi)
        i1, j1 = min(i + 1, len(self.statures) - 1), min(j + 1, len(self.bmis) - 1)
        corners = (
            (self.nodes[i][j], (1 - s) * (1 - t)),
            (self.nodes[i1][j], s * (1 - t)),
            (self.nodes[i][j1], (1 - s) * t),
            (self.nodes[i1][j1], s * t),
        )
        # corners of weight 0 are left out, so that a node (weight 1) is given exactly
        return {name: sum(w * node[name] for node, w in corners if w != 0.0) for name in SETTING_NAMES}


def _cell(axis: tuple[float, ...], value: float) -> tuple[int, float]:
    """The cell of ``axis`` holding ``value`` and the fraction [0, 1] across it (0 at a node within
    :data:`NODE_SNAP`, clamped outside the axis)."""
    if not math.isfinite(value):
        raise ParameterError(f"a schedule is read at finite points, got {value}")
    for k, node in enumerate(axis):
        if abs(value - node) <= NODE_SNAP:
            return k, 0.0
    if value <= axis[0]:
        return 0, 0.0
    if value >= axis[-1]:
        return len(axis) - 1, 0.0
    k = max(k for k, node in enumerate(axis) if node < value)
    return k, (value - axis[k]) / (axis[k + 1] - axis[k])


def _node(**values: float) -> Mapping[str, float]:
    return MappingProxyType(dict(values))


ROTARY_WALK_SCHEDULE = SettingsSchedule(
    statures=(1.50, PAPER_HEIGHT, 1.95),
    bmis=(18.5, PAPER_BMI, 35.0),
    nodes=(
        (
            _node(
                v_stance_flexion=0.6,
                v_stance_extension=0.382,
                v_preswing=0.0,
                swing_brake_start=59.89,
                swing_brake_full=75.718,
                v_terminal=0.081,
                terminal_start=15.898,
                load_fraction=0.803,
                unload_fraction=0.7,
            ),
            _node(
                v_stance_flexion=0.457,
                v_stance_extension=0.209,
                v_preswing=0.038,
                swing_brake_start=55.872,
                swing_brake_full=91.184,
                v_terminal=0.115,
                terminal_start=18.2,
                load_fraction=0.886,
                unload_fraction=0.516,
            ),
            _node(
                v_stance_flexion=0.474,
                v_stance_extension=0.144,
                v_preswing=0.0,
                swing_brake_start=54.866,
                swing_brake_full=63.538,
                v_terminal=0.158,
                terminal_start=21.303,
                load_fraction=0.748,
                unload_fraction=0.7,
            ),
        ),
        (
            _node(
                v_stance_flexion=0.169,
                v_stance_extension=0.184,
                v_preswing=0.017,
                swing_brake_start=53.125,
                swing_brake_full=71.056,
                v_terminal=0.159,
                terminal_start=20.924,
                load_fraction=0.767,
                unload_fraction=0.606,
            ),
            ROTARY_WALK_SETTINGS,
            _node(
                v_stance_flexion=0.313,
                v_stance_extension=0.213,
                v_preswing=0.0,
                swing_brake_start=44.918,
                swing_brake_full=77.458,
                v_terminal=0.261,
                terminal_start=28.891,
                load_fraction=0.69,
                unload_fraction=0.664,
            ),
        ),
        (
            _node(
                v_stance_flexion=0.197,
                v_stance_extension=0.218,
                v_preswing=0.0,
                swing_brake_start=46.567,
                swing_brake_full=78.493,
                v_terminal=0.24,
                terminal_start=22.307,
                load_fraction=0.64,
                unload_fraction=0.639,
            ),
            _node(
                v_stance_flexion=0.307,
                v_stance_extension=0.444,
                v_preswing=0.136,
                swing_brake_start=39.856,
                swing_brake_full=78.828,
                v_terminal=0.338,
                terminal_start=27.169,
                load_fraction=0.829,
                unload_fraction=0.555,
            ),
            _node(
                v_stance_flexion=0.0,
                v_stance_extension=0.133,
                v_preswing=0.037,
                swing_brake_start=43.82,
                swing_brake_full=67.023,
                v_terminal=0.5,
                terminal_start=16.049,
                load_fraction=0.631,
                unload_fraction=0.334,
            ),
        ),
    ),
)
"""The rotary knee's settings over the population's range: statures 1.50, 1.77 and 1.95 m, body-mass indices
18.5, 25.5 (the default subject's) and 35 kg/m^2; the centre node :data:`ROTARY_WALK_SETTINGS`. Each other node
is the best of ``scripts/tune_walk_controller.py --evaluations 400 --seed 1 --margin 0.2 --height H --mass M``
at that wearer, started from the centre's settings (``--start default``; to the 3 decimals it prints). Settings on
the search's box are the box's bounds: ``v_stance_flexion`` 0.6 at 1.50 m and 41.6 kg and 0 at 1.95 m and 133.1
kg, ``v_terminal`` 0.5 at 1.95 m and 133.1 kg, ``unload_fraction`` 0.7 at 1.50 m and 41.6 and 78.8 kg (and
``v_preswing`` 0, a free pre-swing, at five nodes); a wider box was not searched. What each node still misses,
with the targets of :func:`~.simulation.walking_targets` (one walk, the comparisons and the other cadences):

============  ===========  ==============================================================================
stature [m]   mass [kg]    missed
============  ===========  ==============================================================================
1.50          41.6         swing peak (54.3 deg), heel strike (5.5 deg), vGRF RMS (+0.006 BW), weak hip
                           0 V does not buckle, 85 % swing
1.50          57.5         vGRF RMS (+0.009 BW), weak hip 0 V does not buckle, 85 % swing
1.50          78.8         heel strike (5.1 deg), vGRF RMS (+0.006 BW), weak hip 0 V does not buckle, 85 % swing
1.77          58.0         85 % swing (54.2 deg)
1.77          80.0         85 % swing (54.2 deg)
1.77          109.7        85 % swing (53.2 deg)
1.95          70.4         85 % swing (53.6 deg)
1.95          97.1         heel strike (5.4 deg), weak hip 0 V does not buckle, 85 % swing
1.95          133.1        knee RMS (9.0 deg), vGRF RMS (+0.020 BW), weak hip 0 V (31 deg) and held (30 deg),
                           85 % swing
============  ===========  ==============================================================================

The light and short wearers' limp knee does not buckle with the weak hip: the brake's hold is not needed there.
The heaviest wearer's weak-hip stance flexes past 25 deg on every setting the search tried (its best resists no
stance flexion at all, on the box's bound)."""


def rotary_walk_settings(params: ParameterSet) -> dict[str, float]:
    """The rotary knee's walking settings for the subject of ``params`` (units of :data:`ROTARY_WALK_SETTINGS`):
    :data:`ROTARY_WALK_SCHEDULE` at its :func:`subject_stature` and body-mass index (the walking body's mass
    over the stature squared)."""
    stature = subject_stature(params)
    return ROTARY_WALK_SCHEDULE.at(stature, params.walking.body_mass / stature**2)
