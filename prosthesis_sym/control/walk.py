"""The phase-aware semi-active knee for walking: a state machine on what a knee can sense, written once.

A microprocessor knee does not know the gait's clock. It senses its own
flexion angle ``phi`` [rad] and rate ``phidot`` [rad/s] (an encoder) and the
pylon's axial load [N] (a load cell), and switches its resistance by gait
phase, as Ottobock's C-Leg and Össur's Rheo Knee do. This controller is that
state machine; the step is one :class:`~.program.Program`
(:func:`walk_step_program`), so that its Python print
(:func:`walk_controller_step`) and its C print perform the same operations.

States (:data:`STATES`, the memory's first entry) and the law of each, the
coil voltage ``v`` in [0, v_max]:

0. ``stance flexion`` (heel strike to the stance peak): the body's weight
   flexes the knee; the damper resists it at ``v_stance_flexion`` (default
   v_max: the most the damper gives, a yielding knee, not a locked one).
1. ``stance extension`` (the stance peak to late stance): the knee extends
   under load; ``v_stance_extension`` (default a quarter of v_max) lets the hip
   straighten it without letting it snap into the stop.
2. ``pre-swing`` (the load leaving the leg): ``v_preswing`` (0 V), so the knee
   flexes freely for toe-off.
3. ``swing flexion``: resistance that limits the peak flexion, rising with the
   angle: ``v = v_max * clip((phi - swing_brake_start) / (swing_brake_full -
   swing_brake_start), 0, 1)``. The faster the thigh swings (a higher
   cadence), the faster the knee flexes and the more the damper's viscous part
   brakes at the same voltage, so the peak varies less with cadence than a
   constant voltage lets it.
4. ``swing extension``: damping before full extension, rising as the knee
   nears it: ``v = v_terminal * clip((terminal_start - phi) / terminal_start, 0, 1)``,
   so the shank does not slam into the extension stop.

Transitions, evaluated once per sample, from the sensed values only (``W`` is
the configured body weight [N]; the thresholds are fractions of it):

- 0 -> 1 when the knee extends (``phidot < -rate_threshold``); not back: in terminal stance the knee begins to flex
  toward toe-off under a load still near body weight, and resisting that at the stance voltage would delay the
  swing (a knee that re-flexes under load in mid stance meets ``v_stance_extension``);
- 0 or 1 -> 2 when the load falls below ``unload_fraction W`` after it has
  passed ``load_fraction W`` in this stance (the memory's second entry, a
  latch set in stance, cleared in swing): late stance, weight moving to the
  other leg;
- 2 -> 3 when the load falls below ``contact_fraction W`` (toe-off); 2 -> 0 when
  it rises above ``load_fraction W`` again (the weight came back: resist);
- 3 -> 4 when the knee stops flexing (``phidot < 0``);
- 3 or 4 -> 0 when the load rises above ``contact_fraction W`` (heel strike, or
  a foot caught early: stance resistance either way).

Fail-safe: as the swing controller (:mod:`.knee`), the step checks its
configuration, its memory (finite, a known state, a 0/1 latch) and its
inputs (finite, inside the plausible ranges) before it computes, and the
voltage before it leaves; any failure latches a fault and holds the
configured ``safe_voltage`` (a configured constant, never a value computed
from the readings that just failed), until the state is reset with
:func:`walk_initial_state`.

The configuration's default safe voltage, :data:`DEFAULT_SAFE_VOLTAGE` (0 V),
is what a configuration built without one holds. The walking simulation
gives each knee the voltage the safe-voltage rule picks for it
(:func:`prosthesis_sym.simulate.walk.faults.safe_voltage_rule`: of nine
voltages on [0, v_max], the smallest whose stance after a sensor fault at
every fault point of the stride (heel strike, mid stance, 60 to 90 %), at the
subject's hip and at a weak hip of 300 N m/rad, stays under 25 deg, or when
none does, the one that holds the most such stances, then the one whose worst
flexes least), recorded here as
:data:`SAFE_VOLTAGE_FRACTIONS`. For
the default walking subject (1.77 m, 80 kg) on the roll-over foot that is
0 V on both knees: the paper's damper at 0 V holds the stance after every
fault at both hips (its stance flexes at most 19 deg with no current, little
more than with the controller: the damper decides little of the stance), and
on the brake nothing holds after every fault with the weak hip, and no
current holds as many stances as none (six of the twelve, against three to
five), since held through a swing the brake locks the knee flexed and the
next stance lands on it. The measured stances are the fault
tables' (``simulate walk --faults``, and with ``--knee rotary``, the README's);
``tests/simulate/test_walk.py`` checks the rule still gives these values.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from ..errors import SpecificationError
from ..parameters import DamperParams
from .program import (
    Const,
    Expr,
    Let,
    Op,
    Program,
    Ref,
    Require,
    Result,
    all_of,
    any_of,
    compile_checks,
    compile_python,
    isfinite,
    negate,
    select,
)

__all__ = [
    "STATES",
    "STANCE_FLEXION",
    "STANCE_EXTENSION",
    "PRESWING",
    "SWING_FLEXION",
    "SWING_EXTENSION",
    "WalkControllerConfig",
    "WalkControllerState",
    "WalkControllerOutput",
    "walk_controller_config",
    "walk_initial_state",
    "walk_controller_step",
    "walk_step_values",
    "walk_config_values",
    "walk_config_checks",
    "walk_step_program",
    "check_walk_values",
    "WALK_CONFIG_ERRORS",
    "WALK_CONFIG_OK",
    "LOAD_LIMIT_FRACTION",
    "WALK_SAMPLE_TIME",
    "DEFAULT_SAFE_VOLTAGE",
    "SAFE_VOLTAGE_FRACTIONS",
]

STATES = ("stance flexion", "stance extension", "pre-swing", "swing flexion", "swing extension")
"""The gait phases of the state machine, by code (the memory's first entry)."""
STANCE_FLEXION, STANCE_EXTENSION, PRESWING, SWING_FLEXION, SWING_EXTENSION = range(len(STATES))

WALK_SAMPLE_TIME = 1e-3
"""Ts of the walking controller [s] (1 kHz, as the swing controller: MODEL.md section 5)."""

DEFAULT_SAFE_VOLTAGE = 0.0
"""The safe voltage [V] of a configuration built without one (:func:`walk_controller_config`)."""

SAFE_VOLTAGE_FRACTIONS = {"paper": 0.0, "rotary": 0.0}
"""The safe voltage each knee's controller holds after a fault by default, as a fraction of the knee's v_max: what
the safe-voltage rule picks for the default walking subject (1.77 m, 80 kg) on the roll-over foot (see the module
docstring). The paper's damper (``"paper"``): 0 V, the least voltage that holds the stance after every fault at
both hips (at most 18.9 deg; Vmax held through a swing buckles the next stance). The rotary knee
(``"rotary"``): 0 V (no voltage holds everywhere; a brake held through the swing locks the knee flexed and the
next stance buckles or falls, so the limp knee holds the most stances). ``tests/simulate/test_walk.py`` checks both against
the rule; the generated default configuration (:mod:`prosthesis_sym.codegen.walk_controller_c`) holds the paper's."""

LOAD_LIMIT_FRACTION = 5.0
"""Plausible axial loads, as a multiple of the configured body weight: a reading beyond +-5 W (a jump from a
chair gives about 3 W) is a load-cell or wiring fault, not a gait event."""


@dataclass(frozen=True)
class WalkControllerConfig:
    """Everything the walking controller needs (the C struct ``psym_walk_config``).

    Attributes
    ----------
    Ts : float [s]
        Sample time (the laws need none; it is checked and recorded for the device).
    v_max : float [V]
        The damper's largest coil voltage.
    safe_voltage : float [V]
        Held after a fault, in [0, v_max].
    body_weight : float [N]
        The wearer's weight, from which the load thresholds follow.
    contact_fraction, load_fraction, unload_fraction : float [-]
        Load thresholds as fractions of ``body_weight``: foot on the ground (0.1), the stance's weight
        accepted (0.7), the weight leaving before toe-off (0.5).
    rate_threshold : float [rad/s]
        The knee rate's magnitude beyond which the knee counts as extending in stance (0.1 rad/s, above the encoder's noise).
    v_stance_flexion, v_stance_extension, v_preswing : float [V]
        The stance states' voltages.
    swing_brake_start, swing_brake_full : float [rad]
        Swing flexion: the angles where braking starts and reaches v_max (45 and 65 deg).
    v_terminal : float [V]
        Swing extension: the voltage near full extension.
    terminal_start : float [rad]
        Swing extension: the angle below which the terminal damping rises (20 deg).
    phi_min, phi_max : float [rad]
        Plausible knee flexion (the swing controller's range).
    phidot_max : float [rad/s]
        Plausible |knee rate|.

    Raises
    ------
    SpecificationError
        When :func:`check_walk_values` refuses it (the same checks as the C configuration check).
    """

    Ts: float
    v_max: float
    safe_voltage: float
    body_weight: float
    contact_fraction: float = 0.1
    load_fraction: float = 0.7
    unload_fraction: float = 0.5
    rate_threshold: float = 0.1
    v_stance_flexion: float = math.nan  # v_max unless given (walk_controller_config)
    v_stance_extension: float = math.nan
    v_preswing: float = 0.0
    swing_brake_start: float = math.radians(45.0)
    swing_brake_full: float = math.radians(65.0)
    v_terminal: float = math.nan
    terminal_start: float = math.radians(20.0)
    phi_min: float = -0.6
    phi_max: float = 2.8
    phidot_max: float = 30.0

    def __post_init__(self) -> None:
        code = check_walk_values(walk_config_values(self))
        if code != WALK_CONFIG_OK:
            raise SpecificationError(f"walking controller configuration refused: {WALK_CONFIG_ERRORS[code]}")


CONFIG_FIELDS = tuple(f.name for f in fields(WalkControllerConfig))
"""The configuration's fields, in the order of the C struct."""


def walk_config_values(config: WalkControllerConfig, single: bool = False) -> dict:
    """The configuration as ``{field: value}`` (``numpy.float32`` with ``single``), in struct order."""
    real = np.float32 if single else float
    return {name: real(getattr(config, name)) for name in CONFIG_FIELDS}


@dataclass(frozen=True)
class WalkControllerState:
    """The caller-owned state: the memory ``(gait state code, load latch)`` and the latched fault flag."""

    memory: tuple[float, float]
    fault: bool = False

    @property
    def phase(self) -> int:
        """The gait state's code (:data:`STATES`)."""
        return int(self.memory[0])


@dataclass(frozen=True)
class WalkControllerOutput:
    """One sample's output: the coil voltage [V], the gait state now in force, and the latched fault."""

    voltage: float
    state: int
    fault: bool


WALK_CONFIG_OK = 0
WALK_CONFIG_ERRORS = {
    1: "a pointer argument is NULL",
    2: "Ts is not finite and positive",
    3: "v_max is not finite and positive",
    4: "safe_voltage is not finite or lies outside [0, v_max]",
    5: "a state's voltage is not finite or lies outside [0, v_max]",
    6: "body_weight is not finite and positive, or the load fractions are not 0 < contact < unload < load",
    7: "a switching angle or rate is not finite, or swing_brake_start >= swing_brake_full, or terminal_start <= 0",
    8: "the plausible ranges are not finite, or phi_min >= phi_max, or phidot_max <= 0",
}
"""Codes of the configuration check (:func:`check_walk_values`), 0 meaning valid. Code 1 exists in C only."""


def _c(name: str) -> Ref:
    return Ref("cfg", name)


def _within(x: Expr, low: Expr, high: Expr) -> Expr:
    """``low <= x <= high`` (false for NaN)."""
    return all_of(x >= low, x <= high)


def walk_config_checks() -> tuple[tuple[int, Expr], ...]:
    """``(code, condition)`` pairs in order: the first that fails gives the code (:data:`WALK_CONFIG_ERRORS`)."""
    volts = ("v_stance_flexion", "v_stance_extension", "v_preswing", "v_terminal")
    angles = ("swing_brake_start", "swing_brake_full", "terminal_start", "rate_threshold")
    return (
        (2, all_of(isfinite(_c("Ts")), _c("Ts") > 0.0)),
        (3, all_of(isfinite(_c("v_max")), _c("v_max") > 0.0)),
        (4, all_of(isfinite(_c("safe_voltage")), _within(_c("safe_voltage"), Const(0.0), _c("v_max")))),
        (5, all_of(*(all_of(isfinite(_c(v)), _within(_c(v), Const(0.0), _c("v_max"))) for v in volts))),
        (
            6,
            all_of(
                isfinite(_c("body_weight")),
                _c("body_weight") > 0.0,
                *(isfinite(_c(f)) for f in ("contact_fraction", "unload_fraction", "load_fraction")),
                _c("contact_fraction") > 0.0,
                _c("contact_fraction") < _c("unload_fraction"),
                _c("unload_fraction") < _c("load_fraction"),
            ),
        ),
        (
            7,
            all_of(
                *(isfinite(_c(a)) for a in angles),
                _c("swing_brake_start") < _c("swing_brake_full"),
                _c("terminal_start") > 0.0,
                _c("rate_threshold") >= 0.0,
            ),
        ),
        (
            8,
            all_of(
                *(isfinite(_c(n)) for n in ("phi_min", "phi_max", "phidot_max")),
                _c("phi_min") < _c("phi_max"),
                _c("phidot_max") > 0.0,
            ),
        ),
    )


def _clip01(x: Expr) -> Expr:
    return select(x < 0.0, 0.0, select(x > 1.0, 1.0, x))


def walk_step_program() -> Program:
    """The walking controller's step (see the module docstring): inputs ``phi, phidot, load``; outputs ``voltage``
    and ``state``; memory ``(state code, load latch)``."""
    phi, phidot, load = (Ref("in", n) for n in ("phi", "phidot", "load"))
    state, latch = Ref("mem", "m0"), Ref("mem", "m1")
    local = lambda name: Ref("local", name)  # noqa: E731
    weight = _c("body_weight")
    is_state = lambda code: state.equals(float(code))  # noqa: E731
    known = any_of(*(is_state(code) for code in range(len(STATES))))
    statements = [
        Require(Op("config_ok", ()), "the configuration passes the check"),
        Require(
            all_of(isfinite(state), isfinite(latch), known, any_of(latch.equals(0.0), latch.equals(1.0))),
            "the memory is a known state and a 0/1 latch",
        ),
        Require(
            all_of(
                _within(phi, _c("phi_min"), _c("phi_max")),
                phidot >= -_c("phidot_max"),
                phidot <= _c("phidot_max"),
                isfinite(load),
                load >= -weight * LOAD_LIMIT_FRACTION,
                load <= weight * LOAD_LIMIT_FRACTION,
            ),
            "finite inputs inside the plausible ranges",
        ),
        Let("contact", load > _c("contact_fraction") * weight),
        Let("loaded", load > _c("load_fraction") * weight),
        Let("unloading", all_of(latch.equals(1.0), load < _c("unload_fraction") * weight)),
        Let("extending", phidot < -_c("rate_threshold")),
        Let(
            "from_stance_flexion",
            select(
                local("unloading"),
                float(PRESWING),
                select(local("extending"), float(STANCE_EXTENSION), float(STANCE_FLEXION)),
            ),
        ),
        Let("from_stance_extension", select(local("unloading"), float(PRESWING), float(STANCE_EXTENSION))),
        Let(
            "from_preswing",
            select(
                negate(local("contact")),
                float(SWING_FLEXION),
                select(local("loaded"), float(STANCE_FLEXION), float(PRESWING)),
            ),
        ),
        Let(
            "from_swing_flexion",
            select(
                local("contact"),
                float(STANCE_FLEXION),
                select(phidot < 0.0, float(SWING_EXTENSION), float(SWING_FLEXION)),
            ),
        ),
        Let("from_swing_extension", select(local("contact"), float(STANCE_FLEXION), float(SWING_EXTENSION))),
        Let(
            "next_state",
            select(
                is_state(STANCE_FLEXION),
                local("from_stance_flexion"),
                select(
                    is_state(STANCE_EXTENSION),
                    local("from_stance_extension"),
                    select(
                        is_state(PRESWING),
                        local("from_preswing"),
                        select(is_state(SWING_FLEXION), local("from_swing_flexion"), local("from_swing_extension")),
                    ),
                ),
            ),
        ),
        Let("in_stance", local("next_state") < float(SWING_FLEXION)),
        Let("next_latch", select(all_of(local("in_stance"), any_of(latch.equals(1.0), local("loaded"))), 1.0, 0.0)),
        Let(
            "swing_brake",
            _c("v_max") * _clip01((phi - _c("swing_brake_start")) / (_c("swing_brake_full") - _c("swing_brake_start"))),
        ),
        Let("terminal", _c("v_terminal") * _clip01((_c("terminal_start") - phi) / _c("terminal_start"))),
        Let(
            "voltage",
            select(
                local("next_state").equals(float(STANCE_FLEXION)),
                _c("v_stance_flexion"),
                select(
                    local("next_state").equals(float(STANCE_EXTENSION)),
                    _c("v_stance_extension"),
                    select(
                        local("next_state").equals(float(PRESWING)),
                        _c("v_preswing"),
                        select(
                            local("next_state").equals(float(SWING_FLEXION)), local("swing_brake"), local("terminal")
                        ),
                    ),
                ),
            ),
        ),
        Require(
            all_of(isfinite(local("voltage")), local("voltage") >= 0.0, local("voltage") <= _c("v_max")),
            "the voltage is finite and inside [0, v_max]",
        ),
        Result({"voltage": local("voltage"), "state": local("next_state")}, (local("next_state"), local("next_latch"))),
    ]
    return Program("walking controller", ("phi", "phidot", "load"), tuple(statements))


@functools.cache
def _compiled(single: bool):
    checks = compile_checks(walk_config_checks(), WALK_CONFIG_OK)
    return checks, compile_python(walk_step_program(), single, {"config_ok": checks})


def check_walk_values(values: Mapping) -> int:
    """The code of :data:`WALK_CONFIG_ERRORS` for configuration values (0: valid)."""
    return _compiled(False)[0](values)


def walk_controller_config(
    damper: DamperParams,
    body_mass: float,
    gravity: float,
    Ts: float = WALK_SAMPLE_TIME,
    safe_voltage: float | None = None,
    **settings: float,
) -> WalkControllerConfig:
    """The walking controller for a damper and a wearer of ``body_mass`` [kg] (defaults of the module docstring).

    ``safe_voltage`` defaults to :data:`DEFAULT_SAFE_VOLTAGE`; keyword ``settings`` replace any other field.
    """
    v_max = float(damper.v_max)
    defaults = {"v_stance_flexion": v_max, "v_stance_extension": 0.25 * v_max, "v_terminal": 0.5 * v_max}
    return WalkControllerConfig(
        Ts=float(Ts),
        v_max=v_max,
        safe_voltage=DEFAULT_SAFE_VOLTAGE if safe_voltage is None else float(safe_voltage),
        body_weight=float(body_mass * gravity),
        **{**defaults, **settings},
    )


def walk_initial_state(state: int = SWING_EXTENSION) -> WalkControllerState:
    """The controller at rest, no fault: in late swing by default (a simulation starts just before heel strike),
    the load latch clear. Also how a latched fault is cleared."""
    return WalkControllerState((float(state), 0.0), False)


def walk_step_values(
    values: Mapping, state: WalkControllerState, phi: float, phidot: float, load: float, single: bool = False
) -> tuple[WalkControllerState, WalkControllerOutput]:
    """:func:`walk_controller_step` on raw configuration values (valid or not: an invalid one faults)."""
    if state.fault:  # latched: the state the memory holds, as the first faulted step reports it (-1 for none)
        return state, WalkControllerOutput(_safe(values), state.phase if _known(state) else -1, True)
    step = _compiled(single)[1]
    memory_in = tuple(np.float32(m) for m in state.memory) if single else state.memory
    ok, out, memory = step(values, memory_in, phi, phidot, load)
    if not ok:
        faulted = WalkControllerState(state.memory, True)
        return faulted, WalkControllerOutput(_safe(values), state.phase if _known(state) else -1, True)
    return (
        WalkControllerState((float(memory[0]), float(memory[1])), False),
        WalkControllerOutput(float(out["voltage"]), int(out["state"]), False),
    )


def _known(state: WalkControllerState) -> bool:
    return math.isfinite(state.memory[0]) and state.memory[0] in range(len(STATES))


def _safe(values: Mapping) -> float:
    """The fail-safe output: the configured safe voltage when it is itself valid, else 0 V (the last resort: a
    configuration that cannot name a valid safe voltage cannot be trusted with one)."""
    v, top = values.get("safe_voltage", math.nan), values.get("v_max", math.nan)
    return float(v) if math.isfinite(v) and math.isfinite(top) and 0.0 <= v <= top else 0.0


@functools.lru_cache(maxsize=64)
def _values(config: WalkControllerConfig, single: bool) -> dict:
    return walk_config_values(config, single)


def walk_controller_step(
    config: WalkControllerConfig,
    state: WalkControllerState,
    phi: float,
    phidot: float,
    load: float,
    single: bool = False,
) -> tuple[WalkControllerState, WalkControllerOutput]:
    """One sample: ``(new state, output)``, printed from :func:`walk_step_program`.

    Parameters
    ----------
    config : WalkControllerConfig
    state : WalkControllerState
    phi : float [rad]
        Knee flexion (encoder).
    phidot : float [rad/s]
        Knee flexion rate.
    load : float [N]
        The pylon's axial load, compression positive (load cell).
    single : bool
        IEEE single precision, as a float build of the C.
    """
    return walk_step_values(_values(config, single), state, phi, phidot, load, single)
