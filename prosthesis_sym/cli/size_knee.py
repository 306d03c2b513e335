"""``prosthesis-sym size-knee``: the lightest rotary MR knee whose walks meet the walking targets.

A command of its own rather than ``design actuator``: ``design`` takes its subject and specification as options
of its own, with no sub-command, and a sub-command beside them would make ``design --height ...`` ambiguous to
argparse. The search is :func:`prosthesis_sym.design.actuator.size_knee` (a full grid of the brake's geometry,
every candidate walked by several subjects at several cadences, the tuned controller mapped to it in torque
terms); this module parses and prints.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys

from .. import validate
from ..errors import InputError

__all__ = ["register", "run_size_knee", "parse_values", "parse_subjects", "MAX_VALUES"]

log = logging.getLogger(__name__)

MAX_VALUES = 16
"""Most values of one grid or list option."""


def _listed(values) -> str:
    return ",".join(f"{v:g}" for v in values)


def register(sub) -> None:
    from ..design.actuator import DEFAULT_CADENCES, DEFAULT_SUBJECTS, MAX_WORKERS, SizingGrid
    from ..design.actuator_figures import FIGURE_FILES
    from . import add_format_option, add_json_option

    grid = SizingGrid()
    p = sub.add_parser(
        "size-knee",
        help="search the rotary knee's geometry for the lightest brake whose walks meet the targets",
        description=__doc__.splitlines()[0].strip("`").split(": ", 1)[-1],
    )
    p.add_argument("--preset", default="rotary", metavar="NAME", help="the reference rotary knee (default rotary)")
    for option, name, unit in (
        ("--surfaces", "surfaces", "shear surfaces, whole numbers"),
        ("--r-inner", "r_inner", "inner radius of the annulus [m]"),
        ("--r-outer", "r_outer", "outer radius of the annulus [m]"),
        ("--gap", "gap", "fluid gap [m]"),
        ("--turns", "turns", "coil turns"),
    ):
        p.add_argument(
            option,
            default=_listed(getattr(grid, name)),
            metavar="X,X,...",
            help=f"grid of the {unit} (default %(default)s)",
        )
    p.add_argument(
        "--subjects",
        default=",".join(f"{h:g}:{m:g}" for h, m in DEFAULT_SUBJECTS),
        metavar="H:M,...",
        help="subjects as height [m]:body mass [kg] (default %(default)s)",
    )
    p.add_argument(
        "--cadences",
        default=_listed(DEFAULT_CADENCES),
        metavar="C,C,...",
        help="cadences, fractions of Winter's, 0.5 to 1.5 (CADENCE_RANGE); the first is where every one-walk target and the "
        "comparisons are measured, the others the swing peak (default %(default)s)",
    )
    p.add_argument("--strides", type=validate.ascii_int, default=10, metavar="N", help="strides per walk (default 10)")
    p.add_argument(
        "--workers",
        type=validate.ascii_int,
        default=2,
        metavar="N",
        help=f"processes that walk the candidates, 1 to {MAX_WORKERS} (default 2)",
    )
    add_json_option(p, "the search's result")
    p.add_argument("--plot", metavar="DIR", help=f"write {', '.join(FIGURE_FILES)} into DIR")
    add_format_option(p)
    p.set_defaults(func=run_size_knee)


def parse_values(option: str, text: str) -> tuple[float, ...]:
    """``"8,12"`` -> ``(8.0, 12.0)``; InputError naming ``option`` on a bad entry."""
    items = text.split(",")
    if len(items) > MAX_VALUES:
        raise InputError(f"{option}: at most {MAX_VALUES} values, got {len(items)}")
    values = []
    for item in items:
        try:
            values.append(validate.ascii_float(item))
        except argparse.ArgumentTypeError:
            raise InputError(f"{option}: {validate.show_value(item.strip())} is not a finite number") from None
    return tuple(values)


def parse_subjects(text: str) -> tuple[tuple[float, float], ...]:
    """``"1.6:55,1.77:80"`` -> ``((1.6, 55.0), (1.77, 80.0))``; InputError on a bad entry."""
    items = text.split(",")
    if len(items) > MAX_VALUES:
        raise InputError(f"--subjects: at most {MAX_VALUES} subjects, got {len(items)}")
    out = []
    for item in items:
        parts = item.split(":")
        if len(parts) != 2:
            raise InputError(f"--subjects takes HEIGHT:MASS pairs, got {validate.show_value(item.strip())}")
        height, mass = parse_values("--subjects", ",".join(parts))
        out.append((height, mass))
    return tuple(out)


def _cell(value, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def _lines(sizing) -> list[str]:
    from ..design.walk_margins import UNDEFINED_MARGIN

    case = sizing.case
    subjects = ", ".join(f"{h:g} m/{m:g} kg" for h, m in case.subjects)
    walked = [c for c in sizing.candidates if c.walks is not None]
    rejected = [c for c in sizing.candidates if c.rejected is not None]
    lines = [
        f"rotary knee sizing against preset {sizing.reference.name!r}: full grid of {sizing.grid.size()} knees "
        f"({', '.join(f'{n} {_listed(getattr(sizing.grid, n))}' for n in ('surfaces', 'r_inner', 'r_outer', 'gap', 'turns'))})",
        f"walks: subjects {subjects}; cadences {_listed(case.cadences)}; {case.strides} strides each",
        f"constraints: free swing <= 2 N m at 6 rad/s, 0 A; yield at the largest current >= "
        f"{sizing.stance_torque_need:.1f} N m (the preset's largest stance brake torque)",
        f"{len(walked)} walked ({len(rejected)} of the grid rejected by the constraints)",
        "",
        f"{'#':>3} {'knee':<13} {'n':>3} {'ri mm':>6} {'ro mm':>6} {'gap mm':>6} {'turns':>5} {'kg':>6} "
        f"{'T0 Nm':>6} {'Ty Nm':>6} {'Ppk W':>6} {'Pav W':>6} {'worst':>6}  worst target / missed",
    ]
    for i, c in enumerate(walked):
        k = c.knee
        geometry = (
            f"{k.surfaces:3.0f} {1e3 * k.r_inner:6.1f} {1e3 * k.r_outer:6.1f} {1e3 * k.gap:6.3f} {k.turns:5.0f}"
            if k is not None
            else f"{'':>3} {'':>6} {'':>6} {'':>6} {'':>5}"
        )
        w = c.walks
        worst_value, worst_name = c.worst
        mark = "*" if c is sizing.chosen else " "
        missed = f"{len(c.missed())} missed" if c.missed() else "meets all"
        sat = f"; saturates {','.join(c.saturated)}" if c.saturated else ""
        lines.append(
            f"{i:>2}{mark} {c.label:<13} {geometry} {_cell(c.mass, 3):>6} {_cell(c.free_swing_torque):>6} "
            f"{_cell(c.yield_torque_max, 1):>6} {_cell(w.coil_power_peak):>6} {_cell(w.coil_power_mean):>6} "
            f"{worst_value:6.2f}  {worst_name} ({missed}{sat})"
        )
    lines.append("")
    chosen = sizing.chosen
    if chosen is None:
        lines.append("no knee of the grid meets every target; the best worst margin:")
        best = max((c for c in walked if c.knee is not None), key=lambda c: c.worst[0])
    else:
        lines.append(f"chosen: #{walked.index(chosen)}, the lightest knee that meets every target")
        best = chosen
    shown = [("best" if chosen is None else "chosen", best)]
    shown += [(c.label, c) for c in walked if c.label in ("rotary preset", "paper damper") and c is not best]
    header = f"{'target margin (worst over subjects, cadences)':<46}" + "".join(f"{name:>15}" for name, _ in shown)
    lines.append(header)
    names = [t.name for t in best.walks.margins]
    for name in names:
        row = f"{name:<40}"
        unit = next(t.unit for t in best.walks.margins if t.name == name)
        row += f"{unit:>6}"
        for _, c in shown:
            t = next((t for t in c.walks.margins if t.name == name), None)
            if t is None:
                row += f"{'':>15}"
            else:
                text = _cell(t.margin, 3) + ("" if t.met else " MISS")
                row += f"{text:>15}"
        lines.append(row)
    for name, c in shown:
        if c.missed():
            lines.append(f"{name} misses: {', '.join(c.missed())}")
    lines.append(
        "margins in the target's units, negative = missed; 'worst' is the smallest margin over its target's "
        f"scale (an undefined metric counts {UNDEFINED_MARGIN:g})"
    )
    return lines


def run_size_knee(args) -> int:
    from ..design.actuator import SizingCase, SizingGrid, size_knee
    from ..parameters import ROTARY_KNEE_PRESETS
    from . import STDOUT, claim_figures, emit_json, figure_format, json_target, report_written

    validate.one_of("--preset", args.preset, ROTARY_KNEE_PRESETS)
    grid = SizingGrid(
        surfaces=parse_values("--surfaces", args.surfaces),
        r_inner=parse_values("--r-inner", args.r_inner),
        r_outer=parse_values("--r-outer", args.r_outer),
        gap=parse_values("--gap", args.gap),
        turns=parse_values("--turns", args.turns),
    )
    case = SizingCase(parse_subjects(args.subjects), parse_values("--cadences", args.cadences), args.strides)
    plot = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    if plot is not None:
        from ..design.actuator_figures import FIGURE_FILES

        claim_figures(plot, FIGURE_FILES, fmt)
    from ..design.actuator import grid_candidates
    from ..parameters import rotary_knee_preset

    grid_candidates(rotary_knee_preset(args.preset), grid)  # every knee of the grid checked before any walk
    sizing = size_knee(grid, case, args.preset, args.workers, progress=log.info)
    if plot is not None:
        from ..design.actuator_figures import write_sizing

        try:
            plot.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--plot: cannot create {plot}: {exc.strerror}") from None
        for path in write_sizing(sizing, plot, fmt):
            report_written(path, log)
    if json_out is not None:
        emit_json(json_out, json.dumps(sizing.as_dict(), indent=1, allow_nan=False))
        if json_out == STDOUT:
            return 0
    sys.stdout.write("\n".join(_lines(sizing)) + "\n")
    return 0
