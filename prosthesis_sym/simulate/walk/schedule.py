"""The rotary knee's walking settings for each wearer: tuned at nodes of stature and body-mass index, between them
interpolated.

A prosthetist fits a microprocessor knee to its wearer: the resistances and thresholds are set for the person's
weight and build, not once for everyone. The walking controller's settings (:data:`ROTARY_WALK_SETTINGS`, the
state machine's voltages, angles and load thresholds) were found by ``scripts/tune_walk_controller.py`` for the
default subject (1.77 m, 80 kg); the same search at other wearers finds other settings (most of the tallest
wearers' nodes resist the stance's extension at the whole voltage, the short and light wearers' resist its flexion
less). :data:`ROTARY_WALK_SCHEDULE` holds the settings the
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
from ...parameters import PAPER_BMI, PAPER_HEIGHT, ROTARY_CONTROLLER_KEYS, ParameterSet, subject_stature

__all__ = [
    "ROTARY_WALK_SETTINGS",
    "SettingsSchedule",
    "ROTARY_WALK_SCHEDULE",
    "rotary_walk_settings",
    "rotary_walk_neighbours",
    "SETTING_NAMES",
    "NODE_SNAP",
]

SETTING_NAMES = ROTARY_CONTROLLER_KEYS
"""The settings a schedule holds, in the units of :data:`ROTARY_WALK_SETTINGS` (the keys a parameter file's
``[controller]`` may set for the rotary knee: :data:`~prosthesis_sym.parameters.ROTARY_CONTROLLER_KEYS`)."""

ROTARY_WALK_SETTINGS: Mapping[str, float] = MappingProxyType(
    {
        "v_stance_flexion": 0.37,
        "v_stance_extension": 0.59,
        "v_preswing": 0.005,
        "swing_brake_start": 45.81,
        "swing_brake_full": 86.799,
        "v_terminal": 0.464,
        "terminal_start": 13.431,
        "load_fraction": 0.741,
        "unload_fraction": 0.7,
    }
)
"""The walking controller's settings for the rotary knee at the default subject (1.77 m, 80 kg): voltages
(``v_*``) as fractions of the knee's :func:`~.simulation.knee_voltage_max`, angles in degrees, load thresholds as
fractions of the body weight (:class:`~prosthesis_sym.control.walk.WalkControllerConfig`'s fields); the centre
node of :data:`ROTARY_WALK_SCHEDULE`.

The same state machine as for the paper's damper, its thresholds set for a brake on the roll-over foot with its
ankle at rest 0.15 rad plantarflexed, the wearer's support at 0.5 Hz forward (:data:`~.simulation.SUPPORT_HZ`): the
stance flexion is resisted at 0.37 of the voltage (a yielding knee, 12.9 deg of stance flexion, where the limp knee
buckles to 37 deg), the stance extension at 0.59 (the knee stays off its stop in terminal stance), the pre-swing is
nearly free, the swing brake rises from 46 to 87 deg, and the terminal damping (0.46) acts over the last 13 deg.
Found by ``scripts/tune_walk_controller.py`` (a seeded search over these nine settings on the default subject,
scored by how far each walking target of :func:`~.simulation.walking_targets` is missed, with ``--margin 0.2`` by
how far each is met by less than a fifth of its scale, the swing at 85 % cadence left out: the brake reaches it
only with the knee landing flexed; its docstring gives the commands and the result)."""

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
        between the four nodes around the point, clamped to the grid's edges, each setting held inside its corners'
        range (where a convex combination lies: the hold removes round-off only)."""
        i, s = _cell(self.statures, stature)
        j, t = _cell(self.bmis, bmi)
        i1, j1 = min(i + 1, len(self.statures) - 1), min(j + 1, len(self.bmis) - 1)
        corners = (
            (self.nodes[i][j], (1 - s) * (1 - t)),
            (self.nodes[i1][j], s * (1 - t)),
            (self.nodes[i][j1], (1 - s) * t),
            (self.nodes[i1][j1], s * t),
        )
        # corners of weight 0 are left out, so that a node (weight 1) is given exactly; the sum is held inside its
        # corners' range, where a convex combination lies (its round-off alone can leave it: four corners at a
        # voltage of 1.0 of v_max summed to 1.0000000000000002, which the controller's check refuses)
        used = [(node, w) for node, w in corners if w != 0.0]
        out: dict[str, float] = {}
        for name in SETTING_NAMES:
            values = [node[name] for node, _ in used]
            out[name] = min(max(sum(w * node[name] for node, w in used), min(values)), max(values))
        return out

    def around(self, stature: float, bmi: float) -> tuple[dict[str, float], ...]:
        """The nodes of the grid's cell that holds the point (clamped as :meth:`at` is), each once, the heaviest in
        :meth:`at`'s blend first (ties in the grid's order): the settings tuned at the wearers nearest this one,
        which a fitting session tries first (:func:`~prosthesis_sym.design.walk_fitting.fit_walk_settings`)."""
        i, s = _cell(self.statures, stature)
        j, t = _cell(self.bmis, bmi)
        i1, j1 = min(i + 1, len(self.statures) - 1), min(j + 1, len(self.bmis) - 1)
        weighted = [
            ((i, j), (1 - s) * (1 - t)),
            ((i1, j), s * (1 - t)),
            ((i, j1), (1 - s) * t),
            ((i1, j1), s * t),
        ]
        seen: list[tuple[int, int]] = []
        for index, _ in sorted(weighted, key=lambda e: -e[1]):  # sorted is stable: ties keep the grid's order
            if index not in seen:
                seen.append(index)
        return tuple(dict(self.nodes[a][b]) for a, b in seen)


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
    statures=(1.50, 1.635, PAPER_HEIGHT, 1.86, 1.95),
    bmis=(18.5, 22.0, PAPER_BMI, 30.25, 35.0),
    nodes=(
        (
            _node(
                v_stance_flexion=0.278,
                v_stance_extension=0.949,
                v_preswing=0.0,
                swing_brake_start=58.773,
                swing_brake_full=105.106,
                v_terminal=0.38,
                terminal_start=7.693,
                load_fraction=0.77,
                unload_fraction=0.7,
            ),
            _node(
                v_stance_flexion=0.306,
                v_stance_extension=0.858,
                v_preswing=0.0,
                swing_brake_start=57.588,
                swing_brake_full=108.443,
                v_terminal=0.295,
                terminal_start=9.262,
                load_fraction=0.814,
                unload_fraction=0.7,
            ),
            _node(
                v_stance_flexion=0.313,
                v_stance_extension=0.753,
                v_preswing=0.006,
                swing_brake_start=55.311,
                swing_brake_full=101.991,
                v_terminal=0.361,
                terminal_start=9.962,
                load_fraction=0.8,
                unload_fraction=0.631,
            ),
            _node(
                v_stance_flexion=0.321,
                v_stance_extension=1.0,
                v_preswing=0.03,
                swing_brake_start=58.101,
                swing_brake_full=87.683,
                v_terminal=0.303,
                terminal_start=11.44,
                load_fraction=0.66,
                unload_fraction=0.572,
            ),
            _node(
                v_stance_flexion=0.373,
                v_stance_extension=0.913,
                v_preswing=0.114,
                swing_brake_start=57.398,
                swing_brake_full=70.079,
                v_terminal=0.249,
                terminal_start=14.135,
                load_fraction=0.636,
                unload_fraction=0.544,
            ),
        ),
        (
            _node(
                v_stance_flexion=0.409,
                v_stance_extension=0.974,
                v_preswing=0.005,
                swing_brake_start=52.239,
                swing_brake_full=102.46,
                v_terminal=0.246,
                terminal_start=11.429,
                load_fraction=0.75,
                unload_fraction=0.551,
            ),
            _node(
                v_stance_flexion=0.365,
                v_stance_extension=0.968,
                v_preswing=0.016,
                swing_brake_start=51.403,
                swing_brake_full=113.519,
                v_terminal=0.32,
                terminal_start=11.439,
                load_fraction=0.775,
                unload_fraction=0.564,
            ),
            _node(
                v_stance_flexion=0.376,
                v_stance_extension=0.815,
                v_preswing=0.006,
                swing_brake_start=50.212,
                swing_brake_full=91.45,
                v_terminal=0.352,
                terminal_start=12.028,
                load_fraction=0.652,
                unload_fraction=0.562,
            ),
            _node(
                v_stance_flexion=0.453,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=49.287,
                swing_brake_full=79.122,
                v_terminal=0.333,
                terminal_start=14.463,
                load_fraction=0.672,
                unload_fraction=0.549,
            ),
            _node(
                v_stance_flexion=0.56,
                v_stance_extension=0.959,
                v_preswing=0.044,
                swing_brake_start=47.881,
                swing_brake_full=82.234,
                v_terminal=0.449,
                terminal_start=14.381,
                load_fraction=0.676,
                unload_fraction=0.551,
            ),
        ),
        (
            _node(
                v_stance_flexion=0.418,
                v_stance_extension=0.812,
                v_preswing=0.0,
                swing_brake_start=48.594,
                swing_brake_full=87.575,
                v_terminal=0.314,
                terminal_start=12.781,
                load_fraction=0.627,
                unload_fraction=0.583,
            ),
            _node(
                v_stance_flexion=0.394,
                v_stance_extension=0.621,
                v_preswing=0.0,
                swing_brake_start=47.209,
                swing_brake_full=87.189,
                v_terminal=0.393,
                terminal_start=13.163,
                load_fraction=0.669,
                unload_fraction=0.622,
            ),
            ROTARY_WALK_SETTINGS,
            _node(
                v_stance_flexion=0.455,
                v_stance_extension=0.972,
                v_preswing=0.0,
                swing_brake_start=43.353,
                swing_brake_full=89.951,
                v_terminal=0.516,
                terminal_start=14.925,
                load_fraction=0.71,
                unload_fraction=0.548,
            ),
            _node(
                v_stance_flexion=0.596,
                v_stance_extension=0.832,
                v_preswing=0.005,
                swing_brake_start=42.337,
                swing_brake_full=87.843,
                v_terminal=0.673,
                terminal_start=14.271,
                load_fraction=0.73,
                unload_fraction=0.602,
            ),
        ),
        (
            _node(
                v_stance_flexion=0.445,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=45.673,
                swing_brake_full=92.727,
                v_terminal=0.385,
                terminal_start=13.34,
                load_fraction=0.671,
                unload_fraction=0.556,
            ),
            _node(
                v_stance_flexion=0.405,
                v_stance_extension=0.753,
                v_preswing=0.015,
                swing_brake_start=45.285,
                swing_brake_full=73.391,
                v_terminal=0.456,
                terminal_start=14.703,
                load_fraction=0.736,
                unload_fraction=0.655,
            ),
            _node(
                v_stance_flexion=0.534,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=43.979,
                swing_brake_full=78.129,
                v_terminal=0.568,
                terminal_start=14.491,
                load_fraction=0.809,
                unload_fraction=0.65,
            ),
            _node(
                v_stance_flexion=0.456,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=40.63,
                swing_brake_full=90.85,
                v_terminal=0.757,
                terminal_start=14.241,
                load_fraction=0.739,
                unload_fraction=0.56,
            ),
            _node(
                v_stance_flexion=0.663,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=37.2,
                swing_brake_full=95.069,
                v_terminal=0.873,
                terminal_start=14.817,
                load_fraction=0.761,
                unload_fraction=0.556,
            ),
        ),
        (
            _node(
                v_stance_flexion=0.148,
                v_stance_extension=0.915,
                v_preswing=0.004,
                swing_brake_start=44.342,
                swing_brake_full=89.681,
                v_terminal=0.588,
                terminal_start=12.215,
                load_fraction=0.669,
                unload_fraction=0.607,
            ),
            _node(
                v_stance_flexion=0.207,
                v_stance_extension=1.0,
                v_preswing=0.002,
                swing_brake_start=43.666,
                swing_brake_full=73.299,
                v_terminal=0.754,
                terminal_start=12.805,
                load_fraction=0.704,
                unload_fraction=0.627,
            ),
            _node(
                v_stance_flexion=0.416,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=42.983,
                swing_brake_full=71.781,
                v_terminal=0.739,
                terminal_start=13.4,
                load_fraction=0.8,
                unload_fraction=0.7,
            ),
            _node(
                v_stance_flexion=0.753,
                v_stance_extension=1.0,
                v_preswing=0.001,
                swing_brake_start=34.531,
                swing_brake_full=95.531,
                v_terminal=0.978,
                terminal_start=14.664,
                load_fraction=0.809,
                unload_fraction=0.554,
            ),
            _node(
                v_stance_flexion=0.726,
                v_stance_extension=1.0,
                v_preswing=0.0,
                swing_brake_start=30.216,
                swing_brake_full=105.683,
                v_terminal=0.861,
                terminal_start=15.937,
                load_fraction=0.849,
                unload_fraction=0.528,
            ),
        ),
    ),
)
"""The rotary knee's settings over the population's range: statures 1.50, 1.635, 1.77, 1.86 and 1.95 m by
body-mass indices 18.5, 22, 25.5 (the default subject's), 30.25 and 35 kg/m^2; the centre node
:data:`ROTARY_WALK_SETTINGS`. Each node is the best of ``scripts/tune_walk_controller.py --evaluations 400 --seed 1
--margin 0.2 --ignore 'swing_peak_deg at 85 %' --height H --mass M`` at its wearer (to the 3 decimals it prints;
M is the body-mass index times H^2, to 0.01 kg), in two rounds: the eight nodes of the outer 3 x 3 grid (statures
1.50, 1.77, 1.95 by indices 18.5, 25.5, 35) started from the centre's settings (``--start default``), then the
sixteen between them from the outer grid's interpolation at the wearer (``--start schedule``, with only the outer
grid in the schedule). On the outer grid alone 60.5 % of 200 walking subjects met every per-walk target; with
the nodes between, 73.5 %: the settings of neighbouring nodes are not always in one basin, and a wearer between
two is walked on neither's. Settings on the search's box are its bounds: ``v_stance_extension`` at the whole
voltage at ten nodes (eight of them at 1.86 and 1.95 m), ``v_preswing`` 0 at twelve, ``unload_fraction`` 0.7 at four.

What each node still misses, with the targets of :func:`~.simulation.walking_targets` (one walk and the
comparisons; the swing at 85 % cadence, which the brake reaches only with the knee landing flexed, is left out):

============  ===========  ==============================================================================
stature [m]   mass [kg]    missed
============  ===========  ==============================================================================
1.50          41.6         swing peak (53.6 deg), weak hip 0 V does not buckle
1.50          49.5         swing peak (54.7 deg), vGRF RMS (+0.0002 BW), weak hip 0 V does not buckle
1.50          57.5, 78.8   weak hip 0 V does not buckle
1.50          68.1         vGRF RMS (+0.0002 BW), weak hip 0 V does not buckle
1.635         49.5         weak hip 0 V does not buckle
1.635         93.6         heel strike (5.03 deg)
1.77          109.7        vGRF RMS (+0.0018 BW)
1.86          121.1        heel strike (5.03 deg), limit cycle (1.09 deg)
1.95          83.7         weak hip 0 V does not buckle
1.95          97.1         weak hip 0 V does not buckle, weak hip held (26.7 deg)
1.95          115.0        swing peak (54.8 deg), heel strike (5.1 deg), knee RMS (8.2 deg), limit cycle
                           (1.01 deg), weak hip 0 V does not buckle
1.95          133.1        swing peak (54.7 deg), knee RMS (8.3 deg), vGRF RMS (+0.0016 BW), limit cycle
                           (1.39 deg), weak hip 0 V (31.7 deg) and held (27.7 deg)
============  ===========  ==============================================================================

The other twelve nodes meet every target of one walk and the comparisons. The light and short wearers' limp knee
does not buckle with the weak hip (the brake's hold is not needed there); the tallest and heaviest wearers'
stance with the weak hip flexes past 25 deg on the best settings found."""


def rotary_walk_neighbours(params: ParameterSet) -> tuple[dict[str, float], ...]:
    """The settings of :data:`ROTARY_WALK_SCHEDULE`'s nodes around the subject of ``params``
    (:meth:`SettingsSchedule.around` at its :func:`subject_stature` and body-mass index), the nearest first."""
    stature = subject_stature(params)
    return ROTARY_WALK_SCHEDULE.around(stature, params.walking.body_mass / stature**2)


def rotary_walk_settings(params: ParameterSet) -> dict[str, float]:
    """The rotary knee's walking settings for the subject of ``params`` (units of :data:`ROTARY_WALK_SETTINGS`):
    :data:`ROTARY_WALK_SCHEDULE` at its :func:`subject_stature` and body-mass index (the walking body's mass
    over the stature squared)."""
    stature = subject_stature(params)
    return ROTARY_WALK_SCHEDULE.at(stature, params.walking.body_mass / stature**2)
