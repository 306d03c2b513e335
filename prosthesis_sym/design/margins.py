"""Stability of a discrete loop ``L = C(z) G(z)``: every crossover, the margins, the Nyquist count.

:func:`loop_crossovers` lists every gain crossover (``|L| = 1``) and every
phase crossover (``L`` real and negative) on ``0 < omega <= pi/Ts``, from
python-control's ``stability_margins(..., returnall=True)``;
:func:`loop_margins` reads the report's two margins from them, and
:func:`nyquist_count` checks the loop's stability by the Nyquist criterion
with python-control's ``nyquist_response``. The Bode and Nyquist figures
mark exactly what :func:`loop_crossovers` returns.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .pi import ControllerDesign
from .rootlocus import DiscretePlant, polyval_ratio

__all__ = ["Crossovers", "loop_crossovers", "loop_margins", "open_loop", "NyquistCount", "nyquist_count",
           "ON_CIRCLE_TOLERANCE"]

ON_CIRCLE_TOLERANCE = 1e-6
"""Largest relative residual of a crossover python-control reports, checked on the unit circle [-].

``| |L(e^{j omega Ts})| - 1 |`` for a gain crossover, ``|Im L| / |L|`` for a
phase crossover. python-control's polynomial roots of the true crossovers
hold it to about 1e-9; the roots it keeps although they lie off the unit
circle (it accepts ``| |z| - 1 | < eps^(1/n)``, about 0.1 for these loops)
miss it by 1e-2 to 1: the paper's root-locus PID has a "gain crossover" at
4.63 rad/s where ``|L| = 0.21`` (``tests/test_design_figures.py``).
"""


@dataclass(frozen=True)
class Crossovers:
    """Every crossover of the loop ``L = C G`` on ``0 < omega <= pi/Ts``, by increasing frequency.

    Attributes
    ----------
    gain_rad_s : ndarray [rad/s]
        Gain crossovers, where ``|L| = 1``.
    phase_margin_deg : ndarray [deg]
        Phase margin at each gain crossover, python-control's convention
        ``remainder(arg L, 360) - 180`` (negative when ``L`` passes above -1).
    phase_rad_s : ndarray [rad/s]
        Phase crossovers, where ``L`` is real and negative (``arg L = -180 deg`` modulo 360).
    gain_margin : ndarray [-]
        Gain margin ``1 / |L|`` at each phase crossover.
    """

    gain_rad_s: np.ndarray
    phase_margin_deg: np.ndarray
    phase_rad_s: np.ndarray
    gain_margin: np.ndarray

    @property
    def gain_margin_dB(self) -> np.ndarray:
        """The gain margins [dB]."""
        return 20.0 * np.log10(self.gain_margin)


def _loop_tf(plant: DiscretePlant, design: ControllerDesign):
    import control

    return control.tf(list(design.num), list(design.den), design.Ts) * control.tf(
        list(plant.num), list(plant.den), plant.Ts)


def _on_circle(plant: DiscretePlant, design: ControllerDesign, omega: float) -> complex:
    z = np.exp(1j * omega * plant.Ts)
    return polyval_ratio(design.num, design.den, z) * polyval_ratio(plant.num, plant.den, z)


def loop_crossovers(plant: DiscretePlant, design: ControllerDesign) -> Crossovers:
    """Every gain and phase crossover of ``C(z) G(z)`` on the upper unit circle.

    python-control's ``stability_margins(loop, returnall=True, method="poly")``
    (the polynomial method: its ``"frd"`` fallback interpolates a sampled
    response), with three corrections where its root finding is unreliable,
    each shown by a test in ``tests/test_design_figures.py``:

    - a crossover whose root lies off the unit circle is dropped: evaluated
      at ``z = exp(j omega Ts)`` it misses ``|L| = 1`` (or ``Im L = 0``) by
      more than :data:`ON_CIRCLE_TOLERANCE`;
    - a -180 deg "crossing" at omega = 0 is dropped: with the integrator's
      pole at z = 1, ``L(1)`` is infinite, not a phase crossover;
    - the Nyquist frequency (z = -1, where ``L`` is real) is a phase
      crossover whenever ``L(-1) < 0``; python-control misses it there.
    """
    import control

    with warnings.catch_warnings():
        # python-control evaluates L at z = 1 for the omega = 0 crossing and warns about the
        # division by zero (its own errstate overrides numpy's).
        warnings.simplefilter("ignore", RuntimeWarning)
        gms, pms, _, w180, wc, _ = control.stability_margins(_loop_tf(plant, design), returnall=True,
                                                              method="poly")
    nyquist = math.pi / plant.Ts

    def inside(w: float) -> bool:
        return 1e-9 * nyquist < w < nyquist * (1 - 1e-9)

    gain, pm = [], []
    for w, margin in zip(np.asarray(wc, float), np.asarray(pms, float)):
        if inside(w) and abs(abs(_on_circle(plant, design, w)) - 1.0) <= ON_CIRCLE_TOLERANCE:
            gain.append(w)
            pm.append(margin)
    phase, gm = [], []
    for w, margin in zip(np.asarray(w180, float), np.asarray(gms, float)):
        value = _on_circle(plant, design, w) if inside(w) else complex(math.nan)
        if inside(w) and value.real < 0 and abs(value.imag) <= ON_CIRCLE_TOLERANCE * abs(value):
            phase.append(w)
            gm.append(margin)
    at_nyquist = _on_circle(plant, design, nyquist).real  # L(-1) is real: real polynomials at z = -1
    if at_nyquist < 0.0:
        phase.append(nyquist)
        gm.append(1.0 / abs(at_nyquist))
    g_order, p_order = np.argsort(gain, kind="stable"), np.argsort(phase, kind="stable")
    return Crossovers(np.asarray(gain, float)[g_order], np.asarray(pm, float)[g_order],
                      np.asarray(phase, float)[p_order], np.asarray(gm, float)[p_order])


def loop_margins(plant: DiscretePlant, design: ControllerDesign) -> dict[str, float]:
    """Gain margin, phase margin and their crossover frequencies of the loop ``C G``.

    From every crossover of :func:`loop_crossovers`, as python-control picks
    them: the gain margin at the phase crossover whose ``|log GM|`` is least
    (+inf when the phase never crosses -180 deg), the phase margin at the
    gain crossover whose ``|PM|`` is least (+inf without a gain crossover).

    Returns
    -------
    dict
        ``gain_margin`` [-], ``gain_margin_dB`` [dB], ``phase_margin_deg`` [deg],
        ``phase_crossover_rad_s`` [rad/s] (where the gain margin is read) and
        ``gain_crossover_rad_s`` [rad/s] (where the phase margin is read); NaN
        frequencies where there is no crossover.
    """
    c = loop_crossovers(plant, design)
    valid = np.isfinite(c.gain_margin) & (c.gain_margin > 0)
    gms, w180 = c.gain_margin[valid], c.phase_rad_s[valid]
    if gms.size:
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, w_gm = float(gms[k]), float(w180[k])
    else:
        gm, w_gm = math.inf, math.nan
    if c.phase_margin_deg.size:
        k = int(np.argmin(np.abs(c.phase_margin_deg)))
        pm, w_pm = float(c.phase_margin_deg[k]), float(c.gain_rad_s[k])
    else:
        pm, w_pm = math.inf, math.nan
    return {"gain_margin": gm, "gain_margin_dB": 20.0 * math.log10(gm) if math.isfinite(gm) else math.inf,
            "phase_margin_deg": pm, "phase_crossover_rad_s": w_gm, "gain_crossover_rad_s": w_pm}


def open_loop(plant: DiscretePlant, design: ControllerDesign):
    """``C(z) G(z)`` as a python-control state-space system, an integrator's pole exactly at z = 1.

    Not the product of the transfer functions, nor the controller's own
    realization: the roots of a denominator put the integrator's pole of the
    paper's root-locus PID at ``1 + 5e-15``, outside the unit circle, and
    ``nyquist_response`` then indents its contour inside the pole and counts
    it as an unstable open-loop pole. A controller ``num / ((z - 1) q(z))``
    is realized instead as ``z/(z - 1)`` (one state, ``x+ = x + e``) in
    series with ``num / (z q(z))``: the integrator's state is then a row of
    the state matrix with nothing off the diagonal, which the eigenvalue
    solver's balancing isolates, so the pole is exactly 1 (the extra pole at
    z = 0 cancels a zero there and does not change the response).
    """
    import control

    Ts = design.Ts
    den = np.asarray(design.den, float)
    q, remainder = np.polydiv(den, [1.0, -1.0])
    g = control.ss(plant.to_tf())
    if np.max(np.abs(remainder)) > 1e-12 * np.max(np.abs(den)):  # no integrator
        return control.series(control.ss(design.to_tf()), g)
    integrator = control.ss([[1.0]], [[1.0]], [[1.0]], [[1.0]], Ts)
    rest = control.ss(control.tf(list(design.num), list(np.polymul([1.0, 0.0], q)), Ts))
    return control.series(integrator, rest, g)


@dataclass(frozen=True)
class NyquistCount:
    """The Nyquist criterion of a loop, in python-control's convention ``N = P_cl - P_ol``.

    Attributes
    ----------
    response : control.NyquistResponseData
        python-control's ``nyquist_response`` of :func:`open_loop` (its contour
        indented around the integrator's pole at z = 1, which it leaves out of P_ol).
    encirclements : int
        N, clockwise encirclements of -1 by ``L`` on that contour.
    open_loop_unstable : int
        P_ol, open-loop poles the contour encloses (``|z| > 1``).
    closed_loop_unstable : int
        P_cl, closed-loop poles on or outside the unit circle.
    """

    response: object
    encirclements: int
    open_loop_unstable: int
    closed_loop_unstable: int

    @property
    def consistent(self) -> bool:
        """Whether ``N = P_cl - P_ol`` holds."""
        return self.encirclements == self.closed_loop_unstable - self.open_loop_unstable


def nyquist_count(plant: DiscretePlant, design: ControllerDesign, closed_loop_poles) -> NyquistCount:
    """python-control's Nyquist response and count of ``C G``, with P_ol and P_cl beside it.

    Parameters
    ----------
    closed_loop_poles : array_like, complex
        The loop's closed-loop poles (``rootlocus.closed_loop_poles``), counted
        independently of python-control for P_cl.
    """
    import control

    loop = open_loop(plant, design)
    with warnings.catch_warnings():
        # Its own check of N = Z - P: this module's caller reports and tests it instead.
        warnings.filterwarnings("ignore", message="number of encirclements")
        response = control.nyquist_response(loop)
    p_ol = int(np.sum(np.abs(loop.poles()) > 1.0))
    p_cl = int(np.sum(np.abs(np.asarray(closed_loop_poles)) >= 1.0))
    return NyquistCount(response, int(response.count), p_ol, p_cl)
