"""The swing-phase knee controller as a design: the swing PI's gains as a :class:`~.pi.ControllerDesign`.

The controller itself (configuration, state, step, the semi-active voltage
law) lives in the control layer, :mod:`prosthesis_sym.control.knee`, which
the code generator and the gait simulation use too; this module only puts
its PI into the design layer's form, for reports and comparisons.

No SymPy here.
"""

from __future__ import annotations

from ..control.knee import (
    SWING_BANDWIDTH_HZ,
    SWING_SAMPLE_TIME,
    TORQUE_LIMIT,
    KneeControllerConfig,
    controller_config,
    swing_pi_gains,
)
from ..parameters import DamperParams, KneeMount, LegParams
from .pi import ControllerDesign, pi_design

__all__ = ["swing_pi", "design_config"]


def swing_pi(
    leg: LegParams, Ts: float = SWING_SAMPLE_TIME, bandwidth_hz: float = SWING_BANDWIDTH_HZ, name: str = "swing PI"
) -> ControllerDesign:
    """The knee PI for swing (:func:`~prosthesis_sym.control.knee.swing_pi_gains`), ``C(z) = Kp + Ki Ts z/(z - 1)``."""
    kp, ki = swing_pi_gains(leg, bandwidth_hz)
    placement = (
        f"swing rule on the hip-held knee: Kp = J wc^2 - m2 r2 g with wc = 2 pi {bandwidth_hz:g} Hz, "
        f"Ki = half the Routh bound beta2 (k + Kp)/J"
    )
    return pi_design(kp, ki, Ts, name=name, placement=placement)


def design_config(
    design: ControllerDesign,
    leg: LegParams,
    damper: DamperParams,
    knee: KneeMount,
    mode: str = "semi-active",
    torque_limit: float = TORQUE_LIMIT,
) -> KneeControllerConfig:
    """The knee controller running ``design``'s law (PI or PID) at its Ts, in ``mode``."""
    return controller_config(leg, damper, knee, mode, design.Ts, torque_limit, feedback=design.law)
