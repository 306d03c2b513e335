"""Figures of the design reports, in the house style of :mod:`prosthesis_sym.figures`.

``scripts/design_pi.py`` (:func:`write_all`): rootlocus, step, disturbance,
bode, nyquist; ``prosthesis-sym design`` (:func:`write_patient`): rootlocus,
step, bode, nyquist. The loci come from python-control's ``root_locus_map``
(negative gains for the complementary, K < 0, locus: it takes them as they
are), the Bode curves from ``frequency_response`` up to the Nyquist
frequency pi/Ts, the Nyquist curves from ``nyquist_response`` and
``nyquist_plot``; the crossovers they mark are those of
:func:`~.margins.loop_crossovers`, every one of them. The knee angle is the
continuous plant output drawn as a line (:meth:`.loop.Loop.run`), its samples
as dots; the nonlinear leg, which is only integrated from sample to sample
here, as open squares at the samples; the controller torque, held by the
zero-order hold, as the staircase it is.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..figures import PAGE_WIDTH, STYLE, new_figure, save_figure, styled
from ..formatting import label_number
from .margins import Crossovers, loop_crossovers, loop_response, nyquist_count
from .rootlocus import desired_pole

DESIGN_FIGURE_FILES = ("rootlocus.png", "step.png", "disturbance.png", "bode.png", "nyquist.png")
"""The files :func:`write_all` writes (``scripts/design_pi.py --plot``), in the format asked for."""
PATIENT_FIGURE_FILES = ("rootlocus.png", "step.png", "bode.png", "nyquist.png")
"""The files :func:`write_patient` writes (``prosthesis-sym design --plot``), in the format asked for."""

__all__ = ["write_all", "write_patient", "bode_figure", "nyquist_figure", "NYQUIST_RADIUS"]

NYQUIST_RADIUS = 2.5
"""Nyquist plots: ``|L|`` beyond this is drawn compressed onto the circle of this radius (python-control's
``max_curve_magnitude``), so that the arcs closing the curve at the integrator's pole stay in view."""


def _color(i: int) -> str:
    return f"C{i % 10}"


def _unit_circle(ax, color: str = "k", lw: float = 0.8) -> None:
    theta = np.linspace(0.0, 2.0 * np.pi, 400)
    ax.plot(np.cos(theta), np.sin(theta), color=color, ls=":", lw=lw)


def _spec_marks(axes, spec) -> list:
    """The settling band, the overshoot limit and ts on each of ``axes``; returns their legend entries."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    r, band = spec.reference_rad, spec.settling_band
    for a in axes:
        a.axhspan(r * (1 - band), r * (1 + band), color="0.85", lw=0)
        a.axhline(r * (1 + spec.overshoot_pct / 100), color="k", ls=":", lw=0.8)
        a.axvline(spec.settling_time_s, color="k", ls="--", lw=0.8)
    return [
        (Patch(color="0.85"), f"{band * 100:g} % band"),
        (Line2D([], [], color="k", ls=":", lw=0.8), f"OV {spec.overshoot_pct:g} %"),
        (Line2D([], [], color="k", ls="--", lw=0.8), rf"$t_s$ = {spec.settling_time_s:g} s"),
    ]


def _spec_region(ax, spec, color="C2") -> None:
    """Shade the z-plane region where a second-order pole meets OV and ts: ``|z| <= |z_d|``, ``zeta >= zeta_d``.

    The damping ratio and the radius are those of :func:`~.rootlocus.desired_pole` (one formula
    for the design and its figure).
    """
    pole = desired_pole(spec)
    zeta, sigma, ts = pole.xi, pole.xi * pole.wn, spec.sample_time_s
    # Boundary: the constant-zeta spiral out to the constant-sigma circle, and back mirrored.
    wd = np.linspace(0.0, np.pi / ts, 400)
    s_spiral = -zeta / np.sqrt(1 - zeta**2) * wd + 1j * wd
    s_spiral = s_spiral[s_spiral.real <= -sigma]
    z_spiral = np.exp(s_spiral * ts)
    r = pole.radius
    top_angle = np.angle(z_spiral[0]) if z_spiral.size else 0.0
    arc = r * np.exp(1j * np.linspace(0.0, top_angle, 100))
    upper = np.concatenate([arc, z_spiral])
    boundary = np.concatenate([upper, upper[::-1].conj()])
    ax.fill(
        boundary.real,
        boundary.imag,
        color=color,
        alpha=0.15,
        lw=0,
        label=rf"OV and $t_s$ met ($\zeta \geq {zeta:.3f}$, $|z| \leq {r:.3f}$)",
    )


def _z_plane(ax) -> None:
    ax.set_xlim(-1.3, 1.5)
    ax.set_ylim(-1.2, 1.2)
    ax.set_aspect("equal")
    ax.set_xlabel(r"Re $z$")
    ax.set_ylabel(r"Im $z$")


def _legend_below(fig, handles, labels, ncol: int):
    return fig.legend(handles, labels, loc="outside lower center", ncol=ncol)


def _legend_in_spare_axes(fig, axes, used: int, handles, labels):
    """The legend in the first unused panel of ``axes`` when there is one, below the figure otherwise."""
    spare = axes.ravel()[used:]
    for ax in spare:
        ax.axis("off")
    if spare.size:
        spare[0].legend(handles, labels, loc="center", frameon=False)
    else:
        _legend_below(fig, handles, labels, ncol=3)


# --------------------------------------------------------------------------- root locus (design_pi)


def _pi_locus_loop(report):
    """``(z - a)/(z - 1) G(z)`` of the root-locus PI, its gain K left out, and the zero a."""
    import control

    rl = report.rootlocus
    a = rl.zero if rl.exists else rl.complementary_zero
    return control.tf([1.0, -a], [1.0, -1.0], report.plant.Ts) * report.plant.to_tf(), a


def locus_gains(sign: float) -> np.ndarray:
    """Gains of one panel of the design_pi root locus: 0, then ``sign`` times 1e-4 to 1e3."""
    return np.concatenate([[0.0], sign * np.logspace(-4, 3, 1500)])


@styled
def _locus(report, folder: Path, fmt: str) -> Path:
    import control

    plant, rl, pole, spec = report.plant, report.rootlocus, report.pole, report.spec
    loop, a = _pi_locus_loop(report)
    fig, axes = new_figure(1, 2, width=PAGE_WIDTH, aspect=0.56)
    for ax, sign, title in ((axes[0], 1.0, r"$K > 0$ (180° condition)"), (axes[1], -1.0, r"$K < 0$ (0° condition)")):
        # root_locus_map takes negative gains as they are (the roots of den + K num): the K < 0 panel
        # is the complementary locus (tests/design/test_design_figures.py checks it at the design's K).
        loci = np.asarray(control.root_locus_map(loop, gains=locus_gains(sign)).loci)
        _spec_region(ax, spec)
        _unit_circle(ax)
        for j in range(loci.shape[1]):
            ax.plot(loci[:, j].real, loci[:, j].imag, "-", color="C0", lw=1.0, label="root locus" if j == 0 else None)
        op, oz = loop.poles(), loop.zeros()
        ax.plot(op.real, op.imag, "x", color="k", ms=7, label="open-loop poles")
        ax.plot(oz.real, oz.imag, "o", mfc="none", color="k", ms=7, label="open-loop zeros")
        ax.plot(
            [pole.z.real, pole.z.real],
            [pole.z.imag, -pole.z.imag],
            "*",
            color="C3",
            ms=11,
            label=rf"$z_d = {pole.z.real:.4f} \pm {pole.z.imag:.4f}j$",
        )
        if (sign < 0) != rl.exists:
            cl = report.designs[0].poles
            ax.plot(
                cl.real,
                cl.imag,
                "s",
                mfc="none",
                color="C1",
                ms=8,
                mew=1.2,
                label=f"{report.designs[0].design.name}: closed loop at K = {label_number(rl.gain, 4)}",
            )
        _z_plane(ax)
        ax.set_title(title)
    handles: dict[str, Any] = {}  # legend label -> its artist
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    _legend_below(fig, list(handles.values()), list(handles), ncol=3)
    fig.suptitle(rf"Root locus of $K\,(z - a)/(z - 1)\,G(z)$, PI zero $a = {a:.4f}$, $T_s = {plant.Ts:g}$ s")
    return save_figure(fig, folder / "rootlocus.png", fmt)


# --------------------------------------------------------------------------- step and disturbance (design_pi)


def _style_handles(nonlinear: bool, torque: bool = True):
    from matplotlib.lines import Line2D

    out = [
        (Line2D([], [], color="k"), r"linear loop, $\theta_2(t)$ between the samples"),
        (Line2D([], [], color="k", ls="none", marker="o", ms=3), "linear loop, samples"),
    ]
    if nonlinear:
        out.append((Line2D([], [], color="k", ls="none", marker="s", mfc="none", ms=4), "nonlinear leg, samples"))
    if torque:
        out.append((Line2D([], [], color="k", drawstyle="steps-post"), r"$u$ held over $T_s$"))
    return out


@styled
def _responses(report, folder: Path, which: str, fmt: str) -> Path:
    """Three panels: theta2 near the reference, theta2 over the linear loop's full range, the torque."""
    from matplotlib.lines import Line2D

    from .loop import Loop

    spec, plant = report.spec, report.plant
    disturbance = spec.disturbance_Nm if which == "disturbance" else 0.0
    fig, (ax, axf, axu) = new_figure(3, 1, width=PAGE_WIDTH, aspect=1.0, sharex=True, height_ratios=(2, 1.2, 1.2))
    r = spec.reference_rad
    lin_y, lin_u, design_handles = [], [], []
    any_nonlinear = False
    for i, res in enumerate(report.designs):
        color = _color(i)
        dense = Loop(plant, res.design).run(spec, disturbance)
        lin = dense.sampled
        lin_y.append(dense.y)
        lin_u.append(lin.u)
        for a in (ax, axf):
            a.plot(dense.t, dense.y, color=color, lw=1.1)
            a.plot(lin.t, lin.y, "o", color=color, ms=2.0)
        axu.step(lin.t, lin.u, where="post", color=color, lw=1.0)
        if res.nonlinear is not None:
            any_nonlinear = True
            nl = res.nonlinear.step if which == "step" else res.nonlinear.disturbed
            for a in (ax, axf):
                a.plot(nl.t, nl.y, "s", mfc="none", color=color, ms=3.0, mew=0.7)
            axu.plot(nl.t, nl.u, "s", mfc="none", color=color, ms=3.0, mew=0.7)
        design_handles.append((Line2D([], [], color=color), res.design.name))
    marks = _spec_marks((ax, axf), spec)
    for a in (ax, axf):
        a.set_ylabel(r"$\theta_2$ [rad]")
    if which == "disturbance":
        for a in (ax, axf, axu):
            a.axvline(spec.disturbance_time_s, color="C3", ls="-.", lw=0.8)
        marks.append(
            (
                Line2D([], [], color="C3", ls="-.", lw=0.8),
                f"disturbance {label_number(spec.disturbance_Nm)} N m at {spec.disturbance_time_s:g} s",
            )
        )
    ys = np.concatenate(lin_y)
    ys = ys[np.isfinite(ys)]
    span = max(np.max(np.abs(ys)), abs(r)) * 1.1
    axf.set_ylim(-span, span)
    axf.set_title("full range of the linear loop (nonlinear samples beyond it are clipped)")
    near = [y for y in lin_y if np.all(np.isfinite(y)) and np.max(np.abs(y)) < 3 * abs(r)]
    top = max([1.6 * abs(r)] + [1.1 * np.max(np.abs(y)) for y in near])
    lo, hi = sorted((-0.6 * r, np.sign(r) * top))
    ax.set_ylim(lo, hi)
    us = np.concatenate(lin_u)
    us = us[np.isfinite(us)]
    umax = max(np.max(np.abs(us)), 1e-6) * 1.2
    axu.set_ylim(-umax, umax)
    ax.set_xlim(0, min(spec.horizon_s, 10.0))
    axu.set_ylabel(r"$u$ [N m]")
    axu.set_xlabel(r"$t$ [s]")
    entries = design_handles + _style_handles(any_nonlinear) + marks
    _legend_below(fig, [h for h, _ in entries], [lab for _, lab in entries], ncol=3)
    if which == "step":
        title = rf"Knee-angle step of $r$ = {label_number(r)} rad, $T_s$ = {spec.sample_time_s:g} s"
    else:
        title = (
            rf"Step disturbance of {label_number(spec.disturbance_Nm)} N m on $\tau_2$ at "
            rf"{spec.disturbance_time_s:g} s during the $r$ = {label_number(r)} rad step, $T_s$ = {spec.sample_time_s:g} s"
        )
    fig.suptitle(title)
    return save_figure(fig, folder / f"{which}.png", fmt)


# --------------------------------------------------------------------------- Bode


def _nyquist_frequency(Ts: float) -> float:
    """pi/Ts, rounded down until python-control accepts it as not above the Nyquist frequency."""
    w = math.pi / Ts
    while w * Ts > math.pi:
        w = np.nextafter(w, 0.0)
    return float(w)


def _margin_label(name: str, c: Crossovers) -> str:
    def listed(values, unit, freqs):
        if not len(values):
            return None
        return (
            ", ".join(label_number(v) + unit for v in values)
            + " at "
            + ", ".join(label_number(w) for w in freqs)
            + " rad/s"
        )

    pm = listed(c.phase_margin_deg, "°", c.gain_rad_s)
    gm = listed(c.gain_margin_dB, " dB", c.phase_rad_s)
    return f"{name}: PM " + (pm or "none (no gain crossover)") + "; GM " + (gm or "infinite (no phase crossover)")


@styled
def bode_figure(designs, plant, title: str, chosen=None):
    """Bode plot of ``C G`` for every design, every crossover marked (gid ``gain crossovers: <name>``...)."""
    import control
    from matplotlib.lines import Line2D

    nyquist = _nyquist_frequency(plant.Ts)
    all_marks = [loop_crossovers(plant, r.design) for r in designs]
    lowest = min([1e-2] + [0.5 * w for c in all_marks for w in (*c.gain_rad_s, *c.phase_rad_s)])
    fig, (am, ap) = new_figure(2, 1, width=PAGE_WIDTH, aspect=0.82, sharex=True)
    phase_range = [np.inf, -np.inf]
    labels = []
    for i, (res, marks) in enumerate(zip(designs, all_marks)):
        d, color = res.design, _color(i)
        name = d.name + (" (chosen)" if res is chosen else "")
        grid = np.logspace(np.log10(lowest), np.log10(nyquist), 1200)
        grid[-1] = nyquist  # 10 ** log10(w) may round above it
        w = np.union1d(grid, np.concatenate([marks.gain_rad_s, marks.phase_rad_s]).clip(lowest, nyquist))
        response = control.frequency_response(d.to_tf() * plant.to_tf(), w)
        value = np.asarray(response.complex).ravel()
        mag_db = 20.0 * np.log10(np.abs(value))
        phase = np.degrees(np.unwrap(np.angle(value)))
        phase_range = [min(phase_range[0], phase.min()), max(phase_range[1], phase.max())]
        am.semilogx(w, mag_db, color=color)
        ap.semilogx(w, phase, color=color)
        report_margins = res.margins  # the report's margins: the filled marks
        gc, pc = marks.gain_rad_s, marks.phase_rad_s  # the grid w holds them: interp is exact there
        for panel, freqs, ys, decisive, marker, what in (
            (am, gc, np.zeros_like(gc), report_margins["gain_crossover_rad_s"], "o", "gain crossovers"),
            (ap, gc, np.interp(gc, w, phase), report_margins["gain_crossover_rad_s"], "o", "gain crossovers (phase)"),
            (ap, pc, np.interp(pc, w, phase), report_margins["phase_crossover_rad_s"], "^", "phase crossovers"),
            (
                am,
                pc,
                np.interp(pc, w, mag_db),
                report_margins["phase_crossover_rad_s"],
                "^",
                "phase crossovers (magnitude)",
            ),
        ):
            freqs = np.asarray(freqs, float)
            if not freqs.size:
                continue
            filled = np.isclose(freqs, decisive, rtol=1e-12, atol=0.0)
            for sel, face, gid in ((~filled, "white", what), (filled, color, what + ", reported")):
                if sel.any():  # an empty unclipped line has an infinite extent: the layout would collapse
                    # Unclipped, so that a crossover at the Nyquist frequency, the axis' end, shows whole.
                    panel.plot(
                        freqs[sel],
                        ys[sel],
                        marker,
                        mfc=face,
                        color=color,
                        ms=6,
                        mew=1.2,
                        ls="none",
                        clip_on=False,
                        zorder=4,
                        gid=f"{gid}: {d.name}",
                    )
        labels.append((Line2D([], [], color=color), _margin_label(name, marks)))
    am.axhline(0.0, color="k", lw=0.8)
    for k in range(int(np.ceil((phase_range[0] + 180) / 360)), int(np.floor((phase_range[1] + 180) / 360)) + 1):
        ap.axhline(-180.0 + 360.0 * k, color="k", lw=0.6, ls="--")
    ap.set_xlim(lowest, nyquist)
    am.set_ylabel(r"$|C G|$ [dB]")
    ap.set_ylabel(r"$\arg\, C G$ [deg]")
    ap.set_xlabel(r"$\omega$ [rad/s], up to the Nyquist frequency $\pi/T_s$")
    keys = [
        (Line2D([], [], color="k", marker="o", mfc="white", ls="none", ms=6), "gain crossover: PM"),
        (Line2D([], [], color="k", marker="^", mfc="white", ls="none", ms=6), r"phase crossover ($-180°$): GM"),
        (Line2D([], [], color="k", marker="o", ls="none", ms=6), "filled: the margins of the report"),
    ]
    ap.legend([h for h, _ in keys], [lab for _, lab in keys], loc="lower left")
    _legend_below(fig, [h for h, _ in labels], [lab for _, lab in labels], ncol=1)
    fig.suptitle(title)
    return fig


def _bode_title(Ts: float) -> str:
    return rf"Open loop $C(z)\,G(z)$ on $z = e^{{j\omega T_s}}$, $T_s$ = {Ts:g} s: every crossover marked"


# --------------------------------------------------------------------------- Nyquist


@styled
def nyquist_figure(designs, plant, title: str, chosen=None):
    """One Nyquist panel per design (python-control's ``nyquist_plot``), N, P_ol and P_cl in its title."""
    import control
    from matplotlib.lines import Line2D

    n = len(designs)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    legend_below = rows * cols == n  # no spare panel for the legend
    fig, axes = new_figure(
        rows, cols, width=PAGE_WIDTH, aspect=0.43 * rows + (0.2 if legend_below else 0.06), squeeze=False
    )
    limit = NYQUIST_RADIUS * 1.12
    blend = (1.0 - 0.15) * NYQUIST_RADIUS  # python-control's blend_fraction 0.15: unscaled below it
    for i, (ax, res) in enumerate(zip(axes.ravel(), designs)):
        d, color = res.design, _color(i)
        count = nyquist_count(plant, d, res.poles)
        _unit_circle(ax, color="0.55", lw=1.0)  # gray: python-control's black dashed one looked like a mirror
        control.nyquist_plot(
            count.response,
            ax=ax,
            color=color,
            unit_circle=False,
            max_curve_magnitude=NYQUIST_RADIUS,
            arrows=2,
            arrow_size=6,
            rcParams=STYLE,
            show_legend=False,
            label=d.name,
            start_marker="",
            primary_style=["-", "-."],
            mirror_style=["--", ":"],
        )
        ax.plot([-1.0], [0.0], "+", color="r", ms=10, mew=1.6, zorder=5)
        marks = loop_crossovers(plant, d)
        margins = res.margins
        at_gc = np.array([loop_response(plant, d, w) for w in marks.gain_rad_s], complex)
        at_pc = -1.0 / marks.gain_margin
        for values, freqs, decisive, marker, what in (
            (at_gc, marks.gain_rad_s, margins["gain_crossover_rad_s"], "o", "gain crossovers"),
            (at_pc.astype(complex), marks.phase_rad_s, margins["phase_crossover_rad_s"], "^", "phase crossovers"),
        ):
            keep = np.abs(values) <= blend  # beyond it the curve is drawn compressed: see the Bode plot
            filled = np.isclose(freqs, decisive, rtol=1e-12, atol=0.0)
            for sel, face in ((keep & ~filled, "white"), (keep & filled, color)):
                ax.plot(
                    values[sel].real,
                    values[sel].imag,
                    marker,
                    color=color,
                    mfc=face,
                    ms=6,
                    mew=1.2,
                    ls="none",
                    zorder=4,
                    gid=f"{what}: {d.name}",
                )
        ax.set_xlim(-limit, limit)
        ax.set_ylim(-limit, limit)
        ax.set_aspect("equal")
        ax.set_xlabel(r"Re $L$")
        ax.set_ylabel(r"Im $L$" if i % cols == 0 else "")
        verdict = "stable" if count.closed_loop_unstable == 0 else "UNSTABLE"
        if not count.consistent:
            verdict += r", $N \neq P_\mathrm{cl} - P_\mathrm{ol}$!"
        pm = margins["phase_margin_deg"]
        name = d.name + (" (chosen)" if res is chosen else "")
        ax.set_title(
            f"{name}\n" + rf"$N = {count.encirclements}$, $P_\mathrm{{ol}} = {count.open_loop_unstable}$, "
            rf"$P_\mathrm{{cl}} = {count.closed_loop_unstable}$: {verdict}"
            + "\n"
            + (f"PM {label_number(pm)}°" if math.isfinite(pm) else "no gain crossover")
        )
    keys = [
        (Line2D([], [], color="k"), r"$L(e^{j\omega T_s})$, $0 \leq \omega \leq \pi/T_s$"),
        (Line2D([], [], color="k", ls="--"), r"mirror, $\omega < 0$"),
        (Line2D([], [], color="k", ls="-."), rf"$|L| > {NYQUIST_RADIUS:g}$, drawn at radius {NYQUIST_RADIUS:g}"),
        (Line2D([], [], color="k", ls=":"), "its mirror"),
        (Line2D([], [], color="r", marker="+", ls="none", ms=10, mew=1.6), r"the point $-1$"),
        (Line2D([], [], color="0.55", ls=":", lw=1.0), "unit circle"),
        (Line2D([], [], color="k", marker="o", mfc="white", ls="none", ms=6), "gain crossover (PM)"),
        (Line2D([], [], color="k", marker="^", mfc="white", ls="none", ms=6), "phase crossover (GM)"),
        (Line2D([], [], color="k", marker="o", ls="none", ms=6), "filled: the report's margin"),
    ]
    _legend_in_spare_axes(fig, axes, n, [h for h, _ in keys], [lab for _, lab in keys])
    fig.suptitle(title)
    return fig


def _nyquist_title() -> str:
    return (
        r"Nyquist plots of $L = C(z)\,G(z)$: $N$ clockwise encirclements of $-1$, "
        r"$N = P_\mathrm{cl} - P_\mathrm{ol}$"
        + "\n"
        + r"$P_\mathrm{ol}$, $P_\mathrm{cl}$: unstable open- and closed-loop poles ($|z| > 1$; $|z| \geq 1$)"
    )


def write_all(report, folder: Path, fmt: str = "png") -> list[Path]:
    """The figures of ``scripts/design_pi.py``: rootlocus, step, disturbance, bode, nyquist."""
    return [
        _locus(report, folder, fmt),
        _responses(report, folder, "step", fmt),
        _responses(report, folder, "disturbance", fmt),
        save_figure(bode_figure(report.designs, report.plant, _bode_title(report.plant.Ts)), folder / "bode.png", fmt),
        save_figure(nyquist_figure(report.designs, report.plant, _nyquist_title()), folder / "nyquist.png", fmt),
    ]


# --------------------------------------------------------------------------- one patient (prosthesis-sym design)


@styled
def _patient_locus(report, folder: Path, fmt: str) -> Path:
    import control

    plant = report.plant.to_tf()
    n = len(report.designs)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig, axes = new_figure(rows, cols, width=PAGE_WIDTH, aspect=0.31 * rows + 0.05, squeeze=False)
    for i, (ax, res) in enumerate(zip(axes.ravel(), report.designs)):
        d = res.design
        loop = d.to_tf() * plant
        gains = np.concatenate([[0.0], np.logspace(-3, 1.5, 600)])  # multiples of the design's gain (k = 1)
        loci = np.asarray(control.root_locus_map(loop, gains=gains).loci)
        _spec_region(ax, report.spec)
        _unit_circle(ax)
        for j in range(loci.shape[1]):
            ax.plot(
                loci[:, j].real,
                loci[:, j].imag,
                "-",
                lw=0.9,
                color="C0",
                label=r"locus of $k\,C(z)\,G(z)$" if j == 0 else None,
            )
        op, oz = loop.poles(), loop.zeros()
        ax.plot(op.real, op.imag, "x", color="k", ms=6, label="open-loop poles")
        ax.plot(oz.real, oz.imag, "o", mfc="none", color="k", ms=6, label="open-loop zeros")
        cl = res.poles
        ax.plot(cl.real, cl.imag, "s", mfc="none", color="C3", ms=7, mew=1.1, label="closed loop ($k$ = 1)")
        _z_plane(ax)
        if i % cols:
            ax.set_ylabel("")
        mark = " (chosen)" if res is report.chosen_design else ""
        ax.set_title(f"{d.name}{mark}")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    _legend_in_spare_axes(fig, axes, n, handles, labels)
    fig.suptitle(rf"Root loci of $k\,C(z)\,G(z)$ for each design, $T_s$ = {report.plant.Ts:g} s")
    return save_figure(fig, folder / "rootlocus.png", fmt)


@styled
def _patient_steps(report, folder: Path, fmt: str) -> Path:
    from matplotlib.lines import Line2D

    from .loop import Loop

    spec = report.spec
    fig, ax = new_figure(1, 1, width=PAGE_WIDTH, aspect=0.62)
    r = spec.reference_rad
    entries = []
    any_nonlinear = False
    for i, res in enumerate(report.designs):
        if not res.stable:
            continue
        color = _color(i)
        dense = Loop(report.plant, res.design).run(spec)
        chosen = res is report.chosen_design
        ax.plot(dense.t, dense.y, color=color, lw=2.0 if chosen else 1.1, zorder=3 if chosen else 2)
        ax.plot(dense.sampled.t, dense.sampled.y, "o", ms=2.0, color=color)
        if res.nonlinear is not None:
            any_nonlinear = True
            nl = res.nonlinear.step
            ax.plot(nl.t, nl.y, "s", mfc="none", color=color, ms=3.0, mew=0.7)
        entries.append(
            (Line2D([], [], color=color, lw=2.0 if chosen else 1.1), res.design.name + (" (chosen)" if chosen else ""))
        )
    entries += _style_handles(any_nonlinear, torque=False) + _spec_marks((ax,), spec)
    ax.set_xlim(0, min(spec.horizon_s, 5 * spec.settling_time_s))
    lo, hi = sorted((-0.2 * r, 1.6 * r))
    ax.set_ylim(lo, hi)
    ax.set_xlabel(r"$t$ [s]")
    ax.set_ylabel(r"$\theta_2$ [rad]")
    _legend_below(fig, [h for h, _ in entries], [lab for _, lab in entries], ncol=3)
    fig.suptitle(
        rf"Knee-angle step of $r$ = {label_number(r)} rad for each stable design, $T_s$ = {spec.sample_time_s:g} s"
    )
    return save_figure(fig, folder / "step.png", fmt)


def write_patient(report, folder: Path, fmt: str = "png") -> list[Path]:
    """The figures of ``prosthesis-sym design``: rootlocus, step, bode, nyquist."""
    chosen = report.chosen_design
    return [
        _patient_locus(report, folder, fmt),
        _patient_steps(report, folder, fmt),
        save_figure(
            bode_figure(report.designs, report.plant, _bode_title(report.plant.Ts), chosen), folder / "bode.png", fmt
        ),
        save_figure(
            nyquist_figure(report.designs, report.plant, _nyquist_title(), chosen), folder / "nyquist.png", fmt
        ),
    ]
