"""Digital knee controllers: specifications, root locus, PI/PID designs, verification, report.

How a design is evaluated (its linear loop's runs, metrics, margins and score, exactly for one design or
fast for many gain sets at once) is :mod:`.loop`'s.

No SymPy here: the linear model comes in as a :class:`~prosthesis_sym.linear.LinearModel`
(``prosthesis_sym.simulate.leg.linear_model``); the nonlinear leg is the one knee loop of
:mod:`prosthesis_sym.simulate.knee_loop`, run for a design by :mod:`.nonlinear`.

The names below are imported from their modules when first used (a module-level ``__getattr__``), so that
importing one module of the package (``prosthesis_sym.design.specs`` for the command line's options) does not
load the others, nor CasADi and python-control with them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names of EXPORTS for the type checker (tests/project/test_layers.py compares the two)
    from .loop import GainLoops, Loop, LoopMetrics, LoopResponse, assess_linear, simulate_linear  # noqa: F401
    from .margins import loop_margins  # noqa: F401
    from .metrics import DisturbanceMetrics, StepMetrics, disturbance_metrics, settling_time, step_metrics  # noqa: F401
    from .nonlinear import assess_nonlinear, simulate_nonlinear  # noqa: F401
    from .pi import (  # noqa: F401
        ControllerDesign,
        PISearch,
        RootLocusPI,
        pi_design,
        pid_design,
        rootlocus_pi,
        rootlocus_pid,
        search_pi,
    )
    from .report import DesignReport, DesignResult, build_report, meets_sampled_specs  # noqa: F401
    from .rootlocus import (  # noqa: F401
        DesiredPole,
        DiscretePlant,
        closed_loop_poles,
        desired_pole,
        knee_plant,
        required_controller_angle_deg,
    )
    from .specs import MIN_SAMPLES_PER_SETTLING, DesignSpec  # noqa: F401

EXPORTS: dict[str, tuple[str, ...]] = {
    "specs": ("DesignSpec", "MIN_SAMPLES_PER_SETTLING"),
    "rootlocus": (
        "DesiredPole",
        "DiscretePlant",
        "desired_pole",
        "knee_plant",
        "required_controller_angle_deg",
        "closed_loop_poles",
    ),
    "pi": (
        "ControllerDesign",
        "RootLocusPI",
        "PISearch",
        "pi_design",
        "pid_design",
        "rootlocus_pi",
        "search_pi",
        "rootlocus_pid",
    ),
    "metrics": ("StepMetrics", "DisturbanceMetrics", "step_metrics", "disturbance_metrics", "settling_time"),
    "loop": ("LoopResponse", "LoopMetrics", "simulate_linear", "assess_linear", "Loop", "GainLoops"),
    "nonlinear": ("simulate_nonlinear", "assess_nonlinear"),
    "report": ("DesignReport", "DesignResult", "build_report", "meets_sampled_specs"),
    "margins": ("loop_margins",),
}
"""Each name of the package's API by the module (of this package) that defines or re-exports it."""

_MODULE_OF = {name: module for module, names in EXPORTS.items() for name in names}

__all__ = list(_MODULE_OF)


def __getattr__(name: str) -> Any:
    """A name of :data:`EXPORTS`, imported from its module on first use (and kept here after)."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
