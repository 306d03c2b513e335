"""The design specification's command-line options, shared by ``prosthesis-sym design`` and ``scripts/design_pi.py``.

:func:`add_spec_options` adds ``--overshoot``, ``--settling-time``, ``--ts``,
``--band``, ``--reference``, ``--disturbance`` and, with ``margins=True``,
``--gain-margin`` and ``--phase-margin``; :func:`spec_from_args` turns the
parsed values into a :class:`~prosthesis_sym.design.DesignSpec`, whose own
checks refuse bad specifications (a :class:`~prosthesis_sym.errors.SpecificationError`,
one line and exit status 2 through :func:`~prosthesis_sym.cli.run_command`).
"""

from __future__ import annotations

import argparse

from .. import validate
from ..design.specs import MAX_SAMPLES, SETTLING_BANDS, SPEC_BOUNDS, DesignSpec, check_samples
from ..errors import SpecificationError

__all__ = ["add_spec_options", "spec_from_args", "OPTIONS"]

_DEFAULTS = DesignSpec()


def _range(field: str) -> str:
    return SPEC_BOUNDS[field].text().replace("%", "%%")


def add_spec_options(parser: argparse.ArgumentParser, margins: bool = False) -> None:
    """Add the specification options to ``parser`` (values stay unchecked until :func:`spec_from_args`)."""
    parser.add_argument(
        "--overshoot",
        type=validate.ascii_float,
        default=_DEFAULTS.overshoot_pct,
        metavar="PCT",
        help=f"largest overshoot OV [%%], {_range('overshoot_pct')} (default %(default)g)",
    )
    parser.add_argument(
        "--settling-time",
        type=validate.ascii_float,
        default=_DEFAULTS.settling_time_s,
        metavar="S",
        help=f"largest settling time ts [s] in the settling band, {_range('settling_time_s')} (default %(default)g)",
    )
    parser.add_argument(
        "--ts",
        type=validate.ascii_float,
        default=_DEFAULTS.sample_time_s,
        metavar="S",
        help=f"sampling period Ts [s], {_range('sample_time_s')} (default %(default)g); ts/Ts must be >= 10",
    )
    parser.add_argument(
        "--band",
        type=validate.ascii_float,
        default=_DEFAULTS.settling_band,
        metavar="FRAC",
        help="settling band, one of %s (default %%(default)g)" % ", ".join(f"{b:g}" for b in SETTLING_BANDS),
    )
    parser.add_argument(
        "--disturbance",
        type=validate.ascii_float,
        default=_DEFAULTS.disturbance_Nm,
        metavar="NM",
        help="step disturbance on tau2 at %g s [N m] (default %%(default)g)" % _DEFAULTS.disturbance_time_s,
    )
    parser.add_argument(
        "--reference",
        type=validate.ascii_float,
        default=_DEFAULTS.reference_rad,
        metavar="RAD",
        help="knee-angle step [rad] (default %(default)g, small enough for the nonlinear leg to "
        "stay near the linearization; 1 = the paper's unit step)",
    )
    if margins:
        parser.add_argument(
            "--gain-margin",
            type=validate.ascii_float,
            default=_DEFAULTS.gain_margin_dB,
            metavar="DB",
            help="smallest gain margin [dB] (default %(default)g)",
        )
        parser.add_argument(
            "--phase-margin",
            type=validate.ascii_float,
            default=_DEFAULTS.phase_margin_deg,
            metavar="DEG",
            help="smallest phase margin [deg] (default %(default)g)",
        )


OPTIONS = {
    "overshoot": ("--overshoot", "overshoot_pct"),
    "settling_time": ("--settling-time", "settling_time_s"),
    "ts": ("--ts", "sample_time_s"),
    "disturbance": ("--disturbance", "disturbance_Nm"),
    "reference": ("--reference", "reference_rad"),
    "gain_margin": ("--gain-margin", "gain_margin_dB"),
    "phase_margin": ("--phase-margin", "phase_margin_deg"),
}
"""``{argparse dest: (option, DesignSpec field)}``: each option is checked against ``SPEC_BOUNDS[field]``."""


def spec_from_args(args: argparse.Namespace, max_samples: int = MAX_SAMPLES) -> DesignSpec:
    """The :class:`DesignSpec` of parsed options (margins at their defaults when the parser lacks them).

    Every option is checked against its range (:data:`~prosthesis_sym.design.specs.SPEC_BOUNDS`) under
    its own name, then the number of samples against ``max_samples`` (the command's work bound).

    Raises
    ------
    SpecificationError
        Naming the option, its range and the value (exit status 2).
    """
    for dest, (option, field) in OPTIONS.items():
        if hasattr(args, dest):
            validate.bounded(option, getattr(args, dest), SPEC_BOUNDS[field], error=SpecificationError)
    spec = _spec(args)
    check_samples(spec, max_samples)
    return spec


def _spec(args: argparse.Namespace) -> DesignSpec:
    return DesignSpec(
        overshoot_pct=args.overshoot,
        settling_time_s=args.settling_time,
        sample_time_s=args.ts,
        settling_band=getattr(args, "band", _DEFAULTS.settling_band),
        disturbance_Nm=args.disturbance,
        reference_rad=args.reference,
        gain_margin_dB=getattr(args, "gain_margin", _DEFAULTS.gain_margin_dB),
        phase_margin_deg=getattr(args, "phase_margin", _DEFAULTS.phase_margin_deg),
    )
