"""Walking: the loaded leg over whole gait cycles, with the wearer, the ground and the knee's controller.

The model is :mod:`prosthesis_sym.symbolic.walk` (generated as ``walk_mr_*``
and ``walk_torque_*``); the reference is Winter's ensemble
(:mod:`.walk_reference`). What the simulation adds is the wearer, the part of
the person that is not the prosthesis, evaluated in C at every RK4 stage
(:class:`~prosthesis_sym.simulate.walk.stepper.WalkStepper`):

- **the hip**: a PD toward the thigh's reference angle, stiffness
  :attr:`Wearer.hip_stiffness` (default :data:`HIP_STIFFNESS`, 800 N m/rad;
  :data:`WEAK_HIP_STIFFNESS`, 300 N m/rad, is a weak hip) and damping ratio
  :attr:`Wearer.hip_damping_ratio` on the swinging leg's inertia about the hip
  (:func:`hip_damping`). The thigh is not prescribed: a loaded leg pushes back;
- **the other leg**: Winter's left-leg ground reaction acts on the body at the
  hip (:mod:`.walk_reference`);
- **the support**: a PD of the body toward its path (Winter's forces
  integrated twice about the walking speed), natural frequencies
  :attr:`Wearer.support_hz` (forward, up), critically damped on the body mass.
  Whatever it applies is reported (:class:`WalkMetrics`, body weights), never
  hidden: it is the force the legs failed to provide. It is soft by design,
  so that a knee that gives way lets the body fall rather than being held up.

The wearer's rhythm follows the prosthesis (the clock of the hip, the other
leg and the path is the wearer's, reset at each heel strike of the prosthetic
foot, :func:`simulate_walk`): a stride begins when the prosthetic heel
lands, and when the prosthesis has not landed by the end of the wearer's
cycle, the wearer waits, standing on the other leg (it carries the body's
weight and no more), with the hip going on into the next stride's pattern
(retracting the thigh toward the ground), until it does. Without this a
clock-driven wearer would unload the other leg before a late prosthetic foot
had landed and drop the body onto it. The prosthesis' own stride time is
therefore a result (:attr:`WalkMetrics.stride_time`), and ``cadence`` is the
wearer's.

The knee is the paper's MR damper, or, for a subject whose ``rotary_knee`` is
set (``[knee] actuator = "rotary"``), the rotary MR knee (``walk_rotary_*``:
its brake torque on the shank, its coil current a state): every voltage
controller below then drives the rotary knee's coil, over [0, its driver's
``voltage_max``] (:func:`knee_model`, :func:`knee_voltage_max`).

Controllers (:data:`WALK_CONTROLLERS`), sampled at Ts = 1 ms with the output
held; each senses only what its hardware could:

- ``semi-active``: the phase-aware MR knee of :mod:`prosthesis_sym.control.walk`
  (knee angle, rate, the pylon's axial load);
- ``constant``: the damper at one voltage tuned for normal cadence
  (:func:`tuned_constant_voltage`), the behaviour of a single-speed
  hydraulic knee;
- ``passive-0`` and ``passive-max``: the damper at 0 V and at Vmax;
- ``torque``: an ideal knee torque actuator, a stiff PD toward Winter's knee
  angle on the wearer's clock (what full actuation with the gait's phase known
  could do: an upper bound, not a device).

Heel strikes and toe-offs are the wearer's events (the prosthetic foot's
vertical ground reaction crossing :data:`CONTACT_ON` and :data:`CONTACT_OFF`
of body weight); each stride is normalized from one heel strike to the next,
as a gait laboratory does, and compared with Winter's mean.

No SymPy.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ... import validate
from ...control.walk import (
    SAFE_VOLTAGE_FRACTIONS,
    WALK_SAMPLE_TIME,
    WalkControllerConfig,
    walk_controller_config,
    walk_controller_step,
    walk_initial_state,
)
from ...errors import InputError, ParameterError, SpecificationError
from ...model import layout
from ...parameters import ROTARY_CONTROLLER_UNITS, ParameterSet, WalkParams
from ..fourier import fourier_series
from .reference import HARMONICS, PATH_HARMONICS, WalkingReference, walking_reference, winter_ensemble
from .schedule import rotary_walk_settings

__all__ = [
    "HIP_STIFFNESS",
    "WEAK_HIP_STIFFNESS",
    "HIP_STIFFNESS_RANGE",
    "Wearer",
    "hip_damping",
    "WALK_CONTROLLERS",
    "knee_model",
    "knee_voltage_max",
    "rotary_walk_config",
    "knee_controller_config",
    "default_safe_voltage",
    "walk_model_vector",
    "knee_description",
    "coil_resistance",
    "WalkCommand",
    "WalkController",
    "walk_controller",
    "WalkRun",
    "simulate_walk",
    "WalkMetrics",
    "walk_metrics",
    "MAX_STRIDES",
    "RK4_SUBSTEPS",
    "PASSIVITY_TOLERANCE",
    "CONTACT_ON",
    "CONTACT_OFF",
    "tuned_constant_voltage",
    "CONSTANT_SCAN",
    "least_by_scan",
    "stride_cycles",
    "check_strides",
    "check_controller",
    "CONTROLLER_NAMES",
    "FIRST_STEADY_STRIDE",
    "TORQUE_GAINS",
    "TORQUE_LIMIT",
    "Target",
    "walking_targets",
    "TARGET_CADENCES",
    "check_fault_at",
    "stance_after",
    "max_stance_knee",
    "walk_ok",
    "GAIT_TARGETS",
    "within_gait_targets",
    "SAFE_STANCE_KNEE",
    "WALK_TARGETS",
    "walk_targets",
    "WALK_TARGET_BOUNDS",
    "HOLD_MARGIN_DEG",
    "BUCKLE_DEG",
    "controller_from_settings",
    "rotary_settings_from",
    "walk_samples",
    "FALLEN",
    "STALLED",
    "PhaseAware",
    "STANCE_WINDOW",
]

log = logging.getLogger(__name__)

HIP_STIFFNESS = 800.0
"""The wearer's hip stiffness [N m/rad] by default: a hip that keeps the loaded leg under it (with a knee at its
least resistance the stance knee flexes to about 20 deg)."""
WEAK_HIP_STIFFNESS = 300.0
"""A weak hip [N m/rad]: under it a knee that gives no resistance buckles in stance."""
HIP_STIFFNESS_RANGE = (50.0, 5000.0)
"""``--hip-stiffness`` [N m/rad]: from a hip that barely holds the thigh to one far stiffer than a person's."""
HIP_DAMPING_RATIO = 0.7
"""The hip PD's damping ratio on the swinging leg's inertia about the hip [-]."""
SUPPORT_HZ = (0.5, 0.7)
"""Natural frequencies of the support toward the body's path, forward and up [Hz], critically damped on the body
mass: soft, below the stride's 0.88 Hz (and its harmonics), so that the body is free to move over the legs, what the
support applies is the legs' shortfall, and a knee that gives way lets the body sink.

The forward one was 1 Hz, above the stride's frequency: it held the body's forward speed to the path's, and the
prosthetic leg's vertical force with it. Measured with the rotary knee's settings tuned at 1 Hz (strides 4 to 10;
vGRF RMS against Winter's over stance, and the forward support's RMS, in body weights):

=================  ===================  ===================  ===================================================
forward [Hz]       1.77 m, 80 kg        1.50 m, 45 kg        the default subject's walk
=================  ===================  ===================  ===================================================
1.0                0.194, 0.096         0.208, 0.098         every one-walk target met
0.7                0.183, 0.081         0.198, 0.082         knee at heel strike 5.2 deg
0.5                0.173, 0.066         0.188, 0.066         knee at heel strike 6.0 deg
0.4                0.168, 0.059         0.184, 0.057         heel strike 7.6 deg, the swing 2 deg lower
0.3                0.308, 0.072         0.181, 0.047         no limit cycle: the stance knee flexes to 37 deg
=================  ===================  ===================  ===================================================

0.5 Hz: on the settings tuned at 1 Hz the vGRF's RMS, which every wearer under 1.7 m missed at 1 Hz, falls by
0.02 BW and the support's forward force by a third; softer, the walk loses its limit cycle. The settings were then
tuned again on it (:data:`~.schedule.ROTARY_WALK_SCHEDULE`), which spends part of that margin on the knee at heel
strike (the default subject: vGRF RMS 0.196 BW, forward support 0.059 BW). The vertical one stays 0.7 Hz."""

MAX_STRIDES = 30
"""Most strides one call simulates (``--strides``); ten take about a second."""
FIRST_STEADY_STRIDE = 3
"""Strides 0 to 2 settle from the initial state; the metrics of the limit cycle are over the strides after."""
RK4_SUBSTEPS = 4
"""RK4 steps per 1 ms sample (250 us): the stiffest modes are the damper's hysteresis (about -4e3 1/s at 1 cm) and
the sole on the ground (about -3e3 1/s), inside RK4's bound 2.79/|lambda| ~ 0.7 ms; over ten strides the
knee's metrics agree with 8 and 32 steps per sample to 0.01 deg, and the knee angle with 16 steps to 0.5 deg at every
sample (tests/simulate/test_walk.py). The rotary knee needs them too, though its coil (L/R up to 15 ms below the
driver's current limit) is slow: its brake's smooth yield (about 110 N m s/rad at zero rate at 3.2 A) and the
ground are not; over ten strides its knee angle agrees with 32 steps per sample to 0.01 deg at every sample with 4
steps, and is 1 deg off with 2 (tests/simulate/test_walk_rotary.py)."""
PASSIVITY_TOLERANCE = 1e-6
"""The energy [J] by which the knee's dissipated energy may dip below zero and the walk still count as passive
(the quadratures' round-off)."""
CONTACT_ON = 0.02
"""Heel strike: the prosthetic foot's vertical ground reaction rises above this fraction of body weight, after the
foot has been off the ground."""
CONTACT_OFF = 0.01
"""Toe-off: the reaction falls below this fraction of body weight after a loaded stance."""
LOADED = 0.5
"""A stance counts as loaded once the reaction has passed this fraction of body weight (the wearer's toe-off
detection waits for it, so the touch at heel strike is not taken for a toe-off)."""
FALLEN = 0.6
"""The body has fallen when the hip is below this fraction of its height at the first heel strike."""
STALLED = 2.0
"""A walk has stopped when the wearer's clock has run this many of its strides since the last heel strike: the leg
no longer strides (a brake held at Vmax locks the knee and the foot stays down), and the walk ends there instead
of running on to its cap of twice the strides' time (a subject's passive Vmax walk took half its sweep's CPU).
Every stride of a walk that goes on striding is far shorter (the wearer's stride is the clock's)."""
TORQUE_GAINS = (400.0, 0.7)
"""The ideal actuator's PD: stiffness [N m/rad] and damping ratio on the shank's inertia about the knee."""
TORQUE_LIMIT = 120.0
"""The ideal actuator's torque limit [N m] (1.5 N m/kg at 80 kg, above any knee moment of walking)."""

CONTROLLER_NAMES = {
    "semi-active": "phase-aware semi-active",
    "constant": "constant voltage (tuned)",
    "passive-0": "passive 0 V",
    "passive-max": "passive Vmax",
    "torque": "ideal torque actuator",
}
"""How tables and figures name each controller (``--controller`` and the JSON use the keys)."""


@dataclass(frozen=True)
class Wearer:
    """The wearer's hip and the support of the body (see the module docstring).

    Attributes
    ----------
    hip_stiffness : float [N m/rad]
    hip_damping_ratio : float [-]
    support_hz : tuple of float [Hz]
        Forward and vertical natural frequencies of the support.
    """

    hip_stiffness: float = HIP_STIFFNESS
    hip_damping_ratio: float = HIP_DAMPING_RATIO
    support_hz: tuple[float, float] = SUPPORT_HZ

    def __post_init__(self) -> None:
        validate.in_range("--hip-stiffness", self.hip_stiffness, *HIP_STIFFNESS_RANGE, unit="N m/rad", error=InputError)
        validate.in_range("hip damping ratio", self.hip_damping_ratio, 0.05, 5.0, error=InputError)
        for hz in self.support_hz:
            validate.in_range("support frequency", hz, 0.01, 20.0, unit="Hz", error=InputError)


def _swing_inertia(params: ParameterSet) -> float:
    """The straight leg's moment of inertia about the hip [kg m^2] (thigh, shank, foot)."""
    leg, body = params.leg, params.walking
    foot = math.hypot(body.foot_com_x, leg.l[1] - body.foot_com_y)
    return (
        leg.m[0] * leg.r[0] ** 2
        + leg.inertia[0]
        + leg.m[1] * (leg.l[0] + leg.r[1]) ** 2
        + leg.inertia[1]
        + leg.m[2] * (leg.l[0] + foot) ** 2
        + leg.inertia[2]
    )


def hip_damping(params: ParameterSet, wearer: Wearer) -> float:
    """The hip PD's damping [N m s/rad]: ``2 zeta sqrt(K J)`` with J the straight leg's inertia about the hip."""
    return 2.0 * wearer.hip_damping_ratio * math.sqrt(wearer.hip_stiffness * _swing_inertia(params))


def _shank_inertia(params: ParameterSet) -> float:
    """The shank and foot's moment of inertia about the knee [kg m^2] (the ideal actuator's load)."""
    leg, body = params.leg, params.walking
    foot = math.hypot(body.foot_com_x, leg.l[1] - body.foot_com_y)
    return leg.m[1] * leg.r[1] ** 2 + leg.inertia[1] + leg.m[2] * foot**2 + leg.inertia[2]


# --------------------------------------------------------------------------- controllers


@dataclass(frozen=True)
class WalkCommand:
    """What a controller holds for one sample: the actuator's input (V or N m), and for the record the voltage
    (NaN for the torque actuator) and the gait state (-1 where the controller has none)."""

    held: float
    voltage: float
    state: int = -1


@runtime_checkable
class WalkController(Protocol):
    """What the walk needs of a knee controller: a name, an actuator, a start and a step on the sensed values.

    ``step(state, phi, phidot, load, clock)``: knee flexion [rad], its rate [rad/s], the pylon's axial load [N],
    and the wearer's time into the stride [s] (only the ideal actuator may read it).
    """

    # Read-only properties, not plain attributes: the controllers are frozen dataclasses, and a protocol's plain
    # attribute asks for a settable one.
    @property
    def name(self) -> str: ...

    @property
    def actuator(self) -> str: ...

    def start(self) -> Any: ...

    def step(self, state: Any, phi: float, phidot: float, load: float, clock: float) -> tuple[Any, WalkCommand]: ...


@dataclass(frozen=True)
class ConstantVoltage:
    """The damper held at one voltage [V]."""

    name: str
    voltage: float
    actuator: str = "damper"

    def start(self) -> None:
        return None

    def step(self, state, phi, phidot, load, clock):
        return state, WalkCommand(self.voltage, self.voltage)


@dataclass(frozen=True)
class PhaseAware:
    """The phase-aware semi-active knee of :mod:`prosthesis_sym.control.walk` (its Python print)."""

    name: str
    config: WalkControllerConfig
    actuator: str = "damper"
    step_function: Any = walk_controller_step

    def start(self):
        return walk_initial_state()

    def step(self, state, phi, phidot, load, clock):
        state, out = self.step_function(self.config, state, phi, phidot, load)
        return state, WalkCommand(out.voltage, out.voltage, out.state)


@dataclass(frozen=True)
class IdealTorque:
    """A PD toward Winter's knee angle on the wearer's clock, saturated at :data:`TORQUE_LIMIT` (an upper bound)."""

    name: str
    reference: WalkingReference
    stiffness: float
    damping: float
    actuator: str = "torque"

    def start(self) -> None:
        return None

    def step(self, state, phi, phidot, load, clock):
        if not (math.isfinite(phi) and math.isfinite(phidot)):
            return state, WalkCommand(0.0, math.nan)  # an actuator without its sensor lets go
        error = phi - float(self.reference.knee_flexion(clock))
        rate = phidot - float(self.reference.knee_flexion(clock, 1))
        torque = min(max(self.stiffness * error + self.damping * rate, -TORQUE_LIMIT), TORQUE_LIMIT)
        return state, WalkCommand(torque, math.nan)


def knee_model(params: ParameterSet, actuator: str) -> str:
    """The loaded leg's model for a controller's ``actuator`` (:data:`~prosthesis_sym.symbolic.walk.ACTUATORS`):
    a voltage (``"damper"``) drives the rotary knee's coil when the subject has one (``"rotary"``), else the
    paper's damper; the ideal torque actuator stays ``"torque"``."""
    if actuator == "damper" and params.rotary_knee is not None:
        return "rotary"
    return actuator


def knee_voltage_max(params: ParameterSet) -> float:
    """The largest coil voltage [V] a controller holds on the subject's knee: the paper's damper's ``v_max``, or,
    for the rotary knee, the voltage whose steady current is the driver's ``current_max`` (``R current_max``,
    :func:`coil_resistance`), unless the supply ``voltage_max`` is lower.

    The voltage is held over a sample and the model has no current limit, so a held ``voltage_max`` would drive
    the default preset's coil to ``voltage_max / R`` = 10.4 A, three times its driver's 3.2 A, deep into the
    housing's saturation, where the differential inductance has fallen from 34 mH to 0.07 mH (L/R from 15 ms to
    32 us): a current no driver gives, and a coil stiffer than the walk's RK4 step resolves."""
    rotary = params.rotary_knee
    if rotary is None:
        return float(params.damper.v_max)
    return float(min(rotary.voltage_max, coil_resistance(params) * rotary.current_max))


def rotary_walk_config(params: ParameterSet, settings: Mapping[str, float], safe_voltage: float | None = None):
    """:func:`~prosthesis_sym.control.walk.walk_controller_config` for the subject's knee from settings in the
    units of :data:`~prosthesis_sym.parameters.ROTARY_CONTROLLER_UNITS` (voltages as fractions of
    :func:`knee_voltage_max`, angles [deg], loads as fractions of the body weight)."""
    v_max = knee_voltage_max(params)
    convert = {"Vmax": lambda v: v * v_max, "deg": math.radians, "BW": lambda v: v}
    values = {name: convert[ROTARY_CONTROLLER_UNITS[name]](float(value)) for name, value in settings.items()}
    drive = dataclasses.replace(params.damper, v_max=v_max)
    return walk_controller_config(drive, params.walking.body_mass, params.leg.g, safe_voltage=safe_voltage, **values)


def default_safe_voltage(params: ParameterSet) -> float:
    """The safe voltage [V] the subject's knee holds after a fault unless configured
    (:data:`~prosthesis_sym.control.walk.SAFE_VOLTAGE_FRACTIONS` of its :func:`knee_voltage_max`)."""
    knee = "paper" if params.rotary_knee is None else "rotary"
    return SAFE_VOLTAGE_FRACTIONS[knee] * knee_voltage_max(params)


def knee_controller_config(params: ParameterSet, safe_voltage: float | None = None) -> WalkControllerConfig:
    """The semi-active controller's default configuration for the subject's knee
    (:func:`~prosthesis_sym.control.walk.walk_controller_config`, its ``v_max`` :func:`knee_voltage_max`): the
    controller's defaults for the paper's damper; for a rotary knee the settings fitted to the wearer
    (:func:`~.schedule.rotary_walk_settings`: :data:`~.schedule.ROTARY_WALK_SCHEDULE` at the subject's stature and
    body-mass index, :data:`~.schedule.ROTARY_WALK_SETTINGS` at the default subject); ``safe_voltage`` [V] by default
    :func:`default_safe_voltage`."""
    safe = default_safe_voltage(params) if safe_voltage is None else safe_voltage
    if params.rotary_knee is not None:
        return rotary_walk_config(params, rotary_walk_settings(params), safe)
    return walk_controller_config(params.damper, params.walking.body_mass, params.leg.g, safe_voltage=safe)


def knee_description(params: ParameterSet) -> dict[str, Any]:
    """Which knee walks, for the tables and the JSON: ``actuator`` (a key of
    :data:`~prosthesis_sym.parameters.KNEE_ACTUATORS`), ``name`` (the preset and its source), ``voltage_max`` [V]
    (:func:`knee_voltage_max`), ``text`` (one phrase)."""
    rotary = params.rotary_knee
    volts = knee_voltage_max(params)
    if rotary is None:
        name = params.damper.name
        text = f"moment arm {params.knee.moment_arm * 100:g} cm, damper {name} (Vmax {volts:g} V)"
    else:
        name = rotary.name
        text = f"rotary MR knee {name} (coil {coil_resistance(params):.2f} ohm, Vmax {volts:.3g} V)"
    return {"actuator": params.knee_actuator, "name": name, "voltage_max": volts, "text": text}


def walk_model_vector(params: ParameterSet, model: str) -> tuple[float, ...]:
    """``p`` of the generated walking functions of ``model``
    (:func:`~prosthesis_sym.model.layout.walk_actuator_parameters`): the walk vector, then for the rotary knee its
    parameters."""
    p = params.walk_vector()  # a walking subject, or a ParameterError naming what is missing
    if model != "rotary":
        return p
    if params.rotary_knee is None:
        raise ParameterError(f"{params.source}: the rotary knee's walk needs a rotary knee ([knee] actuator)")
    return (*p, *params.rotary_knee.vector())


@functools.lru_cache(maxsize=16)
def _resistance(values: tuple[float, ...]) -> float:
    from ...runtime.functions import load_function

    return float(load_function("rotary_knee_power")(1.0, list(values)))


def coil_resistance(params: ParameterSet) -> float:
    """The rotary knee's coil resistance R [ohm] (the generated ``rotary_knee_power`` at 1 A: R i^2); 1 without a
    rotary knee, so that ``v / coil_resistance`` is the initial actuator state of either knee (the damper's
    filtered voltage u, the rotary coil's steady current)."""
    rotary = params.rotary_knee
    return 1.0 if rotary is None else _resistance(rotary.vector())


def _constant(params, reference, wearer, config):
    return ConstantVoltage("constant", tuned_constant_voltage(params, wearer))


WALK_CONTROLLERS = {
    "semi-active": lambda params, reference, wearer, config: PhaseAware(
        "semi-active", config or knee_controller_config(params)
    ),
    "constant": _constant,
    "passive-0": lambda params, reference, wearer, config: ConstantVoltage("passive-0", 0.0),
    "passive-max": lambda params, reference, wearer, config: ConstantVoltage("passive-max", knee_voltage_max(params)),
    "torque": lambda params, reference, wearer, config: IdealTorque(
        "torque",
        reference,
        TORQUE_GAINS[0],
        2.0 * TORQUE_GAINS[1] * math.sqrt(TORQUE_GAINS[0] * _shank_inertia(params)),
    ),
}
"""Factories ``(params, reference, wearer, config) -> WalkController`` by name (:data:`CONTROLLER_NAMES`)."""


def walk_controller(
    name: str,
    params: ParameterSet,
    reference: WalkingReference,
    wearer: Wearer,
    config: WalkControllerConfig | None = None,
) -> WalkController:
    """The controller registered as ``name``."""
    return WALK_CONTROLLERS[check_controller(name)](params, reference, wearer, config)


def check_controller(name: str) -> str:
    return validate.one_of("controller", name, WALK_CONTROLLERS)


def check_fault_at(value) -> float:
    """``--fault-at`` as a float in [0, 100) [% of the stride], else InputError."""
    value = validate.number("--fault-at", value, error=InputError)
    if not 0.0 <= value < 100.0:
        raise InputError(f"--fault-at must be in [0, 100) % of the stride, got {value:g}")
    return value


def check_strides(strides) -> int:
    """``strides`` as an int in [1, :data:`MAX_STRIDES`], else InputError."""
    return validate.integer("--strides", strides, minimum=1, maximum=MAX_STRIDES)


# --------------------------------------------------------------------------- the simulation


def walk_samples(strides: int, stride_time: float, Ts: float) -> int:
    """The most samples a walk of ``strides`` strides takes: twice the wearer's strides' time (a walk whose leg is
    slower than the wearer's ends there)."""
    return int(math.ceil(2 * strides * stride_time / Ts)) + 1


@dataclass(frozen=True)
class WalkRun:
    """One controller over ``strides`` strides, sampled at ``Ts``.

    Attributes
    ----------
    controller : str
    actuator : str
        The loaded leg's model that walked (:data:`~prosthesis_sym.symbolic.walk.ACTUATORS`): ``"damper"`` (the
        paper's), ``"rotary"`` or ``"torque"``.
    Ts : float [s]
    time : ndarray [s]
    state : ndarray, shape(n, nx)
        The walking state (:func:`~prosthesis_sym.model.layout.walk_actuator_state`).
    outputs : ndarray, shape(n, ny)
        :data:`~prosthesis_sym.model.layout.WALK_OUTPUTS` at each sample.
    hip_torque : ndarray [N m]
        The wearer's hip torque.
    other_leg, support : ndarray, shape(n, 2) [N]
        The other leg's force and the support's, on the body (forward, up).
    command, voltage : ndarray
        The held command (V or N m) and the voltage (NaN for the torque actuator).
    gait_state : ndarray of int
        The controller's gait state (:data:`~prosthesis_sym.control.walk.STATES`), -1 without one.
    work, alpha_term : ndarray [J]
        ``W = int P dt`` (the damper's ``F xdot``, the rotary brake's ``tau_knee phidot``) and
        ``R = int (alpha_dot / 2A) z^2 dt`` (0 but for the damper) from the start (0 for the torque actuator).
    heel_strikes, toe_offs : tuple of float [s]
        The prosthetic foot's events; the first heel strike is t = 0.
    fell : bool
        The body fell (the hip below :data:`FALLEN` of its starting height) or the simulation diverged.
    fault_time : float or None [s]
        When an injected sensor fault began.
    body_weight : float [N]
    reference : WalkingReference
    params : ParameterSet
    wearer : Wearer
    """

    controller: str
    actuator: str
    Ts: float
    time: np.ndarray
    state: np.ndarray
    outputs: np.ndarray
    hip_torque: np.ndarray
    other_leg: np.ndarray
    support: np.ndarray
    command: np.ndarray
    voltage: np.ndarray
    gait_state: np.ndarray
    work: np.ndarray
    alpha_term: np.ndarray
    heel_strikes: tuple[float, ...]
    toe_offs: tuple[float, ...]
    fell: bool
    body_weight: float
    reference: WalkingReference = field(repr=False)
    params: ParameterSet = field(repr=False)
    wearer: Wearer = field(repr=False)
    fault_time: float | None = None
    """When the injected sensor fault began [s] (None without one)."""

    @property
    def complete_strides(self) -> int:
        """Strides walked from heel strike to heel strike (fewer than asked: the walk fell or stopped striding)."""
        return len(self.heel_strikes) - 1

    def first_strides(self, strides: int) -> WalkRun:
        """The walk of ``strides`` strides (fewer than this one's) that this walk begins with, as that walk ends:
        at its heel strike after them, at its cap of samples (:func:`walk_samples`), or where this one fell or
        stopped striding before either. The same to the bit as walking it: a walk does not depend on the strides it
        is asked for until it ends.

        ``strides`` must be fewer than this walk was asked for, which a walk does not record: the caller knows it.

        Raises
        ------
        ValueError
            A walk with a fault (its fault's stride depends on the strides asked), or ``strides`` below 1.
        """
        if strides < 1:
            raise ValueError(f"a walk of at least one stride, not {strides}")
        if self.fault_time is not None:
            raise ValueError("a faulted walk does not begin with a shorter walk without its fault")
        cap = walk_samples(strides, self.reference.stride_time, self.Ts)
        if len(self.heel_strikes) > strides:
            end, fell = int(np.searchsorted(self.time, self.heel_strikes[strides])), False
        else:
            end, fell = self.time.size - 1, self.fell
        if end > cap - 1:
            end, fell = cap - 1, False
        n, t_end = end + 1, self.time[end]
        arrays = (
            *("time", "state", "outputs", "hip_torque", "other_leg", "support", "command", "voltage"),
            *("gait_state", "work", "alpha_term"),
        )
        return dataclasses.replace(
            self,
            **{name: getattr(self, name)[:n] for name in arrays},
            heel_strikes=tuple(t for t in self.heel_strikes if t <= t_end),
            toe_offs=tuple(t for t in self.toe_offs if t <= t_end),
            fell=fell,
        )

    def output(self, name: str) -> np.ndarray:
        """One output column (:data:`~prosthesis_sym.model.layout.WALK_OUTPUTS`)."""
        return self.outputs[:, layout.WALK_OUTPUTS.index(name)]

    @property
    def knee_flexion(self) -> np.ndarray:
        return self.output("phi")

    @property
    def hip_height(self) -> np.ndarray:
        return self.state[:, layout.walk_actuator_state(self.actuator).index("hip_y")]

    @property
    def vgrf(self) -> np.ndarray:
        """The prosthetic foot's vertical ground reaction [body weights]."""
        return self.output("grf_y") / self.body_weight

    @property
    def passivity_margin(self) -> np.ndarray:
        """``W - (S - S0) + R`` [J]: the energy dissipated inside the damper (or the rotary brake: ``W``) since the
        start, >= 0 (MODEL.md 5)."""
        stored = self.output("S")
        return self.work - (stored - stored[0]) + self.alpha_term


@functools.lru_cache(maxsize=4)
def _stepper(actuator: str, knots: int):
    from .stepper import WalkStepper, WearerSeries

    return WalkStepper(actuator, WearerSeries(HARMONICS, PATH_HARMONICS, knots))


def sole_height(body: WalkParams, theta3: float) -> float:
    """Height [m] of the sole's lowest point above the ankle with the sole at ``theta3`` [rad] (toes up positive).

    The arc's lowest point (:mod:`~prosthesis_sym.symbolic.walk`), its angle clamped to the arc's ends. The
    model clamps it smoothly (over ``ROLLOVER_SMOOTHING``, 0.02 rad), which moves the point along the sole by up to
    a few millimetres near an end but its height by at most ``3 R eps^2 / 8`` (0.05 mm at R = 0.39 m).
    """
    radius = body.rollover_radius
    heel = math.asin((body.rollover_x - body.heel_x) / radius)
    ball = math.asin((body.rollover_x - body.ball_x) / radius)
    angle = min(max(theta3, ball), heel)
    x = body.rollover_x - radius * math.sin(angle)
    y = body.sole_y + radius - radius * math.cos(angle)
    return x * math.sin(theta3) + y * math.cos(theta3)


def initial_state(
    params: ParameterSet, reference: WalkingReference, actuator: str, voltage: float
) -> tuple[np.ndarray, float]:
    """The state at the first heel strike and the hip's height [m] there: the reference's thigh, the knee extended
    (a prosthetic knee lands straight; Winter's intact knee lands at 4 deg), the foot at Winter's ankle angle, the
    sole just touching the ground, the body on its path's velocity, the damper relaxed (y = x, z = 0) at
    ``voltage``, or the rotary knee's coil at the steady current of ``voltage`` (``v / R``,
    :func:`coil_resistance`). ``actuator`` is the model (:func:`knee_model`). The height sets the body's path
    (:func:`wearer_array`): the straight prosthetic leg reaches the ground at the reference's heel strike."""
    leg, body = params.leg, params.walking
    th1, w1 = float(reference.thigh_angle(0.0)), float(reference.thigh_angle(0.0, 1))
    th2, w2 = th1, w1 - float(reference.knee_flexion(0.0, 1))
    th3, w3 = th2 + float(reference.ankle_angle(0.0)), w2
    ankle_y = -leg.l[0] * math.cos(th1) - leg.l[1] * math.cos(th2)
    contact_y = ankle_y + sole_height(body, th3)
    vx, vy = (float(v) for v in reference.body_path(0.0, 1))
    values = {
        "hip_x": 0.0,
        "hip_vx": vx,
        "hip_y": -contact_y,
        "hip_vy": vy,
        "theta1": th1,
        "omega1": w1,
        "theta2": th2,
        "omega2": w2,
        "theta3": th3,
        "omega3": w3,
        "y": params.knee.x_mid + params.knee.moment_arm * (th2 - th1),
        "z": 0.0,
        "u": voltage,
        "coil_current": voltage / coil_resistance(params) if actuator == "rotary" else 0.0,
    }
    states = layout.walk_actuator_state(actuator)
    return np.array([values[n] for n in states.names]), -contact_y


def wearer_array(
    params: ParameterSet, reference: WalkingReference, wearer: Wearer, hip_height: float, weight: float
) -> np.ndarray:
    from .stepper import WEARER_FIELDS

    mass = params.walking.body_mass
    (fx, fy) = (2.0 * math.pi * hz for hz in wearer.support_hz)
    head = {
        "omega": reference.omega,
        "hip_stiffness": wearer.hip_stiffness,
        "hip_damping": hip_damping(params, wearer),
        "support_kx": mass * fx**2,
        "support_dx": 2 * mass * fx,
        "support_ky": mass * fy**2,
        "support_dy": 2 * mass * fy,
        "speed": reference.speed,
        "x0": -float(fourier_series(reference.path_x, reference.omega, 0.0)),
        "y0": hip_height - float(fourier_series(reference.path_y, reference.omega, 0.0)),
        "weight": weight,
        "t0": 0.0,
    }
    return np.concatenate(
        [
            [head[f] for f in WEARER_FIELDS],
            reference.thigh,
            reference.path_x,
            reference.path_y,
            reference.other_leg_x.coefficients.ravel(),
            reference.other_leg_y.coefficients.ravel(),
        ]
    )


def simulate_walk(
    params: ParameterSet,
    controller: str | WalkController,
    strides: int = 10,
    cadence: float = 1.0,
    wearer: Wearer | None = None,
    Ts: float = WALK_SAMPLE_TIME,
    config: WalkControllerConfig | None = None,
    substeps: int = RK4_SUBSTEPS,
    fault_at: float | None = None,
    fault_stride: int = FIRST_STEADY_STRIDE,
) -> WalkRun:
    """Walk ``strides`` strides from one heel strike, with no reset between them.

    Parameters
    ----------
    params : ParameterSet
        A 3-segment leg with its ``walk`` body (:func:`~prosthesis_sym.parameters.walking_subject`), the damper and the knee.
    controller : str or WalkController
        A name of :data:`WALK_CONTROLLERS` or any :class:`WalkController`.
    strides : int
        Strides after the first heel strike (:func:`check_strides`).
    cadence : float
        The wearer's cadence as a fraction of Winter's (:data:`~.walk_reference.CADENCE_RANGE`).
    wearer : Wearer, optional
    Ts : float [s]
        The controller's sample time.
    config : WalkControllerConfig, optional
        For ``semi-active``: its configuration (default :func:`~prosthesis_sym.control.walk.walk_controller_config`).
    substeps : int
        RK4 steps per sample (:data:`RK4_SUBSTEPS`).
    fault_at : float, optional [%]
        Inject a sensor fault at this point of stride ``fault_stride`` (0 is its heel strike; the stride's length is
        taken as the one before it): from then on the knee encoder reads NaN, as a broken wire would
        (:func:`check_fault_at`).
    fault_stride : int
        The stride of the fault (counted from 0; default :data:`FIRST_STEADY_STRIDE`, on the limit cycle).

    Returns
    -------
    WalkRun
        Until ``strides`` heel strikes after the first, or until the body fell (``fell``), or until the leg stopped
        striding (:data:`STALLED` wearer cycles without a heel strike), or at most ``2 strides`` wearer cycles.
    """
    strides = check_strides(strides)
    wearer = wearer or Wearer()
    params.walk_vector()  # a walking subject, or a ParameterError naming what is missing
    reference = walking_reference(params.leg.l[0], params.leg.l[1], cadence)
    if isinstance(controller, str):
        controller = walk_controller(controller, params, reference, wearer, config)
    weight = params.walking.body_mass * params.leg.g
    model = knee_model(params, controller.actuator)
    stepper = _stepper(model, reference.other_leg_x.knots)
    state0 = controller.start()
    first = controller.step(state0, 0.0, 0.0, 0.0, 0.0)[1]  # the coil's voltage at the start (voltage only)
    x0, hip_height = initial_state(params, reference, model, first.voltage if model != "torque" else 0.0)
    stepper.state[:] = 0.0
    stepper.state[: x0.size] = x0
    stepper.p[:] = walk_model_vector(params, model)
    stepper.wearer[:] = wearer_array(params, reference, wearer, hip_height, weight)
    from .stepper import WEARER_FIELDS

    i_t0, i_x0 = WEARER_FIELDS.index("t0"), WEARER_FIELDS.index("x0")
    n_max = walk_samples(strides, reference.stride_time, Ts)
    nx, ny = x0.size, stepper.y.size
    states, outputs = np.empty((n_max, nx)), np.empty((n_max, ny))
    inputs = np.empty((n_max, 7))
    command, voltage, gait = np.empty(n_max), np.empty(n_max), np.empty(n_max, dtype=int)
    quad = np.zeros((n_max, 2))
    Y = layout.WALK_OUTPUTS
    i_phi, i_rate, i_load, i_grf = (Y.index(n) for n in ("phi", "phidot", "axial_load", "grf_y"))
    i_hip_y = layout.walk_torque_state().index("hip_y")
    h = Ts / substeps
    stepper.held[0] = 0.0
    stepper.advance(0, h, 0.0)
    heel_strikes, toe_offs = [0.0], []
    loaded, airborne, fell = False, False, False
    fault_time = math.inf
    if fault_at is not None:
        fault_at = check_fault_at(fault_at)
        fault_stride = validate.integer("fault stride", fault_stride, minimum=1, maximum=strides - 1, error=InputError)
    state = state0
    k = 0
    for k in range(n_max):
        t = k * Ts
        y = stepper.y
        grf = y[i_grf] / weight
        # The wearer's events: a toe-off after a loaded stance, a heel strike after the foot was in the air.
        if not airborne:
            loaded = loaded or grf > LOADED
            if loaded and grf < CONTACT_OFF:
                airborne, loaded = True, False
                toe_offs.append(t)
        elif grf > CONTACT_ON:
            airborne = False
            w = stepper.wearer
            phase = min((t - w[i_t0]) / reference.stride_time, 1.0)
            # The body's forward path stays continuous across the reset of the wearer's clock.
            x_ref = (
                w[i_x0]
                + reference.speed * (t - w[i_t0])
                + float(fourier_series(reference.path_x, reference.omega, phase * reference.stride_time))
            )
            w[i_x0] = x_ref - float(fourier_series(reference.path_x, reference.omega, 0.0))
            w[i_t0] = t
            heel_strikes.append(t)
            if fault_at is not None and len(heel_strikes) == fault_stride + 1:
                fault_time = t + fault_at / 100.0 * (t - heel_strikes[-2])
        phi = float(y[i_phi]) if t < fault_time else math.nan
        state, cmd = controller.step(state, phi, float(y[i_rate]), float(y[i_load]), t - stepper.wearer[i_t0])
        states[k] = stepper.state[:nx]
        outputs[k] = y
        inputs[k] = stepper.u
        command[k], voltage[k], gait[k] = cmd.held, cmd.voltage, cmd.state
        if model != "torque":
            quad[k] = stepper.state[nx : nx + 2]
        if len(heel_strikes) > strides:
            break
        if stepper.state[i_hip_y] < FALLEN * hip_height:
            fell = True
            break
        if t - stepper.wearer[i_t0] > STALLED * reference.stride_time:
            log.info("%s: no heel strike since t = %.3f s, the walk has stopped", controller.name, stepper.wearer[i_t0])
            break
        stepper.held[0] = cmd.held
        try:
            stepper.advance(substeps, h, t)
        except FloatingPointError:
            log.info("%s: the walk diverged at t = %.3f s", controller.name, t)
            fell = True
            break
    n = k + 1
    other = inputs[:n, 5:7]
    return WalkRun(
        controller=controller.name,
        actuator=model,
        Ts=float(Ts),
        time=np.arange(n) * Ts,
        state=states[:n],
        outputs=outputs[:n],
        hip_torque=inputs[:n, 0],
        other_leg=other,
        support=inputs[:n, 3:5],
        command=command[:n],
        voltage=voltage[:n],
        gait_state=gait[:n],
        work=quad[:n, 0],
        alpha_term=quad[:n, 1],
        heel_strikes=tuple(heel_strikes),
        toe_offs=tuple(toe_offs),
        fell=fell,
        body_weight=weight,
        reference=reference,
        params=params,
        wearer=wearer,
        fault_time=fault_time if math.isfinite(fault_time) else None,
    )


# --------------------------------------------------------------------------- metrics


def stride_cycles(run: WalkRun, values: np.ndarray, points: int = 101) -> np.ndarray:
    """``values`` of each complete stride resampled at ``points`` fractions of its cycle (0 to 100 %):
    shape ``(strides, points)``; stride i runs from heel strike i to heel strike i + 1."""
    strikes = run.heel_strikes
    grid = np.linspace(0.0, 1.0, points)
    rows = []
    for a, b in zip(strikes[:-1], strikes[1:]):
        rows.append(np.interp(a + grid * (b - a), run.time, values))
    return np.array(rows).reshape(len(rows), points)


@dataclass(frozen=True)
class WalkMetrics:
    """What the walk table shows for one controller, over the limit cycle (strides from
    :data:`FIRST_STEADY_STRIDE` on; fewer strides: all of them).

    Angles [deg], forces [body weights], torques [N m], times [s], fractions of the cycle [%].
    """

    controller: str
    strides: int
    fell: bool
    stride_time: float
    toe_off_pct: float
    stance_peak_deg: float
    stance_peak_pct: float
    swing_peak_deg: float
    swing_peak_pct: float
    heel_strike_knee_deg: float
    knee_rms_deg: float
    loading_pct: float
    vgrf_peaks_bw: tuple[float, float]
    vgrf_rms_bw: float
    stride_change_deg: float
    passive: bool
    hip_torque_rms: float
    hip_torque_peak: float
    support_rms_bw: tuple[float, float]
    support_mean_bw: tuple[float, float]
    support_peak_bw: tuple[float, float]
    max_stance_knee_deg: float

    def as_dict(self) -> dict:
        out = {}
        for key, value in self.__dict__.items():
            if isinstance(value, tuple):
                value = [None if isinstance(v, float) and not math.isfinite(v) else v for v in value]
            elif isinstance(value, float) and not math.isfinite(value):
                value = None
            out[key] = value
        return out


LOADING_LEVEL = 0.1
"""Loading has begun when the prosthetic foot's vertical ground reaction passes this fraction of body weight
(Winter's reaches it within 1 % of the cycle)."""


def walk_metrics(run: WalkRun, first: int = FIRST_STEADY_STRIDE) -> WalkMetrics:
    """The metrics of one run (see :class:`WalkMetrics`)."""
    nan = math.nan
    complete = run.complete_strides
    start = first if complete > first else 0
    if complete < 1:
        return WalkMetrics(
            run.controller,
            0,
            True,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            (nan, nan),
            nan,
            nan,
            bool(np.all(run.passivity_margin >= -PASSIVITY_TOLERANCE)) if run.actuator != "torque" else True,
            float(np.sqrt(np.mean(run.hip_torque**2))),
            float(np.max(np.abs(run.hip_torque))),
            (nan, nan),
            (nan, nan),
            (nan, nan),
            float(np.degrees(np.max(run.knee_flexion))),
        )
    knee = np.degrees(stride_cycles(run, run.knee_flexion))[start:]
    grf = stride_cycles(run, run.vgrf)[start:]
    pct = np.linspace(0.0, 100.0, knee.shape[1])
    ensemble = winter_ensemble()
    winter_knee, _ = ensemble.knee_flexion_deg("r")
    winter_grf, _ = ensemble.vertical_grf("r")
    on = ensemble.percent
    mean_knee, mean_grf = knee.mean(axis=0), grf.mean(axis=0)
    stance, swing = pct <= 40.0, (pct >= 50.0) & (pct <= 95.0)
    i_st = int(np.argmax(np.where(stance, mean_knee, -np.inf)))
    i_sw = int(np.argmax(np.where(swing, mean_knee, -np.inf)))
    knee_at = np.interp(on, pct, mean_knee)
    grf_at = np.interp(on, pct, mean_grf)
    toe = [t for t in run.toe_offs]
    strikes = run.heel_strikes
    toe_pct = []
    for a, b in zip(strikes[start:-1], strikes[start + 1 :]):
        inside = [t for t in toe if a < t < b]
        if inside:
            toe_pct.append(100.0 * (inside[0] - a) / (b - a))
    toe_off = float(np.mean(toe_pct)) if toe_pct else nan
    stance_mask = on <= (toe_off if math.isfinite(toe_off) else 60.0)
    loading = np.argmax(mean_grf >= LOADING_LEVEL) if np.any(mean_grf >= LOADING_LEVEL) else None
    first_half, second_half = (pct < 30.0), (pct >= 30.0) & (pct < 65.0)
    changes = [float(np.sqrt(np.mean((knee[i + 1] - knee[i]) ** 2))) for i in range(len(knee) - 1)]
    a, b = strikes[start], strikes[-1]
    window = (run.time >= a) & (run.time <= b)
    support = run.support[window] / run.body_weight
    hip = run.hip_torque[window]
    stance_knee = [float(np.max(row[pct <= STANCE_WINDOW])) for row in knee]
    return WalkMetrics(
        controller=run.controller,
        strides=len(knee),
        fell=run.fell,
        stride_time=float(np.mean(np.diff(strikes[start:]))),
        toe_off_pct=toe_off,
        stance_peak_deg=float(mean_knee[i_st]),
        stance_peak_pct=float(pct[i_st]),
        swing_peak_deg=float(mean_knee[i_sw]),
        swing_peak_pct=float(pct[i_sw]),
        heel_strike_knee_deg=float(np.mean(knee[:, 0])),
        knee_rms_deg=float(np.sqrt(np.mean((knee_at - winter_knee) ** 2))),
        loading_pct=float(pct[loading]) if loading is not None else nan,
        vgrf_peaks_bw=(float(np.max(mean_grf[first_half])), float(np.max(mean_grf[second_half]))),
        vgrf_rms_bw=float(np.sqrt(np.mean((grf_at[stance_mask] - winter_grf[stance_mask]) ** 2))),
        stride_change_deg=float(max(changes)) if changes else nan,
        passive=bool(np.all(run.passivity_margin >= -PASSIVITY_TOLERANCE)) if run.actuator != "torque" else True,
        hip_torque_rms=float(np.sqrt(np.mean(hip**2))),
        hip_torque_peak=float(np.max(np.abs(hip))),
        support_rms_bw=_pair(np.sqrt(np.mean(support**2, axis=0))),
        support_mean_bw=_pair(np.mean(support, axis=0)),
        support_peak_bw=_pair(np.max(np.abs(support), axis=0)),
        max_stance_knee_deg=float(max(stance_knee)),
    )


def _pair(values: np.ndarray) -> tuple[float, float]:
    """The two columns of the hip support (horizontal, vertical) as floats."""
    horizontal, vertical = values
    return float(horizontal), float(vertical)


@functools.lru_cache(maxsize=32)
def tuned_constant_voltage(params: ParameterSet, wearer: Wearer, strides: int = 5) -> float:
    """The one voltage [V] in [0, v_max] that best walks at Winter's cadence: the knee's RMS difference from
    Winter's mean over the strides after the first two, least over a scan of :data:`CONSTANT_SCAN` voltages, then
    a golden-section search between the best scanned voltage's neighbours (a prosthetist tuning a single-speed
    hydraulic knee at the patient's usual speed).

    The scan comes first because the RMS need not be unimodal in the voltage: the rotary knee on the two-point
    foot walked best near a twentieth of its v_max, worse at 0 V, and locked the swing above about an eighth,
    where the RMS had further dips (a golden section over the whole range settled in one of them, at 44 % of
    v_max). A voltage whose walk falls or stops striding (:data:`STALLED`) costs more than any that walks every
    stride: the rotary knee's least RMS over walks that stopped after two strides was 0.515 V, whose walk stood
    still from 1.9 s on."""

    def cost(v: float) -> float:
        run = simulate_walk(params, ConstantVoltage("constant", v), strides, 1.0, wearer)
        m = walk_metrics(run, first=2)
        walked = not m.fell and run.complete_strides == strides  # not stopped striding
        return m.knee_rms_deg if walked and math.isfinite(m.knee_rms_deg) else 1e3 + v

    return float(round(least_by_scan(cost, knee_voltage_max(params)), 3))


def least_by_scan(cost, v_max: float, iterations: int = 6) -> float:
    """The voltage in [0, ``v_max``] of least ``cost(v)``: the least of 0 V and :data:`CONSTANT_SCAN`'s fractions
    of ``v_max``, then ``iterations`` golden-section steps between its scanned neighbours (the scanned point
    itself when the bracket's interior is no better). A minimum narrower than the scan's spacing can be missed;
    one that a golden section over the whole range would miss for a second minimum elsewhere is not."""
    scan = [0.0, *(v_max * f for f in CONSTANT_SCAN)]
    costs = [cost(v) for v in scan]
    best = int(np.argmin(costs))
    lo, hi = scan[max(best - 1, 0)], scan[min(best + 1, len(scan) - 1)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fc, fd = cost(c), cost(d)
    for _ in range(iterations):
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - ratio * (hi - lo)
            fc = cost(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + ratio * (hi - lo)
            fd = cost(d)
    return scan[best] if costs[best] <= min(fc, fd) else (lo + hi) / 2.0


CONSTANT_SCAN = (1 / 64, 1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0)
"""The fractions of v_max that :func:`tuned_constant_voltage` scans (besides 0 V): halving toward 0, where a
brake's torque changes fastest with the voltage."""


# --------------------------------------------------------------------------- the gait targets

TARGET_CADENCES = (0.85, 1.15)
"""The cadences at which the semi-active knee's swing peak is checked (a fraction of Winter's)."""


@dataclass(frozen=True)
class Target:
    """One target: what was measured (text), what is wanted (text), and whether it is met."""

    name: str
    measured: str
    wanted: str
    met: bool

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _within(value: float, low: float, high: float) -> bool:
    return math.isfinite(value) and low <= value <= high


WALK_TARGETS = (
    "stance_peak",
    "swing_peak",
    "heel_strike",
    "knee_rms",
    "loading",
    "vgrf_peaks",
    "vgrf_rms",
    "stride_change",
    "passivity",
    "support",
)
"""The gait targets that are a property of one walk (:func:`walk_targets`), by key, in the table's order. The
others compare walks (0 V against the semi-active knee, a weak hip, other cadences)."""


WALK_TARGET_BOUNDS: dict[str, tuple[float, float]] = {
    "stance_peak_deg": (10.0, 25.0),
    "stance_peak_pct": (8.0, 20.0),
    "swing_peak_deg": (55.0, 70.0),
    "swing_peak_pct": (65.0, 78.0),
    "heel_strike_knee_deg": (-5.0, 5.0),
    "knee_rms_deg": (0.0, 8.0),
    "loading_pct": (0.0, 3.0),
    "vgrf_peaks_bw": (0.9, 1.3),
    "vgrf_rms_bw": (0.0, 0.2),
    "stride_change_deg": (0.0, 1.0),
    "support_rms_bw": (0.0, 0.15),
}
"""The closed ranges of the metrics (:class:`WalkMetrics`' names; a pair's values each) that :func:`walk_targets`
asks for: Winter's normal gait's stance and swing peaks and their timing, the knee straight at heel strike, its
RMS against Winter's mean, the vertical ground reaction's two peaks of normal gait (about 1.1 to 1.2 BW) and its
RMS against Winter's over stance, the limit cycle, the support's share."""


HOLD_MARGIN_DEG = 5.0
"""How much more the stance knee must flex at 0 V than under the semi-active controller [deg]: what holding it means."""
BUCKLE_DEG = 35.0
"""A stance knee past this flexion [deg] has buckled (with the weak hip, 0 V must: the knee is what holds the leg)."""


def _bounded(m: WalkMetrics, name: str) -> bool:
    low, high = WALK_TARGET_BOUNDS[name]
    value = getattr(m, name)
    values = value if isinstance(value, tuple) else (value,)
    return all(_within(v, low, high) for v in values)


def _range_text(name: str, unit: str) -> str:
    low, high = WALK_TARGET_BOUNDS[name]
    return f"{low:g} to {high:g}{unit}"


def walk_targets(m: WalkMetrics, label: str = "semi-active") -> dict[str, Target]:
    """The gait targets that one walk's metrics ``m`` meet or not, by key of :data:`WALK_TARGETS` (named
    ``"<label>: ..."``), each a range of :data:`WALK_TARGET_BOUNDS`: the knee's stance and swing peaks (value and
    timing), the knee at heel strike, the knee's RMS against Winter's mean, the loading after heel strike, the
    vertical ground reaction's peaks and RMS over stance, the stride-to-stride change (the limit cycle), passivity
    and the support's RMS. An undefined metric (NaN: too few strides) meets none."""
    high = {name: bounds[1] for name, bounds in WALK_TARGET_BOUNDS.items()}
    return {
        "stance_peak": Target(
            f"{label}: stance flexion peak",
            f"{m.stance_peak_deg:.1f} deg at {m.stance_peak_pct:.0f} %",
            f"{_range_text('stance_peak_deg', '')} deg at {_range_text('stance_peak_pct', ' %')}",
            _bounded(m, "stance_peak_deg") and _bounded(m, "stance_peak_pct"),
        ),
        "swing_peak": Target(
            f"{label}: swing flexion peak",
            f"{m.swing_peak_deg:.1f} deg at {m.swing_peak_pct:.0f} %",
            f"{_range_text('swing_peak_deg', '')} deg at {_range_text('swing_peak_pct', ' %')}",
            _bounded(m, "swing_peak_deg") and _bounded(m, "swing_peak_pct"),
        ),
        "heel_strike": Target(
            f"{label}: knee at heel strike",
            f"{m.heel_strike_knee_deg:.1f} deg",
            f"within {high['heel_strike_knee_deg']:g} deg of full extension",
            _bounded(m, "heel_strike_knee_deg"),
        ),
        "knee_rms": Target(
            f"{label}: knee RMS against Winter",
            f"{m.knee_rms_deg:.1f} deg",
            f"<= {high['knee_rms_deg']:g} deg",
            _bounded(m, "knee_rms_deg"),
        ),
        "loading": Target(
            f"{label}: loading after heel strike",
            f"{m.loading_pct:.0f} % of the cycle",
            f"<= {high['loading_pct']:g} % (vGRF > {LOADING_LEVEL:g} BW)",
            _bounded(m, "loading_pct"),
        ),
        "vgrf_peaks": Target(
            f"{label}: vGRF peaks",
            f"{m.vgrf_peaks_bw[0]:.2f} and {m.vgrf_peaks_bw[1]:.2f} BW",
            f"{_range_text('vgrf_peaks_bw', ' BW')} each",
            _bounded(m, "vgrf_peaks_bw"),
        ),
        "vgrf_rms": Target(
            f"{label}: vGRF RMS over stance",
            f"{m.vgrf_rms_bw:.2f} BW",
            f"<= {high['vgrf_rms_bw']:g} BW",
            _bounded(m, "vgrf_rms_bw"),
        ),
        "stride_change": Target(
            f"{label}: stride-to-stride change",
            f"{m.stride_change_deg:.2f} deg RMS",
            f"<= {high['stride_change_deg']:g} deg after stride {FIRST_STEADY_STRIDE}",
            _bounded(m, "stride_change_deg"),
        ),
        "passivity": Target(f"{label}: passivity on every stride", "yes" if m.passive else "NO", "yes", m.passive),
        "support": Target(
            f"{label}: support",
            f"{m.support_rms_bw[0]:.3f} / {m.support_rms_bw[1]:.3f} BW RMS",
            f"<= {high['support_rms_bw']:g} BW RMS each",
            _bounded(m, "support_rms_bw"),
        ),
    }


def walking_targets(
    params: ParameterSet,
    wearer: Wearer,
    runs: list[WalkRun] | None = None,
    metrics: list[WalkMetrics] | None = None,
    strides: int = 10,
    config: WalkControllerConfig | None = None,
) -> list[Target]:
    """The gait targets measured on this subject: the phase-aware knee's shape against Winter's, the ground
    reaction, what the controller adds over 0 V (at ``wearer``'s hip and at :data:`WEAK_HIP_STIFFNESS`), the limit
    cycle, passivity and the swing peak at :data:`TARGET_CADENCES`. ``runs`` and ``metrics`` at ``wearer``'s hip and
    Winter's cadence are reused where given (``semi-active`` and ``passive-0``); ``config`` is the semi-active
    knee's configuration in every walk (default :func:`knee_controller_config`'s, the schedule's settings for the
    rotary knee)."""
    by = {m.controller: (r, m) for r, m in zip(runs or [], metrics or [])}

    def measured(name: str, hip: Wearer = wearer, cadence: float = 1.0) -> WalkMetrics:
        if hip == wearer and cadence == 1.0 and name in by:
            return by[name][1]
        own = config if name == "semi-active" else None
        return walk_metrics(simulate_walk(params, name, strides, cadence, hip, config=own))

    semi, zero = measured("semi-active"), measured("passive-0")
    weak = Wearer(WEAK_HIP_STIFFNESS, wearer.hip_damping_ratio, wearer.support_hz)
    weak_semi, weak_zero = measured("semi-active", weak), measured("passive-0", weak)
    own = walk_targets(semi)
    out = [own[key] for key in ("stance_peak", "swing_peak", "heel_strike", "knee_rms", "loading")]
    out += [own["vgrf_peaks"], own["vgrf_rms"]]
    out += [
        Target(
            f"0 V vs semi-active, hip {wearer.hip_stiffness:g} N m/rad",
            f"{zero.max_stance_knee_deg:.1f} vs {semi.max_stance_knee_deg:.1f} deg (hip "
            f"{zero.hip_torque_rms:.0f} vs {semi.hip_torque_rms:.0f} N m RMS)",
            f"0 V flexes >= {HOLD_MARGIN_DEG:g} deg more",
            zero.max_stance_knee_deg - semi.max_stance_knee_deg >= HOLD_MARGIN_DEG,
        ),
        Target(
            f"weak hip ({WEAK_HIP_STIFFNESS:g} N m/rad): 0 V",
            f"{weak_zero.max_stance_knee_deg:.1f} deg" + (", fell" if weak_zero.fell else ""),
            f"buckles (> {BUCKLE_DEG:g} deg, or falls)",
            weak_zero.fell or weak_zero.max_stance_knee_deg > BUCKLE_DEG,
        ),
        Target(
            f"weak hip ({WEAK_HIP_STIFFNESS:g} N m/rad): semi-active",
            f"{weak_semi.max_stance_knee_deg:.1f} deg" + (", fell" if weak_semi.fell else ""),
            f"<= {SAFE_STANCE_KNEE:g} deg",
            not weak_semi.fell and weak_semi.max_stance_knee_deg <= SAFE_STANCE_KNEE,
        ),
    ]
    out += [own["stride_change"], own["passivity"], own["support"]]
    for cadence in TARGET_CADENCES:
        m = measured("semi-active", wearer, cadence)
        out.append(
            Target(
                f"semi-active at {100 * cadence:.0f} % cadence: swing peak",
                f"{m.swing_peak_deg:.1f} deg" + (", fell" if m.fell else ""),
                f"{_range_text('swing_peak_deg', '')} deg",
                not m.fell and _bounded(m, "swing_peak_deg"),
            )
        )
    return out


def controller_from_settings(params: ParameterSet, settings: dict[str, float] | None) -> WalkControllerConfig | None:
    """The semi-active controller's configuration from a parameter file's ``[controller]`` settings
    (:func:`~prosthesis_sym.parameters.load_walking_parameters`); None without them (the default configuration).

    ``safe_voltage`` [V] is held after a fault; a rotary knee's walking settings
    (:data:`~prosthesis_sym.parameters.ROTARY_CONTROLLER_KEYS`, :func:`rotary_settings_from` fills in the others
    from the schedule) replace the schedule's. The ranges are the controller's own configuration check (the one its
    C runs too), not a second copy of it.

    Raises
    ------
    ParameterError
        A rotary knee's setting for a subject without one, or settings the controller's configuration refuses.
    """
    if settings is None:
        return None
    safe = settings.get("safe_voltage")
    source = validate.quote(params.source)
    rotary = rotary_settings_from(params, settings)
    try:
        if rotary is not None:
            return rotary_walk_config(params, rotary, default_safe_voltage(params) if safe is None else safe)
        return knee_controller_config(params, safe_voltage=safe)
    except SpecificationError as exc:
        given = ", ".join(f"{k} = {v:g}{' V' if k == 'safe_voltage' else ''}" for k, v in settings.items())
        raise ParameterError(f"{source}: [controller] {given}: {exc}") from None


def rotary_settings_from(params: ParameterSet, settings: Mapping[str, float] | None) -> dict[str, float] | None:
    """The rotary knee's nine walking settings (the units of :data:`~.schedule.ROTARY_WALK_SETTINGS`) of a
    ``[controller]`` table that sets any of them, the others the schedule's at the subject
    (:func:`~.schedule.rotary_walk_settings`); None when it sets none.

    Raises
    ------
    ParameterError
        Settings of the rotary knee for a subject on the paper's damper.
    """
    from .schedule import SETTING_NAMES, rotary_walk_settings

    given = {k: float(v) for k, v in (settings or {}).items() if k in SETTING_NAMES}
    if not given:
        return None
    if params.rotary_knee is None:
        raise ParameterError(
            f"{validate.quote(params.source)}: [controller] {', '.join(given)}: the rotary knee's walking settings, "
            "and this subject's knee is the paper's damper ([knee] actuator = \"rotary\", or --knee rotary)"
        )
    return {**rotary_walk_settings(params), **given}


# --------------------------------------------------------------------------- faults

SAFE_STANCE_KNEE = 25.0
"""The knee flexion [deg] a held stance stays within: after a fault, and with the weak hip."""
STANCE_WINDOW = 45.0
"""The part of a stride [%] over which a stance's knee flexion under the weight is taken (the metrics' too)."""


def max_stance_knee(run: WalkRun) -> float:
    """The largest knee flexion [deg] over the first :data:`STANCE_WINDOW` % of every complete stride, the settling
    strides included (a knee that buckles in the second stride has buckled); NaN without a complete stride."""
    if len(run.heel_strikes) < 2:
        return math.nan
    knee = np.degrees(stride_cycles(run, run.knee_flexion))
    pct = np.linspace(0.0, 100.0, knee.shape[1])
    return float(np.max(knee[:, pct <= STANCE_WINDOW]))


def walk_ok(fell: bool, strides: int, wanted: int, stance_knee: float) -> bool:
    """Walks without buckling: no fall, ``wanted`` strides walked, the stance knee at most :data:`SAFE_STANCE_KNEE`."""
    return (not fell) and strides >= wanted and math.isfinite(stance_knee) and stance_knee <= SAFE_STANCE_KNEE


GAIT_TARGETS = WALK_TARGETS[:8]
"""The targets a walk must meet to be within the gait targets: those of :data:`WALK_TARGETS` that describe the gait
(the knee's shape, the ground reaction, the limit cycle), not passivity (the brake's physics) or the support (what
the simulated wearer had to add), which are reported."""


def within_gait_targets(run: WalkRun, metrics: WalkMetrics, wanted: int) -> bool:
    """The verdict of a walk of ``wanted`` strides: it walks without buckling (:func:`walk_ok`) and meets every
    target of :data:`GAIT_TARGETS` (:func:`walk_targets`)."""
    targets = walk_targets(metrics)
    walks = walk_ok(run.fell, run.complete_strides, wanted, max_stance_knee(run))
    return walks and all(targets[t].met for t in GAIT_TARGETS)


def stance_after(run: WalkRun) -> tuple[float, bool]:
    """``(peak knee flexion [deg] under the weight after the fault, fell)``: over the rest of the stance the fault
    falls in (a fault in the first :data:`STANCE_WINDOW` % of a stride, from the fault on) and over the first
    stance that begins at the first heel strike at or after the fault. A stance is the first
    :data:`STANCE_WINDOW` % of its stride (the stride's length taken as its own, or the stride before it), where
    the weight flexes the knee; the flexion toward toe-off comes after. Without a heel strike after the fault the
    next stance never came: ``fell`` is True (the peak is the rest of the faulted stance's, or NaN)."""
    if run.fault_time is None:
        raise ValueError("the run has no fault")
    fault, strikes = run.fault_time, run.heel_strikes
    later = [t for t in strikes if t >= fault - run.Ts / 2]
    earlier = [t for t in strikes if t < fault - run.Ts / 2]
    windows = []
    if earlier:
        length = (later[0] if later else fault) - earlier[-1]
        if not later and len(earlier) > 1:
            length = earlier[-1] - earlier[-2]
        end = earlier[-1] + STANCE_WINDOW / 100.0 * length
        if fault < end:
            windows.append((fault, end))
    if later:
        start = later[0]
        before = [t for t in strikes if t < start]
        length = start - before[-1] if before else run.reference.stride_time
        windows.append((start, start + STANCE_WINDOW / 100.0 * length))
    inside = np.zeros(run.time.size, dtype=bool)
    for a, b in windows:
        inside |= (run.time >= a) & (run.time <= b)
    peak = float(np.degrees(np.max(run.knee_flexion[inside]))) if inside.any() else math.nan
    return peak, run.fell or not later
