#!/usr/bin/env python3
"""Digital PI knee controller by root locus, verified on the linear and the nonlinear leg.

    python scripts/design_pi.py [--overshoot 10] [--settling-time 2] [--ts 0.1] [--params FILE|-]
                                [--disturbance NM] [--reference RAD] [--json [FILE|-]] [--plot DIR]
                                [--format png|svg|pdf] [--linear-only] [-v] [--version]

Prints the paper check (quantity | paper | toolkit | verdict) and every design
with its gains, controller, closed-loop poles, metrics and verdict. The paper
check is printed for the paper's subject and specifications only (the
default run; :func:`prosthesis_sym.design.report.paper_subject_differences`
recognizes them by value): for another leg (``--params``) or other
``--overshoot``, ``--settling-time`` or ``--ts`` one line says why it is not
shown. ``--plot DIR`` writes rootlocus, step, disturbance, bode and nyquist
in the ``--format`` (png by default, svg or pdf). The options
follow the sub-commands' conventions (``prosthesis-sym design``): ``--json FILE``
writes the report as JSON, ``--json -`` (or a bare ``--json``) prints the JSON
instead of the text; ``--params -`` reads the parameters from standard input. Bad
specifications and output paths give one line on stderr and exit status 2,
before anything is computed; a missing or invalid ``generated/`` and a result
that came out non-finite give one line and exit status 1.

The work is bounded: every simulation runs ``horizon / Ts`` samples (the
nonlinear leg about 1 ms each), so every specification value has its range
(:data:`prosthesis_sym.design.specs.SPEC_BOUNDS`: settling time at most 20 s,
Ts from 1 ms to 1 s, the knee-angle step within 90 degrees, the disturbance
within 100 N m, ...) and a simulation at most
:data:`~prosthesis_sym.design.specs.MAX_SAMPLES` samples, which keeps a run
under about half a minute. SIGINT and SIGTERM end it with one line and exit
status 130 and 143, leaving no file (:mod:`prosthesis_sym.cli.process`).
"""

from __future__ import annotations

import json
import logging
import re
import sys
from pathlib import Path

from prosthesis_sym import __version__, validate
from prosthesis_sym.cli import (
    STDOUT,
    OneLineParser,
    add_format_option,
    add_json_option,
    claim_figures,
    emit_json,
    figure_format,
    json_target,
    one_linear_algebra_thread,
    report_written,
    run_command,
)
from prosthesis_sym.cli.spec_options import add_spec_options, spec_from_args
from prosthesis_sym.design.plots import DESIGN_FIGURE_FILES
from prosthesis_sym.errors import InputError, ResultError
from prosthesis_sym.parameters import load_parameters

PROG = "design_pi.py"
PAPER_CLAIMS = Path(__file__).with_name("paper_claims.toml")
"""The paper's printed design numbers, shown beside the derived ones (never used to design)."""

# A number printed as "nan" or "inf" (not inside a word such as "info").
_NON_FINITE_WORD = re.compile(r"(?<![A-Za-z])[-+]?(?:nan|inf)(?![A-Za-z])", re.IGNORECASE)


def _paper_claims() -> dict:
    """The paper's printed numbers (:data:`PAPER_CLAIMS`), read by the toolkit's one TOML reader."""
    try:
        return validate.toml_document(PAPER_CLAIMS.read_bytes(), str(PAPER_CLAIMS))
    except (OSError, InputError) as exc:  # a shipped file: broken install, not bad input
        raise ResultError(f"cannot read the paper's claims: {exc}") from None


def build_parser() -> OneLineParser:
    p = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    add_spec_options(p)
    p.add_argument("--params", default=None, metavar="FILE", help="parameter file (TOML; - reads standard input)")
    add_json_option(p, "the report (with - it replaces the text on standard output)")
    p.add_argument(
        "--plot",
        default=None,
        metavar="DIR",
        help="write the figures here (rootlocus, step, disturbance, bode, nyquist)",
    )
    add_format_option(p)
    p.add_argument("--linear-only", action="store_true", help="skip the nonlinear leg")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    p.add_argument("--version", action="version", version=f"%(prog)s (prosthesis-sym {__version__})")
    return p


def _check_finite_report(report, text: str) -> str:
    """The report's JSON text, after checking that neither it nor ``text`` carries a non-finite number."""
    for r in report.designs:
        d = r.design
        validate.finite_result(f"the gains of {d.name}", [d.Kp, d.Ki])
        validate.finite_result(f"the closed-loop poles of {d.name}", [[p.real, p.imag] for p in r.poles])
    match = _NON_FINITE_WORD.search(text)
    if match:
        line = text[: match.start()].count("\n") + 1
        raise ResultError(
            f"the report came out with a non-finite number ({match.group(0)!r}, line {line}): "
            "the loop overflowed for these inputs"
        )
    try:
        return json.dumps(report.to_json_dict(), indent=2, allow_nan=False) + "\n"
    except ValueError:
        raise ResultError("the report has a non-finite number that JSON cannot hold") from None


def run(args) -> int:
    from prosthesis_sym.design import build_report
    from prosthesis_sym.simulate.leg import LegStepper, linear_model

    # Everything a user can get wrong is checked before anything is computed or written.
    spec = spec_from_args(args)  # every value in its range, at most MAX_SAMPLES samples per simulation
    json_out = json_target(args.json)
    plot_dir = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    fmt = figure_format(args, plot_dir is not None)
    claim_figures(plot_dir, DESIGN_FIGURE_FILES, fmt)
    params = load_parameters(args.params)
    leg = params.leg
    # A missing or invalid generated/ propagates: one line and exit status 1 (run_command).
    model = linear_model(leg, inputs="knee")
    validate.finite_result("the linear model (A, B)", [*model.A.ravel(), *model.B.ravel()])
    stepper = None if args.linear_only else LegStepper(leg, spec.sample_time_s)
    claims = _paper_claims()
    report = build_report(
        model, spec, stepper, model_source=f"simulate.leg.linear_model({leg.name})", paper_claims=claims, leg=leg
    )
    text = report.format_text()
    json_text = _check_finite_report(report, text)
    if json_out != STDOUT:
        print(text)
    if json_out is not None:
        emit_json(json_out, json_text)
    if plot_dir is not None:
        for path in report.write_figures(plot_dir, fmt):
            report_written(path)
    return 0


def main(argv=None) -> int:
    from prosthesis_sym.cli.process import run_program

    one_linear_algebra_thread()

    def parse():
        args = build_parser().parse_args(argv)
        logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
        return args

    return run_program(PROG, parse, lambda args: run_command(PROG, lambda: run(args)))


if __name__ == "__main__":
    sys.exit(main())
