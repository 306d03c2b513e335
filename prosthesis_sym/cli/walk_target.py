"""``simulate walk --controller-target m4f|m0plus``: the walk with the cross-compiled controller in the loop.

The semi-active walking controller runs as firmware in ``qemu-system-arm``
(:class:`prosthesis_sym.embedded.pil.TargetWalkController`; the toolchain ``make tools`` installs); the
walk is then simulated again with the Python controller in float32 and the two must agree bit for bit (the
knee trajectory, the held voltages, the gait states): a difference is a broken result, one line and exit
status 1. What the run measured (the emulated instructions per step of each gait state, the wall time per
stride) is printed after the walk's table and written into the JSON as ``controller_target``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import InputError, ResultError

if TYPE_CHECKING:  # the runtime is imported when a command runs, not when the parser is built
    from ..embedded.pil import PilReport
    from ..simulate.walk.simulation import WalkRun

__all__ = ["add_target_option", "check_controller_target", "TargetWalk", "walk_on_target"]


def add_target_option(walk) -> None:
    """Register ``--controller-target`` on ``simulate walk``."""
    from ..embedded.pil import PIL_TARGETS

    walk.add_argument(
        "--controller-target",
        choices=tuple(PIL_TARGETS),
        default=None,
        metavar="TARGET",
        help="run the semi-active controller's generated C on an emulated microcontroller in the "
        f"loop ({', '.join(PIL_TARGETS)}: Cortex-M4F or Cortex-M0+ in QEMU), checked bit for bit "
        "against the Python float controller",
    )


def check_controller_target(args) -> str | None:
    """The ``--controller-target`` asked for (None: none), after resolving ``--controller`` (default: ``all``,
    or ``semi-active`` with a target); InputError when the combination cannot run."""
    target = args.controller_target
    if args.controller is None:
        args.controller = "semi-active" if target is not None else "all"
    if target is None:
        return None
    if args.controller != "semi-active":
        raise InputError(
            f"--controller-target runs the semi-active controller on the device; not --controller {args.controller}"
        )
    if args.targets:
        raise InputError("--targets runs the Python controllers' scenarios; not with --controller-target")
    return target


@dataclass(frozen=True)
class TargetWalk:
    """The walk with the device in the loop, its report, and whether it equals the Python float controller's."""

    run: WalkRun
    report: PilReport
    same_as_python: bool
    wall_s: float

    def lines(self) -> list[str]:
        steps = self.run.time.size
        return [
            *self.report.lines(),
            f"  the whole run {self.wall_s:.1f} s; the knee trajectory "
            + ("equals" if self.same_as_python else "DIFFERS FROM")
            + f" the Python float controller's in the loop, bit for bit over {steps} samples",
        ]

    def as_dict(self) -> dict:
        return {**self.report.as_dict(), "wall_s": self.wall_s, "same_as_python_float": self.same_as_python}


def walk_on_target(params, target: str, strides: int, cadence: float, wearer, fault_at, config=None) -> TargetWalk:
    """The walk of ``params`` with the semi-active controller (``config``, default the subject's) on ``target``,
    and the same walk with the Python float controller.

    Raises
    ------
    ResultError
        The cross tools are missing, a build or the emulator failed.
    """
    from ..embedded.pil import pil_controller, python_float_controller, same_walk
    from ..embedded.toolchain import DEBIAN_PACKAGES, TargetError, missing_tools
    from ..simulate.walk.simulation import knee_controller_config, simulate_walk

    missing = missing_tools()
    if missing:
        raise ResultError(
            f"--controller-target needs {', '.join(missing)} (install {' '.join(DEBIAN_PACKAGES)}: make tools)"
        )
    start = time.perf_counter()
    controller = pil_controller(params, target, config or knee_controller_config(params))  # the knee's v_max
    try:
        with controller:
            run = simulate_walk(params, controller, strides, cadence, wearer, fault_at=fault_at)
    except TargetError as exc:
        raise ResultError(f"--controller-target {target}: {str(exc).splitlines()[0]}") from exc
    wall = time.perf_counter() - start
    python = simulate_walk(
        params, python_float_controller(controller.config), strides, cadence, wearer, fault_at=fault_at
    )
    report = controller.report
    assert report is not None, "simulate_walk started the device, so closing it made the report"
    return TargetWalk(run, report, same_walk(run, python), wall)
