"""``prosthesis-sym damper``: hysteresis loops of the MR damper under a sinusoidal piston motion."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from .. import validate
from ..errors import InputError
from ..figures import plain_text

__all__ = ["register", "parse_voltages"]

log = logging.getLogger(__name__)

MAX_VOLTAGES = 16
"""Most voltages of one ``--voltages`` list (one simulation and one curve each)."""


def register(sub) -> None:
    from ..simulate.damper import DEFAULT_AMPLITUDE, DEFAULT_FREQUENCY, DEFAULT_VOLTAGES
    from ..simulate.damper_figures import FIGURE_FILES
    from . import add_format_option, add_json_option

    parser = sub.add_parser(
        "damper",
        help="simulate the MR damper's hysteresis under x(t) = X sin(2 pi f t)",
        description="Force of the modified Bouc-Wen MR damper over one steady-state cycle of a "
        "sinusoidal piston motion, at constant voltages (MODEL.md section 2).",
    )
    parser.add_argument(
        "--amplitude",
        type=validate.ascii_real,
        default=DEFAULT_AMPLITUDE,
        metavar="X",
        help=f"piston amplitude [m] (default {DEFAULT_AMPLITUDE})",
    )
    parser.add_argument(
        "--frequency",
        type=validate.ascii_real,
        default=DEFAULT_FREQUENCY,
        metavar="F",
        help=f"drive frequency [Hz] (default {DEFAULT_FREQUENCY})",
    )
    parser.add_argument(
        "--voltages",
        default=",".join(f"{v:g}" for v in DEFAULT_VOLTAGES),
        metavar="V,V,...",
        help="comma-separated constant coil voltages [V] (default %(default)s)",
    )
    parser.add_argument(
        "--cycles",
        type=validate.ascii_int,
        default=3,
        metavar="N",
        help="cycles simulated, 2 to 100; the last is kept (default 3)",
    )
    parser.add_argument("--params", metavar="FILE", help="TOML parameter file (default: the paper's set)")
    add_json_option(parser, "the loops")
    parser.add_argument("--plot", metavar="DIR", help=f"write {', '.join(FIGURE_FILES)} into DIR")
    add_format_option(parser)
    parser.set_defaults(func=run_damper)


def parse_voltages(text: str) -> tuple[float, ...]:
    """``"0,0.75,1.5"`` -> ``(0.0, 0.75, 1.5)`` [V]; raises InputError on a bad entry."""
    values = []
    items = text.split(",")
    if len(items) > MAX_VOLTAGES:
        raise InputError(f"--voltages: at most {MAX_VOLTAGES} voltages, got {len(items)}")
    for item in items:
        try:
            value = validate.ascii_float(item)
        except argparse.ArgumentTypeError:
            raise InputError(f"--voltages: {validate.show_value(item.strip())} is not a finite number") from None
        values.append(value)
    return tuple(values)


def run_damper(args) -> int:
    from ..parameters import load_parameters
    from ..simulate.damper import check_cycles, check_drive, hysteresis_loops
    from . import STDOUT, claim_figures, emit_json, figure_format, json_target, report_written

    amplitude, frequency = check_drive(args.amplitude, args.frequency, names=("--amplitude", "--frequency"))
    voltages = parse_voltages(args.voltages)
    check_cycles(args.cycles, "--cycles")
    plot = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    if plot is not None:
        from ..simulate.damper_figures import FIGURE_FILES

        claim_figures(plot, FIGURE_FILES, fmt)
    damper = load_parameters(args.params).damper
    for v in voltages:
        damper.check_voltage(v)

    cycles = hysteresis_loops(damper, voltages, amplitude, frequency, cycles=args.cycles)
    for c in cycles:
        validate.finite_result(f"the damper force at {c.voltage:g} V", [c.force_max, c.force_min, c.energy_per_cycle])
        validate.finite_result(f"the damper force at {c.voltage:g} V", c.force)
    if plot is not None:
        from ..simulate.damper_figures import damper_figures

        try:
            plot.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--plot: cannot create {plot}: {exc.strerror}") from None
        title = f"MR damper {plain_text(repr(damper.name), 16)}, {1e3 * amplitude:g} mm at {frequency:g} Hz"
        for path in damper_figures(cycles, plot, title, fmt):
            report_written(path, log)
    if json_out is not None:
        data = {
            "amplitude_m": amplitude,
            "frequency_hz": frequency,
            "damper": {"name": damper.name, **damper.as_dict()},
            "cycles": [c.to_json_dict() for c in cycles],
        }
        emit_json(json_out, json.dumps(data, indent=1))
        if json_out == STDOUT:
            return 0
    out = sys.stdout
    out.write(
        f"MR damper {damper.name!r}: x(t) = {amplitude:g} m sin(2 pi {frequency:g} Hz t), "
        f"last of {args.cycles} cycles\n"
    )
    out.write(f"{'voltage [V]':>12} {'force_max [N]':>14} {'force_min [N]':>14} {'energy_per_cycle [J]':>21}\n")
    for c in cycles:
        out.write(f"{c.voltage:12.3f} {c.force_max:14.1f} {c.force_min:14.1f} {c.energy_per_cycle:21.3f}\n")
    return 0
