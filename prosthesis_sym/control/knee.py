"""The swing-phase knee controller: configuration, state, one step, and the semi-active voltage law.

The step is written once, as a :class:`~.program.Program`
(:func:`step_program`, with the configuration checks of :func:`config_checks`):
:func:`controller_step` is its Python print (double, or single precision with
``single=True``) and ``generated/c/knee_controller.c`` its C print
(:mod:`prosthesis_sym.codegen.controller_c`), so both perform the same
floating-point operations in the same order. Both ``codegen`` and ``runtime``
build on this layer; it imports neither, nor ``design``.

Signals (per sample, period Ts):

- measured knee flexion ``phi = theta1 - theta2`` [rad] and its rate
  ``phidot`` [rad/s], reference flexion ``phi_ref`` [rad], and a feedforward
  torque ``tau_ff`` [N m] (the inverse-dynamics knee torque of the
  reference, 0 if unused);
- the feedback law (:mod:`.laws`; the PI by default) works on
  ``e = phi - phi_ref`` [rad] (= theta2_ref - theta2 when the thigh is on its
  reference), the error sign of the loop tau2 -> theta2, and demands the
  shank torque ``tau = sat(tau_ff + C e)``: for the PI,
  ``tau = sat(tau_ff + Kp e + I)``, ``I <- I + Ki Ts e``;
- semi-active mode turns the demand into a coil voltage by an inverse damper
  model (:func:`step_program`, step 3); torque mode passes the torque through.

Anti-windup is clamping: the law's integrator keeps its value only in a
sample where the actuator is at a limit *and* integrating would push the
demand further past it (the torque clipped at ``+torque_limit`` while the
increment is positive, or at ``-torque_limit`` while it is negative; in
semi-active mode the damper at Vmax while integration asks for more braking,
or at 0 V, where the demand is not dissipative or below the passive force,
while it asks for less). Holding whenever the voltage clips would freeze the
integrator for most of the swing, since the damper cannot follow a demand
that is not dissipative for much of it.

Fail-safe: the step checks its configuration (:func:`check_config`), its
memory (finite) and its inputs (finite, the knee angle inside
[phi_min, phi_max], the rate inside +-phidot_max) before it computes, and
every output (finite, torque inside +-torque_limit, voltage inside
[0, v_max]) and the next memory before they leave. Any failure gives the
fail-safe output, 0 V and 0 N m (the damper stays passive), and a latched
fault flag until :func:`initial_state`.

Why an inverse model rather than the clipped-optimal law (Dyke et al. 1996)?
The clipped-optimal law switches between 0 and Vmax on the sign of
``(F_demand - F_measured) F_measured``: it needs a force sensor on the piston
and gives bang-bang voltages that the coil filter (eta = 190 1/s) smears
into torque ripple. The inverse model needs only the knee encoder (phi and
phidot) and gives a voltage that follows the demand within the damper's
range, 0 V where the demand is not dissipative.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..errors import SpecificationError
from ..parameters import DamperParams, KneeMount, LegParams
from .laws import PI, PID, FeedbackLaw, LeadLag
from .program import (
    Const,
    Expr,
    Let,
    Op,
    Program,
    Ref,
    Require,
    Result,
    absolute,
    all_of,
    any_of,
    compile_checks,
    compile_python,
    isfinite,
    negate,
    select,
)

__all__ = [
    "SWING_SAMPLE_TIME",
    "SWING_BANDWIDTH_HZ",
    "TORQUE_LIMIT",
    "MODES",
    "MODE_CODES",
    "KNEE_FLEXION_RANGE",
    "KNEE_RATE_LIMIT",
    "VoltageLaw",
    "KneeControllerConfig",
    "ControllerState",
    "ControllerOutput",
    "swing_pi_gains",
    "voltage_law",
    "controller_config",
    "initial_state",
    "controller_step",
    "step_values",
    "config_values",
    "check_config",
    "check_values",
    "config_checks",
    "step_program",
    "law_accepted",
    "CONFIG_OK",
    "CONFIG_ERRORS",
    "FAULT",
    "VOLTAGE_LAW_FIELDS",
]

SWING_SAMPLE_TIME = 1e-3
"""Ts of the swing controller [s]: ~400 samples over a 0.4 s swing, five times faster than the coil
filter's time constant 1/eta ~ 5 ms (MODEL.md section 5)."""

SWING_BANDWIDTH_HZ = 5.0
"""Natural frequency of the PI's error loop on the hip-held knee [Hz]: twice the highest harmonic
that carries most of the swing's knee motion (~2.5 Hz at a 1 s stride), a sixth of the coil
filter's corner eta / (2 pi) ~ 30 Hz."""

TORQUE_LIMIT = 40.0
"""Output saturation of the torque demand [N m]: GAIT.md's peak net knee moment for an 80 kg walker
(0.46 N m/kg extensor), the most a prosthetic knee actuator need deliver."""

MODES = ("torque", "semi-active")


@dataclass(frozen=True)
class VoltageLaw:
    """Inverse Bingham model of the damper mounted at the knee.

    In steady sliding the modified Bouc-Wen force is close to
    ``F = r [alpha(u) z_s sign(xdot) + c0(u) xdot] + k1 (x - x0)``, with
    ``r = c1a / (c0a + c1a)`` (the share of the force carried through the
    c1 dashpot), ``z_s = (A / (gamma + beta))^(1/n)`` (the saturated
    hysteretic variable), ``alpha(u) = alpha_a + alpha_b u`` and
    ``c0(u) = c0a + c0b u``. Solving for u at the demanded force gives
    the voltage of :func:`step_program`. The units of the damper's coefficients are those
    of :data:`prosthesis_sym.model.layout.DAMPER_PARAMETERS`.

    Attributes
    ----------
    moment_arm : float [m]
    x_mid : float [m]
    k1 : float [N/m]
    x0 : float [m]
    ratio : float [-]          r
    z_sat : float [m]          z_s
    alpha_a : float [N/m]
    alpha_b : float [N/(m V)]
    c0a : float [N s/m]
    c0b : float [N s/(m V)]
    v_max : float [V]
    """

    moment_arm: float
    x_mid: float
    k1: float
    x0: float
    ratio: float
    z_sat: float
    alpha_a: float
    alpha_b: float
    c0a: float
    c0b: float
    v_max: float


KNEE_FLEXION_RANGE = (-0.6, 2.8)
"""Plausible knee flexion readings [rad] (-34 to 160 deg): a knee encoder reading outside this range
is a sensor or wiring fault, not a posture (a prosthetic knee's extension stop sits near 0 and its
flexion stop near 150 deg); the controller faults to the passive damper rather than act on it."""

KNEE_RATE_LIMIT = 30.0
"""Plausible knee flexion rates [rad/s] (1700 deg/s, about four times the fastest swing of running):
a larger reading is a differentiation or sensor fault."""

MODE_CODES = {"torque": 0, "semi-active": 1}
"""The integer of each mode in the C struct (``PSYM_KNEE_MODE_TORQUE``, ``PSYM_KNEE_MODE_SEMI_ACTIVE``)."""


@dataclass(frozen=True)
class KneeControllerConfig:
    """Everything the embedded controller needs (the C struct ``psym_knee_config``).

    Attributes
    ----------
    mode : {"torque", "semi-active"}
    feedback : FeedbackLaw
        The law on the knee error (PI, PID, lead-lag: :mod:`.laws`).
    torque_limit : float [N m]
    voltage_law : VoltageLaw
    phi_min, phi_max : float [rad]
        Plausible knee flexion (default :data:`KNEE_FLEXION_RANGE`); a reading outside faults.
    phidot_max : float [rad/s]
        Plausible |knee flexion rate| (default :data:`KNEE_RATE_LIMIT`).

    Raises
    ------
    SpecificationError
        When :func:`check_config` (the same checks as the C ``psym_knee_check_config``) refuses it.
    """

    mode: str
    feedback: FeedbackLaw
    torque_limit: float
    voltage_law: VoltageLaw
    phi_min: float = KNEE_FLEXION_RANGE[0]
    phi_max: float = KNEE_FLEXION_RANGE[1]
    phidot_max: float = KNEE_RATE_LIMIT

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SpecificationError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not isinstance(self.feedback, FeedbackLaw):
            raise SpecificationError(f"feedback must implement FeedbackLaw, got {type(self.feedback).__name__}")
        code = check_values(config_values(self))
        if code != CONFIG_OK:
            raise SpecificationError(f"knee controller configuration refused: {CONFIG_ERRORS[code]}")

    @property
    def Ts(self) -> float:
        """Sample time [s] of the feedback law."""
        return self.feedback.Ts


def config_values(config: KneeControllerConfig, single: bool = False) -> dict:
    """The C struct's fields as ``{name: value}`` (``mode`` as its integer code), in struct order.

    With ``single`` the real values are ``numpy.float32``, rounded as the C
    float build rounds its ``PSYM_KNEE_REAL(...)`` literals.
    """
    real = np.float32 if single else float
    values: dict = {"mode": MODE_CODES[config.mode]}
    values.update({name: real(v) for name, v in config.feedback.values().items()})
    values["torque_limit"] = real(config.torque_limit)
    values.update({name: real(getattr(config.voltage_law, name)) for name in VOLTAGE_LAW_FIELDS})
    values.update({name: real(getattr(config, name)) for name in ("phi_min", "phi_max", "phidot_max")})
    return values


@dataclass(frozen=True)
class ControllerState:
    """The caller-owned state: the law's memory (for the PI, the integrator [N m]) and the latched fault flag."""

    memory: tuple[float, ...]
    fault: bool = False


@dataclass(frozen=True)
class ControllerOutput:
    """One sample's output.

    Attributes
    ----------
    torque : float [N m]
        Saturated torque demand on the shank (tau2); 0 on a fault.
    voltage : float [V]
        Coil voltage in [0, v_max] (0 in torque mode and on a fault).
    saturated : bool
        The integrator was held this sample (anti-windup).
    fault : bool
        Latched: an input, the configuration, the state or an output was invalid.
    """

    torque: float
    voltage: float
    saturated: bool
    fault: bool


# --------------------------------------------------------------------------- the step, written once

VOLTAGE_LAW_FIELDS = ("moment_arm", "x_mid", "k1", "x0", "ratio", "z_sat", "alpha_a", "alpha_b", "c0a", "c0b", "v_max")
"""Fields of :class:`VoltageLaw`, in the order of the C struct."""

CONFIG_OK = 0
CONFIG_ERRORS = {
    1: "a pointer argument is NULL",
    2: "mode is neither torque (0) nor semi-active (1)",
    3: "Ts is not finite and positive",
    4: "a gain is not finite, or Ki < 0, or a filter pole outside [0, 1), or a zero or pole outside (-1, 1)",
    5: "torque_limit is not finite and positive",
    6: "moment_arm is not finite and positive",
    7: "a voltage-law coefficient is not finite or has the wrong sign (v_max, ratio, z_sat, alpha_b > 0 needed)",
    8: "the plausible ranges are not finite, or phi_min >= phi_max, or phidot_max <= 0",
}
"""Codes of ``psym_knee_check_config`` (and :func:`check_config`), 0 meaning valid. Code 1 exists in C only."""

FAULT = 1
"""Return value of ``psym_knee_step`` when the output is the fail-safe (0 V, 0 N m) and the fault is latched."""


def _c(name: str) -> Ref:
    return Ref("cfg", name)


def _finite_all(*names: str) -> Expr:
    return all_of(*(isfinite(_c(n)) for n in names))


def config_checks(law: FeedbackLaw) -> tuple[tuple[int, Expr], ...]:
    """``(code, condition)`` pairs, in order: the first condition that fails gives the code (see :data:`CONFIG_ERRORS`)."""
    gain_names = [n for n, _, _ in law.fields if n != "Ts"]
    gains = [isfinite(_c(n)) for n in gain_names]
    # Only the integral gain has a sign every stabilizing law shares (the knee's static gain is positive,
    # so integration must push the command the way the error asks); a PID's proportional and derivative
    # gains may take either sign to place its zeros (the paper subject's root-locus PID has Kp < 0).
    gains += [_c(n) >= 0.0 for n in ("Ki",) if n in gain_names]
    gains += [all_of(_c(n) >= 0.0, _c(n) < 1.0) for n in ("filter_pole",) if n in gain_names]
    gains += [all_of(_c(n) > -1.0, _c(n) < 1.0) for n in ("zero", "pole") if n in gain_names]
    law_signs = [_c(n) > 0.0 for n in ("ratio", "z_sat", "alpha_b", "v_max")]
    law_signs += [_c(n) >= 0.0 for n in ("k1", "alpha_a", "c0a", "c0b")]
    return (
        (2, any_of(_c("mode").equals(0.0), _c("mode").equals(1.0))),
        (3, all_of(isfinite(_c("Ts")), _c("Ts") > 0.0)),
        (4, all_of(*gains)),
        (5, all_of(isfinite(_c("torque_limit")), _c("torque_limit") > 0.0)),
        (6, all_of(isfinite(_c("moment_arm")), _c("moment_arm") > 0.0)),
        (7, all_of(_finite_all(*(n for n in VOLTAGE_LAW_FIELDS if n != "moment_arm")), *law_signs)),
        (
            8,
            all_of(
                _finite_all("phi_min", "phi_max", "phidot_max"), _c("phi_min") < _c("phi_max"), _c("phidot_max") > 0.0
            ),
        ),
    )


def step_program(law: FeedbackLaw) -> Program:
    """The knee controller's step for ``law``, as a :class:`~.program.Program` (the one source of the step).

    Inputs ``phi_ref, phi, phidot, tau_ff``; outputs ``torque``, ``voltage``,
    ``saturated``; memory: the law's. In order:

    1. the fail-safe's preconditions: a valid configuration (:func:`config_checks`),
       a finite memory, finite inputs inside the plausible ranges;
    2. the law's command on ``e = phi - phi_ref``, saturated at +-torque_limit;
    3. in semi-active mode the voltage of the inverse damper model, clipped to [0, v_max]
       (0 where the demand is not dissipative);
    4. anti-windup by clamping: the integrator is held only when the actuator is at a limit
       *and* integrating would push further past it (torque clipped high and a positive
       increment, clipped low and a negative one; the damper at Vmax while integration asks
       for more braking, or at 0 V while it asks for less);
    5. every output and the next memory checked (finite, inside its range) before it leaves.
    """
    phi_ref, phi, phidot, tau_ff = (Ref("in", n) for n in ("phi_ref", "phi", "phidot", "tau_ff"))
    local = lambda name: Ref("local", name)  # noqa: E731
    memory = [Ref("mem", f"m{i}") for i in range(law.memory_size)]
    ex = law.expressions(local("error"), tau_ff)
    limit, a, v_max = _c("torque_limit"), _c("moment_arm"), _c("v_max")
    in_range = lambda x: all_of(x >= _c("phi_min"), x <= _c("phi_max"))  # noqa: E731 - NaN fails both
    statements = [
        Require(Op("config_ok", ()), "the configuration passes psym_knee_check_config"),
        Require(all_of(*(isfinite(m) for m in memory)) if memory else Const(1.0) > 0.0, "the memory is finite"),
        Require(
            all_of(
                in_range(phi_ref),
                in_range(phi),
                phidot >= -_c("phidot_max"),
                phidot <= _c("phidot_max"),
                isfinite(tau_ff),
            ),
            "finite inputs inside the plausible ranges",
        ),
        Let("error", phi - phi_ref),
        *ex.lets,
        Let("command", ex.command),
        Let("clipped_high", local("command") > limit),
        Let("clipped_low", local("command") < -limit),
        Let("torque", select(local("clipped_high"), limit, select(local("clipped_low"), -limit, local("command")))),
        Let("semi_active", _c("mode").equals(1.0)),
        Let("piston", _c("x_mid") - a * phi),
        Let("piston_rate", -a * phidot),
        Let("force", -local("torque") / a - _c("k1") * (local("piston") - _c("x0"))),
        Let("dissipative", local("force") * local("piston_rate") > 0.0),
        Let("speed", absolute(local("piston_rate"))),
        Let("passive", _c("ratio") * (_c("alpha_a") * _c("z_sat") + _c("c0a") * local("speed"))),
        Let("slope", _c("ratio") * (_c("alpha_b") * _c("z_sat") + _c("c0b") * local("speed"))),
        Let("v_raw", (absolute(local("force")) - local("passive")) / local("slope")),
        Let("at_zero", any_of(negate(local("dissipative")), local("v_raw") <= 0.0)),
        Let("at_max", all_of(negate(local("at_zero")), local("v_raw") >= v_max)),
        Let(
            "voltage",
            select(
                local("semi_active"), select(local("at_zero"), 0.0, select(local("at_max"), v_max, local("v_raw"))), 0.0
            ),
        ),
        Let("push", ex.integrating * local("piston_rate")),
        Let(
            "hold",
            any_of(
                all_of(local("clipped_high"), ex.integrating > 0.0),
                all_of(local("clipped_low"), ex.integrating < 0.0),
                all_of(local("semi_active"), local("at_max"), local("push") < 0.0),
                all_of(local("semi_active"), local("at_zero"), local("push") > 0.0),
            ),
        ),
        *(Let(f"next{i}", select(local("hold"), h, adv)) for i, (adv, h) in enumerate(zip(ex.advance, ex.hold))),
        Require(
            all_of(
                isfinite(local("torque")),
                local("torque") <= limit,
                local("torque") >= -limit,
                isfinite(local("voltage")),
                local("voltage") >= 0.0,
                local("voltage") <= v_max,
                *(isfinite(local(f"next{i}")) for i in range(law.memory_size)),
            ),
            "every output finite and inside its range",
        ),
        Result(
            {"torque": local("torque"), "voltage": local("voltage"), "saturated": local("hold")},
            tuple(local(f"next{i}") for i in range(law.memory_size)),
        ),
    ]
    return Program(
        "knee controller", ("phi_ref", "phi", "phidot", "tau_ff"), tuple(statements), integer_fields=("mode",)
    )


@functools.cache
def _compiled(law_type: type[FeedbackLaw], single: bool):
    law = law_type.example()
    checks = compile_checks(config_checks(law), CONFIG_OK)
    step = compile_python(step_program(law), single, {"config_ok": checks})
    return checks, step


@functools.cache
def _gain_check(law_type: type[FeedbackLaw]):
    gains = dict(config_checks(law_type.example()))[4]
    return compile_checks(((4, gains),), CONFIG_OK)


def law_accepted(law: FeedbackLaw) -> bool:
    """Whether the embedded controller accepts the law's gains (the check of code 4 of :data:`CONFIG_ERRORS`)."""
    return _gain_check(type(law))(law.values()) == CONFIG_OK


def check_values(values: Mapping) -> int:
    """The code of :data:`CONFIG_ERRORS` for configuration values (0: valid); what ``psym_knee_check_config`` returns."""
    return _compiled(_law_type(values), False)[0](values)


def check_config(config: KneeControllerConfig) -> int:
    """0 if ``config`` is valid, else the code of :data:`CONFIG_ERRORS` (as the C ``psym_knee_check_config``)."""
    return check_values(config_values(config))


def swing_pi_gains(leg: LegParams, bandwidth_hz: float = SWING_BANDWIDTH_HZ) -> tuple[float, float]:
    """``(Kp [N m/rad], Ki [N m/(rad s)])`` of the swing PI on the hip-held knee.

    The plant is the knee with the thigh on its (prescribed) trajectory,
    linearized at the hanging leg: ``J theta2'' + beta2 theta2' + k theta2 = tau2``
    with ``J = m2 r2^2 + I2`` and ``k = m2 r2 g``. Kp puts the error loop's
    natural frequency at ``wc = 2 pi bandwidth_hz``: ``Kp = J wc^2 - k``. With
    a PI on a nearly undamped inertia the Routh condition of
    ``J s^3 + beta2 s^2 + (k + Kp) s + Ki`` is ``Ki < beta2 (k + Kp) / J``;
    Ki is half that bound, so the integrator removes slow offsets without
    destabilizing the loop. (The paper's 10 Hz root-locus PI has no real
    zero at this Ts and speed, see :mod:`prosthesis_sym.design.pi`; the
    feedforward torque, not the PI, carries the trajectory.)
    """
    wc = 2.0 * math.pi * bandwidth_hz
    inertia = leg.m[1] * leg.r[1] ** 2 + leg.inertia[1]
    stiffness = leg.m[1] * leg.r[1] * leg.g
    kp = max(inertia * wc**2 - stiffness, 0.0)
    ki = 0.5 * leg.beta[1] * (stiffness + kp) / inertia
    return kp, ki


def voltage_law(damper: DamperParams, knee: KneeMount) -> VoltageLaw:
    """The inverse-model coefficients of :class:`VoltageLaw` from the damper's parameters."""
    z_sat = (damper.A / (damper.gamma + damper.beta)) ** (1.0 / damper.n)
    return VoltageLaw(
        moment_arm=knee.moment_arm,
        x_mid=knee.x_mid,
        k1=damper.k1,
        x0=damper.x0,
        ratio=damper.c1a / (damper.c0a + damper.c1a),
        z_sat=z_sat,
        alpha_a=damper.alpha_a,
        alpha_b=damper.alpha_b,
        c0a=damper.c0a,
        c0b=damper.c0b,
        v_max=damper.v_max,
    )


def controller_config(
    leg: LegParams,
    damper: DamperParams,
    knee: KneeMount,
    mode: str = "semi-active",
    Ts: float = SWING_SAMPLE_TIME,
    torque_limit: float = TORQUE_LIMIT,
    feedback: FeedbackLaw | None = None,
) -> KneeControllerConfig:
    """The controller of one mode from the parameters (the swing PI of :func:`swing_pi_gains` unless given)."""
    if feedback is None:
        feedback = PI(*swing_pi_gains(leg), Ts=float(Ts))
    return KneeControllerConfig(
        mode=mode, feedback=feedback, torque_limit=float(torque_limit), voltage_law=voltage_law(damper, knee)
    )


def initial_state(config: KneeControllerConfig) -> ControllerState:
    """The law at rest, no fault (at toe-off; also how a latched fault is cleared)."""
    return ControllerState(config.feedback.initial_memory(), False)


_FAIL_SAFE = ControllerOutput(0.0, 0.0, True, True)


def step_values(
    values: Mapping,
    state: ControllerState,
    phi_ref: float,
    phi: float,
    phidot: float,
    tau_ff: float,
    single: bool = False,
    law_type: type | None = None,
) -> tuple[ControllerState, ControllerOutput]:
    """:func:`controller_step` on raw configuration values (:func:`config_values`), valid or not.

    The embedded controller's view: the configuration is whatever the caller
    wrote into the struct, and an invalid one faults.
    """
    law_type = law_type or _law_type(values)
    step = _compiled(law_type, single)[1]
    if state.fault:
        return state, _FAIL_SAFE
    memory_in = tuple(np.float32(m) for m in state.memory) if single else state.memory
    ok, out, memory = step(values, memory_in, phi_ref, phi, phidot, tau_ff)
    if not ok:
        return ControllerState(state.memory, True), _FAIL_SAFE
    return (
        ControllerState(memory, False),
        ControllerOutput(out["torque"], out["voltage"], bool(out["saturated"]), False),
    )


def controller_step(
    config: KneeControllerConfig,
    state: ControllerState,
    phi_ref: float,
    phi: float,
    phidot: float,
    tau_ff: float = 0.0,
    single: bool = False,
) -> tuple[ControllerState, ControllerOutput]:
    """One sample of the controller: ``(new state, output)``, printed from :func:`step_program`.

    Parameters
    ----------
    config : KneeControllerConfig
    state : ControllerState
    phi_ref : float [rad]
        Reference knee flexion.
    phi : float [rad]
        Measured knee flexion theta1 - theta2.
    phidot : float [rad/s]
        Measured knee flexion rate.
    tau_ff : float [N m]
        Feedforward torque on the shank.
    single : bool
        Evaluate in IEEE single precision (``numpy.float32``), as the C float build does.
    """
    return step_values(_values(config, single), state, phi_ref, phi, phidot, tau_ff, single, type(config.feedback))


@functools.lru_cache(maxsize=256)
def _values(config: KneeControllerConfig, single: bool) -> dict:
    return config_values(config, single)


_FIXED_FIELDS = frozenset(("mode", "torque_limit", *VOLTAGE_LAW_FIELDS, "phi_min", "phi_max", "phidot_max"))
_LAW_BY_FIELDS = {tuple(name for name, _, _ in law.fields): law for law in (PI, PID, LeadLag)}


def _law_type(values: Mapping) -> type:
    """The law whose gains are the configuration's fields beyond the fixed ones (raw values carry no type)."""
    return _LAW_BY_FIELDS[tuple(k for k in values if k not in _FIXED_FIELDS)]
