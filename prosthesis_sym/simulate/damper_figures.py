"""The damper's figures: force against displacement, against velocity and over time, one curve per voltage.

:func:`damper_figures` draws the steady-state cycles that
:func:`~prosthesis_sym.simulate.damper.hysteresis_loops` returned (``damper --plot DIR`` calls it; the command
line only parses and prints). Matplotlib with the Agg backend, through :mod:`prosthesis_sym.figures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .. import figures

if TYPE_CHECKING:
    from .damper import HysteresisCycle

__all__ = ["damper_figures", "FIGURE_FILES"]

FIGURE_FILES = ("damper_force_displacement.png", "damper_force_velocity.png", "damper_force_time.png")
"""Files written by :func:`damper_figures` (``damper --plot DIR``; the suffix follows ``--format``)."""


@figures.styled
def damper_figures(
    cycles: Sequence[HysteresisCycle], directory: Path, title: str = "", fmt: str | None = None
) -> list[Path]:
    """Force vs displacement, vs velocity and vs time, one curve per voltage; returns the paths written.

    Parameters
    ----------
    cycles : sequence of HysteresisCycle
        One steady-state cycle per coil voltage.
    directory : Path
        Existing folder.
    title : str
        What is driven (e.g. the damper set and the drive), the first line of each title.
    fmt : {"png", "svg", "pdf"}, optional
        File format (default: the suffix of :data:`FIGURE_FILES`, PNG).

    Returns
    -------
    list of Path
        The files written, in the order of :data:`FIGURE_FILES`.
    """
    panels = (
        ("force against displacement", "piston displacement $x$ [mm]", lambda c: 1e3 * c.x),
        ("force against velocity", r"piston velocity $\dot{x}$ [m/s]", lambda c: c.xdot),
        ("force over one steady-state cycle", "time $t$ [s]", lambda c: c.time),
    )
    written = []
    for filename, (name, xlabel, abscissa) in zip(FIGURE_FILES, panels):
        fig, ax = figures.new_figure(aspect=0.95)
        for cycle in cycles:
            ax.plot(abscissa(cycle), cycle.force, label=f"{cycle.voltage:g} V")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("damper force $F$ [N]")
        ax.set_title(f"{title}\n{name}" if title else name)
        fig.legend(title="coil voltage $v$", loc="outside lower center", ncol=min(len(cycles), 4))
        written.append(figures.save_figure(fig, Path(directory) / filename, fmt))
    return written
