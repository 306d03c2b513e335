"""Gain and phase margins of a discrete loop ``C(z) G(z)``, robust at the ends of the frequency axis."""

from __future__ import annotations

import math
import warnings

import numpy as np

from .pi import ControllerDesign
from .rootlocus import DiscretePlant, polyval_ratio

__all__ = ["loop_margins"]


def loop_margins(plant: DiscretePlant, design: ControllerDesign) -> dict[str, float]:
    """Gain margin, phase margin and their crossover frequencies of the loop ``C G``.

    python-control's ``stability_margins`` (polynomial method), with two
    corrections at the ends of the frequency axis, where its root finding is
    unreliable:

    - a -180 deg "crossing" at w = 0 is dropped: with the integrator's pole at
      z = 1, ``L(1)`` is infinite, and python-control reports a gain margin of
      about -250 dB (or +inf) for it on some plants: not a phase crossover;
    - the Nyquist frequency (z = -1, where ``L`` is real) is a crossover
      whenever ``L(-1) < 0``; python-control misses it when the phase only
      reaches -180 deg there.

    The gain margin is then taken, as python-control does, at the crossover
    whose |log GM| is least; +inf when the phase never crosses -180 deg.

    Returns
    -------
    dict
        ``gain_margin`` [-], ``gain_margin_dB`` [dB], ``phase_margin_deg`` [deg],
        ``phase_crossover_rad_s`` [rad/s] (where the gain margin is read) and
        ``gain_crossover_rad_s`` [rad/s] (where the phase margin is read); NaN
        frequencies where there is no crossover.
    """
    import control

    loop = control.tf(list(design.num), list(design.den), design.Ts) * control.tf(
        list(plant.num), list(plant.den), plant.Ts)
    with warnings.catch_warnings():
        # python-control evaluates L at z = 1 for that crossing and warns about the
        # division by zero (its own errstate overrides numpy's).
        warnings.simplefilter("ignore", RuntimeWarning)
        gms, pms, _, w180, wc, _ = control.stability_margins(loop, returnall=True)
    nyquist = math.pi / design.Ts
    w180 = np.asarray(w180, float)
    gms = np.asarray(gms, float)
    keep = (w180 > 1e-9) & (w180 < nyquist * (1 - 1e-9))
    w180, gms = w180[keep], gms[keep]
    at_nyquist = polyval_ratio(design.num, design.den, -1.0) * polyval_ratio(plant.num, plant.den, -1.0)
    if at_nyquist.real < 0.0:
        gms = np.append(gms, 1.0 / abs(at_nyquist.real))
        w180 = np.append(w180, nyquist)
    valid = np.isfinite(gms) & (gms > 0)
    gms, w180 = gms[valid], w180[valid]
    if gms.size:
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, w_gm = float(gms[k]), float(w180[k])
    else:
        gm, w_gm = math.inf, math.nan
    pms = np.asarray(pms, float)
    wc = np.asarray(wc, float)
    if pms.size:
        k = int(np.argmin(np.abs(pms)))
        pm, w_pm = float(pms[k]), float(wc[k])
    else:
        pm, w_pm = math.inf, math.nan
    return {"gain_margin": gm, "gain_margin_dB": 20.0 * math.log10(gm) if math.isfinite(gm) else math.inf,
            "phase_margin_deg": pm, "phase_crossover_rad_s": w_gm, "gain_crossover_rad_s": w_pm}
