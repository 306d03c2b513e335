#!/usr/bin/env python3
"""Search the walking controller's settings for a knee and a wearer: how ``ROTARY_WALK_SETTINGS`` and the nodes
of ``ROTARY_WALK_SCHEDULE`` were found.

    python scripts/tune_walk_controller.py [--knee rotary] [--evaluations 300] [--seed 1] [--height M] [--mass KG]
        [--margin 0] [--start schedule|default] [--ignore TARGET ...]

The controller (:mod:`prosthesis_sym.control.walk`) is a state machine with nine settings that its laws and
transitions read (:data:`prosthesis_sym.simulate.walk.schedule.ROTARY_WALK_SETTINGS`: three stance and
pre-swing voltages, the swing brake's two angles, the terminal damping's voltage and angle, two load
thresholds). A setting is good when the walks meet the gait targets (:func:`~prosthesis_sym.simulate.walk.
walking_targets`), so the score of a setting is how far they are missed: each target's distance outside its range
(:data:`~prosthesis_sym.simulate.walk.simulation.WALK_TARGET_BOUNDS`, the hold and buckle margins), divided by a
scale of that target (5 deg for the peaks, 0.05 BW for the vGRF peaks, ...), summed; a fall counts 50. The
walks are the compiled C loop's (:func:`~prosthesis_sym.simulate.walk.simulate_walk_c`, the C controller in
double), ten strides at the default subject's hip, then, for a setting whose own walk scores under 3, the
comparisons: 0 V at the same hip, the weak hip (300 N m/rad) at 0 V and semi-active, 85 % and 115 % cadence.

The search is a seeded random search (deterministic for a seed and a number of evaluations): it starts at the wearer's
present settings (:func:`~prosthesis_sym.simulate.walk.schedule.rotary_walk_settings`, the schedule at that height and
mass; ``--start default``: at ``ROTARY_WALK_SETTINGS``, the default subject's), and then each evaluation either draws
a point uniformly from the box (one in five) or moves about half the settings of the best point by a normal step
of 6 % of the box. It prints each improvement and, at the end, the best settings in the units of ``ROTARY_WALK_SETTINGS``
(to 3 decimals: the walks are sensitive to the settings' fourth digit) and the score and misses of those printed
values. Nothing is written: a setting goes into the package by hand, with the command that found it.

``ROTARY_WALK_SETTINGS`` came from this search over the rotary preset on the roll-over foot with the ankle's spring
at rest 0.15 rad plantarflexed and the support's forward frequency at 0.5 Hz (the default subject, 1.77 m and
80 kg): ``--evaluations 400 --seed 1 --margin 0.2 --start default`` from the settings tuned with the support at
1 Hz (``v_stance_flexion`` 0.148, ``v_stance_extension`` 0.199, ``v_preswing`` 0, ``swing_brake_start`` 49.9,
``swing_brake_full`` 75.1, ``v_terminal`` 0.191, ``terminal_start`` 25.3, ``load_fraction`` 0.689,
``unload_fraction`` 0.622; found the same way, from the relaxed ankle's), then the same command with ``--ignore
'swing_peak_deg at 85 %'`` in today's box (rounded as printed: score 0.029, every other target met, the swing peak
by 0.8 deg and the knee at heel strike by 0.4). The swing at 85 % cadence is left out because the brake reaches it
only with the knee landing flexed (docs/gait.md has the searches): with the swing brake never on
(``swing_brake_start`` 89 deg, ``swing_brake_full`` 90) the default subject's knee swings to 54.6 deg at 85 %
cadence (and lands 13.7 deg flexed at 100 %), against 55; searching it only spent the other targets' margins (the
first search's best, 52.2 deg at 85 %, met the swing peak by 0.8 and the knee at heel strike by 0.3). The nodes
of ``ROTARY_WALK_SCHEDULE`` (its docstring lists the commands and what each misses) are the same search at each
wearer.

``--margin m`` asks more than meeting: a target met by less than ``m`` of its scale costs half of what it lacks
(:func:`~prosthesis_sym.design.walk_margins.missed`), so that the search moves inside the ranges where it can; a
wearer between the schedule's nodes walks on settings none of them was tuned for. On the relaxed ankle the same
search without a margin ended every node on the edge of the swing peak, the heel strike and the vGRF's RMS.

Measured on the relaxed ankle, with the settings tuned for it: a swing brake moved past the swing
(``swing_brake_start`` 65, ``swing_brake_full`` 95) reached 55.7 deg at 85 % cadence, but at 100 % cadence that
knee swung to 67 deg and landed at 41 deg of flexion; a trial build whose swing brake acted on ``phi + tau
phidot`` (``tau`` searched from 0 to 0.08 s, 600 evaluations) kept ``tau`` at 0.004 s and the 85 % swing at
52.4 deg (not built). The same search on the toolkit's earlier two-point foot (a heel and a ball on a flat sole,
replaced by the roll-over sole) ended at a score of 2.31, the stance hold and the vGRF missed: on that foot the limp
knee flexed the stance only 1.5 deg more than the controlled one, and a harder stance brake raised the first vGRF
peak past 1.4 BW.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from prosthesis_sym import validate
from prosthesis_sym.cli import OneLineParser, run_command
from prosthesis_sym.design.walk_fitting import SETTINGS_BOX
from prosthesis_sym.design.walk_margins import (
    TARGET_SCALES,
    comparison_margins,
    missed,
    swing_margin,
    swing_target_name,
    walk_margins,
)
from prosthesis_sym.errors import InputError, SpecificationError
from prosthesis_sym.parameters import KNEE_ACTUATORS, PAPER_BODY_MASS, PAPER_HEIGHT, walking_subject, with_knee
from prosthesis_sym.simulate.walk import simulate_walk_c, walk_metrics
from prosthesis_sym.simulate.walk.schedule import ROTARY_WALK_SETTINGS, rotary_walk_settings
from prosthesis_sym.simulate.walk.simulation import (
    TARGET_CADENCES,
    WEAK_HIP_STIFFNESS,
    Wearer,
    rotary_walk_config,
)

BOX = SETTINGS_BOX
"""The searched box (:data:`~prosthesis_sym.design.walk_fitting.SETTINGS_BOX`, which the fitting session moves in too)."""

CADENCE_TARGETS = tuple(swing_target_name(cadence) for cadence in TARGET_CADENCES)
"""The swing peaks at the other cadences, by the names ``--ignore`` takes (an ignored one is not walked)."""

FALL = 50.0
"""The score of a walk of the knee's own settings that falls."""


def evaluate(
    params, settings: dict[str, float], ignore: frozenset[str] = frozenset(), margin: float = 0.0
) -> tuple[float, dict[str, Any]]:
    """The score of ``settings`` on ``params`` (the targets in ``ignore`` left out, each asked to be met by
    ``margin`` of its scale, :func:`missed`) and what the walks measured: the stance peaks of the comparisons and
    ``missed``, the targets missed with their margins [their units]."""
    try:
        config = rotary_walk_config(params, settings)
    except SpecificationError:  # the controller's own check refuses it (the brake's angles crossed, ...)
        return 200.0, {}

    def walk(name: str, hip: float = 800.0, cadence: float = 1.0):
        own = config if name == "semi-active" else None
        run = simulate_walk_c(params, name, 10, cadence, Wearer(hip), config=own)
        return run, walk_metrics(run)

    def seen_missed():
        return [f"{t.name} {t.margin:+.3g}" for t in every if not t.met and t.name not in ignore]

    run, semi = walk("semi-active")
    every = walk_margins(semi, run)
    score = FALL if semi.fell else missed(every, ignore, margin)
    seen: dict[str, Any] = {"stance": semi.max_stance_knee_deg}
    if score >= 3.0:
        return score + 20.0, {**seen, "missed": seen_missed()}
    zero, weak_zero, weak_semi = (
        walk("passive-0")[1],
        walk("passive-0", WEAK_HIP_STIFFNESS)[1],
        walk("semi-active", WEAK_HIP_STIFFNESS)[1],
    )
    compared = comparison_margins(semi, zero, weak_semi, weak_zero)
    every += compared
    score += missed(compared, ignore, margin)
    seen.update(zero=zero.max_stance_knee_deg, weak_zero=weak_zero.max_stance_knee_deg)
    seen["weak_semi"] = weak_semi.max_stance_knee_deg
    for cadence, name in zip(TARGET_CADENCES, CADENCE_TARGETS):
        if name in ignore:
            continue
        m = walk("semi-active", cadence=cadence)[1]
        every.append(swing_margin(m, cadence))
        score += missed(every[-1:], ignore, margin)
        seen[f"swing at {cadence:g}"] = m.swing_peak_deg
    seen["missed"] = seen_missed()
    return score, seen


PROG = "tune_walk_controller.py"


def build_parser() -> OneLineParser:
    """The script's options, on the sub-commands' parser (:class:`~prosthesis_sym.cli.OneLineParser`)."""
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--knee", default="rotary", help="a rotary knee preset (default rotary)")
    parser.add_argument("--evaluations", type=int, default=300, help="settings tried, 1 to 100000 (default 300)")
    parser.add_argument("--seed", type=int, default=1, help="the search's seed, >= 0 (default 1)")
    parser.add_argument("--height", type=float, default=PAPER_HEIGHT, help="body height [m] (default 1.77)")
    parser.add_argument("--mass", type=float, default=PAPER_BODY_MASS, help="body mass [kg] (default 80)")
    parser.add_argument(
        "--start",
        choices=("schedule", "default"),
        default="schedule",
        help="where the search starts: the wearer's scheduled settings, or ROTARY_WALK_SETTINGS (default schedule)",
    )
    parser.add_argument(
        "--margin",
        type=float,
        default=0.0,
        help="count a target as met only this far inside its range, in units of its scale, 0 to 1 (default 0)",
    )
    parser.add_argument(
        "--ignore",
        action="append",
        default=[],
        metavar="TARGET",
        help=(
            "leave a target out of the score (a key of TARGET_SCALES, e.g. hold_deg, or a cadence's swing, "
            "'swing_peak_deg at 85 %%'; repeatable)"
        ),
    )
    return parser


def run(args) -> int:
    """The search of the module docstring, on checked arguments."""
    validate.integer("--evaluations", args.evaluations, minimum=1, maximum=100_000, error=InputError)
    validate.integer("--seed", args.seed, minimum=0, maximum=2**32 - 1, error=InputError)
    rotary = tuple(name for name in KNEE_ACTUATORS if name != "paper")
    validate.one_of("--knee", args.knee, rotary, error=InputError)
    for name in args.ignore:
        validate.one_of("--ignore", name, (*TARGET_SCALES, *CADENCE_TARGETS), error=InputError)
    ignore = frozenset(args.ignore)
    margin = validate.in_range("--margin", args.margin, 0.0, 1.0, error=InputError)
    params = with_knee(walking_subject(args.height, args.mass), args.knee)
    names = list(BOX)
    low = np.array([BOX[n][0] for n in names])
    high = np.array([BOX[n][1] for n in names])
    rng = np.random.default_rng(args.seed)
    start = rotary_walk_settings(params) if args.start == "schedule" else ROTARY_WALK_SETTINGS
    best_x = np.array([start[n] for n in names], float)
    best, seen = evaluate(params, dict(zip(names, best_x)), ignore, margin)
    print(f"start: score {best:.3f} {seen}", flush=True)
    t0 = time.perf_counter()
    for n in range(1, args.evaluations):
        if rng.random() < 0.2:
            x = low + rng.random(low.size) * (high - low)
        else:
            move = rng.random(low.size) < 0.5
            x = np.clip(best_x + rng.normal(0.0, 0.06, low.size) * (high - low) * move, low, high)
        score, what = evaluate(params, dict(zip(names, x)), ignore, margin)
        if score < best:
            best, best_x, seen = score, x, what
            print(
                f"{n} ({time.perf_counter() - t0:.0f} s): score {best:.3f} {np.round(x, 3).tolist()} {seen}", flush=True
            )
    print(f"best score {best:.3f} after {args.evaluations} evaluations; settings:")
    rounded = {name: round(float(value), 3) for name, value in zip(names, best_x)}
    for name, value in rounded.items():
        print(f"    {name!r}: {value:g},")
    score, what = evaluate(params, rounded, ignore, margin)
    print(f"rounded as printed: score {score:.3f}, missed: {', '.join(what.get('missed', [])) or 'none'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse, then run as every command runs (:func:`~prosthesis_sym.cli.process.run_program`)."""
    from prosthesis_sym.cli.process import run_program

    return run_program(PROG, lambda: build_parser().parse_args(argv), lambda args: run_command(PROG, lambda: run(args)))


if __name__ == "__main__":
    sys.exit(main())
