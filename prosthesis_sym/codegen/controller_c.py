"""Render the embeddable swing-phase knee controller: ``generated/c/knee_controller.c`` and ``.h``.

The C is the template pair ``codegen/templates/knee_controller.{c,h}`` (the
same algorithm as :func:`prosthesis_sym.control.knee.controller_step`, the
same floating-point operations in the same order); this module fills in the
configuration struct's fields (names and units from the control layer's
dataclasses and the model layout) and the default configuration, every
number printed by ``repr`` (17 significant digits, so the double build reads
back the very same values).

C99, no heap, no globals (configuration and state are structs the caller
owns), ``double`` by default and ``float`` with ``-DKNEE_CONTROLLER_FLOAT``,
no library calls beyond ``<math.h>`` (``fabs``/``fabsf``, ``isfinite``).
Output is deterministic: no timestamps, fixed order.
"""

from __future__ import annotations

from ..control.knee import KneeControllerConfig
from ..control.laws import PI
from ..model import layout
from ..templates import render
from .header import header_comment

__all__ = ["controller_sources", "CONTROLLER_BASENAME", "CONFIG_FIELDS", "LAW_FIELDS"]

CONTROLLER_BASENAME = "knee_controller"

CONFIG_FIELDS = (("Kp", "N m/rad", "proportional gain"),
                 ("Ki", "N m/(rad s)", "integral gain"),
                 ("Ts", "s", "sample time"),
                 ("torque_limit", "N m", "output saturation of the torque demand"))
"""The PI's fields of ``knee_controller_config``: ``(name, unit, description)``."""


def _damper(name: str, description: str | None = None) -> tuple[str, str, str]:
    entry = layout.DAMPER_PARAMETERS.entry(name)
    return name, entry.unit, description or entry.description


def _mount(name: str, description: str) -> tuple[str, str, str]:
    return name, layout.KNEE_MOUNT.entry(name).unit, description


LAW_FIELDS = (_mount("moment_arm", "damper moment arm a about the knee"),
              _mount("x_mid", "piston displacement with the knee straight"),
              _damper("k1"),
              _damper("x0"),
              ("ratio", "-", "c1a / (c0a + c1a)"),
              ("z_sat", layout.DAMPER_STATE.entry("z").unit, "saturated hysteretic variable (A / (gamma + beta))^(1/n)"),
              _damper("alpha_a"),
              _damper("alpha_b"),
              _damper("c0a", "viscous damping at 0 V"),
              _damper("c0b"),
              ("v_max", layout.DAMPER_VOLTAGE.entry("v").unit, "largest coil voltage"))
"""The voltage law's fields of ``knee_controller_config``, in the order of :class:`~.control.knee.VoltageLaw`."""

_PRODUCER = "prosthesis_sym.codegen.controller_c"
_SOURCE = ["Source: the knee controller of prosthesis_sym/control/knee.py with its default configuration,",
           "rendered from prosthesis_sym/codegen/templates/knee_controller.{c,h}."]


def _literal(value: float) -> str:
    text = repr(float(value))
    if "e" not in text and "." not in text and "inf" not in text and "nan" not in text:
        text += ".0"
    return f"KNEE_REAL({text})"


def _values(config: KneeControllerConfig) -> dict[str, float]:
    law = config.feedback
    if not isinstance(law, PI):
        raise ValueError(f"the generated C controller implements a PI, got a {law.kind}")
    values = {"Kp": law.Kp, "Ki": law.Ki, "Ts": law.Ts, "torque_limit": config.torque_limit}
    values.update({name: getattr(config.voltage_law, name) for name, _, _ in LAW_FIELDS})
    return values


def controller_sources(config: KneeControllerConfig, digest: str) -> dict[str, bytes]:
    """``{"c/knee_controller.c": ..., "c/knee_controller.h": ...}`` for the default ``config``."""
    values = _values(config)
    fields = "\n".join(f"    knee_real {name}; /* [{unit}] {what} */" for name, unit, what in (*CONFIG_FIELDS, *LAW_FIELDS))
    assigns = "\n".join(f"    cfg->{name} = {_literal(value)};" for name, value in values.items())
    out = {}
    for name, extra in ((f"{CONTROLLER_BASENAME}.h", dict(sample_time=_literal(config.Ts),
                                                        sample_time_repr=repr(config.Ts), config_fields=fields)),
                        (f"{CONTROLLER_BASENAME}.c", dict(default_assignments=assigns))):
        header = header_comment(name, _PRODUCER, _SOURCE, digest)
        out[f"c/{name}"] = render("prosthesis_sym.codegen", name, header=header, **extra).encode()
    return out
