"""Print the embeddable phase-aware walking knee controller: ``generated/c/walk_controller.c`` and ``.h``.

The step, its state machine and the configuration checks are printed from the control layer's description
(:func:`prosthesis_sym.control.walk.walk_step_program` and :func:`~prosthesis_sym.control.walk.walk_config_checks`),
the one the Python controller (:func:`~prosthesis_sym.control.walk.walk_controller_step`) is printed from, by
the printer the swing controller uses (:class:`~.program_c.CPrinter`), so that the C and the Python perform the
same IEEE operations in the same order. The template pair ``codegen/templates/walk_controller.{c,h}`` holds what
surrounds them: the types, the fail-safe's helpers and the documentation.

The fail-safe's voltage is the configured ``safe_voltage`` when that is itself valid (finite, inside
[0, v_max] with v_max finite), else 0 V: the rule of the Python controller's fail-safe, written in the
template's ``psym_walk_safe_voltage`` (it is not part of the program: it runs where the program has stopped),
and checked against the Python on every fault sequence (``tests/codegen/test_walk_controller_c.py``). A fault output
names the gait state the memory holds, or -1 when the memory holds none.

The default configuration (``psym_walk_default_config``) is the walking controller of the default walking
subject (:func:`default_walk_config`: the generation parameters' damper, the default body mass and gravity),
printed with ``repr`` (17 significant digits). C99, no heap, no globals, ``float`` by default and ``double``
with ``-DPSYM_WALK_DOUBLE``, no library calls; every exported symbol and macro is prefixed ``psym_walk_`` /
``PSYM_WALK_``. Output is deterministic.
"""

from __future__ import annotations

import math

from ..control.walk import (
    CONFIG_FIELDS,
    LOAD_LIMIT_FRACTION,
    SAFE_VOLTAGE_FRACTIONS,
    STATES,
    WALK_CONFIG_ERRORS,
    WALK_CONFIG_OK,
    WALK_SAMPLE_TIME,
    WalkControllerConfig,
    walk_config_checks,
    walk_config_values,
    walk_controller_config,
    walk_initial_state,
    walk_step_program,
)
from ..model import layout
from ..parameters import GRAVITY, WalkParams, damper_preset
from ..templates import render
from .header import header_comment
from .program_c import CPrinter, real_literal

__all__ = [
    "walk_controller_sources",
    "WALK_CONTROLLER_BASENAME",
    "WALK_CONFIG_FIELDS",
    "WALK_CODE_NAMES",
    "walk_printer",
    "default_walk_config",
    "state_macro",
]

WALK_CONTROLLER_BASENAME = "walk_controller"
PREFIX = "psym_walk"

WALK_CODE_NAMES = {
    0: "CONFIG_OK",
    1: "E_NULL",
    2: "E_SAMPLE_TIME",
    3: "E_V_MAX",
    4: "E_SAFE_VOLTAGE",
    5: "E_STATE_VOLTAGE",
    6: "E_LOAD",
    7: "E_SWITCHING",
    8: "E_RANGE",
}
"""``PSYM_WALK_<name>`` of each code of :data:`~prosthesis_sym.control.walk.WALK_CONFIG_ERRORS`."""
assert set(WALK_CODE_NAMES) == {WALK_CONFIG_OK, *WALK_CONFIG_ERRORS}

_VOLT = layout.DAMPER_VOLTAGE.entry("v").unit
WALK_CONFIG_FIELDS = (
    ("Ts", "s", "sample time (checked; the laws need none)"),
    ("v_max", _VOLT, "largest coil voltage"),
    ("safe_voltage", _VOLT, "held after a fault, inside [0, v_max]"),
    ("body_weight", "N", "the wearer's weight W; the load thresholds are fractions of it"),
    ("contact_fraction", "-", "foot on the ground: load > contact_fraction W"),
    ("load_fraction", "-", "the stance's weight accepted: load > load_fraction W"),
    ("unload_fraction", "-", "the weight leaving before toe-off: load < unload_fraction W"),
    ("rate_threshold", "rad/s", "the knee extends in stance when phidot < -rate_threshold"),
    ("v_stance_flexion", _VOLT, "stance flexion's voltage"),
    ("v_stance_extension", _VOLT, "stance extension's voltage"),
    ("v_preswing", _VOLT, "pre-swing's voltage"),
    ("swing_brake_start", "rad", "swing flexion: braking starts at this flexion"),
    ("swing_brake_full", "rad", "swing flexion: braking reaches v_max at this flexion"),
    ("v_terminal", _VOLT, "swing extension: the voltage at full extension"),
    ("terminal_start", "rad", "swing extension: the terminal damping rises below this flexion"),
    ("phi_min", "rad", "smallest plausible knee flexion reading"),
    ("phi_max", "rad", "largest plausible knee flexion reading"),
    ("phidot_max", "rad/s", "largest plausible |knee flexion rate|"),
)
"""``(name, unit, description)`` of every field of ``psym_walk_config``, in struct order (the control layer's)."""
assert tuple(f[0] for f in WALK_CONFIG_FIELDS) == CONFIG_FIELDS


def state_macro(code: int) -> str:
    """``PSYM_WALK_<STATE>`` of a gait state's code (``PSYM_WALK_STANCE_FLEXION``)."""
    return f"{PREFIX.upper()}_{STATES[code].upper().replace(' ', '_').replace('-', '')}"


def walk_printer() -> CPrinter:
    """The shared program printer with the walking controller's names (the output ``state`` is an ``int``)."""
    return CPrinter(walk_step_program(), PREFIX, f"{PREFIX}_fail_safe(cfg, state, out)", int_outputs=("state",))


def default_walk_config() -> WalkControllerConfig:
    """The walking controller of the default walking subject: the generation parameters' damper (the paper's),
    the default body mass (:class:`~prosthesis_sym.parameters.WalkParams`) and gravity, the safe voltage the rule
    picked for the paper's damper (:data:`~prosthesis_sym.control.walk.SAFE_VOLTAGE_FRACTIONS`); what ``simulate
    walk`` uses for the semi-active knee of its default subject."""
    damper = damper_preset("paper")
    safe = SAFE_VOLTAGE_FRACTIONS["paper"] * damper.v_max
    return walk_controller_config(damper, WalkParams().body_mass, GRAVITY, safe_voltage=safe)


def _known_state() -> str:
    """The chain of ``psym_walk_known_state``: the memory's code when it is one of the states, else -1."""
    lines = []
    for code in range(len(STATES)):
        keyword = "if" if code == 0 else "} else if"
        lines += [
            f"    {keyword} (state->memory[0] == {real_literal(float(code), PREFIX.upper())}) {{",
            f"        code = {state_macro(code)};",
        ]
    lines += ["    } else {", "        code = -1;", "    }"]
    return "\n".join(lines)


_PRODUCER = "prosthesis_sym.codegen.walk_controller_c"
_SOURCE = [
    "Source: the walking controller of prosthesis_sym/control/walk.py (walk_step_program,",
    "walk_config_checks) with the default walking subject's configuration, printed into",
    "prosthesis_sym/codegen/templates/walk_controller.{c,h}.",
]


def walk_controller_sources(config: WalkControllerConfig, digest: str) -> dict[str, bytes]:
    """``{"c/walk_controller.c": ..., "c/walk_controller.h": ...}`` with ``config`` as the default configuration."""
    printer = walk_printer()
    macro = printer.macro
    values = walk_config_values(config)
    fields = "\n".join(f"    {PREFIX}_real {name}; /* [{unit}] {what} */" for name, unit, what in WALK_CONFIG_FIELDS)
    assigns = "\n".join(f"        cfg->{name} = {printer.literal(value)};" for name, value in values.items())
    codes = "\n".join(
        f" *     {macro}_{WALK_CODE_NAMES[code]:<17} {code}  "
        f"{'valid' if code == WALK_CONFIG_OK else WALK_CONFIG_ERRORS[code]}"
        for code in sorted(WALK_CODE_NAMES)
    )
    defines = "\n".join(f"#define {macro}_{WALK_CODE_NAMES[code]} {code}" for code in sorted(WALK_CODE_NAMES))
    state_defines = "\n".join(f"#define {state_macro(code)} {code} /* {name} */" for code, name in enumerate(STATES))
    initial = walk_initial_state()
    declarations, body = printer.step_body()
    checks = printer.checks(walk_config_checks(), WALK_CODE_NAMES)
    out = {}
    for name, extra in (
        (
            f"{WALK_CONTROLLER_BASENAME}.h",
            dict(
                sample_time=repr(float(WALK_SAMPLE_TIME)),
                config_fields=fields,
                config_codes=codes,
                code_defines=defines,
                state_defines=state_defines,
                states=len(STATES),
                memory_size=len(initial.memory),
                load_limit=f"{LOAD_LIMIT_FRACTION:g}",
                initial_state=state_macro(int(initial.memory[0])),
                body_weight=f"{config.body_weight:.6g}",
                safe_voltage=f"{config.safe_voltage:g}",
                v_max=f"{config.v_max:g}",
                brake=f"{math.degrees(config.swing_brake_start):g} to {math.degrees(config.swing_brake_full):g} deg",
                terminal=f"{math.degrees(config.terminal_start):g} deg",
            ),
        ),
        (
            f"{WALK_CONTROLLER_BASENAME}.c",
            dict(
                default_assignments=assigns,
                config_checks=checks,
                declarations=declarations,
                body=body,
                known_state=_known_state(),
                initial_memory="\n".join(
                    f"    state->memory[{i}] = {printer.literal(m)};" for i, m in enumerate(initial.memory)
                ),
            ),
        ),
    ):
        header = header_comment(name, _PRODUCER, _SOURCE, digest)
        out[f"c/{name}"] = render("prosthesis_sym.codegen", name, header=header, **extra).encode()
    return out
