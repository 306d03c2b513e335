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
