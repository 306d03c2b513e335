"""Print the embeddable swing-phase knee controller: ``generated/c/knee_controller.c`` and ``.h``.

The step and the configuration checks are printed from the control layer's
description (:func:`prosthesis_sym.control.knee.step_program` and
:func:`~prosthesis_sym.control.knee.config_checks`), the same one the Python
controller is printed from, so the two perform the same IEEE operations in
the same order (the printer is :class:`~.program_c.CPrinter`, shared with the
walking controller's :mod:`.walk_controller_c`); the template pair
``codegen/templates/knee_controller.{c,h}`` holds only what surrounds them (types, the fail-safe's helpers, the
documentation). The configuration struct's fields and units come from the
law (its ``fields``), the control layer and the model layout; the default
configuration is printed with ``repr`` (17 significant digits, so the
double build reads back the very same values, and the float build rounds
them as ``numpy.float32`` does).

C99, no heap, no globals (configuration and state are structs the caller
owns), ``float`` by default and ``double`` with ``-DPSYM_KNEE_DOUBLE``, no
library calls (``|x|`` is a comparison, finite-ness a test of the bits).
Every exported symbol carries the prefix ``psym_knee_``. Output is
deterministic: no timestamps, fixed order.
"""

from __future__ import annotations

from ..control.knee import (
    CONFIG_ERRORS,
    CONFIG_OK,
    MODE_CODES,
    VOLTAGE_LAW_FIELDS,
    KneeControllerConfig,
    config_checks,
    config_values,
    step_program,
)
from ..control.program import Expr, Program
from ..model import layout
from ..templates import render
from .header import header_comment
from .program_c import CPrinter, real_literal

__all__ = ["controller_sources", "CONTROLLER_BASENAME", "config_fields", "c_expression", "c_step_body"]

CONTROLLER_BASENAME = "knee_controller"

_CODE_NAMES = {
    0: "CONFIG_OK",
    1: "E_NULL",
    2: "E_MODE",
    3: "E_SAMPLE_TIME",
    4: "E_GAIN",
    5: "E_TORQUE_LIMIT",
    6: "E_MOMENT_ARM",
    7: "E_VOLTAGE_LAW",
    8: "E_RANGE",
}
"""``PSYM_KNEE_<name>`` of each code of :data:`~prosthesis_sym.control.knee.CONFIG_ERRORS`."""


def _damper(name: str, description: str | None = None) -> tuple[str, str, str]:
    entry = layout.DAMPER_PARAMETERS.entry(name)
    return name, entry.unit, description or entry.description


def _mount(name: str, description: str) -> tuple[str, str, str]:
    return name, layout.KNEE_MOUNT.entry(name).unit, description


_VOLTAGE_LAW = (
    _mount("moment_arm", "damper moment arm a about the knee"),
    _mount("x_mid", "piston displacement with the knee straight"),
    _damper("k1"),
    _damper("x0"),
    ("ratio", "-", "c1a / (c0a + c1a)"),
    ("z_sat", layout.DAMPER_STATE.entry("z").unit, "saturated hysteretic variable (A/(gamma + beta))^(1/n)"),
    _damper("alpha_a"),
    _damper("alpha_b"),
    _damper("c0a", "viscous damping at 0 V"),
    _damper("c0b"),
    ("v_max", layout.DAMPER_VOLTAGE.entry("v").unit, "largest coil voltage"),
)
assert tuple(f[0] for f in _VOLTAGE_LAW) == VOLTAGE_LAW_FIELDS

_LIMITS = (
    ("phi_min", "rad", "smallest plausible knee flexion reading"),
    ("phi_max", "rad", "largest plausible knee flexion reading"),
    ("phidot_max", "rad/s", "largest plausible |knee flexion rate|"),
)


def config_fields(config: KneeControllerConfig) -> tuple[tuple[str, str, str], ...]:
    """``(name, unit, description)`` of every real field of ``psym_knee_config``, in struct order."""
    return (
        *config.feedback.fields,
        ("torque_limit", "N m", "saturation of the torque demand"),
        *_VOLTAGE_LAW,
        *_LIMITS,
    )


def _printer(program: Program) -> CPrinter:
    """The shared program printer (:mod:`.program_c`) with the knee controller's names."""
    return CPrinter(program, "psym_knee", "psym_knee_fail_safe(state, out)")


def _literal(value: float) -> str:
    return real_literal(value, "PSYM_KNEE")


def c_expression(expr: Expr, program: Program) -> str:
    """C of one expression (every operation parenthesized, as the Python printer does)."""
    return _printer(program).expression(expr)


def c_step_body(program: Program) -> tuple[str, str]:
    """``(declarations, body)`` of ``psym_knee_step`` printed from the program."""
    return _printer(program).step_body()


def _checks(config: KneeControllerConfig, program: Program) -> str:
    return _printer(program).checks(config_checks(config.feedback), _CODE_NAMES)


_PRODUCER = "prosthesis_sym.codegen.controller_c"
_SOURCE = [
    "Source: the knee controller of prosthesis_sym/control/knee.py (step_program, config_checks) with",
    "its default configuration, printed into prosthesis_sym/codegen/templates/knee_controller.{c,h}.",
]

_LAW_LINES = {
    "PI": "I' = I + Ki Ts e; command = tau_ff + Kp e + I';",
    "PID": "I' = I + Ki Ts e; D' = p D + Kd (1 - p)/Ts (e - e_prev); command = tau_ff + Kp e + I' + D';",
    "lead-lag": "u' = pc u + K (e - zc e_prev); command = tau_ff + u';",
}
_MEMORY_DOC = {
    "PI": "the integrator I [N m]",
    "PID": "I [N m], the filtered derivative D [N m], e_prev [rad]",
    "lead-lag": "the previous output u [N m] and error [rad]",
}


def controller_sources(config: KneeControllerConfig, digest: str) -> dict[str, bytes]:
    """``{"c/knee_controller.c": ..., "c/knee_controller.h": ...}`` for ``config`` (any law of control.laws)."""
    law = config.feedback
    program = step_program(law)
    values = config_values(config)
    fields = "\n".join(
        f"    psym_knee_real {name}; /* [{unit}] {what} */" for name, unit, what in config_fields(config)
    )
    assigns = "\n".join(f"        cfg->{name} = {_literal(value)};" for name, value in values.items() if name != "mode")
    codes = "\n".join(
        f" *     PSYM_KNEE_{_CODE_NAMES[code]:<14} {code}  {'valid' if code == CONFIG_OK else CONFIG_ERRORS[code]}"
        for code in sorted(_CODE_NAMES)
    )
    defines = "\n".join(f"#define PSYM_KNEE_{_CODE_NAMES[code]} {code}" for code in sorted(_CODE_NAMES))
    declarations, body = c_step_body(program)
    assert set(MODE_CODES.values()) == {0, 1}  # the header's PSYM_KNEE_MODE_* constants
    out = {}
    for name, extra in (
        (
            f"{CONTROLLER_BASENAME}.h",
            dict(
                sample_time=repr(float(config.Ts)),
                sample_time_repr=repr(config.Ts),
                config_fields=fields,
                law_kind=law.kind,
                law_line=_LAW_LINES[law.kind],
                memory_size=law.memory_size,
                memory_doc=_MEMORY_DOC[law.kind],
                config_codes=codes,
                code_defines=defines,
            ),
        ),
        (
            f"{CONTROLLER_BASENAME}.c",
            dict(
                default_assignments=assigns,
                config_checks=_checks(config, program),
                declarations=declarations,
                body=body,
            ),
        ),
    ):
        header = header_comment(name, _PRODUCER, _SOURCE, digest)
        out[f"c/{name}"] = render("prosthesis_sym.codegen", name, header=header, **extra).encode()
    return out
