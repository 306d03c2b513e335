"""The swing-phase knee controller: configuration, state, one step, and the semi-active voltage law.

This module is the reference (Python) implementation of the embedded
controller ``generated/c/knee_controller.c`` (rendered by
:mod:`prosthesis_sym.codegen.controller_c` from the same
:class:`KneeControllerConfig`); :func:`controller_step` and the C function
``knee_controller_step`` perform the same floating-point operations in the
same order. Both ``codegen`` and ``runtime`` build on this layer; it imports
neither, nor ``design``.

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
  model (:func:`inverse_voltage`); torque mode passes the torque through.

Anti-windup is conditional integration: the law's integrator keeps its value
in a sample where the actuator saturates, i.e. the torque is clipped at
``torque_limit`` or, in semi-active mode, the voltage law had to clip its
voltage to 0 or to Vmax (including a demand the damper cannot deliver
because it would inject energy).

Fail-safe: a NaN or infinite input sets a latched fault flag; from then on
the output is 0 V (the damper stays passive) and 0 N m until
:func:`initial_state`.

Why an inverse model rather than the clipped-optimal law (Dyke et al. 1996)?
The clipped-optimal law switches between 0 and Vmax on the sign of
``(F_demand - F_measured) F_measured``: it needs a force sensor on the piston
and gives bang-bang voltages that the coil filter (eta = 190 1/s) smears
into torque ripple. The inverse model needs only the knee encoder (phi and
phidot) and gives a voltage that follows the demand within the damper's
range, 0 V where the demand is not dissipative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import SpecificationError
from ..parameters import DamperParams, KneeMount, LegParams
from .laws import PI, FeedbackLaw

__all__ = ["SWING_SAMPLE_TIME", "SWING_BANDWIDTH_HZ", "TORQUE_LIMIT", "MODES", "VoltageLaw",
           "KneeControllerConfig", "ControllerState", "ControllerOutput", "swing_pi_gains", "voltage_law",
           "controller_config", "inverse_voltage", "initial_state", "controller_step"]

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
    :func:`inverse_voltage`. The units of the damper's coefficients are those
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


@dataclass(frozen=True)
class KneeControllerConfig:
    """Everything the embedded controller needs (the C struct ``knee_controller_config``).

    Attributes
    ----------
    mode : {"torque", "semi-active"}
    feedback : FeedbackLaw
        The law on the knee error (:class:`~.laws.PI` for the generated C).
    torque_limit : float [N m]
    voltage_law : VoltageLaw
    """

    mode: str
    feedback: FeedbackLaw
    torque_limit: float
    voltage_law: VoltageLaw

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SpecificationError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not isinstance(self.feedback, FeedbackLaw):
            raise SpecificationError(f"feedback must implement FeedbackLaw, got {type(self.feedback).__name__}")

    @property
    def Ts(self) -> float:
        """Sample time [s] of the feedback law."""
        return self.feedback.Ts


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
        Saturated torque demand on the shank (tau2).
    voltage : float [V]
        Coil voltage in [0, v_max] (0 in torque mode and on a fault).
    saturated : bool
        The integrator was held this sample (anti-windup).
    fault : bool
        Latched: an input was NaN or infinite.
    """

    torque: float
    voltage: float
    saturated: bool
    fault: bool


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
    kp = max(inertia * wc ** 2 - stiffness, 0.0)
    ki = 0.5 * leg.beta[1] * (stiffness + kp) / inertia
    return kp, ki


def voltage_law(damper: DamperParams, knee: KneeMount) -> VoltageLaw:
    """The inverse-model coefficients of :class:`VoltageLaw` from the damper's parameters."""
    z_sat = (damper.A / (damper.gamma + damper.beta)) ** (1.0 / damper.n)
    return VoltageLaw(moment_arm=knee.moment_arm, x_mid=knee.x_mid, k1=damper.k1, x0=damper.x0,
                      ratio=damper.c1a / (damper.c0a + damper.c1a), z_sat=z_sat, alpha_a=damper.alpha_a,
                      alpha_b=damper.alpha_b, c0a=damper.c0a, c0b=damper.c0b, v_max=damper.v_max)


def controller_config(leg: LegParams, damper: DamperParams, knee: KneeMount, mode: str = "semi-active",
                      Ts: float = SWING_SAMPLE_TIME, torque_limit: float = TORQUE_LIMIT,
                      feedback: FeedbackLaw | None = None) -> KneeControllerConfig:
    """The controller of one mode from the parameters (the swing PI of :func:`swing_pi_gains` unless given)."""
    if feedback is None:
        feedback = PI(*swing_pi_gains(leg), Ts=float(Ts))
    return KneeControllerConfig(mode=mode, feedback=feedback, torque_limit=float(torque_limit),
                                voltage_law=voltage_law(damper, knee))


def inverse_voltage(law: VoltageLaw, torque: float, phi: float, phidot: float) -> tuple[float, bool]:
    """Voltage [V] for the shank torque ``torque`` [N m] at knee flexion ``phi`` [rad], rate ``phidot`` [rad/s].

    The damper's torque on the shank is ``-a F``, so the demanded piston force
    is ``F = -torque / a``; the accumulator's ``k1 (x - x0)`` is subtracted and
    the rest must oppose the piston's motion (``F_dis xdot > 0``): otherwise
    the demand would need the damper to give energy, and the voltage is 0.

    Returns
    -------
    (voltage, clipped) : (float [V], bool)
        ``clipped`` is True when the unclipped voltage fell outside (0, v_max)
        or the demand was not dissipative.
    """
    x = law.x_mid - law.moment_arm * phi
    xdot = -law.moment_arm * phidot
    force = -torque / law.moment_arm - law.k1 * (x - law.x0)
    if force * xdot <= 0.0:
        return 0.0, True
    speed = math.fabs(xdot)
    passive = law.ratio * (law.alpha_a * law.z_sat + law.c0a * speed)
    slope = law.ratio * (law.alpha_b * law.z_sat + law.c0b * speed)
    v = (math.fabs(force) - passive) / slope
    if v <= 0.0:
        return 0.0, True
    if v >= law.v_max:
        return law.v_max, True
    return v, False


def initial_state(config: KneeControllerConfig) -> ControllerState:
    """The law at rest, no fault (at toe-off; also how a latched fault is cleared)."""
    return ControllerState(config.feedback.initial_memory(), False)


def controller_step(config: KneeControllerConfig, state: ControllerState, phi_ref: float, phi: float,
                    phidot: float, tau_ff: float = 0.0) -> tuple[ControllerState, ControllerOutput]:
    """One sample of the controller: ``(new state, output)``.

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
    """
    if state.fault or not all(math.isfinite(s) for s in (phi_ref, phi, phidot, tau_ff)):
        return ControllerState(state.memory, True), ControllerOutput(0.0, 0.0, True, True)
    law = config.feedback.step(state.memory, phi - phi_ref, tau_ff)
    torque = law.command
    saturated = False
    if torque > config.torque_limit:
        torque = config.torque_limit
        saturated = True
    elif torque < -config.torque_limit:
        torque = -config.torque_limit
        saturated = True
    voltage = 0.0
    if config.mode == "semi-active":
        voltage, clipped = inverse_voltage(config.voltage_law, torque, phi, phidot)
        saturated = saturated or clipped
    memory = law.hold if saturated else law.advance
    return ControllerState(memory, False), ControllerOutput(torque, voltage, saturated, False)
