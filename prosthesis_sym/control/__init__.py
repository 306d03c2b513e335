"""The control layer: feedback laws, the knee controller's configuration, state and step, the voltage law.

Below ``codegen`` (which renders the embedded C from it), ``runtime`` (which
simulates it in the loop) and ``design`` (which chooses its gains); it
imports none of them. Numbers only: no SymPy, no CasADi.

- :mod:`.program`: the small description a step is written in, and its Python printer;
- :mod:`.laws`: the :class:`~.laws.FeedbackLaw` interface and PI, PID, lead-lag;
- :mod:`.knee`: the embedded knee controller (saturation, anti-windup,
  semi-active voltage law, fail-safe);
- :mod:`.swing`: swing-phase controllers for the gait simulation, by name.
"""

from .knee import (
    MODES,
    SWING_SAMPLE_TIME,
    TORQUE_LIMIT,
    ControllerOutput,
    ControllerState,
    KneeControllerConfig,
    VoltageLaw,
    check_config,
    controller_config,
    controller_step,
    initial_state,
    step_program,
    swing_pi_gains,
    voltage_law,
)
from .laws import PI, PID, DifferenceEquation, FeedbackLaw, LawStep, LeadLag
from .swing import SWING_CONTROLLERS, SwingCommand, SwingController, swing_controller

__all__ = [
    "MODES",
    "SWING_SAMPLE_TIME",
    "TORQUE_LIMIT",
    "ControllerOutput",
    "ControllerState",
    "KneeControllerConfig",
    "VoltageLaw",
    "controller_config",
    "controller_step",
    "initial_state",
    "check_config",
    "step_program",
    "swing_pi_gains",
    "voltage_law",
    "PI",
    "PID",
    "LeadLag",
    "FeedbackLaw",
    "LawStep",
    "DifferenceEquation",
    "SWING_CONTROLLERS",
    "SwingCommand",
    "SwingController",
    "swing_controller",
]
