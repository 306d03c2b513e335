"""``prosthesis-sym sweep``: population robustness of the knee controllers, on Dask.

Draws subjects (height, body-mass index, damper within its tolerance) from a
seed, evaluates on each the nominal controllers designed for the nominal
subject, the root-locus PID (``pid``, the design that meets the
specifications on the paper's subject) and the searched PI (``pi``),
optionally a root-locus PID redesigned per subject (``--redesign``) and a
swing phase with the semi-active damper controller (``--swing``), and writes
the table, the summary and the figures (``--format png|svg|pdf``) to ``--out``.

``--params FILE`` (``-``: standard input) is a parameter file as for the other
commands (:func:`prosthesis_sym.parameters.load_parameters`). For a population
it means, table by table:

- ``[leg]``: the nominal subject, the one the nominal controllers (and the
  robust PID's first start) are designed for; it must have two segments.
  The subjects' own legs do not come from it: each is Winter-scaled from the
  subject's height and body mass, drawn from ``--height-range`` and
  ``--bmi-range`` (point masses, the paper's friction), with or without a file;
- ``[damper]``: the nominal damper, around which ``--damper-tolerance``
  draws each subject's damper (the draws are the same for every nominal
  damper: one seed, the same factors);
- ``[knee]``: the damper's mounting at the knee in the ``--swing`` check.

Without ``--params`` all three are the paper's set (the ``paper`` presets),
exactly as a file naming the paper's values would give.

``--device FILE`` (a file of one ``[device]`` table), or the ``[device]`` table of ``--params``, is the
prosthesis every subject wears (:class:`prosthesis_sym.parameters.DeviceParams`): each subject's leg is the
device's shank on its own Winter-scaled residual thigh and socket
(:func:`prosthesis_sym.parameters.device_leg`), the nominal subject is the device on the file's ``[leg]
height`` and ``body_mass`` (default the paper's subject), and the device's damper is the nominal damper;
``summary.json`` records the device under ``population.device``. Without a device every number is the one
the sweep gave before devices existed. A device given twice (``--device`` and a ``[device]`` in ``--params``)
is one line and exit status 2.

``--redesign --identify`` is the end to end with a pendulum test (:mod:`prosthesis_sym.population.identified`):
each subject wears the device (``--device``, else the ``typical`` preset, the nominal subject staying the
parameters' leg) on a hidden true leg drawn within the
residual thigh's and the device's uncertainty; its pendulum test is simulated from that leg with 1 % noise,
identified, and three per-patient designs (on the true leg itself, on the identified leg with the identified
family, on the Winter-scaled leg with the table family) are verified on the true leg. The summary states the
three fractions of true legs meeting the full specification, and the identified design's fraction of those the
true-leg design meets (:mod:`prosthesis_sym.population.identified_results`).

``--walk`` sweeps the whole gait cycle instead (:mod:`prosthesis_sym.population.walking`):
ten strides of every subject on the loaded leg with the phase-aware
semi-active knee and the passive baselines, and the semi-active knee's walk
with a sensor fault at heel strike, on the subject's damper or (``--knee rotary``)
the rotary MR knee; the fractions that walk without buckling,
within the gait targets and after the fault, the worst subjects and the
figures (:mod:`prosthesis_sym.population.walk_results`). It draws the same
subjects (``--seed``, ``--height-range``, ``--bmi-range``,
``--damper-tolerance``) and runs on the same Dask engine (``--scheduler``,
``--workers``, ``--batch-size``); it refuses, with one line and exit status 2,
the options of the step sweep it cannot honour (:data:`NOT_WITH_WALK`). ``summary.json``
records the source (``parameters.source``: ``"defaults"``, the file's path or
``"<stdin>"``) and the nominal leg, damper and knee mount. A file that does
not load (unknown key, non-physical value, unreadable), a leg of other than
two segments or a tolerance that would draw a non-physical damper around the
file's is one line and exit status 2, before any cluster starts.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time

from .. import validate
from ..errors import InputError

__all__ = ["register", "run"]

log = logging.getLogger(__name__)


_int = validate.ascii_int
_float = validate.ascii_float


def _check_subject_ranges(height_range, bmi_range) -> None:
    """Every subject the ranges can draw must be a plausible leg (:data:`prosthesis_sym.parameters.PLAUSIBLE`).

    Checked here, before a cluster starts, so that no worker meets a subject
    the parameter checks refuse.
    """
    from ..parameters import PLAUSIBLE

    height = PLAUSIBLE["height"]
    for h in height_range:
        if not height.low <= h <= height.high:
            raise InputError(f"--height-range must lie in [{height.low:g}, {height.high:g}] m, got {h:g} m")
    mass = PLAUSIBLE["body_mass"]
    lightest, heaviest = bmi_range[0] * height_range[0] ** 2, bmi_range[1] * height_range[1] ** 2
    if lightest < mass.low or heaviest > mass.high:
        raise InputError(
            f"--bmi-range {bmi_range[0]:g} {bmi_range[1]:g} with --height-range {height_range[0]:g} "
            f"{height_range[1]:g} gives body masses {lightest:.3g} to {heaviest:.3g} kg, outside the "
            f"plausible [{mass.low:g}, {mass.high:g}] kg"
        )


def register(sub) -> None:
    from ..design.walk_fitting import FITTING_WALKS
    from ..parameters import KNEE_ACTUATORS
    from ..population.evaluate import NONLINEAR_METHODS
    from ..population.sampling import DEFAULT_BMI_RANGE, DEFAULT_DAMPER_TOLERANCE, DEFAULT_HEIGHT_RANGE
    from ..simulate.knee_loop import DEFAULT_SUBSTEPS
    from . import add_device_option, add_format_option, add_json_option

    p = sub.add_parser(
        "sweep",
        help="Monte Carlo sweep over subjects and damper tolerances (Dask)",
        description="Population robustness of the knee controllers: a Monte Carlo sweep "
        "over subjects (height, body-mass index) and damper tolerances on Dask. "
        "Nominal controllers, designed for the nominal subject (the paper's, or "
        "the [leg] of --params): the root-locus PID (pid, meets the "
        "specifications on the paper's subject) and the searched PI (pi). With "
        "--params, the file's [damper] is the nominal damper the tolerance draws "
        "around and its [knee] the knee mount of --swing; every subject's leg is "
        "still Winter-scaled from its height and body mass.",
    )
    p.add_argument(
        "--params",
        metavar="FILE",
        default=None,
        help="TOML parameter file (- = standard input): [leg] the nominal subject the nominal "
        "controllers are designed for (two segments), [damper] the nominal damper the "
        "tolerance draws around, [knee] the knee mount of --swing; the subjects' legs "
        "come from --height-range and --bmi-range (default: the paper's set)",
    )
    add_device_option(p)
    p.add_argument("--subjects", type=_int, default=1000, metavar="N", help="number of subjects (default 1000)")
    p.add_argument("--seed", type=_int, default=1, help="seed of the population (default 1)")
    p.add_argument(
        "--height-range",
        type=_float,
        nargs=2,
        default=DEFAULT_HEIGHT_RANGE,
        metavar=("LOW", "HIGH"),
        help="body height [m] (default %g %g)" % DEFAULT_HEIGHT_RANGE,
    )
    p.add_argument(
        "--bmi-range",
        type=_float,
        nargs=2,
        default=DEFAULT_BMI_RANGE,
        metavar=("LOW", "HIGH"),
        help="body-mass index [kg/m^2] (default %g %g)" % DEFAULT_BMI_RANGE,
    )
    p.add_argument(
        "--damper-tolerance",
        type=_float,
        default=DEFAULT_DAMPER_TOLERANCE,
        metavar="FRAC",
        help=f"relative tolerance of each damper coefficient (default {DEFAULT_DAMPER_TOLERANCE:g} = "
        f"+-{100 * DEFAULT_DAMPER_TOLERANCE:g} %%)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="address of a running Dask scheduler (default: an embedded LocalCluster)",
    )
    p.add_argument(
        "--workers",
        type=_int,
        default=None,
        metavar="N",
        help="worker processes of the embedded cluster (default: the usable cores)",
    )
    p.add_argument(
        "--batch-size",
        type=_int,
        default=None,
        metavar="N",
        help="subjects per Dask task (default: about 8 tasks per worker, at most 20)",
    )
    p.add_argument(
        "--redesign",
        action="store_true",
        help="also design for each subject: the root-locus PID and the per-patient rule (patient)",
    )
    p.add_argument(
        "--identify",
        action="store_true",
        help="with --redesign, the end to end: give each subject a hidden true leg, simulate its pendulum test "
        "(1 %% noise), identify, design on the identified leg and family, and verify on the true leg, beside "
        "designing on the true leg itself and on the Winter-scaled leg (true_leg, identified, table_rule)",
    )
    p.add_argument(
        "--robust",
        action="store_true",
        help="also fit one robust PID on a training population (--train-seed) and sweep it (robust)",
    )
    p.add_argument(
        "--train-seed",
        type=_int,
        default=None,
        metavar="SEED",
        help="seed of the robust PID's training population (default 2; must differ from --seed)",
    )
    p.add_argument(
        "--train-subjects",
        type=_int,
        default=None,
        metavar="N",
        help="subjects of the training population (default 100, at most 400)",
    )
    p.add_argument(
        "--swing",
        action="store_true",
        help="also simulate one swing phase with the semi-active damper controller (simulate.swing)",
    )
    p.add_argument(
        "--nonlinear",
        choices=NONLINEAR_METHODS,
        default="rk4",
        help=f"integrator of the nonlinear loop: RK4 at Ts/{DEFAULT_SUBSTEPS} in one CasADi call "
        "(default) or CVODES per sample (the design report's, ~20x slower)",
    )
    p.add_argument("--no-margins", action="store_true", help="skip the gain and phase margins (faster)")
    p.add_argument(
        "--walk",
        action="store_true",
        help="instead of the step checks, walk every subject ten strides on the loaded leg (Winter-scaled) "
        "with the phase-aware semi-active knee (the generated C) and the passive 0 V and Vmax dampers, and "
        "the semi-active knee once with a sensor fault at heel strike; report per controller the fraction "
        "that walks without buckling (no fall, stance knee <= 25 deg in every stride), the fraction within "
        "the per-walk gait targets of simulate walk (stance and swing flexion peaks and their timing, knee "
        "within 5 deg of extension at heel strike, knee RMS <= 8 deg against Winter, loading <= 3 %%, vGRF "
        "peaks 0.9-1.3 BW and RMS <= 0.2 BW, stride-to-stride change <= 1 deg), the fraction still walking "
        "after the fault, the worst subjects and figures over height and body mass",
    )
    p.add_argument(
        "--knee",
        choices=KNEE_ACTUATORS,
        default=None,
        help="with --walk: the knee every subject walks on, paper (the subject's damper, drawn around the "
        "paper's) or rotary (the rotary MR knee's preset, the same brake for every subject, its controller's "
        "settings fitted to each wearer); default paper",
    )
    p.add_argument(
        "--fitting-walks",
        type=int,
        default=None,
        metavar="N",
        help="with --walk --knee rotary: each subject's fitting session tries at most N settings, the semi-active "
        "knee's settings moved from the schedule's until the walk meets every per-walk gait target; 0: the "
        f"schedule's settings alone (default {FITTING_WALKS})",
    )
    p.add_argument("--out", default="out/sweep", metavar="DIR", help="output folder (default out/sweep)")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    add_format_option(p, where="--out")
    add_json_option(p, "the summary (summary.json's content; with - it replaces the text on standard output)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    p.set_defaults(func=run)


def _training_population(args, population):
    from ..population.robust import TRAIN_SEED, TRAIN_SUBJECTS

    seed = TRAIN_SEED if args.train_seed is None else args.train_seed
    if seed == population.seed:
        raise InputError(
            f"--train-seed must differ from --seed ({seed}): the robust PID is tested on subjects it was not fitted to"
        )
    subjects = TRAIN_SUBJECTS if args.train_subjects is None else args.train_subjects
    validate.integer("--train-subjects", subjects, minimum=5, maximum=400)
    return dataclasses.replace(population, seed=seed, subjects=subjects)


def _fit_robust(ctx, train, client):
    """The robust PID on the training population, and its fractions there on the nonlinear leg too."""
    from ..population.engine import run_sweep
    from ..population.results import results_frame, summarize
    from ..population.robust import robust_pid
    from ..population.sampling import sample_population

    print(
        f"fitting the robust PID on {train.subjects} training subjects (seed {train.seed}); this takes "
        f"about {max(5, train.subjects // 3)} s",
        file=sys.stderr,
    )
    robust = robust_pid(ctx.spec, train, nominal_leg=ctx.nominal_leg)
    train_ctx = dataclasses.replace(
        ctx, controllers=(("robust", robust.design),), redesign=False, swing=False, identify=None
    )
    rows = run_sweep(sample_population(train), train_ctx, client=client).rows
    train_summary = summarize(results_frame(rows), train_ctx, train, run={})["meets_specs"]["robust"]
    return robust, train_summary


NOT_WITH_WALK = (
    ("redesign", "--redesign"),
    ("identify", "--identify"),
    ("robust", "--robust"),
    ("swing", "--swing"),
    ("no_margins", "--no-margins"),
    ("params", "--params"),
    ("device", "--device"),
    ("train_seed", "--train-seed"),
    ("train_subjects", "--train-subjects"),
)
"""Options of the step sweep that ``--walk`` refuses: they change the step checks it does not run, or (``--params``,
``--device``) the walking subjects are Winter-scaled with the paper's damper and knee mount, which a file's [leg] or
a device cannot set."""


def _check_walk_options(args) -> None:
    """``--walk`` with an option it cannot honour: InputError naming it."""
    from . import given_options

    given = given_options(args, NOT_WITH_WALK)
    if args.nonlinear != "rk4":
        given.append("--nonlinear")
    if given:
        raise InputError(
            f"--walk cannot be combined with {', '.join(given)}: those options belong to the step sweep "
            "(the walk sweep draws Winter-scaled walking subjects around the paper's damper)"
        )


def run(args) -> int:
    from ..design.walk_fitting import MAX_FITTING_WALKS
    from ..files import LOCK_FILE, FolderBusy, check_folder_free, commit_pending, folder_lock
    from ..parameters import load_parameters
    from ..population.engine import check_scheduler, check_workers
    from ..population.evaluate import nominal_context
    from ..population.results import FIGURES, SAMPLE_FILE, TABLE_FILES
    from ..population.sampling import MAX_SUBJECTS, PopulationSpec
    from ..population.walk_results import WALK_FIGURES
    from . import claim_figures, figure_format, json_target

    # Everything a user can get wrong is checked before a cluster starts: the options, the parameter file.
    if args.walk:
        _check_walk_options(args)
    elif args.knee is not None:
        raise InputError(f"--knee {args.knee} chooses the knee the walking subjects walk on: it needs --walk")
    if args.fitting_walks is not None:
        if not args.walk or (args.knee or "paper") == "paper":
            raise InputError(
                "--fitting-walks fits the rotary knee's settings to each wearer: it needs --walk --knee rotary"
            )
        validate.integer("--fitting-walks", args.fitting_walks, minimum=0, maximum=MAX_FITTING_WALKS)
    if args.workers is not None:
        check_workers(args.workers)
    if args.scheduler is not None:
        check_scheduler(args.scheduler, args.workers)
    if args.batch_size is not None:
        validate.integer("--batch-size", args.batch_size, minimum=1, maximum=MAX_SUBJECTS)
    out = validate.output_dir("--out", args.out)
    fmt = figure_format(args, not args.no_figures, why_not="and --no-figures contradict each other: drop one")
    # no --json may be one of the folder's files (a figure's name too: found only after the sweep otherwise)
    validate.claim_files("--out", out, (*TABLE_FILES, SAMPLE_FILE, LOCK_FILE))
    if not args.no_figures:
        claim_figures(out, WALK_FIGURES if args.walk else FIGURES, fmt, "--out")
    try:
        check_folder_free(out)  # before the nominal designs; the lock itself is taken once they are done
    except FolderBusy as exc:
        raise InputError(
            f"--out {validate.quote(out)}: {exc.strerror}; wait for it to finish or give another --out"
        ) from None
    json_out = json_target(args.json)
    parameters = load_parameters(args.params, device=args.device)
    if args.identify and parameters.device is None:  # a pendulum test is a test of a fitted prosthesis
        from ..parameters import device_preset

        parameters = dataclasses.replace(parameters, device=device_preset())
    population = PopulationSpec(
        subjects=args.subjects,
        seed=args.seed,
        height_range=tuple(args.height_range),
        bmi_range=tuple(args.bmi_range),
        damper_tolerance=args.damper_tolerance,
        damper=parameters.damper,
        device=parameters.device,
    )
    _check_subject_ranges(population.height_range, population.bmi_range)
    if args.walk:
        try:
            with folder_lock(out, "a sweep"):
                _walk_sweep(args, out, json_out, fmt, population)
                commit_pending()
        except FolderBusy as exc:
            raise InputError(
                f"--out {validate.quote(out)}: {exc.strerror}; wait for it to finish or give another --out"
            ) from None
        return 0
    if args.identify and not args.redesign:
        raise InputError("--identify designs for each subject on its identified leg: it needs --redesign")
    train = _training_population(args, population) if args.robust else None
    # One sweep at a time per folder, until its files have landed: two would mix their sets.
    # The nominal designs need no cluster: a leg they refuse (check_nominal first) fails here, before one starts.
    ctx = nominal_context(
        redesign=args.redesign,
        nonlinear=args.nonlinear,
        margins=not args.no_margins,
        swing=args.swing,
        parameters=parameters,
    )
    if args.identify:
        from ..population.evaluate import IdentifyOptions

        ctx = dataclasses.replace(ctx, identify=IdentifyOptions(seed=population.seed))
    try:
        with folder_lock(out, "a sweep"):
            _sweep(args, out, json_out, fmt, ctx, population, train)
            commit_pending()
    except FolderBusy as exc:
        raise InputError(
            f"--out {validate.quote(out)}: {exc.strerror}; wait for it to finish or give another --out"
        ) from None
    return 0


def _sweep(args, out, json_out, fmt, ctx, population, train) -> None:
    """The sweep itself, once everything a user can get wrong is checked (see :func:`run`)."""
    from ..population.engine import open_client, run_sweep
    from ..population.evaluate import evaluate_batch
    from ..population.results import format_summary, results_frame, summarize, summary_json, write_results, write_sample
    from ..population.sampling import sample_population
    from . import STDOUT, emit_json, progress_stream, report_written

    started = time.perf_counter()
    with open_client(args.scheduler, args.workers, scratch=out) as client:
        print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr)
        subjects = sample_population(population)
        robust = None
        if train is not None:
            robust, train_summary = _fit_robust(ctx, train, client)
            ctx = dataclasses.replace(ctx, controllers=(*ctx.controllers, ("robust", robust.design)))
        write_sample(subjects, out)
        evaluate = evaluate_batch
        if ctx.identify is not None:
            from ..population.identified import evaluate_identified_batch as evaluate
        sweep = run_sweep(
            subjects,
            ctx,
            client=client,
            batch_size=args.batch_size,
            progress=progress_stream(args.progress),
            evaluate=evaluate,
        )
    total = time.perf_counter() - started
    df = results_frame(sweep.rows)
    summary = summarize(
        df,
        ctx,
        population,
        run={
            "workers": sweep.workers,
            "batch_size": sweep.batch_size,
            "wall_time_s": sweep.wall_time_s,
            "subjects_per_s": sweep.subjects_per_s,
            "total_time_s": total,
            "scheduler": sweep.scheduler,
        },
    )
    if robust is not None:
        summary["robust"] = {
            **robust.design.as_dict(),
            "train_seed": robust.train.seed,
            "train_subjects": robust.train.subjects,
            "train_fraction_linear_full": robust.train_fraction_linear,
            "train_meets_specs": train_summary,
            "test_meets_specs": summary["meets_specs"]["robust"],
        }
    paths = write_results(df, summary, ctx, out, figures=not args.no_figures, fmt=fmt)
    if json_out is not None:
        # summary.json's text (its non-finite values made JSON-safe as in the file)
        emit_json(json_out, summary_json(summary))
    if json_out != STDOUT:
        print(format_summary(summary))
    for path in paths:
        report_written(path)


def _walk_sweep(args, out, json_out, fmt, population) -> None:
    """``--walk``: the walks of every subject on Dask, then the table, the summary and the figures."""
    from ..design.walk_fitting import FITTING_WALKS
    from ..population.engine import open_client, run_sweep
    from ..population.results import results_frame, summary_json, write_sample
    from ..population.sampling import sample_population
    from ..population.walk_results import format_walk_summary, summarize_walk, write_walk_results
    from ..population.walking import WALK_MAX_BATCH, WalkSweepContext, evaluate_walk_batch
    from . import STDOUT, emit_json, progress_stream, report_written

    knee = args.knee or "paper"
    ctx = WalkSweepContext(knee=knee, fitting_walks=FITTING_WALKS if args.fitting_walks is None else args.fitting_walks)
    started = time.perf_counter()
    with open_client(args.scheduler, args.workers, scratch=out) as client:
        print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr)
        subjects = sample_population(population)
        write_sample(subjects, out)
        workers = max(1, len(client.nthreads()))
        batch = args.batch_size or max(1, min(WALK_MAX_BATCH, -(-len(subjects) // (8 * workers))))
        sweep = run_sweep(
            subjects,
            ctx,
            client=client,
            batch_size=batch,
            progress=progress_stream(args.progress),
            evaluate=evaluate_walk_batch,
        )
    total = time.perf_counter() - started
    df = results_frame(sweep.rows)
    summary = summarize_walk(
        df,
        ctx,
        population,
        run={
            "workers": sweep.workers,
            "batch_size": sweep.batch_size,
            "wall_time_s": sweep.wall_time_s,
            "subjects_per_s": sweep.subjects_per_s,
            "total_time_s": total,
            "scheduler": sweep.scheduler,
        },
    )
    paths = write_walk_results(df, summary, ctx, out, figures=not args.no_figures, fmt=fmt)
    if json_out is not None:
        emit_json(json_out, summary_json(summary))
    if json_out != STDOUT:
        print(format_walk_summary(summary))
    for path in paths:
        report_written(path)
