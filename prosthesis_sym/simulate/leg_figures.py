"""The free response's figures: hip and knee angle over time (the paper's Figures 2 and 3).

:func:`leg_figures` draws what :func:`~prosthesis_sym.simulate.leg.simulate_free` or
:func:`~prosthesis_sym.simulate.leg.simulate_rk4` returned (``simulate leg --plot DIR`` calls it; the command
line only parses and prints). Matplotlib with the Agg backend, through :mod:`prosthesis_sym.figures`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from .. import figures

if TYPE_CHECKING:
    from .leg import FreeResponse

__all__ = ["leg_figures", "FIGURE_FILES"]

FIGURE_FILES = ("leg_hip_angle.png", "leg_knee_angle.png")
"""Files written by :func:`leg_figures` (``simulate leg --plot DIR``; the suffix follows ``--format``)."""


@figures.styled
def leg_figures(
    result: FreeResponse, directory: Path, name: str, integrator: str = "cvodes", fmt: str | None = None
) -> list[Path]:
    """Hip and knee angle of the free response over time; returns the paths written.

    Parameters
    ----------
    result : FreeResponse
        From :func:`~prosthesis_sym.simulate.leg.simulate_free` or ``simulate_rk4``.
    directory : Path
        Existing folder.
    name : str
        The parameter set's name (shown in the titles).
    integrator : str
        ``"cvodes"`` or ``"rk4"`` (shown in the titles).
    fmt : {"png", "svg", "pdf"}, optional
        File format (default PNG).

    Returns
    -------
    list of Path
        The files written, in the order of :data:`FIGURE_FILES`.
    """
    paths = []
    x0 = result.state[0]
    start = rf"from $\theta_1(0)$ = {x0[0]:.3g} rad, $\theta_2(0)$ = {x0[2]:.3g} rad"
    for column, label, filename, title in (
        (0, r"thigh angle $\theta_1$ [rad]", FIGURE_FILES[0], "Hip (thigh) angle, free response"),
        (2, r"shank angle $\theta_2$ [rad]", FIGURE_FILES[1], "Knee (shank) angle, free response"),
    ):
        fig, ax = figures.new_figure()
        ax.plot(result.time, result.state[:, column])
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xlabel("time $t$ [s]")
        ax.set_ylabel(label)
        ax.set_title(f"{title}\nleg {figures.plain_text(repr(name), 16)}, {integrator.upper()}\n{start}")
        paths.append(figures.save_figure(fig, Path(directory) / filename, fmt))
    return paths
