"""``prosthesis-sym design``: the knee controller of one patient, verified, with its embedded C.

The subject is given by height and body mass (Winter scaling, as ``sweep``
does) or by a parameter file; with ``--device FILE`` (or the ``[device]`` table of
``--params``) the leg is the measured prosthesis's shank on the subject's residual
thigh (:func:`prosthesis_sym.parameters.device_leg`), and the report names the device.
With ``--identified FILE`` (a file ``prosthesis-sym identify`` wrote) the fit's
estimates replace their values in the subject's leg and damper, and the perturbed
family is drawn from what is still unknown (``--family identified``,
:func:`prosthesis_sym.design.family.identified_tolerance`): the identified
parameters within their 95 % confidence ellipsoid, the shank's other values within
the device's tolerances, the residual thigh within anthropometric ranges.
One run designs the paper's root-locus PI and PID, the searched PI and the
per-patient designs (the global minimax-spec search of
:mod:`prosthesis_sym.design.patient`), verifies every one on the linear loop and
on the nonlinear leg (the generated ``leg_rk4_step`` at Ts/N in a compiled loop,
the knee angle kept between the samples), with the margins of python-control's
polynomial method, and on the leg's perturbed family (``--legs`` legs within
``--mass-tolerance``, ``--com-tolerance``, ``--inertia``,
``--friction-tolerance`` of the estimate; ``design.family``, linear and
nonlinear), and names the recommended design (``chosen``: the nominal
specification first, then the most perturbed legs). An infeasible
specification is an answer (``meets_specs: false``, the failing requirement
named, the global stage's statement of what the box holds, exit status 0),
not an error.

Plausible subjects: height 1.0 to 2.3 m, body mass 20 to 250 kg (the range
Winter's proportions are meant for, adults and older children); anything
else, NaN or infinite is refused with one line and exit status 2, before
anything is computed or written.
"""

from __future__ import annotations

import hashlib
import json
import logging
import sys
from pathlib import Path
from typing import Any

from .. import validate
from ..errors import InputError
from ..parameters import PLAUSIBLE
from .spec_options import add_spec_options, spec_from_args

__all__ = ["register", "run", "HEIGHT_RANGE_M", "MASS_RANGE_KG", "MAX_SAMPLES", "write_controller_c"]

log = logging.getLogger(__name__)

MAX_SAMPLES = 2_000
"""Most samples per simulation of ``design`` (horizon / Ts): its per-patient search simulates each
candidate on the nonlinear leg, ~15 ms a sample, so 2000 samples (ts = 2 s at Ts = 0.01 s, or ts = 20 s at
the paper's 0.1 s) is about half a minute; the default specification is 200."""
HEIGHT_RANGE_M = (PLAUSIBLE["height"].low, PLAUSIBLE["height"].high)
"""Plausible body height [m] (:data:`prosthesis_sym.parameters.PLAUSIBLE`)."""
MASS_RANGE_KG = (PLAUSIBLE["body_mass"].low, PLAUSIBLE["body_mass"].high)
"""Plausible body mass [kg] (:data:`prosthesis_sym.parameters.PLAUSIBLE`)."""


def register(sub) -> None:
    from . import add_device_option, add_format_option, add_json_option

    p = sub.add_parser(
        "design",
        help="design and verify the knee controller of one patient (PI/PID, C)",
        description=__doc__.splitlines()[0].strip("`").split(": ", 1)[-1],
    )
    p.add_argument(
        "--height",
        type=validate.ascii_float,
        default=None,
        metavar="M",
        help=f"body height [m], {HEIGHT_RANGE_M[0]:g} to {HEIGHT_RANGE_M[1]:g} (with --mass)",
    )
    p.add_argument(
        "--mass",
        type=validate.ascii_float,
        default=None,
        metavar="KG",
        help=f"body mass [kg], {MASS_RANGE_KG[0]:g} to {MASS_RANGE_KG[1]:g} (with --height)",
    )
    p.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="parameter file (TOML; - reads standard input) instead of --height/--mass",
    )
    add_device_option(p)
    p.add_argument(
        "--identified",
        default=None,
        metavar="FILE",
        help="a parameter file prosthesis-sym identify wrote: its estimates replace their values in the leg and "
        "damper, and the perturbed family is drawn from its covariance (--family identified)",
    )
    add_spec_options(p, margins=True)
    add_json_option(p, "the report (with - it replaces the text on standard output)")
    p.add_argument(
        "--plot", default=None, metavar="DIR", help="write the figures here (rootlocus, step, bode, nyquist)"
    )
    add_format_option(p)
    p.add_argument(
        "--c-out", default=None, metavar="DIR", help="write the chosen controller's C (knee_controller.c, .h) here"
    )
    _add_tolerance_options(p)
    p.set_defaults(func=run)


def _add_tolerance_options(p) -> None:
    """The perturbed family's options (:class:`~prosthesis_sym.design.family.LegTolerance`)."""
    from ..design.family import DEFAULT_FAMILY, DEFAULT_SEED, LegTolerance

    tol = LegTolerance()
    p.add_argument(
        "--legs",
        type=validate.ascii_int,
        default=DEFAULT_FAMILY,
        metavar="N",
        help=f"perturbed legs every design is also verified on (default {DEFAULT_FAMILY}; 0: none)",
    )
    p.add_argument(
        "--leg-seed",
        type=validate.ascii_int,
        default=DEFAULT_SEED,
        metavar="SEED",
        help=f"seed of the perturbed legs (default {DEFAULT_SEED})",
    )
    p.add_argument(
        "--family",
        choices=FAMILIES,
        default=None,
        help="the perturbed legs' ranges: table (the same ranges for every segment, the options below; the "
        "default without a device), device (the shank's from the device file's tolerances, the residual "
        "thigh's anthropometric; the default with --device or a [device] table) or identified (the identified "
        "parameters' from the fit's covariance, the rest as device; the default with --identified)",
    )
    p.add_argument(
        "--mass-tolerance",
        type=validate.ascii_float,
        default=None,
        metavar="FRAC",
        help=f"segment masses within +-FRAC of the estimate (default {tol.mass:g})",
    )
    p.add_argument(
        "--com-tolerance",
        type=validate.ascii_float,
        default=None,
        metavar="FRAC",
        help=f"centres of mass within +-FRAC of the estimate (default {tol.com:g})",
    )
    p.add_argument(
        "--inertia",
        type=validate.ascii_float,
        default=None,
        metavar="FRAC",
        help=f"segment inertias from 0 to FRAC times Winter's radius-of-gyration inertia (default {tol.inertia:g})",
    )
    p.add_argument(
        "--friction-tolerance",
        type=validate.ascii_float,
        default=None,
        metavar="FRAC",
        help=f"friction coefficients within +-FRAC of the paper's (default {tol.friction:g})",
    )


FAMILIES = ("table", "device", "identified")
"""``--family``: the perturbed legs' ranges (:func:`_tolerance`)."""


def _tolerance(args, params, fit=None):
    """The perturbed family's :class:`~prosthesis_sym.design.family.LegTolerance`, None for ``--legs 0``.

    ``--family identified`` (the default with ``--identified``: ``fit``, an
    :class:`~prosthesis_sym.identify.fitfile.IdentifiedFile`) draws the fit's identified leg parameters within
    their confidence ellipsoid and the rest as the device family does
    (:func:`~prosthesis_sym.design.family.identified_tolerance`).

    ``--family device`` (the default when the leg is a device's) takes the device file's tolerances for the
    shank and the residual thigh's anthropometric ranges (:func:`~prosthesis_sym.design.family.device_tolerance`);
    the table options then do not apply. ``--family table`` is today's family, the same ranges for each segment.
    """
    from ..design.family import (
        MAX_FAMILY,
        LegTolerance,
        check_tolerance,
        device_tolerance,
        identified_ellipsoid,
        identified_tolerance,
    )

    validate.integer("--legs", args.legs, minimum=0, maximum=MAX_FAMILY)
    validate.integer("--leg-seed", args.leg_seed, minimum=0)
    family = args.family or ("identified" if fit is not None else "device" if params.device is not None else "table")
    ranges = {  # the table family's options; None: not given
        "--mass-tolerance": ("mass", args.mass_tolerance),
        "--com-tolerance": ("com", args.com_tolerance),
        "--inertia": ("inertia", args.inertia),
        "--friction-tolerance": ("friction", args.friction_tolerance),
    }
    if family == "identified" and fit is None:
        raise InputError("--family identified needs --identified FILE")
    if family in ("device", "identified"):
        if family == "device" and params.device is None:
            raise InputError("--family device needs a device (--device FILE, or a [device] table in --params)")
        given = [flag for flag, (_, value) in ranges.items() if value is not None]
        if given:
            raise InputError(f"{', '.join(given)} set the table family's ranges: add --family table")
    if args.legs == 0:
        return None
    leg = params.leg
    if family == "identified":
        tol = identified_tolerance(identified_ellipsoid(fit), params.device, args.legs, args.leg_seed)
        check_tolerance(leg, tol)
        return tol
    if family == "device":
        tol = device_tolerance(params.device, args.legs, args.leg_seed)
        check_tolerance(leg, tol)
        return tol
    table = LegTolerance()
    tol = LegTolerance(
        **{field: getattr(table, field) if value is None else value for field, value in ranges.values()},
        legs=args.legs,
        seed=args.leg_seed,
    )
    check_tolerance(leg, tol)
    return tol


def _identified(args, params, subject):
    """``(params, subject, fit)`` with ``--identified``'s estimates in place (``fit`` None without it)."""
    from ..identify.fitfile import read_identified, with_identified

    if args.identified is None:
        return params, subject, None
    fit = read_identified(args.identified)
    return with_identified(params, fit), {**subject, "identified": fit.as_dict()}, fit


def _subject(args):
    """``(ParameterSet, subject dict)`` from the options, every value checked.

    With ``--device`` (or a ``[device]`` table in ``--params``) the leg is the device's shank on the subject's
    residual thigh (:func:`~prosthesis_sym.parameters.device_leg`) and the subject dict names the device.
    """
    from ..parameters import KneeMount, ParameterSet, damper_preset, load_parameters, scaled_leg

    given = (args.height is not None, args.mass is not None)
    if args.params is not None:
        if any(given):
            raise InputError("give either --params or --height and --mass, not both")
        params = load_parameters(args.params, device=args.device)
        return params, _with_device({"height_m": None, "body_mass_kg": None}, params)
    if not all(given):
        raise InputError("give the subject: --height M and --mass KG, or --params FILE")
    height = validate.in_range("--height", args.height, *HEIGHT_RANGE_M, unit="m")
    mass = validate.in_range("--mass", args.mass, *MASS_RANGE_KG, unit="kg")
    if args.device is not None:
        params = load_parameters(device=args.device, subject=(height, mass))
        return params, _with_device({"height_m": height, "body_mass_kg": mass}, params)
    leg = scaled_leg(height, mass)
    return (
        ParameterSet(leg=leg, damper=damper_preset(), knee=KneeMount(), source=leg.name),
        {"height_m": height, "body_mass_kg": mass},
    )


def _with_device(subject: dict[str, Any], params) -> dict[str, Any]:
    """``subject`` with the device's description (``device``), when the leg is a device's."""
    return subject if params.device is None else {**subject, "device": params.device.as_dict()}


def nonlinear_run(leg, points: int):
    """The nonlinear leg's loop of a design with the continuous knee angle (RK4 at Ts/points)."""
    import numpy as np

    from ..design.nonlinear import simulate_loop_dense

    p = np.asarray(leg.vector(), float)

    def run_loop(design, disturbance: float, spec):
        return simulate_loop_dense(p, design, spec, disturbance, points)

    return run_loop


def write_controller_c(report, params, folder: Path) -> list[Path]:
    """The chosen design's C (``knee_controller.c``, ``.h``, torque mode) into ``folder``."""
    from ..codegen.controller_c import controller_sources
    from ..design.semiactive import design_config
    from ..files import write_atomic

    chosen = report.chosen_design.design
    config = design_config(chosen, params.leg, params.damper, params.knee, mode="torque")
    identity = {
        "subject": report.subject,
        "design": {
            "name": chosen.name,
            "kind": chosen.kind,
            "num": list(chosen.num),
            "den": list(chosen.den),
            "Ts": chosen.Ts,
        },
        "leg": params.leg.as_dict(),
    }
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()
    folder.mkdir(parents=True, exist_ok=True)
    return [write_atomic(folder / Path(name).name, data) for name, data in controller_sources(config, digest).items()]


def run(args) -> int:
    from ..codegen.controller_c import CONTROLLER_BASENAME
    from ..design.family import perturbed_family
    from ..design.loop import INTERSAMPLE_POINTS
    from ..design.patient_report import design_patient
    from ..design.plots import PATIENT_FIGURE_FILES
    from ..simulate.leg import linear_model
    from . import STDOUT, claim_figures, figure_format, json_target, report_written

    # Everything a user can get wrong is checked before anything is computed or written.
    spec = spec_from_args(args, MAX_SAMPLES)
    params, subject, fit = _identified(args, *_subject(args))
    tolerance = _tolerance(args, params, fit)
    plot, c_out = (
        None if folder is None else validate.output_dir(option, folder)
        for option, folder in (("--plot", args.plot), ("--c-out", args.c_out))
    )
    if c_out is not None:  # no --json may be one of the C files
        validate.claim_files("--c-out", c_out, (f"{CONTROLLER_BASENAME}.c", f"{CONTROLLER_BASENAME}.h"))
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    claim_figures(plot, PATIENT_FIGURE_FILES, fmt)
    json_path = None if json_out in (None, STDOUT) else json_out
    model = linear_model(params.leg, inputs="knee")
    run_loop = nonlinear_run(params.leg, INTERSAMPLE_POINTS)
    family = perturbed_family(params.leg, spec, tolerance, INTERSAMPLE_POINTS) if tolerance is not None else None
    report = design_patient(model, spec, lambda d, dist: run_loop(d, dist, spec), subject, family)
    if json_out == STDOUT:
        sys.stdout.write(report.json_text())
    else:
        if params.device is not None:
            print(f"{params.device.describe()}; leg {params.leg.name}")
        if fit is not None:
            print(f"leg and damper with the estimates of the {fit.describe()}")
        print(report.format_text())
    if json_path is not None:
        report.write_json(json_path)
    if c_out is not None:
        for path in write_controller_c(report, params, c_out):
            report_written(path)
    if plot is not None:
        for path in report.write_figures(plot, fmt):
            report_written(path)
    return 0
