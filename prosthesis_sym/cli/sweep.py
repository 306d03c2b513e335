"""``prosthesis-sym sweep``: population robustness of the knee controllers, on Dask.

Draws subjects (height, body-mass index, damper within its tolerance) from a
seed, evaluates on each the nominal controllers designed for the paper's
subject, the root-locus PID (``pid``, the design that meets the
specifications) and the searched PI (``pi``), optionally a root-locus PID
redesigned per subject (``--redesign``) and a swing phase with the
semi-active damper controller (``--swing``), and writes the table, the
summary and the figures to ``--out``.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from pathlib import Path

from .. import validate
from ..errors import InputError

__all__ = ["register", "run"]

log = logging.getLogger(__name__)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def register(sub) -> None:
    from ..population.evaluate import DEFAULT_SUBSTEPS, NONLINEAR_METHODS
    from ..population.sampling import DEFAULT_BMI_RANGE, DEFAULT_DAMPER_TOLERANCE, DEFAULT_HEIGHT_RANGE

    p = sub.add_parser("sweep", help="Monte Carlo sweep over subjects and damper tolerances (Dask)",
                       description="Population robustness of the knee controllers: a Monte Carlo sweep "
                                   "over subjects (height, body-mass index) and damper tolerances on Dask. "
                                   "Nominal controllers, designed for the paper's subject: the root-locus "
                                   "PID (pid, meets the specifications) and the searched PI (pi).")
    p.add_argument("--subjects", type=_int, default=1000, metavar="N", help="number of subjects (default 1000)")
    p.add_argument("--seed", type=_int, default=1, help="seed of the population (default 1)")
    p.add_argument("--height-range", type=_float, nargs=2, default=DEFAULT_HEIGHT_RANGE, metavar=("LOW", "HIGH"),
                   help="body height [m] (default %g %g)" % DEFAULT_HEIGHT_RANGE)
    p.add_argument("--bmi-range", type=_float, nargs=2, default=DEFAULT_BMI_RANGE, metavar=("LOW", "HIGH"),
                   help="body-mass index [kg/m^2] (default %g %g)" % DEFAULT_BMI_RANGE)
    p.add_argument("--damper-tolerance", type=_float, default=DEFAULT_DAMPER_TOLERANCE, metavar="FRAC",
                   help=f"relative tolerance of each damper coefficient (default {DEFAULT_DAMPER_TOLERANCE:g} = "
                        f"+-{100 * DEFAULT_DAMPER_TOLERANCE:g} %%)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="address of a running Dask scheduler (default: an embedded LocalCluster)")
    p.add_argument("--workers", type=_int, default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: the usable cores)")
    p.add_argument("--batch-size", type=_int, default=None, metavar="N",
                   help="subjects per Dask task (default: about 8 tasks per worker, at most 20)")
    p.add_argument("--redesign", action="store_true", help="also redesign the root-locus PID for each subject")
    p.add_argument("--swing", action="store_true",
                   help="also simulate one swing phase with the semi-active damper controller (runtime.gait)")
    p.add_argument("--nonlinear", choices=NONLINEAR_METHODS, default="rk4",
                   help=f"integrator of the nonlinear loop: RK4 at Ts/{DEFAULT_SUBSTEPS} in one CasADi call "
                        "(default) or CVODES per sample (the design report's, ~20x slower)")
    p.add_argument("--no-margins", action="store_true", help="skip the gain and phase margins (faster)")
    p.add_argument("--out", type=Path, default=Path("out/sweep"), metavar="DIR",
                   help="output folder (default out/sweep)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the PNGs")
    p.add_argument("--progress", action="store_true", help="show the progress line even when stderr is not a terminal")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..population.engine import check_workers, open_client, progress_stream, run_sweep
    from ..population.evaluate import nominal_context
    from ..population.results import format_summary, results_frame, summarize, write_results, write_sample
    from ..population.sampling import PopulationSpec, sample_population

    # Everything a user can get wrong is checked before a cluster starts.
    population = PopulationSpec(subjects=args.subjects, seed=args.seed, height_range=tuple(args.height_range),
                                bmi_range=tuple(args.bmi_range), damper_tolerance=args.damper_tolerance)
    if args.workers is not None:
        check_workers(args.workers)
    if args.batch_size is not None:
        validate.integer("--batch-size", args.batch_size, minimum=1)
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} exists and is not a folder")
    started = time.perf_counter()
    with open_client(args.scheduler, args.workers) as client:
        subjects = sample_population(population)
        ctx = nominal_context(redesign=args.redesign, nonlinear=args.nonlinear, margins=not args.no_margins,
                              swing=args.swing)
        write_sample(subjects, args.out)
        sweep = run_sweep(subjects, ctx, client=client, batch_size=args.batch_size,
                          progress=progress_stream(args.progress))
    total = time.perf_counter() - started
    df = results_frame(sweep.rows)
    summary = summarize(df, ctx, population, run={
        "workers": sweep.workers, "batch_size": sweep.batch_size, "wall_time_s": sweep.wall_time_s,
        "subjects_per_s": sweep.subjects_per_s, "total_time_s": total, "scheduler": sweep.scheduler})
    paths = write_results(df, summary, ctx, args.out, figures=not args.no_figures)
    print(format_summary(summary))
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)
    return 0
