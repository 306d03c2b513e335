"""``prosthesis-sym simulate walk``: whole gait cycles of the loaded leg, the knee's controllers compared."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .. import validate
from ..errors import InputError
from ..formatting import table_cell

__all__ = ["add_parser", "run_walk", "format_table", "format_fault_table", "CHOICES"]


CHOICES = ("semi-active", "constant", "passive-0", "passive-max", "torque", "all")
_ORDER = CHOICES[:-1]


def add_parser(what) -> None:
    """Register ``walk`` under ``simulate``."""
    from ..parameters import KNEE_ACTUATORS, PAPER_BODY_MASS, PAPER_HEIGHT
    from ..simulate.walk.faults import FAULT_POINTS
    from ..simulate.walk.figures import FIGURE_FILES
    from ..simulate.walk.simulation import (
        BUCKLE_DEG,
        FIRST_STEADY_STRIDE,
        HIP_STIFFNESS,
        MAX_STRIDES,
        SAFE_STANCE_KNEE,
        WEAK_HIP_STIFFNESS,
    )
    from . import add_format_option, add_json_option
    from .walk_target import add_target_option

    walk = what.add_parser(
        "walk",
        help="whole gait cycles: the loaded leg on the ground, the MR knee's controllers compared",
        description="Strides of the loaded leg (body, thigh, shank, foot on a compliant ground) from one heel "
        "strike, with no reset between them: the wearer's hip drives the thigh, the other leg and a "
        "soft support carry the body, the knee is the MR damper under a controller (or an ideal "
        "torque actuator). Compared with Winter's normal-gait ensemble.",
    )
    walk.add_argument(
        "--controller",
        choices=CHOICES,
        default=None,
        help="which controller (default: all; semi-active with --controller-target)",
    )
    walk.add_argument(
        "--strides",
        type=int,
        default=10,
        metavar="N",
        help=f"strides after the first heel strike, 1 to {MAX_STRIDES} (default 10)",
    )
    walk.add_argument(
        "--cadence",
        type=float,
        default=1.0,
        metavar="F",
        help="the wearer's cadence as a fraction of Winter's (default 1)",
    )
    walk.add_argument(
        "--height",
        type=float,
        default=None,
        metavar="M",
        help=f"body height [m]: the leg scaled with Winter's table (default {PAPER_HEIGHT:g})",
    )
    walk.add_argument(
        "--mass", type=float, default=None, metavar="KG", help=f"body mass [kg] (default {PAPER_BODY_MASS:g})"
    )
    walk.add_argument(
        "--hip-stiffness",
        type=float,
        default=HIP_STIFFNESS,
        metavar="K",
        help=f"the wearer's hip stiffness [N m/rad] (default {HIP_STIFFNESS:g}; 300 is a weak hip)",
    )
    walk.add_argument(
        "--params",
        metavar="FILE",
        help="TOML parameter file ([damper], [knee], [walk], [controller] safe_voltage; - reads standard input)",
    )
    walk.add_argument(
        "--knee",
        choices=KNEE_ACTUATORS,
        default=None,
        help="the knee that walks: paper (the paper's linear MR damper) or rotary (the multi-plate MR brake "
        "preset); default: the --params file's [knee] actuator, else paper",
    )
    walk.add_argument(
        "--fault-at",
        type=float,
        default=None,
        metavar="PCT",
        help="inject a sensor fault (the knee encoder reads NaN from then on) at PCT %% of stride 4, "
        "0 to 100 (0: its heel strike)",
    )
    walk.add_argument(
        "--faults",
        action="store_true",
        help="instead of the controllers' table, print the fault table of the semi-active knee: a fault at "
        f"{', '.join(f'{name} ({pct:g} %%)' if not name.endswith('%') else name + '%' for name, pct in FAULT_POINTS.items())} "
        f"of stride {FIRST_STEADY_STRIDE + 1}, in three failure modes (safe state: the controller detects the "
        "fault, latches it and holds its safe voltage, [controller] safe_voltage of --params or the knee's "
        "default; loss of power: 0 V from the fault on, the coil's current decaying with its L/R; Vmax held: "
        "a C-Leg-like high-resistance safe state), at the "
        f"--hip-stiffness hip and the weak hip ({WEAK_HIP_STIFFNESS:g} N m/rad): the knee's peak flexion under "
        f"the weight after the fault and whether it holds (<= {SAFE_STANCE_KNEE:g} deg), flexes, buckles "
        f"(> {BUCKLE_DEG:g} deg) or falls; --strides does not apply",
    )
    walk.add_argument(
        "--fitting-walks",
        type=int,
        default=None,
        metavar="N",
        help="the rotary knee only: first a fitting session on this wearer (at most N settings tried on the walk "
        "asked for, its cadence, hip and strides; seed 0), then every semi-active walk, --targets' too, on the "
        "settings it kept; 0: the schedule's settings, as without it",
    )
    walk.add_argument(
        "--write-settings",
        metavar="FILE",
        default=None,
        help="the rotary knee only: write the semi-active knee's settings (the fitting session's, else the "
        "schedule's or --params') as a parameter file's [controller] table, which --params FILE reads back",
    )
    walk.add_argument(
        "--targets",
        action="store_true",
        help="also run the target scenarios (a weak hip, 85 %% and 115 %% cadence) and print the table of targets",
    )
    add_target_option(walk)
    add_json_option(walk, "the metrics and time series")
    walk.add_argument("--plot", metavar="DIR", help=f"write {', '.join(FIGURE_FILES)} into DIR")
    add_format_option(walk)
    walk.set_defaults(func=run_walk)


def format_table(metrics) -> list[str]:
    """The comparison table as text lines: one row per controller (the limit cycle's metrics)."""
    from ..simulate.walk.simulation import CONTROLLER_NAMES

    head = (
        f"{'controller':<26} {'stance pk':>12} {'swing pk':>12} {'at HS':>6} {'RMS':>5} {'load':>5} "
        f"{'vGRF peaks':>10} {'vGRF':>5} {'stride':>6} {'passive':>7} {'hip tau':>9} {'support x/y':>11}"
    )
    units = (
        f"{'':<26} {'[deg @ %]':>12} {'[deg @ %]':>12} {'[deg]':>6} {'[deg]':>5} {'[%]':>5} "
        f"{'[BW]':>10} {'RMS':>5} {'[s]':>6} {'':>7} {'RMS/pk':>9} {'RMS [BW]':>11}"
    )
    lines = [head, units]
    for m in metrics:
        if m.strides == 0:
            lines.append(f"{CONTROLLER_NAMES[m.controller]:<26} fell before the first full stride")
            continue
        name = CONTROLLER_NAMES[m.controller] + (" (fell)" if m.fell else "")
        lines.append(
            f"{name:<26} {table_cell(m.stance_peak_deg, '5.1f')} @ {table_cell(m.stance_peak_pct, '3.0f'):>3} "
            f"{table_cell(m.swing_peak_deg, '5.1f')} @ {table_cell(m.swing_peak_pct, '3.0f'):>3} "
            f"{table_cell(m.heel_strike_knee_deg, '6.1f')} {table_cell(m.knee_rms_deg, '5.1f')} {table_cell(m.loading_pct, '5.0f')} "
            f"{table_cell(m.vgrf_peaks_bw[0], '4.2f')}, {table_cell(m.vgrf_peaks_bw[1], '4.2f')} {table_cell(m.vgrf_rms_bw, '5.2f')} "
            f"{table_cell(m.stride_time, '6.3f')} {('yes' if m.passive else 'NO'):>7} "
            f"{table_cell(m.hip_torque_rms, '4.0f')}/{table_cell(m.hip_torque_peak, '4.0f')} "
            f"{table_cell(m.support_rms_bw[0], '5.3f')}/{table_cell(m.support_rms_bw[1], '5.3f')}"
        )
    return lines


def stopped_lines(runs, metrics, strides: int) -> list[str]:
    """One line per walk that ended short of its ``strides`` strides without a fall: it stopped striding
    (:data:`~prosthesis_sym.simulate.walk.simulation.STALLED` wearer strides without a heel strike), so its row's
    metrics are over fewer strides than the header's."""
    from ..simulate.walk.simulation import CONTROLLER_NAMES, STALLED

    lines = []
    for run, m in zip(runs, metrics):
        complete = run.complete_strides
        if run.fell or complete >= strides:
            continue
        over = metric_strides(run)
        lines.append(
            f"{CONTROLLER_NAMES[m.controller]}: stopped striding after {complete} of {strides} strides (no heel "
            f"strike in the {STALLED:g} wearer strides after t = {run.heel_strikes[-1]:.3f} s); its metrics: "
            + ("none" if over == "none" else f"strides {over}")
        )
    return lines


def _subject(args):
    """``(ParameterSet, semi-active configuration or None, the rotary knee's nine settings or None)`` from
    ``--height``, ``--mass`` and ``--params`` (the settings when its ``[controller]`` sets any of them).

    The two options are checked here, where they enter (the messages name them); the parameter file's values
    where it is read.
    """
    from ..parameters import (
        PAPER_BODY_MASS,
        PAPER_HEIGHT,
        PLAUSIBLE,
        load_walking_parameters,
        walking_subject,
        with_knee,
    )
    from ..simulate.walk.simulation import controller_from_settings, rotary_settings_from

    height = (
        PAPER_HEIGHT
        if args.height is None
        else validate.in_range("--height", args.height, PLAUSIBLE["height"].low, PLAUSIBLE["height"].high, unit="m")
    )
    mass = (
        PAPER_BODY_MASS
        if args.mass is None
        else validate.in_range("--mass", args.mass, PLAUSIBLE["body_mass"].low, PLAUSIBLE["body_mass"].high, unit="kg")
    )
    knee = getattr(args, "knee", None)
    if args.params is None:
        subject = walking_subject(height, mass)
        return (with_knee(subject, knee) if knee else subject), None, None
    params, settings = load_walking_parameters(args.params, height, mass)
    params = with_knee(params, knee) if knee else params
    return params, controller_from_settings(params, settings), rotary_settings_from(params, settings)


def run_walk(args) -> int:
    from ..simulate.walk.reference import CADENCE_RANGE
    from ..simulate.walk.simulation import (
        FIRST_STEADY_STRIDE,
        Wearer,
        check_fault_at,
        check_strides,
        hip_damping,
        knee_description,
        simulate_walk,
        stance_after,
        walk_metrics,
        walking_targets,
    )
    from . import STDOUT, claim_figures, emit_json, figure_format, json_target, report_written
    from .walk_target import check_controller_target, walk_on_target

    if getattr(args, "faults", False):
        return _run_faults(args)
    target = check_controller_target(args)
    strides = check_strides(args.strides)
    validate.in_range("--cadence", args.cadence, *CADENCE_RANGE, error=InputError)
    fault_at = check_fault_at(args.fault_at) if args.fault_at is not None else None
    if fault_at is not None and strides < FIRST_STEADY_STRIDE + 2:
        raise InputError(
            f"--fault-at needs --strides {FIRST_STEADY_STRIDE + 2} or more (the fault is in stride "
            f"{FIRST_STEADY_STRIDE + 1} and the stance after it is drawn)"
        )
    wearer = Wearer(hip_stiffness=args.hip_stiffness)
    plot = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    write = validate.output_file("--write-settings", args.write_settings) if args.write_settings else None
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    if plot is not None:
        from ..simulate.walk.figures import FAULT_FIGURE, FIGURE_FILES

        claim_figures(plot, (*FIGURE_FILES, FAULT_FIGURE), fmt)
    params, config, settings = _subject(args)
    fitted, config = _fitting_session(args, params, config, settings, strides, wearer, target)
    if write is not None:  # lands with the command's other files, once it has succeeded
        _write_settings(write, params, config, fitted, settings, args)
        report_written(write, "stderr" if json_out == STDOUT else "stdout")
    controllers = _ORDER if args.controller == "all" else (args.controller,)
    device = walk_on_target(params, target, strides, args.cadence, wearer, fault_at, config) if target else None
    runs = (
        [device.run]
        if device
        else [
            simulate_walk(
                params,
                c,
                strides,
                args.cadence,
                wearer,
                config=config if c == "semi-active" else None,
                fault_at=fault_at,
            )
            for c in controllers
        ]
    )
    metrics = [walk_metrics(r) for r in runs]
    # the runs stand for the targets' nominal walks only when they are those walks: Winter's cadence, no fault, no
    # device in the loop; else the targets walk their own
    nominal = args.cadence == 1.0 and fault_at is None and device is None
    targets = (
        walking_targets(params, wearer, runs if nominal else None, metrics if nominal else None, strides, config)
        if args.targets
        else None
    )
    if plot is not None:
        from ..simulate.walk.figures import walk_figures

        walk_figures(runs, Path(plot), fmt)
    ref = runs[0].reference
    if json_out is not None:
        data = _json(params, args, wearer, runs, metrics, targets)
        if fitted is not None:
            data["fitting"] = _fitting_json(fitted, params, settings)
        if device:
            data["controller_target"] = device.as_dict()
        emit_json(json_out, json.dumps(data, allow_nan=False))
        if json_out == STDOUT:
            return _device_status(device)
    body = params.walk
    print(
        f"walking: {params.source}, body {body.body_mass:g} kg; the wearer's cadence {args.cadence:g} of Winter's "
        f"(stride {ref.stride_time:.3f} s), speed {ref.speed:.3f} m/s"
    )
    print(
        f"hip PD {wearer.hip_stiffness:g} N m/rad, {hip_damping(params, wearer):.1f} N m s/rad; support "
        f"{wearer.support_hz[0]:g} / {wearer.support_hz[1]:g} Hz (forward / up); "
        f"{knee_description(params)['text']}; "
        f"Ts = {runs[0].Ts * 1e3:g} ms; metrics over strides {_steady(runs)} of {strides}, each from heel "
        f"strike to heel strike"
    )
    if fitted is not None:
        for line in fitting_lines(fitted, params, args.fitting_walks, settings):
            print(line)
    for line in format_table(metrics):
        print(line)
    for line in stopped_lines(runs, metrics, strides):
        print(line)
    if fault_at is not None:
        print(
            f"sensor fault at {fault_at:g} % of stride {FIRST_STEADY_STRIDE + 1} (from then on the knee encoder's "
            "reading is not a number); the stance after it:"
        )
        for run in runs:
            peak, fell = stance_after(run)
            print(f"  {run.controller:<12} knee peak {peak:5.1f} deg" + (" (fell)" if fell else ""))
    if targets is not None:
        print("gait targets:")
        for line in format_targets(targets):
            print(line)
    if device:
        for line in device.lines():
            print(line)
    return _device_status(device)


FAULTS_NOT_WITH = (
    ("controller", "--controller"),
    ("fault_at", "--fault-at"),
    ("targets", "--targets"),
    ("plot", "--plot"),
    ("controller_target", "--controller-target"),
    ("fitting_walks", "--fitting-walks"),
    ("write_settings", "--write-settings"),
)
"""Options ``--faults`` refuses: the table is the semi-active knee's, at every fault point, walked in C."""


def _fitting_session(args, params, config, settings, strides: int, wearer, target=None):
    """``(FittedSettings or None, the semi-active configuration)``: with ``--fitting-walks N`` (N > 0) the rotary
    knee's fitting session (:func:`~prosthesis_sym.design.walk_fitting.fit_walk_settings`, seed 0) on the walk asked
    for, from the ``[controller]`` settings of ``--params`` when it gives them (else the schedule's and its nodes),
    and the configuration of the settings it kept (the ``[controller]`` safe voltage of ``--params`` kept, in the
    session's walks too)."""
    if getattr(args, "fitting_walks", None) is None:
        return None, config
    from ..design.walk_fitting import MAX_FITTING_WALKS, fit_walk_settings
    from ..simulate.walk.simulation import FIRST_STEADY_STRIDE, rotary_walk_config

    walks = validate.integer("--fitting-walks", args.fitting_walks, minimum=0, maximum=MAX_FITTING_WALKS)
    _needs_rotary(params, "--fitting-walks fits the rotary knee's settings to the wearer")
    if strides < FIRST_STEADY_STRIDE + 2:
        raise InputError(
            f"--fitting-walks needs --strides {FIRST_STEADY_STRIDE + 2} or more (a session reads the targets on "
            f"the strides after the {FIRST_STEADY_STRIDE}rd, at least two of them)"
        )
    if args.controller not in ("semi-active", "all") and not args.targets and target is None:
        raise InputError(
            f"--fitting-walks fits the semi-active knee's settings: --controller {args.controller} does not walk it "
            "(--controller semi-active or all, or --targets)"
        )
    if walks == 0:
        return None, config
    safe = _safe_voltage(params, config)
    fitted = fit_walk_settings(
        params, walks, seed=0, strides=strides, start=settings, cadence=args.cadence, wearer=wearer, safe_voltage=safe
    )
    return fitted, rotary_walk_config(params, fitted.settings, safe)


def _needs_rotary(params, what: str) -> None:
    """InputError ``what: it needs --knee rotary`` for a subject on the paper's damper."""
    if params.rotary_knee is None:
        raise InputError(f'{what}: it needs --knee rotary (or a --params file\'s [knee] actuator = "rotary")')


def _safe_voltage(params, config) -> float:
    """The semi-active knee's safe voltage [V]: ``--params``' configuration's, else the knee's default."""
    from ..simulate.walk.simulation import default_safe_voltage

    return config.safe_voltage if config is not None else default_safe_voltage(params)


def _write_settings(path, params, config, fitted, settings, args) -> None:
    """``--write-settings``: the semi-active knee's settings as a ``[controller]`` table (each value exactly, so
    that ``--params`` reads back the same walk), written atomically."""
    from ..files import write_atomic
    from ..simulate.walk.schedule import rotary_walk_settings

    _needs_rotary(params, "--write-settings writes the rotary knee's walking settings")
    kept = fitted.settings if fitted is not None else (settings or rotary_walk_settings(params))
    if fitted is not None:
        origin = f"the fitting session's (at most {args.fitting_walks} settings tried, seed 0)"
    else:
        origin = "--params'" if settings else "the schedule's"
    safe = _safe_voltage(params, config)
    lines = [
        f"# prosthesis-sym simulate walk: the rotary knee's walking settings, {origin}, for the wearer of "
        f"{params.source}",
        "# (voltages as fractions of the knee's largest, angles in degrees, loads as fractions of the body weight);",
        '# read back by simulate walk --params FILE (with --knee rotary, or a [knee] actuator = "rotary" table)',
        "[controller]",
        f"safe_voltage = {float(safe)!r}",
        *(f"{name} = {float(value)!r}" for name, value in kept.items()),
    ]
    write_atomic(path, "\n".join(lines) + "\n")


def _session_start(params, settings) -> tuple[str, dict]:
    """Where a session started (``"schedule"``, or ``"params"`` for a ``[controller]`` table's settings) and the
    settings there."""
    from ..simulate.walk.schedule import rotary_walk_settings

    return ("params", dict(settings)) if settings else ("schedule", dict(rotary_walk_settings(params)))


def fitting_lines(fitted, params, walks: int, settings=None) -> list[str]:
    """The fitting session's lines of ``simulate walk``: its verdict, and each setting kept beside the starting
    one where it moved (the schedule's, or ``--params``'; voltages as fractions of the knee's largest, angles in
    degrees, loads in body weights: :data:`~prosthesis_sym.parameters.ROTARY_CONTROLLER_UNITS`)."""
    from ..parameters import ROTARY_CONTROLLER_UNITS

    origin, start = _session_start(params, settings)
    name_of = {"schedule": "the schedule's settings", "params": "--params' settings"}[origin]
    head = f"fitting session (at most {walks} settings tried, seed 0): "
    if fitted.start_met:
        head += f"{name_of} meet every per-walk target: kept"
    else:
        head += (
            f"{fitted.walks} settings tried, {fitted.strides_walked} strides walked; {name_of} miss a per-walk "
            "target, the kept ones "
            + ("meet every one" if fitted.met else "miss one too (the walk that missed least is kept)")
        )
    lines = [head]
    cells = []
    for name, value in fitted.settings.items():
        cell = f"{name} {value:.4g} {ROTARY_CONTROLLER_UNITS[name]}"
        if value != start[name]:
            cell += f" ({'schedule' if origin == 'schedule' else '--params'} {start[name]:.4g})"
        cells.append(cell)
    lines.append("  settings: " + ", ".join(cells))
    return lines


def _fitting_json(fitted, params, settings=None) -> dict:
    origin, start = _session_start(params, settings)
    return {
        "settings_tried": int(fitted.walks),
        "strides_walked": int(fitted.strides_walked),
        "start": origin,
        "start_met": bool(fitted.start_met),
        "met": bool(fitted.met),
        "moved": bool(fitted.moved),
        "settings": {k: float(v) for k, v in fitted.settings.items()},
        "start_settings": {k: float(v) for k, v in start.items()},
    }


def _run_faults(args) -> int:
    """``--faults``: the fault table (:func:`~prosthesis_sym.simulate.walk.faults.fault_table`), as text or JSON."""
    from ..simulate.walk.reference import CADENCE_RANGE
    from ..simulate.walk.simulation import Wearer, knee_description
    from . import STDOUT, emit_json, given_options, json_target

    given = given_options(args, FAULTS_NOT_WITH)
    if given:
        raise InputError(
            f"--faults cannot be combined with {', '.join(given)}: it walks the semi-active knee at every fault point"
        )
    validate.in_range("--cadence", args.cadence, *CADENCE_RANGE, error=InputError)
    wearer = Wearer(hip_stiffness=args.hip_stiffness)
    json_out = json_target(args.json)
    params, config, _ = _subject(args)
    from ..simulate.walk.faults import fault_table

    table = fault_table(params, wearer, config, args.cadence)
    if json_out is not None:
        data = {
            "subject": params.source,
            "body_mass": params.walk.body_mass,
            "knee": {k: v for k, v in knee_description(params).items() if k != "text"},
            "cadence": args.cadence,
            **table.as_dict(),
        }
        emit_json(json_out, json.dumps(data, allow_nan=False))
        if json_out == STDOUT:
            return 0
    print(
        f"faults: {params.source}, body {params.walk.body_mass:g} kg, cadence {args.cadence:g} of Winter's; "
        f"{knee_description(params)['text']}; the semi-active knee"
    )
    for line in format_fault_table(table):
        print(line)
    return 0


def format_fault_table(table) -> list[str]:
    """The fault table as text lines: one row per fault point, each hip's failure modes side by side."""
    from ..simulate.walk.faults import FAULT_MODES, FAULT_POINTS
    from ..simulate.walk.simulation import BUCKLE_DEG, SAFE_STANCE_KNEE, STANCE_WINDOW

    titles = {
        "safe-state": f"safe state ({table.safe_voltage:.3g} V)",
        "power-loss": "loss of power (0 V)",
        "high-resistance": f"Vmax held ({table.voltage_max:.3g} V)",
    }
    hips = list(table.unfaulted_peaks)
    width = 20
    group = len(FAULT_MODES) * (width + 2)
    lines = [
        f"a fault at each point of stride {table.fault_stride + 1}: safe state, the controller latches the fault "
        f"and holds its safe voltage {table.safe_voltage:.3g} V (of {table.voltage_max:.3g} V); loss of power, "
        "0 V from the fault on whatever the code does (the knee's actuator decays with its own lag); Vmax held, "
        "the safe state of a C-Leg-like knee (high flexion resistance)",
        f"the knee's peak flexion under the weight after the fault (the first {STANCE_WINDOW:g} % of the faulted "
        f"stride from the fault on, and of the next): holds <= {SAFE_STANCE_KNEE:g} deg, flexes <= "
        f"{BUCKLE_DEG:g} deg, buckles beyond, or falls",
        (f"{'':<18}" + "".join(f"  {f'hip {hip:g} N m/rad':<{group - 2}}" for hip in hips)).rstrip(),
        (f"{'fault at':<18}" + "".join(f"  {titles[m]:<{width}}" for _ in hips for m in FAULT_MODES)).rstrip(),
    ]
    for point, pct in FAULT_POINTS.items():
        cells = []
        for hip in hips:
            for mode in FAULT_MODES:
                c = table.case(hip, point, mode)
                cells.append(f"  {table_cell(c.stance_peak_deg, '5.1f') + ' deg ' + c.verdict:<{width}}")
        where = point if point.endswith("%") else f"{point} ({pct:g} %)"
        lines.append((f"{where:<18}" + "".join(cells)).rstrip())
    unfaulted = "".join(
        f"  {table_cell(peak, '5.1f') + ' deg':<{group - 2}}" for peak in table.unfaulted_peaks.values()
    )
    lines.append((f"{'no fault':<18}" + unfaulted).rstrip())
    return lines


def _device_status(device) -> int:
    """0, or 1 with one line when the device's walk differs from the Python float controller's (a broken
    result)."""
    import sys

    if device is None or device.same_as_python:
        return 0
    print(
        f"prosthesis-sym: error: the walk on {device.report.target.name} differs from the Python float controller's",
        file=sys.stderr,
    )
    return 1


def metric_strides(run) -> str:
    """The strides ``walk_metrics`` reads of ``run``: from :data:`~prosthesis_sym.simulate.walk.simulation.
    FIRST_STEADY_STRIDE` on, all of them when the walk has no more ("1 to 2"), "none" without a complete one."""
    from ..simulate.walk.simulation import FIRST_STEADY_STRIDE

    complete = run.complete_strides
    if complete < 1:
        return "none"
    start = FIRST_STEADY_STRIDE if complete > FIRST_STEADY_STRIDE else 0
    return f"{start + 1} to {complete}"


def _steady(runs) -> str:
    """The header's strides: those of the walk with the most strides (a shorter one says its own below)."""
    return metric_strides(max(runs, key=lambda run: len(run.heel_strikes)))


def format_targets(targets) -> list[str]:
    """The targets table as text lines."""
    widths = [max(len(getattr(t, f)) for t in targets) for f in ("name", "measured", "wanted")]
    widths = [max(w, len(h)) for w, h in zip(widths, ("target", "measured", "wanted"))]
    lines = [f"{'target':<{widths[0]}}  {'measured':<{widths[1]}}  {'wanted':<{widths[2]}}  verdict"]
    for t in targets:
        lines.append(
            f"{t.name:<{widths[0]}}  {t.measured:<{widths[1]}}  {t.wanted:<{widths[2]}}  {'met' if t.met else 'MISSED'}"
        )
    return lines


def _json(params, args, wearer, runs, metrics, targets) -> dict:
    import numpy as np

    from ..simulate.walk.simulation import knee_description, stance_after

    def clean(values):
        return [None if not math.isfinite(v) else float(v) for v in np.asarray(values, float).tolist()]

    return {
        "subject": params.source,
        "body_mass": params.walk.body_mass,
        "knee": {k: v for k, v in knee_description(params).items() if k != "text"},
        "cadence": args.cadence,
        "strides": args.strides,
        "Ts": runs[0].Ts,
        "speed": runs[0].reference.speed,
        "stride_time": runs[0].reference.stride_time,
        "wearer": {
            "hip_stiffness": wearer.hip_stiffness,
            "hip_damping_ratio": wearer.hip_damping_ratio,
            "support_hz": list(wearer.support_hz),
        },
        **({"fault_at_pct": args.fault_at} if args.fault_at is not None else {}),
        "runs": {
            r.controller: {
                "t": clean(r.time),
                "knee_flexion_rad": clean(r.knee_flexion),
                "vgrf_bw": clean(r.vgrf),
                "hip_height_m": clean(r.hip_height),
                "voltage": clean(r.voltage),
                "state": [int(s) for s in r.gait_state],
                "heel_strikes": [float(t) for t in r.heel_strikes],
                "toe_offs": [float(t) for t in r.toe_offs],
                "fell": bool(r.fell),
                **(
                    {"fault_time": r.fault_time, "stance_after_fault_deg": stance_after(r)[0]}
                    if r.fault_time is not None
                    else {}
                ),
            }
            for r in runs
        },
        "metrics": {m.controller: m.as_dict() for m in metrics},
        **({"targets": [t.as_dict() for t in targets]} if targets is not None else {}),
    }
