#!/usr/bin/env python3
"""Digital PI knee controller by root locus, verified on the linear and the nonlinear leg (issue 5).

    python scripts/design_pi.py [--overshoot 10] [--settling-time 2] [--ts 0.1] [--params FILE]
                                [--disturbance NM] [--reference RAD] [--json FILE] [--plot DIR]
                                [--linear-only]

Prints the paper check (quantity | paper | toolkit | verdict) and every design
with its gains, controller, closed-loop poles, metrics and verdict. Bad
specifications give one line on stderr and exit status 2.
"""

from __future__ import annotations

import logging
import sys
import tomllib
from pathlib import Path

from prosthesis_sym.cli import OneLineParser, run_command
from prosthesis_sym.design import DesignSpec, build_report
from prosthesis_sym.errors import InputError
from prosthesis_sym.parameters import load_parameters

PROG = "design_pi.py"
PAPER_CLAIMS = Path(__file__).with_name("paper_claims.toml")
"""The paper's printed design numbers, shown beside the derived ones (never used to design)."""
_DEFAULTS = DesignSpec()


def build_parser() -> OneLineParser:
    p = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--overshoot", type=float, default=_DEFAULTS.overshoot_pct, metavar="PCT",
                   help="largest overshoot OV [%%] (default %(default)g)")
    p.add_argument("--settling-time", type=float, default=_DEFAULTS.settling_time_s, metavar="S",
                   help="largest settling time ts [s], 2 %% band (default %(default)g)")
    p.add_argument("--ts", type=float, default=_DEFAULTS.sample_time_s, metavar="S",
                   help="sampling period Ts [s] (default %(default)g); ts/Ts must be >= 10")
    p.add_argument("--params", type=Path, default=None, metavar="FILE", help="parameter file (TOML)")
    p.add_argument("--disturbance", type=float, default=_DEFAULTS.disturbance_Nm, metavar="NM",
                   help="step disturbance on tau2 at %g s [N m] (default %%(default)g)"
                        % _DEFAULTS.disturbance_time_s)
    p.add_argument("--reference", type=float, default=_DEFAULTS.reference_rad, metavar="RAD",
                   help="knee-angle step [rad] (default %(default)g, small enough for the nonlinear leg to "
                        "stay near the linearization; 1 = the paper's unit step)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE", help="write the report as JSON")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write the four figures (PNG) here")
    p.add_argument("--linear-only", action="store_true", help="skip the nonlinear leg")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    return p


def run(args) -> int:
    spec = DesignSpec(overshoot_pct=args.overshoot, settling_time_s=args.settling_time,
                      sample_time_s=args.ts, disturbance_Nm=args.disturbance, reference_rad=args.reference)
    from prosthesis_sym.runtime.functions import GeneratedFilesMissing
    from prosthesis_sym.runtime.leg import LegStepper, linear_model

    params = load_parameters(args.params)
    leg = params.leg
    try:
        model = linear_model(leg, inputs="knee")
        stepper = None if args.linear_only else LegStepper(leg, spec.sample_time_s)
    except GeneratedFilesMissing as exc:
        raise InputError(str(exc)) from None
    claims = tomllib.loads(PAPER_CLAIMS.read_text())
    report = build_report(model, spec, stepper, model_source=f"runtime.leg.linear_model({leg.name})",
                          paper_claims=claims)
    print(report.format_text())
    if args.json is not None:
        report.write_json(args.json)
    if args.plot is not None:
        for path in report.write_figures(args.plot):
            print(f"wrote {path}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    return run_command(PROG, lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
