"""``prosthesis-sym identify``: fit the device's parameters to a recorded pendulum or damper bench test.

Reads a record (:mod:`prosthesis_sym.identify.records`; its columns say which test it is), fits it
(:mod:`prosthesis_sym.identify.pendulum` or :mod:`prosthesis_sym.identify.bench`) from the prior ``--params``
(default: the paper's device), and writes a ``--params`` file with the estimates and their intervals in
``[identified]`` (:mod:`prosthesis_sym.identify.output`).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .. import validate
from ..errors import InputError

if TYPE_CHECKING:
    from ..identify.bench import BenchFit
    from ..identify.pendulum import PendulumFit

__all__ = ["register", "run_identify"]

log = logging.getLogger(__name__)


def register(sub) -> None:
    from ..identify.figures import BENCH_FIGURE_FILES, FIGURE_FILES
    from . import add_format_option, add_json_option

    parser = sub.add_parser(
        "identify",
        help="fit the knee's friction, the damper and the shank to a recorded pendulum or damper bench test",
        description="Nonlinear least squares of a pendulum-test record (Radau collocation, IPOPT: the knee's "
        "friction, the shank, the damper's off-state and voltage terms) or of a damper bench-test record (Radau "
        "collocation interval by interval, trust-region least squares: the modified Bouc-Wen parameters): "
        "estimates with 95 % intervals from the Gauss-Newton covariance (with --profile: from the profile "
        "likelihood where the model is not quadratic); poorly identifiable parameters are "
        "kept at their prior values and named. Writes a parameter file the other commands read (--params).",
    )
    parser.add_argument(
        "record", metavar="RECORD", help="the pendulum-test or damper bench-test CSV record (its columns say which)"
    )
    parser.add_argument("--out", metavar="FILE", required=True, help="write the identified parameter file (TOML)")
    parser.add_argument(
        "--params",
        metavar="FILE",
        help="TOML parameter file of the prior (default: the paper's damper, --height/--mass)",
    )
    parser.add_argument(
        "--height", type=validate.ascii_real, default=None, metavar="M", help="subject height [m] (default 1.77)"
    )
    parser.add_argument(
        "--mass", type=validate.ascii_real, default=None, metavar="KG", help="subject body mass [kg] (default 80)"
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="judge each interval's ends by the profile likelihood (refits with the parameter held) and replace "
        "those where the model is not quadratic (about 10 to 20 refits, each a few IPOPT iterations to a fit)",
    )
    add_json_option(parser, "the estimates, intervals, correlations and fitted series")
    parser.add_argument(
        "--plot",
        metavar="DIR",
        help=f"write {', '.join(FIGURE_FILES)} (a pendulum test) or {', '.join(BENCH_FIGURE_FILES)} (a bench test) "
        "into DIR",
    )
    add_format_option(parser)
    parser.set_defaults(func=run_identify)


HEADER_BYTES = 2**16
"""Most characters read for a record's header line [-]."""


def _kind(path: str) -> str:
    """``pendulum`` or ``bench`` from the record's header (one line, exit 2 for anything else): a bench test's own
    column (``force_N`` or ``displacement_m``) without the pendulum's ``knee_angle_rad`` makes it a bench test, so
    that :func:`~prosthesis_sym.identify.records.read_record` names the bench columns it lacks. At most
    :data:`HEADER_BYTES` are read for the header (a file with no line end, ``/dev/zero``, is not read whole)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            header = {cell.strip() for cell in handle.readline(HEADER_BYTES).split(",")}
    except OSError as exc:
        raise InputError(f"cannot read {validate.quote(path)} ({exc.strerror})") from None
    if header & {"force_N", "displacement_m"} and "knee_angle_rad" not in header:
        return "bench"  # read_record names any bench column missing
    return "pendulum"


def run_identify(args) -> int:
    from ..identify.output import fit_json, parameter_toml
    from ..identify.records import read_record
    from . import STDOUT, claim_figures, emit_json, figure_format, json_target, report_written
    from .experiments import prior_parameters

    out = validate.output_file("--out", args.out)
    plot = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    kind = _kind(args.record)
    if plot is not None:
        from ..identify.figures import BENCH_FIGURE_FILES, FIGURE_FILES

        claim_figures(plot, BENCH_FIGURE_FILES if kind == "bench" else FIGURE_FILES, fmt)
    record = read_record(args.record, kind)
    prior = prior_parameters(args.params, args.height, args.mass)
    fit: PendulumFit | BenchFit
    if kind == "bench":
        from ..identify.bench import fit_bench

        fit = fit_bench(record, prior, profile=args.profile)
    else:
        from ..identify.pendulum import fit_pendulum

        fit = fit_pendulum(record, prior, profile=args.profile)
    validate.finite_result("the identified parameters", [e.value for e in fit.statistics.estimates])
    from ..files import write_atomic

    write_atomic(out, parameter_toml(fit, str(args.record)))
    if plot is not None:
        from ..identify.figures import bench_figures, pendulum_figures

        try:
            plot.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--plot: cannot create {plot}: {exc.strerror}") from None
        title = f"record {validate.quote(Path(args.record).name)}"
        draw = bench_figures if kind == "bench" else pendulum_figures
        for path in draw(fit, plot, title, fmt):
            report_written(path, log)
    if json_out is not None:
        emit_json(json_out, json.dumps(fit_json(fit, str(args.record)), indent=1))
        if json_out == STDOUT:
            return 0
    w = sys.stdout.write
    stats = fit.statistics
    test, unit, solver = (
        ("damper bench test", "N", "least-squares") if kind == "bench" else ("pendulum test", "rad", "IPOPT")
    )
    w(
        f"{test} {validate.quote(args.record)}: {len(record.runs)} runs, {stats.samples} samples, "
        f"residual RMS {stats.residual_rms:.3g} {unit}, {fit.iterations} {solver} iterations, {fit.seconds:.1f} s\n"
    )
    convergence = getattr(fit, "convergence", "converged")
    if convergence != "converged":
        w(f"IPOPT: {convergence}\n")
    w(f"{'parameter':<10} {'estimate':>12} {'95 % interval':>27} {'prior':>12} unit\n")
    from ..model import layout

    units = layout.knee_parameters(2)
    for e in stats.estimates:
        w(
            f"{e.name:<10} {e.value:12.5g} [{e.low:12.5g}, {e.high:12.5g}] {fit.prior[e.name]:12.5g} "
            f"{units.entry(e.name).unit}{' (profile likelihood)' if e.interval == 'profile' else ''}\n"
        )
    refits = getattr(fit, "profile_refits", 0)
    if refits:
        profiled = [e.name for e in stats.estimates if e.interval == "profile"]
        w(
            f"profile likelihood: {refits} refits; not quadratic, the interval the profile's: "
            f"{', '.join(profiled) or 'none'}\n"
        )
    for e in fit.poorly_identifiable:
        w(f"{e.name:<10} poorly identifiable ({e.reason}): kept at its prior {fit.prior[e.name]:.5g}\n")
    big = [
        f"{stats.estimates[i].name}/{stats.estimates[j].name} {stats.correlation[i, j]:+.2f}"
        for i in range(len(stats.estimates))
        for j in range(i)
        if abs(stats.correlation[i, j]) > 0.9
    ]
    if big:
        w(f"correlations above 0.9: {', '.join(big)}\n")
    report_written(out, "stdout")
    return 0
