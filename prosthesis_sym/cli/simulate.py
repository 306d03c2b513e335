"""``prosthesis-sym simulate leg``: the free response of the paper's Figures 2 and 3.

``--params FILE`` and ``--device FILE`` give the leg (the paper's by default; with a device, its shank on the
residual thigh of the file's ``[leg] height`` and ``body_mass``, :func:`prosthesis_sym.parameters.device_leg`).

``prosthesis-sym simulate gait``: swing-phase knee control with the MR damper (:mod:`.gait`).

``prosthesis-sym simulate walk``: whole gait cycles of the loaded leg (:mod:`.walk`).

``prosthesis-sym simulate pendulum`` and ``simulate bench``: synthetic records of the identification tests
(:mod:`.experiments`).
"""

from __future__ import annotations

import json
import math

from .. import validate
from ..errors import InputError

__all__ = ["register", "MAX_DURATION", "MIN_DT", "MAX_SAMPLES", "MAX_ANGLE"]

MAX_DURATION = 120.0
"""Longest simulated time of ``simulate leg`` [s]: the free response has died out long before (~10 s);
120 s takes a few seconds with either integrator."""
MIN_DT = 1e-4
"""Smallest output step [s] (a tenth of the RK4 step)."""
MAX_SAMPLES = 200_000
"""Most output samples (duration / dt): beyond, the JSON alone is hundreds of MB."""
MAX_ANGLE = math.pi
"""Largest initial |theta| [rad]."""
_SETTLED_AFTER = 0.5
"""The text report's "max |theta1| after" time [s]: past the first swing of the free response."""


def register(sub) -> None:
    from ..simulate.leg_figures import FIGURE_FILES
    from . import add_device_option, add_format_option, add_json_option

    sim = sub.add_parser("simulate", help="simulate the leg (free response) or the swing phase of gait")
    what = sim.add_subparsers(dest="what", required=True, parser_class=type(sim))
    leg = what.add_parser("leg", help="free response from an initial angle (paper, Figures 2 and 3)")
    leg.add_argument(
        "--theta1", type=validate.ascii_float, default=0.349, help="initial thigh angle [rad] (default 0.349)"
    )
    leg.add_argument("--theta2", type=validate.ascii_float, default=0.0, help="initial shank angle [rad] (default 0)")
    leg.add_argument("--duration", type=validate.ascii_float, default=10.0, help="simulated time [s] (default 10)")
    leg.add_argument("--dt", type=validate.ascii_float, default=0.01, help="output sample step [s] (default 0.01)")
    leg.add_argument(
        "--integrator",
        choices=("cvodes", "rk4"),
        default="cvodes",
        help="CasADi CVODES (rtol 1e-10) or the generated fixed-step RK4 (1 ms)",
    )
    leg.add_argument("--params", metavar="FILE", help="TOML parameter file")
    add_device_option(leg)
    add_json_option(leg, "the time series")
    leg.add_argument("--plot", metavar="DIR", help=f"write {' and '.join(FIGURE_FILES)} to DIR")
    add_format_option(leg)
    leg.set_defaults(func=run_leg)
    from .experiments import add_parsers as add_experiments
    from .gait import add_parser
    from .walk import add_parser as add_walk

    add_parser(what)
    add_walk(what)
    add_experiments(what)


def run_leg(args) -> int:
    from ..parameters import load_parameters
    from ..simulate.leg import simulate_free, simulate_rk4
    from . import STDOUT, claim_figures, emit_json, figure_format, json_target

    # Everything a user can get wrong is checked before the parameters are even loaded.
    for option, value in (("--theta1", args.theta1), ("--theta2", args.theta2)):
        validate.in_range(option, value, -MAX_ANGLE, MAX_ANGLE, unit="rad")
    validate.positive("--duration", args.duration)
    validate.in_range("--duration", args.duration, 0.0, MAX_DURATION, unit="s")
    if not 0 < args.dt <= args.duration:
        raise InputError(f"--dt must be in (0, duration], got {args.dt}")
    validate.in_range("--dt", args.dt, MIN_DT, args.duration, unit="s")
    if args.duration / args.dt > MAX_SAMPLES * (1 + 1e-9):  # 120 s / 0.6 ms is 200000 samples, not 200000.0000003
        raise InputError(
            f"--duration / --dt gives {args.duration / args.dt:.0f} samples, more than "
            f"{MAX_SAMPLES}: raise --dt or shorten --duration"
        )
    plot = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    if plot is not None:
        from ..simulate.leg_figures import FIGURE_FILES

        claim_figures(plot, FIGURE_FILES, fmt)
    leg = load_parameters(args.params, device=args.device).leg
    x0 = [args.theta1, 0.0, args.theta2, 0.0]
    if args.integrator == "cvodes":
        result = simulate_free(leg, x0, args.duration, args.dt)
    else:
        result = simulate_rk4(leg, x0, args.duration, 1e-3)
        stride = max(1, int(round(args.dt / 1e-3)))
        from ..simulate.leg import FreeResponse

        result = FreeResponse(
            result.time[::stride], result.state[::stride], result.kinetic[::stride], result.potential[::stride]
        )
    validate.finite_result("the simulated leg state", result.state)
    validate.finite_result("the leg's energy", [result.kinetic, result.potential])
    if plot is not None:
        from ..simulate.leg_figures import leg_figures

        leg_figures(result, plot, leg.name, args.integrator, fmt)
    if json_out is not None:
        emit_json(
            json_out,
            json.dumps(
                {
                    "parameters": leg.name,
                    "integrator": args.integrator,
                    "time": result.time.tolist(),
                    "theta1": result.theta1.tolist(),
                    "theta2": result.theta2.tolist(),
                    "omega1": result.state[:, 1].tolist(),
                    "omega2": result.state[:, 3].tolist(),
                    "kinetic_energy": result.kinetic.tolist(),
                    "potential_energy": result.potential.tolist(),
                }
            ),
        )
    if json_out != STDOUT:
        e0 = result.kinetic[0] + result.potential[0]
        e1 = result.kinetic[-1] + result.potential[-1]
        print(f"free response of the leg ({leg.name}), {args.integrator}, {result.time[-1]:g} s")
        late = result.theta1[result.time >= _SETTLED_AFTER]
        after = (
            f"max |theta1| after {_SETTLED_AFTER:g} s {abs(late).max():.4f} rad"
            if late.size
            else f"(shorter than {_SETTLED_AFTER:g} s)"
        )
        print(f"  theta1: {result.theta1[0]:+.4f} -> {result.theta1[-1]:+.6f} rad, {after}")
        print(
            f"  theta2: {result.theta2[0]:+.4f} -> {result.theta2[-1]:+.6f} rad, "
            f"peak |theta2| {abs(result.theta2).max():.4f} rad"
        )
        print(f"  T + V: {e0:.4f} -> {e1:.4f} J (dissipated by friction: {e0 - e1:.4f} J)")
    return 0
