"""The full specification of a knee loop: OV and ts on the continuous trajectory, gain and phase margins.

A design meets the specification when, on a stable loop,

* the overshoot over the continuous knee angle (between the samples too) is
  below ``spec.overshoot_pct``,
* the settling time over the continuous knee angle, in ``spec.settling_band``,
  is below ``spec.settling_time_s``,
* the gain margin of ``C(z) G(z)`` is at least ``spec.gain_margin_dB`` and the
  phase margin at least ``spec.phase_margin_deg`` (python-control's
  ``stability_margins`` through :func:`~.margins.loop_margins`).

:func:`spec_ratios` expresses each requirement as a ratio that is below 1
when it holds (``OV / OV_spec``, ``ts / ts_spec``, ``GM_spec / GM``,
``PM_spec / PM``); their maximum, :func:`spec_score`, is what the per-patient
search of :mod:`.patient` minimises and how designs are ranked.
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import StepMetrics
from .specs import DesignSpec

__all__ = ["REQUIREMENTS", "spec_ratios", "spec_score", "failing_requirements", "fast_margins"]

REQUIREMENTS = ("overshoot", "settling_time", "gain_margin", "phase_margin")
UNMET = 1e3
"""Ratio given to a requirement that cannot be judged (unsettled run, no margin, unstable loop)."""


def _ratio_margin(required: float, value: float) -> float:
    if required <= 0.0:
        return 0.0
    if not math.isfinite(value):
        return 0.0 if value > 0 else UNMET  # +inf: the phase never crosses
    if value <= 0.0:
        return UNMET + abs(value)
    return required / value


def spec_ratios(metrics: StepMetrics, margins: dict, spec: DesignSpec, stable: bool = True) -> dict[str, float]:
    """Each requirement as ``value / limit`` (below 1 when met); :data:`UNMET` where undefined."""
    if not stable:
        return dict.fromkeys(REQUIREMENTS, UNMET)
    ov, ts = metrics.overshoot_pct, metrics.settling_time(spec.settling_band)
    return {
        "overshoot": ov / spec.overshoot_pct if math.isfinite(ov) else UNMET,
        "settling_time": ts / spec.settling_time_s if math.isfinite(ts) else UNMET,
        "gain_margin": _ratio_margin(spec.gain_margin_dB, margins["gain_margin_dB"]),
        "phase_margin": _ratio_margin(spec.phase_margin_deg, margins["phase_margin_deg"]),
    }


def spec_score(ratios: dict[str, float]) -> float:
    """The worst requirement's ratio; the specification holds when it is below 1."""
    return float(max(ratios.values()))


def failing_requirements(metrics: StepMetrics, margins: dict, spec: DesignSpec, stable: bool = True,
                         where: str = "") -> list[str]:
    """One phrase per unmet requirement (empty when the design meets the specification)."""
    at = f" ({where})" if where else ""
    if not stable:
        return [f"stability{at}: the closed loop is unstable"]
    out = []
    ov, ts = metrics.overshoot_pct, metrics.settling_time(spec.settling_band)
    if not (math.isfinite(ov) and ov < spec.overshoot_pct):
        out.append(f"overshoot{at}: {ov:.3g} % >= {spec.overshoot_pct:g} %" if math.isfinite(ov)
                   else f"overshoot{at}: undefined (diverged)")
    if not (math.isfinite(ts) and ts < spec.settling_time_s):
        out.append(f"settling time{at}: {ts:.3g} s >= {spec.settling_time_s:g} s "
                   f"({spec.settling_band * 100:g} % band)" if math.isfinite(ts)
                   else f"settling time{at}: not settled within the {spec.horizon_s:g} s horizon")
    gm, pm = margins["gain_margin_dB"], margins["phase_margin_deg"]
    if not gm >= spec.gain_margin_dB:
        out.append(f"gain margin: {gm:.3g} dB < {spec.gain_margin_dB:g} dB")
    if not pm >= spec.phase_margin_deg:
        out.append(f"phase margin: {pm:.3g} deg < {spec.phase_margin_deg:g} deg")
    return out


def fast_margins(loop_num, loop_den, Ts: float, w: np.ndarray) -> tuple[float, float]:
    """``(gain margin [dB], phase margin [deg])`` of ``L = num/den`` on a frequency grid ``w`` [rad/s].

    The same selection as :func:`~.margins.loop_margins` (the phase crossover
    with the least |log GM|, the Nyquist frequency included; the gain
    crossover with the least |PM|), with the crossings found by linear
    interpolation on the grid instead of polynomial roots: about 50 times
    faster, for the inner loop of a search. The searches' results are always
    judged again by :func:`~.margins.loop_margins`.
    """
    z = np.exp(1j * w * Ts)
    loop = np.polyval(loop_num, z) / np.polyval(loop_den, z)
    im, re = loop.imag, loop.real
    gms = []
    idx = np.nonzero(np.signbit(im[:-1]) != np.signbit(im[1:]))[0]
    for i in idx:
        frac = im[i] / (im[i] - im[i + 1])
        r = re[i] + frac * (re[i + 1] - re[i])
        if r < 0.0:
            gms.append(-1.0 / r)
    at_nyquist = complex(np.polyval(loop_num, -1.0) / np.polyval(loop_den, -1.0))
    if at_nyquist.real < 0.0:
        gms.append(-1.0 / at_nyquist.real)
    gms = np.array([g for g in gms if g > 0 and math.isfinite(g)])
    gm_db = float(20.0 * np.log10(gms[np.argmin(np.abs(np.log(gms)))])) if gms.size else math.inf
    mag = np.abs(loop) - 1.0
    idx = np.nonzero(np.signbit(mag[:-1]) != np.signbit(mag[1:]))[0]
    pms = []
    for i in idx:
        frac = mag[i] / (mag[i] - mag[i + 1])
        at = loop[i] + frac * (loop[i + 1] - loop[i])
        pms.append((math.degrees(np.angle(at)) + 180.0 + 180.0) % 360.0 - 180.0)
    pm = float(min(pms, key=abs)) if pms else math.inf
    return gm_db, pm
