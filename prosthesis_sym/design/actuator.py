"""Sizing the rotary MR knee: the lightest brake geometry whose walks meet the walking targets.

The searched geometry is the brake's (:class:`~prosthesis_sym.parameters.RotaryKneeParams`): the number of shear
surfaces, the annulus' inner and outer radii, the fluid gap and the coil's turns (:data:`SIZED`). Every other
value is the reference preset's (``rotary`` by default: its fluid, plates, wire, driver), except that the coil
and the housing keep their clearances beyond the plates: ``r_coil`` and ``r_housing`` move with ``r_outer`` by
the preset's ``r_coil - r_outer`` and ``r_housing - r_outer`` (a brake with a smaller annulus has a smaller
housing, and one with a larger annulus still has its coil outside it).

The search is a full grid (:class:`SizingGrid`): every combination of the given values, in order; nothing
random. Each candidate is first held to two constraints evaluated from the generated ``rotary_knee_torque``
(no walk):

- the free swing: at most :data:`FREE_SWING_TORQUE_MAX` at :data:`FREE_SWING_RATE` with no current (the
  viscous torque and the seals);
- the stance: a yield torque at the driver's largest current (``knee_voltage_max / R``) of at least what the
  stance needs, measured on the reference knee: the largest brake torque it gives while its foot is on the
  ground (vGRF above ``CONTACT_ON``), over the reference's walks at Winter's cadence (:func:`stance_torque_need`).

A candidate that passes both walks (:func:`walk_candidate`): for each subject of :class:`SizingCase`, the
semi-active knee at each cadence and, at Winter's cadence, 0 V, and the weak hip (300 N m/rad) at 0 V and
semi-active: the walks :func:`~prosthesis_sym.simulate.walk.walking_targets` measures, in the compiled C loop
(:func:`~prosthesis_sym.simulate.walk.simulate_walk_c`). Its margins (:mod:`.walk_margins`) are the worst over
the subjects: every one-walk target at Winter's cadence, the comparisons, the swing peak at the other cadences,
and the falls.

The controller is the one tuned for the reference on each subject (:func:`~prosthesis_sym.simulate.walk.
schedule.rotary_walk_settings`, the settings fitted to the wearer), mapped to the candidate in torque terms, not
in volts: a candidate of another geometry gives another torque at the same voltage (:func:`map_voltages`). Each
voltage of the reference's configuration on a subject (its ``v_max``, to which the swing brake rises, the stance,
pre-swing and terminal voltages, the safe voltage) is taken to the reference's steady yield torque at that
voltage's steady current ``v / R``; the candidate's voltage is the one whose steady current gives the candidate
the same yield torque, by bisection on the generated torque function. A torque beyond the candidate's reach
saturates at its ``knee_voltage_max``, and is reported (on any subject): it is one reason the candidate may
miss. The paper's damper walks the same walks with its own default controller, as the row that shows what it
cannot do.

Yield torque. The brake's torque is ``T(omega, i) = T_y(i) tanh(omega / yield_rate) + viscous(omega) +
seals(omega)`` (:mod:`prosthesis_sym.symbolic.rotary_knee`), and the fluid yields not at all without current
(``T_y(0) = 0``), so ``T_y(i) = (T(omega, i) - T(omega, 0)) / tanh(omega / yield_rate)`` at any rate: exact,
from the generated function alone (:func:`yield_torque`).

No SymPy.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np

from .. import validate
from ..control.walk import WalkControllerConfig
from ..errors import InputError, ParameterError
from ..model import layout
from ..parameters import (
    ROTARY_KNEE_PRESETS,
    ParameterSet,
    RotaryKneeParams,
    rotary_knee_preset,
    walking_subject,
    with_knee,
)
from ..runtime.functions import load_function
from ..simulate.walk import simulate_walk_c, walk_metrics
from ..simulate.walk.reference import CADENCE_RANGE
from ..simulate.walk.simulation import (
    CONTACT_ON,
    MAX_STRIDES,
    WEAK_HIP_STIFFNESS,
    WalkMetrics,
    Wearer,
    coil_resistance,
    knee_controller_config,
    knee_voltage_max,
)
from .walk_margins import (
    TargetMargin,
    comparison_margins,
    falls_margin,
    swing_margin,
    walk_margins,
    worst,
    worst_over,
)

__all__ = [
    "SIZED",
    "FREE_SWING_RATE",
    "FREE_SWING_TORQUE_MAX",
    "VOLTAGE_FIELDS",
    "BISECTION_TOLERANCE",
    "SizingGrid",
    "SizingCase",
    "DEFAULT_SUBJECTS",
    "DEFAULT_CADENCES",
    "MAX_WORKERS",
    "candidate_knee",
    "grid_candidates",
    "yield_torque",
    "steady_yield_torque",
    "free_swing_torque",
    "voltage_for_torque",
    "map_voltages",
    "subject_voltages",
    "mapped_config",
    "knee_mass",
    "CandidateWalks",
    "walk_candidate",
    "stance_torque_need",
    "Candidate",
    "Sizing",
    "size_knee",
]

log = logging.getLogger(__name__)

SIZED = ("surfaces", "r_inner", "r_outer", "gap", "turns")
"""The searched fields of :class:`~prosthesis_sym.parameters.RotaryKneeParams`."""

FREE_SWING_RATE = 6.0
"""The knee rate [rad/s] of the free-swing constraint: the swing's fastest knee flexion."""
FREE_SWING_TORQUE_MAX = 2.0
"""The most brake torque [N m] at :data:`FREE_SWING_RATE` with no current: a swing the brake leaves free."""

VOLTAGE_FIELDS = ("v_max", "safe_voltage", "v_stance_flexion", "v_stance_extension", "v_preswing", "v_terminal")
"""The fields of :class:`~prosthesis_sym.control.walk.WalkControllerConfig` that are coil voltages [V]: what
:func:`map_voltages` maps in torque terms (``v_max`` too: the swing brake rises to it)."""

BISECTION_TOLERANCE = 1e-9
"""The width [V] to which :func:`voltage_for_torque` brackets a voltage."""

MAX_WORKERS = 8
"""The most worker processes the search runs its walks in."""

DEFAULT_SUBJECTS: tuple[tuple[float, float], ...] = ((1.6, 55.0), (1.77, 80.0), (1.93, 128.0))
"""``(height [m], body mass [kg])`` of the subjects every candidate walks: a small woman, the default subject,
a tall heavy man (within the population's range of height and mass)."""
DEFAULT_CADENCES: tuple[float, ...] = (1.0, 0.85, 1.15)
"""Cadences [fraction of Winter's]: Winter's, and the two of the swing-peak targets."""


@dataclass(frozen=True)
class SizingGrid:
    """The searched values of each field of :data:`SIZED`; the grid is every combination.

    Attributes
    ----------
    surfaces : tuple of float [-]
    r_inner, r_outer : tuple of float [m]
    gap : tuple of float [m]
    turns : tuple of float [-]
    """

    surfaces: tuple[float, ...] = (8.0, 12.0, 16.0, 20.0)
    r_inner: tuple[float, ...] = (0.020, 0.028)
    r_outer: tuple[float, ...] = (0.035, 0.040, 0.045)
    gap: tuple[float, ...] = (1e-4, 1.5e-4)
    turns: tuple[float, ...] = (40.0, 80.0)

    def __post_init__(self) -> None:
        for name in SIZED:
            values = getattr(self, name)
            if not values:
                raise InputError(f"the grid of {name} is empty")
            for v in values:
                validate.number(name, v, error=ParameterError)

    def size(self) -> int:
        return int(np.prod([len(getattr(self, name)) for name in SIZED]))


@dataclass(frozen=True)
class SizingCase:
    """What every candidate walks.

    Attributes
    ----------
    subjects : tuple of (float [m], float [kg])
    cadences : tuple of float [-]
        Fractions of Winter's cadence; the first is where the one-walk targets and the comparisons are measured
        (1.0 by default), the others check the swing peak.
    strides : int
        Strides per walk (the metrics from stride ``FIRST_STEADY_STRIDE`` on).
    """

    subjects: tuple[tuple[float, float], ...] = DEFAULT_SUBJECTS
    cadences: tuple[float, ...] = DEFAULT_CADENCES
    strides: int = 10

    def __post_init__(self) -> None:
        if not self.subjects or not self.cadences:
            raise InputError("the sizing needs at least one subject and one cadence")
        for height, mass in self.subjects:
            walking_subject(height, mass)  # a ParameterError naming an implausible one
        for cadence in self.cadences:
            validate.in_range("--cadences", cadence, *CADENCE_RANGE, error=InputError)
        validate.integer("--strides", self.strides, minimum=2, maximum=MAX_STRIDES, error=InputError)


def candidate_knee(reference: RotaryKneeParams, **geometry: float) -> RotaryKneeParams:
    """``reference`` with the fields of :data:`SIZED` in ``geometry``, its coil and housing moved with
    ``r_outer`` (module docstring).

    Raises
    ------
    ParameterError
        A field not in :data:`SIZED`, or a knee :class:`~prosthesis_sym.parameters.RotaryKneeParams` refuses
        (zero surfaces, the inner radius above the outer, a negative gap, NaN).
    """
    unknown = sorted(set(geometry) - set(SIZED))
    if unknown:
        raise ParameterError(f"not a sized field: {', '.join(unknown)}; sized: {', '.join(SIZED)}")
    values = {name: float(geometry.get(name, getattr(reference, name))) for name in SIZED}
    r_outer = values["r_outer"]
    if math.isfinite(r_outer):
        values["r_coil"] = r_outer + (reference.r_coil - reference.r_outer)
        values["r_housing"] = r_outer + (reference.r_housing - reference.r_outer)
    label = ", ".join(f"{name} {values[name]:g}" for name in SIZED)
    return dataclasses.replace(reference, **values, name=f"{reference.name.split(' + ')[0]} sized: {label}")


def grid_candidates(reference: RotaryKneeParams, grid: SizingGrid) -> list[RotaryKneeParams]:
    """Every knee of ``grid`` (:func:`candidate_knee`), in the grid's order (the last field fastest).

    Raises
    ------
    ParameterError
        The first combination that is not a knee (the message names its value).
    """
    out = []
    for combo in np.ndindex(*(len(getattr(grid, name)) for name in SIZED)):
        geometry = {name: getattr(grid, name)[k] for name, k in zip(SIZED, combo)}
        out.append(candidate_knee(reference, **geometry))
    return out


def _torque(knee: RotaryKneeParams, rate: float, current: float) -> float:
    return float(load_function("rotary_knee_torque")(rate, current, list(knee.vector())))


def yield_torque(knee: RotaryKneeParams, current: float) -> float:
    """The brake's yield torque [N m] at coil current ``current`` [A], from the generated torque (module
    docstring): ``(T(w, i) - T(w, 0)) / tanh(w / yield_rate)`` at ``w`` = :data:`FREE_SWING_RATE`."""
    rate = FREE_SWING_RATE
    return (_torque(knee, rate, current) - _torque(knee, rate, 0.0)) / math.tanh(rate / knee.yield_rate)


def free_swing_torque(knee: RotaryKneeParams) -> float:
    """The brake's torque [N m] at :data:`FREE_SWING_RATE` with no current (viscous and seals)."""
    return _torque(knee, FREE_SWING_RATE, 0.0)


def knee_mass(knee: RotaryKneeParams) -> float:
    """The brake's mass estimate [kg] (the generated ``rotary_knee_mass``)."""
    return float(load_function("rotary_knee_mass")(list(knee.vector())))


def _with(knee: RotaryKneeParams, params: ParameterSet | None = None) -> ParameterSet:
    return dataclasses.replace(params if params is not None else walking_subject(), rotary_knee=knee)


@functools.lru_cache(maxsize=256)
def _drive(knee: RotaryKneeParams) -> tuple[float, float]:
    """``(R [ohm], knee_voltage_max [V])`` of ``knee``'s coil and driver."""
    params = _with(knee)
    return coil_resistance(params), knee_voltage_max(params)


def steady_yield_torque(knee: RotaryKneeParams, voltage: float) -> float:
    """The yield torque [N m] at the steady current of ``voltage`` [V] across the coil, ``v / R``."""
    return yield_torque(knee, voltage / _drive(knee)[0])


def voltage_for_torque(
    knee: RotaryKneeParams, torque: float, tolerance: float = BISECTION_TOLERANCE
) -> tuple[float, bool]:
    """The coil voltage [V] whose steady current gives ``knee`` the yield torque ``torque`` [N m], by bisection
    on [0, ``knee_voltage_max``] (the yield torque rises with the current); ``(voltage, saturated)``, saturated
    (and the voltage ``knee_voltage_max``) when even that voltage yields less.

    Raises
    ------
    InputError
        A torque that is negative or not finite.
    """
    torque = validate.nonnegative("yield torque", torque)
    v_max = _drive(knee)[1]
    if torque == 0.0:
        return 0.0, False  # no current, no yield
    if steady_yield_torque(knee, v_max) < torque:
        return v_max, True
    low, high = 0.0, v_max
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        if steady_yield_torque(knee, middle) < torque:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high), False


def map_voltages(
    reference: RotaryKneeParams, candidate: RotaryKneeParams, config: WalkControllerConfig
) -> tuple[dict[str, float], tuple[str, ...]]:
    """The voltages of :data:`VOLTAGE_FIELDS` for ``candidate`` that give it the yield torques ``config`` gives
    ``reference`` (module docstring), and the fields whose torque ``candidate`` cannot reach (saturated)."""
    out, saturated = {}, []
    for name in VOLTAGE_FIELDS:
        torque = steady_yield_torque(reference, getattr(config, name))
        out[name], hit = voltage_for_torque(candidate, torque)
        if hit:
            saturated.append(name)
    return out, tuple(saturated)


def subject_voltages(
    reference: RotaryKneeParams, candidate: RotaryKneeParams, subject: ParameterSet
) -> tuple[dict[str, float], tuple[str, ...]]:
    """:func:`map_voltages` of the reference's configuration on ``subject`` (the settings fitted to that wearer,
    :func:`~prosthesis_sym.simulate.walk.simulation.knee_controller_config`)."""
    return map_voltages(reference, candidate, knee_controller_config(_with(reference, subject)))


def mapped_config(params: ParameterSet, voltages: dict[str, float]) -> WalkControllerConfig:
    """The candidate's controller on subject ``params`` (its rotary knee the candidate): the tuned
    configuration (:func:`~prosthesis_sym.simulate.walk.simulation.knee_controller_config`: angles, load
    thresholds, the subject's weight), its voltages replaced by :func:`map_voltages`'."""
    return dataclasses.replace(knee_controller_config(params), **voltages)


@dataclass(frozen=True)
class CandidateWalks:
    """What one knee's walks measured (:func:`walk_candidate`).

    Attributes
    ----------
    margins : tuple of TargetMargin
        Each target's worst margin over the subjects and cadences.
    coil_power_peak, coil_power_mean : float or None [W]
        The coil's ``R i^2``: its peak, and its mean over time, over the semi-active walks at the normal hip
        (every subject and cadence); None for the paper's damper.
    stance_torque_peak : float [N m]
        The largest brake torque magnitude while the foot was on the ground, over the semi-active walks at
        Winter's cadence (first cadence) and the normal hip.
    walks : int
    by_subject : tuple of (str, tuple of TargetMargin)
        Each subject's margins (``"1.77 m/80 kg"``: the worst over its cadences, and its falls).
    """

    margins: tuple[TargetMargin, ...]
    coil_power_peak: float | None
    coil_power_mean: float | None
    stance_torque_peak: float
    walks: int
    by_subject: tuple[tuple[str, tuple[TargetMargin, ...]], ...] = ()


def walk_candidate(
    knee: RotaryKneeParams | None,
    case: SizingCase,
    voltages: Sequence[dict[str, float]] | None = None,
) -> CandidateWalks:
    """Walk ``knee`` (None: the paper's damper, its own default controller) over ``case`` (module docstring),
    its semi-active controller on each subject the knee's own configuration with that subject's ``voltages``
    (one per subject of ``case``, :func:`subject_voltages`; None: the configuration as it is)."""
    normal, weak = Wearer(), Wearer(WEAK_HIP_STIFFNESS)
    groups: list[list[TargetMargin]] = []
    counted: list[WalkMetrics] = []
    powers, means, stance = [], [], 0.0
    by_subject = []
    for index, (height, mass) in enumerate(case.subjects):
        own_groups, own_counted = len(groups), len(counted)
        subject = walking_subject(height, mass)
        params = with_knee(subject, "paper") if knee is None else _with(knee, subject)
        config = mapped_config(params, voltages[index]) if knee is not None and voltages is not None else None
        resistance = coil_resistance(params)

        def walk(controller: str, cadence: float, wearer: Wearer, params=params, config=config):
            own = config if controller == "semi-active" else None
            run = simulate_walk_c(params, controller, case.strides, cadence, wearer, config=own)
            return run, walk_metrics(run)

        first = case.cadences[0]
        semi_run, semi = walk("semi-active", first, normal)
        zero = walk("passive-0", first, normal)[1]
        weak_semi = walk("semi-active", first, weak)[1]
        weak_zero = walk("passive-0", first, weak)[1]
        groups.append(walk_margins(semi, semi_run) + comparison_margins(semi, zero, weak_semi, weak_zero))
        counted += [semi, zero, weak_semi]  # the weak hip's 0 V walk is meant to fall
        loaded = semi_run.vgrf >= CONTACT_ON
        stance = max(stance, float(np.max(np.abs(semi_run.output("tau_d")[loaded]), initial=0.0)))
        semi_runs = [semi_run]
        for cadence in case.cadences[1:]:
            run, m = walk("semi-active", cadence, normal)
            groups.append([swing_margin(m, cadence)])
            counted.append(m)
            semi_runs.append(run)
        own = worst_over(groups[own_groups:]) + [falls_margin(counted[own_counted:])]
        by_subject.append((f"{height:g} m/{mass:g} kg", tuple(own)))
        if knee is not None:
            index = layout.walk_actuator_state(semi_run.actuator).index("coil_current")
            for run in semi_runs:
                power = resistance * run.state[:, index] ** 2
                powers.append(float(np.max(power)))
                means.append(float(np.mean(power)))
    margins = worst_over(groups) + [falls_margin(counted)]
    return CandidateWalks(
        margins=tuple(margins),
        coil_power_peak=max(powers) if powers else None,
        coil_power_mean=float(np.mean(means)) if means else None,
        stance_torque_peak=stance,
        walks=len(counted) + len(case.subjects),
        by_subject=tuple(by_subject),
    )


def stance_torque_need(reference_walks: CandidateWalks) -> float:
    """The yield torque [N m] a candidate must reach at its largest current: the largest brake torque the
    reference knee gave in stance (:attr:`CandidateWalks.stance_torque_peak`)."""
    return reference_walks.stance_torque_peak


@dataclass(frozen=True)
class Candidate:
    """One row of the sizing.

    Attributes
    ----------
    label : str
        ``"rotary preset"``, ``"grid"`` or ``"paper damper"``.
    knee : RotaryKneeParams or None
        None for the paper's damper.
    mass : float or None [kg]
        The brake's mass estimate (None: the paper's damper has none).
    free_swing_torque : float or None [N m]
        At :data:`FREE_SWING_RATE`, no current.
    yield_torque_max : float or None [N m]
        Yield torque at the largest current (``knee_voltage_max / R``).
    rejected : str or None
        Why it was not walked (a constraint), None when walked.
    saturated : tuple of str
        The controller's voltages whose torque it cannot reach on any subject (:func:`subject_voltages`).
    walks : CandidateWalks or None
    """

    label: str
    knee: RotaryKneeParams | None
    mass: float | None
    free_swing_torque: float | None
    yield_torque_max: float | None
    rejected: str | None = None
    saturated: tuple[str, ...] = ()
    walks: CandidateWalks | None = field(default=None, repr=False)

    @property
    def meets(self) -> bool:
        """Walked, and every target met."""
        return self.walks is not None and all(t.met for t in self.walks.margins)

    @property
    def worst(self) -> tuple[float, str] | None:
        """The smallest normalized margin and its target (:func:`.walk_margins.worst`); None if not walked."""
        return worst(self.walks.margins) if self.walks is not None else None

    def missed(self) -> list[str]:
        return [t.name for t in self.walks.margins if not t.met] if self.walks is not None else []

    def as_dict(self) -> dict[str, Any]:
        knee = self.knee
        geometry = {name: getattr(knee, name) for name in SIZED} if knee is not None else None
        walks = self.walks
        worst_pair = self.worst
        return {
            "label": self.label,
            "geometry": geometry,
            "mass_kg": self.mass,
            "free_swing_torque_nm": self.free_swing_torque,
            "yield_torque_max_nm": self.yield_torque_max,
            "rejected": self.rejected,
            "saturated": list(self.saturated),
            "walked": walks is not None,
            "meets": self.meets,
            "missed": self.missed(),
            "worst_normalized_margin": worst_pair[0] if worst_pair else None,
            "worst_target": worst_pair[1] if worst_pair else None,
            "coil_power_peak_w": walks.coil_power_peak if walks else None,
            "coil_power_mean_w": walks.coil_power_mean if walks else None,
            "margins": [t.as_dict() for t in walks.margins] if walks else [],
            "margins_by_subject": {name: [t.as_dict() for t in own] for name, own in walks.by_subject} if walks else {},
        }


@dataclass(frozen=True)
class Sizing:
    """The search's result (:func:`size_knee`).

    Attributes
    ----------
    reference : RotaryKneeParams
    grid : SizingGrid
    case : SizingCase
    stance_torque_need : float [N m]
    candidates : tuple of Candidate
        The rotary knees (the reference preset and the grid's), lightest first, then the paper's damper.
    chosen : Candidate or None
        The lightest that meets every target; None when none does.
    """

    reference: RotaryKneeParams
    grid: SizingGrid
    case: SizingCase
    stance_torque_need: float
    candidates: tuple[Candidate, ...]
    chosen: Candidate | None

    def as_dict(self) -> dict[str, Any]:
        return {
            "reference": self.reference.name,
            "search": "full grid",
            "grid": {name: list(getattr(self.grid, name)) for name in SIZED},
            "subjects": [{"height_m": h, "body_mass_kg": m} for h, m in self.case.subjects],
            "cadences": list(self.case.cadences),
            "strides": self.case.strides,
            "free_swing": {"rate_rad_s": FREE_SWING_RATE, "torque_max_nm": FREE_SWING_TORQUE_MAX},
            "stance_torque_need_nm": self.stance_torque_need,
            "chosen": self.candidates.index(self.chosen) if self.chosen is not None else None,
            "candidates": [c.as_dict() for c in self.candidates],
        }


def _describe(label: str, knee: RotaryKneeParams) -> Candidate:
    resistance, v_max = _drive(knee)
    current_max = v_max / resistance
    return Candidate(label, knee, knee_mass(knee), free_swing_torque(knee), yield_torque(knee, current_max))


def _walk_task(args: tuple) -> CandidateWalks:
    knee, case, voltages = args
    return walk_candidate(knee, case, voltages)


def _mapper(workers: int) -> tuple[Callable, Callable[[], None]]:
    """``(map, close)``: in this process for one worker, else over a pool of spawned processes."""
    if workers <= 1:
        return map, lambda: None
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    return pool.map, lambda: pool.shutdown(cancel_futures=True)


def size_knee(
    grid: SizingGrid | None = None,
    case: SizingCase | None = None,
    preset: str = "rotary",
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
) -> Sizing:
    """Search ``grid`` for the lightest rotary knee whose walks over ``case`` meet every target (module
    docstring), against the reference ``preset`` (a key of :data:`~prosthesis_sym.parameters.ROTARY_KNEE_PRESETS`)
    and the paper's damper.

    Parameters
    ----------
    grid, case : SizingGrid, SizingCase
        Defaults: :class:`SizingGrid` (96 knees), :class:`SizingCase` (3 subjects, 3 cadences, 10 strides).
    preset : str
    workers : int
        Processes to walk in (1 to :data:`MAX_WORKERS`).
    progress : callable of str, optional
        Told of each candidate walked.

    Raises
    ------
    ParameterError, InputError
        An unknown preset, a grid value that makes no knee, a subject or cadence out of range.
    """
    grid = grid if grid is not None else SizingGrid()
    case = case if case is not None else SizingCase()
    validate.one_of("--preset", preset, ROTARY_KNEE_PRESETS, error=ParameterError)
    workers = validate.integer("--workers", workers, minimum=1, maximum=MAX_WORKERS, error=InputError)
    reference = rotary_knee_preset(preset)
    knees = grid_candidates(reference, grid)
    say = progress or (lambda text: None)
    subjects = [walking_subject(height, mass) for height, mass in case.subjects]
    run_map, close = _mapper(workers)
    try:
        ref_walks, paper_walks = run_map(_walk_task, [(reference, case, None), (None, case, None)])
        need = stance_torque_need(ref_walks)
        say(f"reference walked; the stance needs {need:.1f} N m of yield torque")
        rows, tasks = [], []
        for knee in knees:
            row = _describe("grid", knee)
            free, strong = free_swing_torque(knee), row.yield_torque_max or 0.0
            if free > FREE_SWING_TORQUE_MAX:
                rows.append(dataclasses.replace(row, rejected=f"free swing {free:.2f} N m"))
                continue
            if strong < need:
                rows.append(dataclasses.replace(row, rejected=f"yield {strong:.1f} N m"))
                continue
            mapped = [subject_voltages(reference, knee, subject) for subject in subjects]
            saturated = {name for _, hit in mapped for name in hit}
            rows.append(dataclasses.replace(row, saturated=tuple(n for n in VOLTAGE_FIELDS if n in saturated)))
            tasks.append((len(rows) - 1, (knee, case, tuple(v for v, _ in mapped))))
        say(f"{len(tasks)} of {len(knees)} grid knees pass the constraints; walking them")
        for done, ((index, _), walks) in enumerate(
            zip(tasks, run_map(_walk_task, [task for _, task in tasks])), start=1
        ):
            rows[index] = dataclasses.replace(rows[index], walks=walks)
            if done % 10 == 0 or done == len(tasks):
                say(f"walked {done} of {len(tasks)}")
    finally:
        close()
    preset_row = dataclasses.replace(_describe("rotary preset", reference), walks=ref_walks)
    rotary = sorted([preset_row, *rows], key=lambda c: (c.mass, c.label != "rotary preset"))
    paper = Candidate("paper damper", None, None, None, None, walks=paper_walks)
    feasible = [c for c in rotary if c.meets]
    return Sizing(
        reference=reference,
        grid=grid,
        case=case,
        stance_torque_need=need,
        candidates=(*rotary, paper),
        chosen=feasible[0] if feasible else None,
    )
