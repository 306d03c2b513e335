"""The swing phase's figures: knee angle against the reference, coil voltage and knee torque over the gait cycle.

:func:`swing_figures` draws the :class:`~prosthesis_sym.simulate.swing.Comparison` that
:func:`~prosthesis_sym.simulate.swing.compare_controllers` returned (``simulate gait --plot DIR`` calls it; the
command line only parses and prints). Matplotlib with the Agg backend, through :mod:`prosthesis_sym.figures`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import figures

if TYPE_CHECKING:
    from .swing import Comparison, SwingRun

__all__ = ["swing_figures", "FIGURE_FILES", "COLORS", "FIGURE_NAMES"]

FIGURE_FILES = ("gait_knee_angle.png", "gait_voltage.png", "gait_torque.png")
"""Files written by :func:`swing_figures` (``simulate gait --plot DIR``; the suffix follows ``--format``)."""

COLORS = {"pi": "tab:green", "semi-active": "tab:blue", "passive-0": "tab:orange", "passive-max": "tab:red"}
"""The line colour of each controller."""
FIGURE_NAMES = {
    "pi": "ideal torque PI",
    "semi-active": "semi-active",
    "passive-0": "passive 0 V",
    "passive-max": r"passive $V_\mathrm{max}$",
}
"""How the figures' legends name each controller."""


def _per_swing(run: SwingRun, values: np.ndarray, stride: float) -> tuple[np.ndarray, np.ndarray]:
    """``(gait cycle [%], values)`` with a NaN between two swings, so that one line is not drawn across them."""
    t, v = [], []
    for c in np.unique(run.cycle):
        sel = run.cycle == c
        t += [100.0 * run.time[sel] / stride, [np.nan]]
        v += [values[sel], [np.nan]]
    return np.concatenate(t), np.concatenate(v)


@figures.styled
def swing_figures(comparison: Comparison, directory: Path, fmt: str | None = None) -> list[Path]:
    """Knee angle against the reference, voltage and knee torque over % of the gait cycle, one curve per controller.

    The reference is drawn last (black, dashed) so that no controller's curve hides it; the extension
    stop's angle is marked; the held voltage is a staircase (it is held: a zero-order hold is what the
    coil receives), the simulated angle and torque are lines.

    Parameters
    ----------
    comparison : Comparison
        From :func:`~prosthesis_sym.simulate.swing.compare_controllers`.
    directory : Path
        Existing folder.
    fmt : {"png", "svg", "pdf"}, optional
        File format (default: the suffix of :data:`FIGURE_FILES`, PNG).

    Returns
    -------
    list of Path
        The files written, in the order of :data:`FIGURE_FILES`.
    """
    directory = Path(directory)
    runs = comparison.runs
    stride = comparison.reference.stride_time
    styles = {key: (COLORS[key], FIGURE_NAMES[key]) for key in COLORS}
    note = f"$T_s$ = {comparison.Ts * 1e3:g} ms, moment arm $a$ = {comparison.moment_arm * 100:g} cm"
    xlabel = "gait cycle [%] (heel strike at 0 %)"
    paths = []

    # Column-wide figures: the legends go below the axes, where they hide no curve.
    fig, ax = figures.new_figure(aspect=1.05)
    for run in runs:
        color, label = styles[run.controller]
        ax.plot(
            *_per_swing(run, np.degrees(run.phi), stride),
            color=color,
            lw=2.0 if run.controller == "pi" else 1.3,
            alpha=0.6 if run.controller == "pi" else 1.0,
            label=label,
        )
    ax.plot(
        *_per_swing(runs[0], np.degrees(runs[0].phi_ref), stride),
        color="k",
        lw=1.2,
        ls="--",
        zorder=5,
        label="reference (Winter)",
    )
    if comparison.stop_angle is not None:
        ax.axhline(np.degrees(comparison.stop_angle), color="0.4", lw=0.8, ls=":", label="extension stop")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"knee flexion $\varphi = \theta_1 - \theta_2$ [deg]")
    ax.set_title(f"Knee angle in the swing phase\n{note}")
    fig.legend(loc="outside lower center", ncol=2)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[0], fmt))

    fig, ax = figures.new_figure(aspect=0.95)
    for run in runs:
        if run.actuator != "damper":
            continue
        color, label = styles[run.controller]
        # The semi-active law on top: at 0 V it would hide under the passive 0 V line.
        ax.step(
            *_per_swing(run, run.voltage, stride),
            where="post",
            color=color,
            lw=1.2,
            label=label,
            zorder=3 if run.controller == "semi-active" else 2,
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("coil voltage $v$ [V]")
    ax.set_title(f"Coil voltage, held over each sample\n{note}")
    fig.legend(loc="outside lower center", ncol=2)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[1], fmt))

    fig, ax = figures.new_figure(aspect=1.0)
    for run in runs:
        color, label = styles[run.controller]
        ax.plot(*_per_swing(run, run.torque, stride), color=color, lw=1.2, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"knee torque on the shank $\tau_2$ [N m]")
    ax.set_title(f"Knee torque (damper: $-aF$)\n{note}")
    fig.legend(loc="outside lower center", ncol=2)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[2], fmt))
    return paths
