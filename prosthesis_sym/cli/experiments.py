"""``prosthesis-sym simulate pendulum`` and ``simulate bench``: synthetic records of the two identification tests.

A record is a CSV file of :mod:`prosthesis_sym.identify.records` written from a known device (the truth
an identification is tested against), with Gaussian noise of ``--noise`` times each measured signal's
range from the seeded generator ``--seed``.
"""

from __future__ import annotations

import math
import sys

from .. import validate
from ..errors import InputError
from . import report_written

__all__ = ["add_parsers", "run_pendulum", "run_bench", "prior_parameters", "DEFAULT_NOISE"]

DEFAULT_NOISE = 0.01
"""Default noise: 1 % of the signal's range (the issue's target level)."""


def _common(parser, what: str) -> None:
    parser.add_argument("--csv", metavar="FILE", required=True, help=f"write the {what} record to FILE (CSV)")
    parser.add_argument("--params", metavar="FILE", help="TOML parameter file of the true device")
    parser.add_argument(
        "--voltages", metavar="V,V,...", default=None, help="comma-separated constant coil voltages [V], one run each"
    )
    parser.add_argument(
        "--noise",
        type=validate.ascii_real,
        default=DEFAULT_NOISE,
        metavar="FRAC",
        help=f"noise standard deviation as a fraction of the signal's range, in [0, 1] (default {DEFAULT_NOISE})",
    )
    parser.add_argument(
        "--seed", type=validate.ascii_int, default=0, metavar="N", help="seed of the noise, 0 to 10^18 - 1 (default 0)"
    )


def add_parsers(what) -> None:
    """Register ``pendulum`` and ``bench`` under ``simulate``."""
    from ..simulate.damper import DEFAULT_AMPLITUDE, DEFAULT_FREQUENCY
    from ..simulate.pendulum import DEFAULT_DURATION, DEFAULT_SAMPLE_TIME

    pendulum = what.add_parser(
        "pendulum",
        help="synthetic pendulum-test record: the socket held, the shank released, constant coil voltages",
        description="The pendulum test of the fitted prosthesis (the thigh held, the shank released at rest "
        "from a knee flexion, the damper at a constant voltage per release), simulated with the generated "
        "knee_mr_ode and written as a CSV record with noise.",
    )
    _common(pendulum, "pendulum")
    pendulum.add_argument(
        "--height", type=validate.ascii_real, default=None, metavar="M", help="subject height [m] (default 1.77)"
    )
    pendulum.add_argument(
        "--mass", type=validate.ascii_real, default=None, metavar="KG", help="subject body mass [kg] (default 80)"
    )
    pendulum.add_argument(
        "--angle",
        type=validate.ascii_real,
        default=0.0,
        metavar="DEG",
        help="knee flexion at release [deg] (default 0)",
    )
    pendulum.add_argument(
        "--thigh-angle",
        type=validate.ascii_real,
        default=90.0,
        metavar="DEG",
        help="where the socket holds the thigh, from the downward vertical [deg] (default 90: horizontal)",
    )
    pendulum.add_argument(
        "--duration",
        type=validate.ascii_real,
        default=DEFAULT_DURATION,
        metavar="S",
        help=f"recorded time per release [s] (default {DEFAULT_DURATION:g})",
    )
    pendulum.add_argument(
        "--dt",
        type=validate.ascii_real,
        default=DEFAULT_SAMPLE_TIME,
        metavar="S",
        help=f"sample period [s] (default {DEFAULT_SAMPLE_TIME:g})",
    )
    pendulum.set_defaults(func=run_pendulum)

    bench = what.add_parser(
        "bench",
        help="synthetic damper bench-test record: force under a sinusoidal displacement at constant voltages",
        description="The damper on a bench: x(t) = X sin(2 pi f t) at constant voltages (the paper's "
        "1.5 cm, 2.5 Hz), the steady-state cycle of each written as a CSV record with noise on the force.",
    )
    _common(bench, "bench")
    bench.add_argument(
        "--amplitude",
        type=validate.ascii_real,
        default=DEFAULT_AMPLITUDE,
        metavar="X",
        help=f"piston amplitude [m] (default {DEFAULT_AMPLITUDE})",
    )
    bench.add_argument(
        "--frequency",
        type=validate.ascii_real,
        default=DEFAULT_FREQUENCY,
        metavar="F",
        help=f"drive frequency [Hz] (default {DEFAULT_FREQUENCY})",
    )
    bench.set_defaults(func=run_bench)


def prior_parameters(params: str | None, height: float | None, mass: float | None):
    """The device of a pendulum test: ``--params``, else the paper's damper on a Winter-scaled shank.

    The shank of ``--height`` [m] and ``--mass`` [kg] (default the paper's subject) has Winter's inertia
    about its CoM: a real shank is not a point mass, and the pendulum test measures it.
    """
    import dataclasses

    from ..parameters import PAPER_BODY_MASS, PAPER_HEIGHT, load_parameters, plausible, scaled_leg

    if params is not None and (height is not None or mass is not None):
        raise InputError("--height and --mass scale the leg; --params gives it: use one or the other")
    loaded = load_parameters(params)
    if params is not None:
        return loaded
    height = plausible("height", "--height", PAPER_HEIGHT if height is None else height)
    mass = plausible("body_mass", "--mass", PAPER_BODY_MASS if mass is None else mass)
    return dataclasses.replace(loaded, leg=scaled_leg(height, mass, 2, with_inertia=True))


def _seed(value: int) -> int:
    return validate.integer("--seed", value, minimum=0, maximum=10**18 - 1)


def _write(path, record) -> None:
    from ..files import write_atomic
    from ..identify.records import record_csv

    write_atomic(path, record_csv(record))


def run_pendulum(args) -> int:
    from ..identify.records import pendulum_record, with_noise
    from ..simulate.pendulum import DEFAULT_VOLTAGES, pendulum_runs
    from .damper import parse_voltages

    csv_path = validate.output_file("--csv", args.csv)
    noise = validate.in_range("--noise", args.noise, 0.0, 1.0)
    seed = _seed(args.seed)
    voltages = DEFAULT_VOLTAGES if args.voltages is None else parse_voltages(args.voltages)
    params = prior_parameters(args.params, args.height, args.mass)
    runs = pendulum_runs(
        params,
        voltages,
        thigh_angle=math.radians(validate.in_range("--thigh-angle", args.thigh_angle, -180.0, 180.0, unit="deg")),
        release_flexion=math.radians(validate.in_range("--angle", args.angle, -90.0, 180.0, unit="deg")),
        duration=validate.positive("--duration", args.duration),
        sample_time=validate.positive("--dt", args.dt),
    )
    record = with_noise(pendulum_record(runs), noise, seed, ["knee_angle_rad"])
    _write(csv_path, record)
    sys.stdout.write(
        f"pendulum test of leg {params.leg.name!r} and damper {params.damper.name!r}: {len(runs)} releases "
        f"at {', '.join(f'{v:g}' for v in voltages)} V, {record.samples} samples, noise {noise:g} of the range "
        f"(seed {seed})\n"
    )
    report_written(csv_path)
    for r in runs:
        sys.stdout.write(
            f"  {r.voltage:5.2f} V: knee flexion {math.degrees(r.knee_angle[0]):6.1f} -> "
            f"{math.degrees(r.knee_angle[-1]):6.1f} deg, peak {math.degrees(r.knee_angle.max()):6.1f} deg\n"
        )
    return 0


def run_bench(args) -> int:
    from ..identify.records import bench_record, with_noise
    from ..parameters import load_parameters
    from ..simulate.damper import DEFAULT_VOLTAGES, check_drive, hysteresis_loops
    from .damper import parse_voltages

    csv_path = validate.output_file("--csv", args.csv)
    noise = validate.in_range("--noise", args.noise, 0.0, 1.0)
    seed = _seed(args.seed)
    amplitude, frequency = check_drive(args.amplitude, args.frequency, names=("--amplitude", "--frequency"))
    voltages = DEFAULT_VOLTAGES if args.voltages is None else parse_voltages(args.voltages)
    damper = load_parameters(args.params).damper
    cycles = hysteresis_loops(damper, voltages, amplitude, frequency)
    for c in cycles:
        validate.finite_result(f"the damper force at {c.voltage:g} V", c.force)
    record = with_noise(bench_record(cycles), noise, seed, ["force_N"])
    _write(csv_path, record)
    sys.stdout.write(
        f"bench test of damper {damper.name!r}: {amplitude:g} m at {frequency:g} Hz, {len(cycles)} voltages, "
        f"{record.samples} samples, noise {noise:g} of the force range (seed {seed})\n"
    )
    report_written(csv_path)
    return 0
