"""``prosthesis-sym simulate gait``: swing-phase knee control with the MR damper, controllers compared."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .. import validate
from ..errors import InputError
from ..formatting import table_cell

__all__ = ["add_parser", "run_gait", "format_table", "CONTROLLER_NAMES"]

_CHOICES = ("pi", "semi-active", "passive-0", "passive-max", "all")

CONTROLLER_NAMES = {
    "pi": "ideal torque PI",
    "semi-active": "semi-active",
    "passive-0": "passive 0 V",
    "passive-max": "passive Vmax",
}
"""How the table names each controller (``--controller`` and the JSON use the keys; the figures'
legends: :data:`prosthesis_sym.simulate.swing_figures.FIGURE_NAMES`)."""


def add_parser(what) -> None:
    """Register ``gait`` under ``simulate``."""
    from ..simulate.swing_figures import FIGURE_FILES
    from . import add_device_option, add_format_option, add_json_option

    gait = what.add_parser(
        "gait",
        help="swing phase of gait: the MR knee under PI, semi-active and passive control",
        description="Swing phase (toe-off to heel strike) of normal gait (GAIT.md), the thigh on its "
        "reference by prescribed motion, the knee controlled: the ideal torque PI, the "
        "semi-active damper, and the damper at 0 V and at Vmax.",
    )
    gait.add_argument(
        "--controller", choices=_CHOICES, default="all", help="which controller to simulate (default: all)"
    )
    gait.add_argument("--cycles", type=int, default=1, metavar="N", help="gait cycles (swings) (default 1)")
    gait.add_argument("--params", metavar="FILE", help="TOML parameter file ([leg], [damper], [knee], [device])")
    add_device_option(gait)
    add_json_option(gait, "the metrics and time series")
    gait.add_argument("--plot", metavar="DIR", help=f"write {', '.join(FIGURE_FILES)} into DIR")
    add_format_option(gait)
    gait.set_defaults(func=run_gait)


def format_table(comparison) -> list[str]:
    """The comparison table as text lines."""
    head = (
        f"{'controller':<16} {'RMS err':>8} {'peak err':>8} {'peak V':>7} {'mean V':>7} {'W':>8} "
        f"{'dissip.':>8} {'returned':>9} {'allowed':>8} {'passive':>8} {'peak tau':>8}"
    )
    units = (
        f"{'':<16} {'[deg]':>8} {'[deg]':>8} {'[V]':>7} {'[V]':>7} {'[J]':>8} {'[J]':>8} {'[J]':>9} "
        f"{'[J]':>8} {'':>8} {'[N m]':>8}"
    )
    lines = [head, units]
    for m in comparison.metrics:
        mr = m.controller != "pi"
        lines.append(
            f"{CONTROLLER_NAMES[m.controller]:<16} {m.rms_error_deg:8.3f} {m.peak_error_deg:8.3f} "
            f"{table_cell(m.peak_voltage, '7.3f')} {table_cell(m.mean_voltage, '7.3f')} "
            f"{table_cell(m.work if mr else math.nan, '8.4f')} {table_cell(m.dissipated if mr else math.nan, '8.4f')} "
            f"{table_cell(m.max_returned if mr else math.nan, '9.2e')} "
            f"{table_cell(m.accumulator_bound if mr else math.nan, '8.2e')} "
            f"{('yes' if m.passive else 'NO') if mr else '-':>8} {m.peak_torque:8.3f}"
        )
    return lines


def _improvements(comparison) -> list[str]:
    by = {m.controller: m for m in comparison.metrics}
    if "semi-active" not in by:
        return []
    semi = by["semi-active"].rms_error_deg
    out = []
    for base in ("passive-0", "passive-max"):
        if base in by:
            b, name = by[base].rms_error_deg, CONTROLLER_NAMES[base]
            if b <= 0:
                out.append(f"{name}: zero error")
                continue
            change = 100.0 * (b - semi) / b
            out.append(
                f"semi-active vs {name}: RMS error {semi:.3f} vs {b:.3f} deg, "
                f"{abs(change):.1f} % {'lower' if change >= 0 else 'higher'}"
            )
    if "pi" in by:
        out.append(f"ideal torque PI (full actuation): RMS error {by['pi'].rms_error_deg:.3f} deg")
    return out


def _pi_gains(config) -> dict[str, float]:
    """``{"Kp", "Ki"}`` of the swing PI (the gait comparison's feedback law), by field name."""
    gains = config.feedback.values()
    return {"Kp": gains["Kp"], "Ki": gains["Ki"]}


def run_gait(args) -> int:
    from ..control.knee import SWING_SAMPLE_TIME, controller_config
    from ..parameters import load_parameters
    from ..simulate.swing import CONTROLLERS, check_cycles, compare_controllers
    from . import STDOUT, claim_figures, emit_json, figure_format, json_target

    cycles = check_cycles(args.cycles)
    plot = validate.output_dir("--plot", args.plot) if args.plot is not None else None
    json_out = json_target(args.json)
    fmt = figure_format(args, plot is not None)
    if plot is not None:
        from ..simulate.swing_figures import FIGURE_FILES

        claim_figures(plot, FIGURE_FILES, fmt)
    params = load_parameters(args.params, device=args.device)
    if params.leg.segments != 2:
        raise InputError(f"simulate gait needs the 2-segment leg, got {params.leg.segments} segments")
    controllers = CONTROLLERS if args.controller == "all" else (args.controller,)
    comparison = compare_controllers(params, controllers, cycles, Ts=SWING_SAMPLE_TIME)
    config = controller_config(params.leg, params.damper, params.knee)
    ref = comparison.reference
    if plot is not None:
        from ..simulate.swing_figures import swing_figures

        swing_figures(comparison, Path(plot), fmt)
    if json_out is not None:
        emit_json(
            json_out,
            json.dumps(
                {
                    "parameters": params.source,
                    "Ts": comparison.Ts,
                    "moment_arm": comparison.moment_arm,
                    "cycles": cycles,
                    "stride_time": ref.stride_time,
                    "toe_off": ref.toe_off,
                    "reference": ref.source,
                    "pi": {**_pi_gains(config), "torque_limit": config.torque_limit},
                    "semi_active_law": "inverse Bingham model of the damper (prosthesis_sym.control.knee)",
                    "metrics": [m.as_dict() for m in comparison.metrics],
                    "runs": {
                        r.controller: {
                            "time": r.time.tolist(),
                            "phi": r.phi.tolist(),
                            "phi_ref": r.phi_ref.tolist(),
                            "voltage": [None if math.isnan(v) else v for v in r.voltage.tolist()],
                            "torque": r.torque.tolist(),
                            "work": r.work.tolist(),
                            "passivity_margin": r.passivity_margin.tolist(),
                        }
                        for r in comparison.runs
                    },
                }
            ),
        )
        if json_out == STDOUT:
            return 0
    print(
        f"swing phase of gait ({ref.source}: stride {ref.stride_time:.3f} s, toe-off at "
        f"{100 * ref.toe_off:.1f} %), {cycles} cycle(s), hip by prescribed motion"
    )
    print(
        f"Ts = {comparison.Ts:g} s ({1 / comparison.Ts:g} Hz), moment arm a = {comparison.moment_arm:g} m, "
        f"damper {params.damper.name} (Vmax = {params.damper.v_max:g} V)"
    )
    print(
        f"PI: Kp = {_pi_gains(config)['Kp']:.4g} N m/rad, Ki = {_pi_gains(config)['Ki']:.4g} N m/(rad s), |tau| <= "
        f"{config.torque_limit:g} N m, plus the reference's inverse-dynamics feedforward; "
        f"semi-active: inverse Bingham model of the damper"
    )
    for line in format_table(comparison):
        print(line)
    for line in _improvements(comparison):
        print(line)
    print(
        "passivity: returned = max energy the damper gave back to the leg, allowed = S0 - S + R at "
        "that time (accumulator and springs, MODEL.md section 5); W = work done on the damper"
    )
    return 0
