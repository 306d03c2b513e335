"""Figures of the design report (matplotlib Agg, atomic writes)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..figures import save_figure  # noqa: E402

__all__ = ["write_all"]

_STYLES = ("C0", "C1", "C2", "C3", "C4")


def _save(fig, path: Path) -> Path:
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def _locus(report, folder: Path) -> Path:
    plant, rl, pole = report.plant, report.rootlocus, report.pole
    a = rl.zero if rl.exists else rl.complementary_zero
    num_c, den_c = np.array([1.0, -a]), np.array([1.0, -1.0])
    ng, dg = np.polymul(num_c, plant.num), np.polymul(den_c, plant.den)
    ng = np.concatenate([np.zeros(len(dg) - len(ng)), ng])
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2))
    theta = np.linspace(0, 2 * np.pi, 400)
    for ax, sign, title in ((axes[0], 1.0, "K > 0 (180 deg condition)"), (axes[1], -1.0, "K < 0 (0 deg condition)")):
        gains = sign * np.concatenate([np.logspace(-4, 3, 1500)])
        roots = np.array([np.sort_complex(np.roots(dg + k * ng)) for k in gains])
        for j in range(roots.shape[1]):
            ax.plot(roots[:, j].real, roots[:, j].imag, ".", ms=1.5, color="C0")
        ax.plot(np.cos(theta), np.sin(theta), "k:", lw=0.8)
        op = np.roots(dg)
        oz = np.roots(ng[np.argmax(np.abs(ng) > 0):])
        ax.plot(op.real, op.imag, "x", color="k", ms=8, label="open-loop poles")
        ax.plot(oz.real, oz.imag, "o", mfc="none", color="k", ms=8, label="open-loop zeros")
        ax.plot([pole.z.real, pole.z.real], [pole.z.imag, -pole.z.imag], "*", color="C3", ms=14,
                label=f"z_d = {pole.z.real:.4f} ± {pole.z.imag:.4f}j")
        if (sign < 0) != rl.exists:
            cl = report.designs[0].poles
            ax.plot(cl.real, cl.imag, "s", mfc="none", color="C2", ms=9, label=f"closed loop at K = {rl.gain:.3f}")
        ax.set_xlim(-1.3, 1.5)
        ax.set_ylim(-1.2, 1.2)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        ax.set_title(f"PI zero a = {a:.4f}: {title}")
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle("Root locus of K (z - a)/(z - 1) G(z), Ts = %g s" % plant.Ts)
    fig.tight_layout()
    return _save(fig, folder / "rootlocus.png")


def _responses(report, folder: Path, which: str) -> Path:
    """Three panels: theta2 near the reference, theta2 over the full linear range, torque."""
    spec = report.spec
    fig, (ax, axf, axu) = plt.subplots(3, 1, figsize=(9, 9.5), sharex=True, height_ratios=(2, 1.2, 1.2))
    r = spec.reference_rad
    lin_y, lin_u = [], []
    for i, res in enumerate(report.designs):
        color = _STYLES[i % len(_STYLES)]
        lin = res.linear.step if which == "step" else res.linear.disturbed
        lin_y.append(lin.y)
        lin_u.append(lin.u)
        for a in (ax, axf):
            a.step(lin.t, lin.y, where="post", color=color, label=f"{res.design.name} (linear)")
        axu.step(lin.t, lin.u, where="post", color=color)
        if res.nonlinear is not None:
            nl = res.nonlinear.step if which == "step" else res.nonlinear.disturbed
            for a in (ax, axf):
                a.plot(nl.t, nl.y, "o", ms=2.5, color=color, label=f"{res.design.name} (nonlinear leg)")
            axu.plot(nl.t, nl.u, "o", ms=2, color=color)
    band = spec.settling_band
    for a in (ax, axf):
        a.axhspan(r * (1 - band), r * (1 + band), color="0.85", label=f"{band * 100:g} % band")
        a.axhline(r * (1 + spec.overshoot_pct / 100), color="k", ls=":", lw=0.8,
                  label=f"OV {spec.overshoot_pct:g} %")
        a.axvline(spec.settling_time_s, color="k", ls="--", lw=0.8, label=f"ts {spec.settling_time_s:g} s")
        a.grid(alpha=0.3)
        a.set_ylabel("theta2 [rad]")
    for a in (ax, axf, axu):
        if which == "disturbance":
            a.axvline(spec.disturbance_time_s, color="C3", ls="-.", lw=0.8,
                      label=f"disturbance {spec.disturbance_Nm:g} N m" if a is ax else None)
    ys = np.concatenate(lin_y)
    ys = ys[np.isfinite(ys)]
    span = max(np.max(np.abs(ys)), abs(r)) * 1.1
    axf.set_ylim(-span, span)
    axf.set_title("full range of the linear responses (nonlinear points beyond it clipped)", fontsize=9)
    near = [y for y in lin_y if np.all(np.isfinite(y)) and np.max(np.abs(y)) < 3 * abs(r)]
    top = max([1.6 * abs(r)] + [1.1 * np.max(np.abs(y)) for y in near])
    lo, hi = sorted((-0.6 * r, np.sign(r) * top))
    ax.set_ylim(lo, hi)
    us = np.concatenate(lin_u)
    us = us[np.isfinite(us)]
    umax = max(np.max(np.abs(us)), 1e-6) * 1.2
    axu.set_ylim(-umax, umax)
    ax.set_xlim(0, min(spec.horizon_s, 10.0))
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    axu.set_ylabel("controller torque u [N m]")
    axu.set_xlabel("t [s]")
    axu.grid(alpha=0.3)
    title = ("Figure 7: step response" if which == "step" else
             f"Figure 8: {spec.disturbance_Nm:g} N m step on tau2 at {spec.disturbance_time_s:g} s")
    ax.set_title(f"{title} (r = {r:g} rad, Ts = {spec.sample_time_s:g} s, sampled and held)")
    fig.tight_layout()
    return _save(fig, folder / ("step.png" if which == "step" else "disturbance.png"))


def _bode(report, folder: Path) -> Path:
    plant = report.plant
    w = np.logspace(-2, np.log10(np.pi / plant.Ts), 800)
    z = np.exp(1j * w * plant.Ts)
    fig, (am, ap) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i, res in enumerate(report.designs):
        d = res.design
        loop = np.array([d(zz) * plant(zz) for zz in z])
        mg = res.margins
        label = (f"{d.name}: GM {mg['gain_margin_dB']:.3g} dB at {mg['phase_crossover_rad_s']:.3g} rad/s, "
                 f"PM {mg['phase_margin_deg']:.3g} deg at {mg['gain_crossover_rad_s']:.3g} rad/s")
        color = _STYLES[i % len(_STYLES)]
        am.semilogx(w, 20 * np.log10(np.abs(loop)), color=color, label=label)
        ap.semilogx(w, np.degrees(np.unwrap(np.angle(loop))), color=color)
        if np.isfinite(mg["gain_crossover_rad_s"]):
            am.axvline(mg["gain_crossover_rad_s"], color=color, ls=":", lw=0.8)
            ap.axvline(mg["gain_crossover_rad_s"], color=color, ls=":", lw=0.8)
    am.axhline(0, color="k", lw=0.8)
    for k in (-180, -540, 180):
        ap.axhline(k, color="k", lw=0.6, ls="--")
    am.set_ylabel("|C G| [dB]")
    ap.set_ylabel("arg C G [deg]")
    ap.set_xlabel("omega [rad/s] (up to the Nyquist frequency pi/Ts)")
    am.legend(fontsize=7)
    am.grid(alpha=0.3, which="both")
    ap.grid(alpha=0.3, which="both")
    am.set_title("Open loop C(z) G(z) on z = exp(j omega Ts), with stability margins")
    fig.tight_layout()
    return _save(fig, folder / "bode.png")


def write_all(report, folder: Path) -> list[Path]:
    return [_locus(report, folder), _responses(report, folder, "step"),
            _responses(report, folder, "disturbance"), _bode(report, folder)]


# --------------------------------------------------------------------------- one patient (prosthesis-sym design)

def _spec_region(ax, spec, color="C2") -> None:
    """Shade the z-plane region where a second-order pole meets OV and ts: |z| < exp(-4 Ts/ts), zeta >= zeta_spec."""
    log_ov = np.log(spec.overshoot_pct / 100.0)
    zeta = -log_ov / np.sqrt(np.pi ** 2 + log_ov ** 2)
    sigma = 4.0 / spec.settling_time_s  # xi wn of the envelope settling in ts (2 % band)
    ts = spec.sample_time_s
    # Boundary: the constant-zeta spiral out to the constant-sigma circle, and back mirrored.
    wd = np.linspace(0.0, np.pi / ts, 400)
    s_spiral = -zeta / np.sqrt(1 - zeta ** 2) * wd + 1j * wd
    s_spiral = s_spiral[s_spiral.real <= -sigma]
    z_spiral = np.exp(s_spiral * ts)
    r = np.exp(-sigma * ts)
    top_angle = np.angle(z_spiral[0]) if z_spiral.size else 0.0
    arc = r * np.exp(1j * np.linspace(0.0, top_angle, 100))
    upper = np.concatenate([arc, z_spiral])
    boundary = np.concatenate([upper, upper[::-1].conj()])
    ax.fill(boundary.real, boundary.imag, color=color, alpha=0.15,
            label=f"spec region (zeta >= {zeta:.3f}, |z| <= {r:.3f})")


def _patient_locus(report, folder: Path) -> Path:
    import control

    plant = report.plant.to_tf()
    n = len(report.designs)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 5.0 * rows), squeeze=False)
    theta = np.linspace(0, 2 * np.pi, 400)
    for ax, res in zip(axes.ravel(), report.designs):
        d = res.design
        loop = d.to_tf() * plant
        gains = np.concatenate([[0.0], np.logspace(-3, 1.5, 600)])  # multiples of the design's gain (k = 1)
        rl = control.root_locus_map(loop, gains=gains)
        loci = np.asarray(rl.loci)
        for j in range(loci.shape[1]):
            ax.plot(loci[:, j].real, loci[:, j].imag, "-", lw=0.9, color="C0")
        _spec_region(ax, report.spec)
        _zgrid(ax)
        ax.plot(np.cos(theta), np.sin(theta), "k:", lw=0.8)
        op, oz = loop.poles(), loop.zeros()
        ax.plot(op.real, op.imag, "x", color="k", ms=8, label="open-loop poles")
        ax.plot(oz.real, oz.imag, "o", mfc="none", color="k", ms=8, label="open-loop zeros")
        cl = res.poles
        ax.plot(cl.real, cl.imag, "s", mfc="none", color="C3", ms=9, label="closed loop (gain 1)")
        ax.set_xlim(-1.3, 1.5)
        ax.set_ylim(-1.2, 1.2)
        ax.set_aspect("equal")
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        mark = " (chosen)" if res is report.chosen_design else ""
        ax.set_title(f"{d.name}{mark}: locus of k C(z) G(z)", fontsize=9)
        ax.legend(fontsize=6, loc="lower left")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(f"Root loci (python-control root_locus_map), Ts = {report.plant.Ts:g} s")
    fig.tight_layout()
    return _save(fig, folder / "rootlocus.png")


def _zgrid(ax) -> None:
    """python-control's z-plane grid of constant zeta and wn on ``ax``."""
    import control.grid

    control.grid.zgrid(ax=ax)


def _patient_steps(report, folder: Path) -> Path:
    from .intersample import simulate_linear_dense

    spec = report.spec
    fig, ax = plt.subplots(figsize=(9, 5.5))
    r = spec.reference_rad
    for i, res in enumerate(report.designs):
        if not res.stable:
            continue
        color = _STYLES[i % len(_STYLES)]
        dense = simulate_linear_dense(report.plant, res.design.num, res.design.den, spec)
        ax.plot(dense.t, dense.y, color=color, lw=1.0, label=f"{res.design.name} (linear, continuous)")
        ax.plot(dense.sampled.t, dense.sampled.y, "o", ms=2.5, color=color)
    ax.axhspan(r * (1 - spec.settling_band), r * (1 + spec.settling_band), color="0.85",
               label=f"{spec.settling_band * 100:g} % band")
    ax.axhline(r * (1 + spec.overshoot_pct / 100), color="k", ls=":", lw=0.8, label=f"OV {spec.overshoot_pct:g} %")
    ax.axvline(spec.settling_time_s, color="k", ls="--", lw=0.8, label=f"ts {spec.settling_time_s:g} s")
    ax.set_xlim(0, min(spec.horizon_s, 5 * spec.settling_time_s))
    ax.set_ylim(-0.2 * abs(r), 1.6 * abs(r))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("theta2 [rad]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Step response between the samples (lines) and at them (dots)")
    fig.tight_layout()
    return _save(fig, folder / "step.png")


def write_patient(report, folder: Path) -> list[Path]:
    return [_patient_locus(report, folder), _patient_steps(report, folder), _bode(report, folder)]
