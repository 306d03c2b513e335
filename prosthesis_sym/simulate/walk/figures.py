"""The walk's figures: knee angle, ground reaction, coil voltage and the body over the gait cycle, and a fault.

:func:`walk_figures` draws what :func:`~prosthesis_sym.simulate.walk.simulation.simulate_walk` returned (the
command line only parses and prints: ``simulate walk --plot DIR`` calls it). Matplotlib with the Agg backend,
through :mod:`prosthesis_sym.figures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ... import figures
from ...control.walk import STATES
from .reference import winter_ensemble
from .simulation import FIRST_STEADY_STRIDE, SAFE_STANCE_KNEE, WalkRun, stride_cycles

__all__ = ["walk_figures", "FIGURE_FILES", "FAULT_FIGURE", "COLORS", "FIGURE_NAMES"]

FIGURE_FILES = ("walk_knee_angle.png", "walk_vgrf.png", "walk_voltage.png", "walk_body.png")
"""Files written by :func:`walk_figures` (``--plot DIR``; the suffix follows ``--format``)."""
FAULT_FIGURE = "walk_fault.png"
"""Written as well when a run has a fault (``--fault-at``)."""

COLORS = {
    "semi-active": "tab:blue",
    "constant": "tab:purple",
    "passive-0": "tab:orange",
    "passive-max": "tab:red",
    "torque": "tab:green",
}
"""The line colour of each controller."""
FIGURE_NAMES = {
    "semi-active": "phase-aware semi-active",
    "constant": "constant voltage (tuned)",
    "passive-0": "passive 0 V",
    "passive-max": r"passive $V_\mathrm{max}$",
    "torque": "ideal torque actuator",
}
"""How the figures' legends name each controller."""
SHORT_NAMES = {
    "semi-active": "semi-active",
    "constant": "tuned",
    "passive-0": "0 V",
    "passive-max": r"$V_\mathrm{max}$",
    "torque": "torque",
}
"""How a legend names the controller whose walk another one repeats to the bit (``passive 0 V (= tuned)``)."""
NARROW_LEGEND = {"handlelength": 1.5, "columnspacing": 1.0}
"""The column-wide figures' two-column legends, tighter than matplotlib's default (2 and 2 font sizes): with all five
controllers the default reached past the figure's edges."""


def _same_walks(runs: Sequence[WalkRun]) -> dict[str, str]:
    """Controller -> the earlier controller whose walk it repeats to the bit (the same fault, time, knee angle and
    voltage: a tuned constant voltage of 0 V is the passive 0 V walk). Drawn solid, the later would hide the
    earlier."""
    twins: dict[str, str] = {}
    for i, run in enumerate(runs):
        for earlier in runs[:i]:
            if (
                earlier.controller not in twins
                and run.fault_time == earlier.fault_time
                and all(
                    np.array_equal(a, b)
                    for a, b in (
                        (run.time, earlier.time),
                        (run.knee_flexion, earlier.knee_flexion),
                        (run.voltage, earlier.voltage),
                    )
                )
            ):
                twins[run.controller] = earlier.controller
                break
    return twins


@figures.styled
def walk_figures(runs: Sequence[WalkRun], directory: Path, fmt: str | None = None) -> list[Path]:
    """The walk's figures over % of the gait cycle (heel strike to heel strike of the prosthesis), Winter's mean and
    standard deviation as a gray band: knee angle, the prosthetic leg's vertical ground reaction, the coil voltage
    with the semi-active controller's state, and the body (hip height, support and other leg's forces).

    Each controller's curve is the mean of its steady strides (the first three settle), drawn as a line; the held
    voltage is a staircase. A controller whose walk repeats an earlier one's to the bit (on the rotary knee the tuned
    constant voltage is 0 V) is dashed over it and its legend says so: ``passive 0 V (= tuned)``, in every figure.
    With a fault, :data:`FAULT_FIGURE` too: the knee and the voltage around it.

    Returns
    -------
    list of Path
        The files written, in the order of :data:`FIGURE_FILES` (then :data:`FAULT_FIGURE`).
    """
    directory = Path(directory)
    ensemble = winter_ensemble()
    pct = np.linspace(0.0, 100.0, 101)
    xlabel = "gait cycle [%] (heel strike at 0 %)"
    paths = []

    def steady(run, values):
        cycles = stride_cycles(run, values)
        if len(cycles) == 0:
            return None
        return cycles[FIRST_STEADY_STRIDE:].mean(axis=0) if len(cycles) > FIRST_STEADY_STRIDE else cycles.mean(axis=0)

    def band(ax, mean, sd, label):
        ax.fill_between(ensemble.percent, mean - sd, mean + sd, color="0.85", lw=0, label=f"{label} $\\pm$ SD")
        ax.plot(ensemble.percent, mean, color="k", lw=1.0, ls="--", label=label, zorder=5)

    twins = _same_walks(runs)

    def draw(ax, run, curve, x=pct, **kwargs):
        """One controller's curve; one whose walk is another's to the bit dashed on top of it, and named so."""
        twin = twins.get(run.controller)
        label = FIGURE_NAMES[run.controller] + (f" (= {SHORT_NAMES[twin]})" if twin else "")
        ax.plot(x, curve, color=COLORS[run.controller], label=label, ls="--" if twin else "-", **kwargs)

    params = runs[0].params
    note = (
        f"{params.walking.body_mass:g} kg, cadence {runs[0].reference.cadence:g}, "
        f"hip {runs[0].wearer.hip_stiffness:g} N m/rad"
    )
    fig, ax = figures.new_figure(aspect=1.05)
    band(ax, *ensemble.knee_flexion_deg("r"), "Winter")
    for run in runs:
        curve = steady(run, np.degrees(run.knee_flexion))
        if curve is not None:
            draw(ax, run, curve)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"knee flexion $\varphi$ [deg]")
    ax.set_title(f"Knee angle over the gait cycle\n{note}", fontsize=8)
    fig.legend(loc="outside lower center", ncol=2, **NARROW_LEGEND)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[0], fmt))

    fig, ax = figures.new_figure(aspect=1.0)
    mean, sd = ensemble.vertical_grf("r")
    band(ax, mean, sd, "Winter")
    for run in runs:
        curve = steady(run, run.vgrf)
        if curve is not None:
            draw(ax, run, curve)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("vertical GRF [body weights]")
    ax.set_title(f"Prosthetic foot's vertical ground reaction\n{note}", fontsize=8)
    fig.legend(loc="outside lower center", ncol=2, **NARROW_LEGEND)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[1], fmt))

    fig, (ax, ax2) = figures.new_figure(2, 1, width=figures.PAGE_WIDTH, aspect=0.55, sharex=True)
    for run in runs:
        if run.actuator == "torque":  # no coil
            continue
        curve = steady(run, run.voltage)
        if curve is not None:
            draw(ax, run, curve, drawstyle="steps-post")
    ax.set_ylabel("coil voltage $v$ [V]")
    ax.set_title("Coil voltage (mean of the steady strides) and the semi-active controller's state")
    semi = [r for r in runs if r.controller == "semi-active"]
    if semi:
        cycles = stride_cycles(semi[0], semi[0].gait_state.astype(float))
        if len(cycles):
            last = cycles[-1]
            ax2.step(
                pct, np.round(last), where="post", color=COLORS["semi-active"], label="semi-active: state, last stride"
            )
    ax2.set_yticks(range(len(STATES)))
    ax2.set_yticklabels(STATES)
    ax2.set_xlabel(xlabel)
    fig.legend(loc="outside lower center", ncol=3)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[2], fmt))

    fig, (ax, ax2) = figures.new_figure(2, 1, width=figures.PAGE_WIDTH, aspect=0.55, sharex=True)
    for run in runs:
        t = run.time
        draw(ax, run, run.hip_height, x=t)
        if run.controller in twins:  # its support's lines are the earlier walk's, which they would hide
            continue
        ax2.plot(t, run.support[:, 1] / run.body_weight, color=COLORS[run.controller])
        ax2.plot(t, run.support[:, 0] / run.body_weight, color=COLORS[run.controller], ls=":")
    ax.set_ylabel("hip height [m]")
    ax.set_title("The body: hip height, and the support's force (solid: up, dotted: forward)")
    ax2.set_ylabel("support [body weights]")
    ax2.set_xlabel("time [s]")
    fig.legend(loc="outside lower center", ncol=3)
    paths.append(figures.save_figure(fig, directory / FIGURE_FILES[3], fmt))
    faulted = [r for r in runs if r.fault_time is not None]
    if faulted:
        fig, (ax, ax2) = figures.new_figure(2, 1, width=figures.PAGE_WIDTH, aspect=0.55, sharex=True)
        t0 = next(r.fault_time for r in faulted if r.fault_time is not None)
        for run in faulted:
            near = (run.time >= t0 - 1.5) & (run.time <= t0 + 2.5)
            draw(ax, run, np.degrees(run.knee_flexion[near]), x=run.time[near] - t0)
            if run.actuator != "torque":
                style = "--" if run.controller in twins else "-"  # a twin's faulted walk is faulted alike
                ax2.step(run.time[near] - t0, run.voltage[near], where="post", color=COLORS[run.controller], ls=style)
        ax.axhline(SAFE_STANCE_KNEE, color="0.4", lw=0.8, ls=":", label=f"{SAFE_STANCE_KNEE:g} deg")
        for a in (ax, ax2):
            a.axvline(0.0, color="k", lw=0.8)
        ax.set_ylabel(r"knee flexion $\varphi$ [deg]")
        ax.set_title("A sensor fault at t = 0 (the encoder reads NaN) and what follows")
        ax2.set_ylabel("coil voltage $v$ [V]")
        ax2.set_xlabel("time from the fault [s]")
        fig.legend(loc="outside lower center", ncol=3)
        paths.append(figures.save_figure(fig, directory / FAULT_FIGURE, fmt))
    return paths
