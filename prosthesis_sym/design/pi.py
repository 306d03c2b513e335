"""Digital PI (and PID) knee controllers: root-locus placement and gain search.

Controller forms (all in descending powers of z, sampling period Ts):

    PI    C(z) = Kp + Ki Ts z / (z - 1)
               = (Kp + Ki Ts) (z - a) / (z - 1),      a = Kp / (Kp + Ki Ts)

    PID   C(z) = Kp + Ki Ts z / (z - 1) + Kd (1 - p)/Ts (z - 1) / (z - p)

The PI integrator is the backward-Euler (rectangular, current error included)
sum; the PID derivative is the ZOH equivalent of ``Kd s / (Tf s + 1)``, with
the filter pole ``p = exp(-Ts / Tf)``. The forms themselves (their transfer
functions and their sample-by-sample steps) are the control layer's laws,
:mod:`prosthesis_sym.control.laws`; this module chooses their gains.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.signal import lfilter

from ..control.laws import PI, PID, FeedbackLaw
from .rootlocus import (DesiredPole, DiscretePlant, closed_loop_poles, required_controller_angle_deg,
                        wrap_deg)
from .specs import DesignSpec

__all__ = [
    "ControllerDesign",
    "RootLocusPI",
    "PISearch",
    "pi_design",
    "pid_design",
    "rootlocus_pi",
    "search_pi",
    "rootlocus_pid",
    "spec_cost",
    "OVERSHOOT_MARGIN",
    "closed_loop_step",
    "DEFAULT_FILTER_TIME_FACTOR",
]

log = logging.getLogger(__name__)

DEFAULT_FILTER_TIME_FACTOR = 1.0
"""Derivative filter time constant of the PID as a multiple of Ts (Tf = Ts, p = exp(-1))."""


@dataclass(frozen=True)
class ControllerDesign:
    """One discrete controller, with how it was obtained.

    Attributes
    ----------
    name : str
        Short label used in tables, JSON and figures.
    kind : {"PI", "PID"}
    Kp : float [N m/rad]
    Ki : float [N m/(rad s)]
    Kd : float or None [N m s/rad]
    filter_pole : float or None [-]
        Pole p of the PID's derivative filter.
    Ts : float [s]
    num, den : tuple of float
        ``C(z)`` in descending powers of z.
    placement : str
        One line saying how the gains were chosen.
    """

    name: str
    kind: str
    Kp: float
    Ki: float
    Ts: float
    num: tuple[float, ...]
    den: tuple[float, ...]
    placement: str
    Kd: float | None = None
    filter_pole: float | None = None

    @property
    def zeros(self) -> np.ndarray:
        return np.roots(self.num) if len(self.num) > 1 else np.zeros(0)

    def __call__(self, z: complex) -> complex:
        return complex(np.polyval(self.num, z) / np.polyval(self.den, z))

    def to_tf(self):
        """``C(z)`` as a python-control ``TransferFunction`` with ``dt = Ts``."""
        import control

        return control.tf(list(map(float, self.num)), list(map(float, self.den)), self.Ts)

    @property
    def law(self) -> FeedbackLaw:
        """The control layer's law with these gains (what the knee controller runs)."""
        if self.kind == "PID":
            return PID(self.Kp, self.Ki, self.Kd, self.filter_pole, self.Ts)
        return PI(self.Kp, self.Ki, self.Ts)


def pi_design(Kp: float, Ki: float, Ts: float, name: str = "PI", placement: str = "given") -> ControllerDesign:
    """The PI ``C(z) = Kp + Ki Ts z/(z - 1)`` as a :class:`ControllerDesign`."""
    num, den = PI(float(Kp), float(Ki), float(Ts)).transfer_function()
    return ControllerDesign(name, "PI", float(Kp), float(Ki), float(Ts), num, den, placement)


def pid_design(Kp: float, Ki: float, Kd: float, filter_pole: float, Ts: float, name: str = "PID",
               placement: str = "given") -> ControllerDesign:
    """The filtered PID of the module docstring over the common denominator ``(z - 1)(z - p)``."""
    law = PID(float(Kp), float(Ki), float(Kd), float(filter_pole), float(Ts))
    num, den = law.transfer_function()
    return ControllerDesign(name, "PID", law.Kp, law.Ki, law.Ts, num, den, placement, Kd=law.Kd,
                            filter_pole=law.filter_pole)


# --------------------------------------------------------------------------- root-locus PI

@dataclass(frozen=True)
class RootLocusPI:
    """The root-locus PI at z_d and whether it exists.

    Attributes
    ----------
    plant_angle_deg : float [deg]
        ``arg G(z_d)``.
    plant_magnitude : float [rad/(N m)]
        ``|G(z_d)|``.
    controller_angle_deg : float [deg]
        Angle the controller must add, ``-180 - arg G(z_d)`` in (-360, 0].
    integrator_angle_deg : float [deg]
        ``arg(z_d - 1)``, subtracted by the PI's pole at 1.
    zero_angle_deg : float [deg]
        ``arg(z_d - a)`` the PI zero a must produce with K > 0.
    exists : bool
        A real zero with K > 0 satisfies the angle condition, i.e. the zero
        angle lies in (0, 180) deg (z_d is in the upper half plane).
    zero : float or None
        That zero a (K > 0), None if it does not exist.
    complementary_zero : float or None
        Zero of the 0 deg (K < 0) locus through z_d, used when ``exists`` is False.
    gain : float
        K of ``C = K (z - a)/(z - 1)`` from the magnitude condition (negative on the 0 deg locus).
    design : ControllerDesign
        The placed PI: the K > 0 one if it exists, else the K < 0 one.
    """

    plant_angle_deg: float
    plant_magnitude: float
    controller_angle_deg: float
    integrator_angle_deg: float
    zero_angle_deg: float
    exists: bool
    zero: float | None
    complementary_zero: float | None
    gain: float
    design: ControllerDesign


def _zero_for_angle(z: complex, angle_rad: float) -> float | None:
    """Real a with ``arg(z - a) = angle`` (mod 2 pi), for Im z > 0; None if none exists."""
    s = math.sin(angle_rad)
    if s <= 1e-12:
        return None
    return z.real - z.imag * math.cos(angle_rad) / s


def rootlocus_pi(plant: DiscretePlant, pole: DesiredPole, name: str = "root-locus PI") -> RootLocusPI:
    """Place the PI zero by the angle condition and its gain by the magnitude condition at z_d.

    With ``C = K (z - a)/(z - 1)``, K > 0, the angle condition reads
    ``arg(z_d - a) - arg(z_d - 1) + arg G(z_d) = -180 deg``. A real a exists
    only if the required ``arg(z_d - a)`` lies in (0, 180) deg. Otherwise the
    same point lies on the complementary (K < 0, 0 deg) locus, whose zero is
    returned instead, flagged by ``exists = False``.
    """
    z = pole.z
    g = plant(z)
    phi_c = required_controller_angle_deg(plant, z)
    integ = math.degrees(np.angle(z - 1.0))
    theta = wrap_deg(phi_c + integ, 360.0)  # in (0, 360]
    a = _zero_for_angle(z, math.radians(theta))
    exists = a is not None
    comp = None
    if exists:
        gain = abs(z - 1.0) / (abs(z - a) * abs(g))
        placement = (f"root locus (K > 0): zero a = {a:.4f} from the angle condition, "
                     f"K = {gain:.4f} from the magnitude condition at z_d")
    else:
        comp = _zero_for_angle(z, math.radians(theta - 180.0))
        a = comp
        gain = -abs(z - 1.0) / (abs(z - a) * abs(g))
        placement = (f"complementary root locus (K < 0, 0 deg condition): no real zero gives -180 deg; "
                     f"zero a = {a:.4f}, K = {gain:.4f} place z_d")
    kp = gain * a
    ki = gain * (1.0 - a) / plant.Ts
    design = pi_design(kp, ki, plant.Ts, name=name, placement=placement)
    return RootLocusPI(math.degrees(np.angle(g)), abs(g), phi_c, integ, theta, exists,
                       a if exists else None, comp, gain, design)


# --------------------------------------------------------------------------- gain search

@dataclass(frozen=True)
class PISearch:
    """Result of the search over (Kp, Ki).

    Attributes
    ----------
    design : ControllerDesign
        The best PI found.
    cost : float [-]
        :func:`spec_cost`; below 1 means both specifications are met on the
        linear discrete loop.
    found : bool
        The best PI meets OV and ts by the sample-based metrics of :mod:`.metrics`.
    evaluated : int
        Number of (Kp, Ki) pairs simulated.
    box : tuple of float
        ``(Kp_min, Kp_max, Ki_min, Ki_max)`` of the grid.
    """

    design: ControllerDesign
    cost: float
    found: bool
    evaluated: int
    box: tuple[float, float, float, float] = field(default=(0, 0, 0, 0))


def closed_loop_step(plant: DiscretePlant, num_c, den_c, n: int) -> np.ndarray:
    """Unit-step output samples y[0..n] of ``CG/(1 + CG)`` by direct filtering (fast, for searches)."""
    ng = np.polymul(num_c, plant.num)
    char = np.polyadd(np.polymul(den_c, plant.den), ng)
    ng = np.concatenate([np.zeros(len(char) - len(ng)), ng])
    return lfilter(ng / char[0], char / char[0], np.ones(n + 1))


OVERSHOOT_MARGIN = 0.99
"""The searches aim at OV <= 0.99 OV_spec, so that no design sits on the strict limit."""


def spec_cost(plant: DiscretePlant, num_c, den_c, spec: DesignSpec) -> float:
    """Search cost ``t_s / ts_spec + 100 max(0, OV / (0.99 OV_spec) - 1)`` (inf if unstable).

    ``t_s`` is the settling time in ``spec.settling_band``, interpolated
    between the last sample outside the band and the next one so that the cost
    varies smoothly with the gains; whether a design meets the specifications
    is always decided by the sample-based metrics of :mod:`.metrics`.
    """
    if np.max(np.abs(closed_loop_poles(plant, num_c, den_c))) >= 1.0:
        return math.inf
    y = closed_loop_step(plant, num_c, den_c, spec.samples)
    if not np.all(np.isfinite(y)):
        return math.inf
    overshoot = max(0.0, (y.max() - 1.0) * 100.0)
    err = np.abs(y - 1.0)
    outside = np.nonzero(err >= spec.settling_band)[0]
    if outside.size == 0:
        t_settle = 0.0
    elif outside[-1] + 1 >= err.size:
        t_settle = spec.horizon_s * (1.0 + err[-1])  # unsettled: worse the farther out
    else:
        k = outside[-1]
        frac = (err[k] - spec.settling_band) / max(err[k] - err[k + 1], 1e-12)
        t_settle = (k + min(frac, 1.0)) * spec.sample_time_s
    penalty = 100.0 * max(0.0, overshoot / (OVERSHOOT_MARGIN * spec.overshoot_pct) - 1.0)
    return float(t_settle / spec.settling_time_s + penalty)


def search_pi(plant: DiscretePlant, spec: DesignSpec, name: str = "searched PI",
              grid: int = 61) -> PISearch:
    """Search (Kp, Ki) for a PI meeting OV and ts (in ``spec.settling_band``) on the linear loop.

    A ``grid x grid`` scan of ``Kp in [-2, 12] / G(1)`` and ``Ki in [0, 40] / (G(1) ts)``
    (a box scaled by the plant's static gain G(1), so that it does not depend on
    the units of a particular leg), then Nelder-Mead from the five best points.
    """
    g1 = abs(plant(1.0 + 0j))
    kp_range = (-2.0 / g1, 12.0 / g1)
    ki_range = (0.0, 40.0 / (g1 * spec.settling_time_s))
    best: list[tuple[float, float, float]] = []
    count = 0
    for kp in np.linspace(*kp_range, grid):
        for ki in np.linspace(*ki_range, grid):
            d = pi_design(kp, ki, plant.Ts)
            c = spec_cost(plant, d.num, d.den, spec)
            count += 1
            if math.isfinite(c):
                best.append((c, kp, ki))
    best.sort()

    def cost(v: np.ndarray) -> float:
        d = pi_design(v[0], v[1], plant.Ts)
        return min(spec_cost(plant, d.num, d.den, spec), 1e6)

    candidates = list(best[:5])
    for c0, kp, ki in best[:5]:
        res = minimize(cost, np.array([kp, ki]), method="Nelder-Mead",
                       options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 400})
        count += res.nfev
        candidates.append((float(res.fun), float(res.x[0]), float(res.x[1])))
    c, kp, ki = min(candidates)
    log.info("PI search: best cost %.4f at Kp=%.4f Ki=%.4f (%d evaluations)", c, kp, ki, count)
    from .metrics import step_metrics
    from .rootlocus import closed_loop_dc_gain

    best_design = pi_design(kp, ki, plant.Ts)
    y = closed_loop_step(plant, best_design.num, best_design.den, spec.samples)
    m = step_metrics(np.arange(y.size) * plant.Ts, y, np.zeros(1), 1.0,
                     closed_loop_dc_gain(plant, best_design.num, best_design.den))
    found = bool(m.overshoot_pct < spec.overshoot_pct and m.settling_time(spec.settling_band) < spec.settling_time_s)
    band = f"{spec.settling_band:.0%}"
    placement = (f"grid {grid}x{grid} over Kp in [{kp_range[0]:.3g}, {kp_range[1]:.3g}], "
                 f"Ki in [{ki_range[0]:.3g}, {ki_range[1]:.3g}] + Nelder-Mead; "
                 f"cost t_s({band} band)/ts + overshoot penalty = {c:.3f}")
    return PISearch(pi_design(kp, ki, plant.Ts, name=name, placement=placement), c, found, count,
                    (*kp_range, *ki_range))


# --------------------------------------------------------------------------- root-locus PID

def rootlocus_pid(plant: DiscretePlant, pole: DesiredPole, spec: DesignSpec,
                  filter_time_factor: float = DEFAULT_FILTER_TIME_FACTOR,
                  name: str = "root-locus PID", grid: int = 401) -> ControllerDesign:
    """PID with a filtered derivative that puts a closed-loop pole exactly at z_d.

    ``C(z_d) = -1 / G(z_d)`` (the angle and the magnitude condition together)
    is linear in (Kp, Ki, Kd): two real equations, three gains. For each Kd
    the pair (Kp, Ki) follows, and every member of this one-parameter family
    has z_d (and its conjugate) among its closed-loop poles. The remaining
    degree of freedom Kd is chosen to minimise the search cost of
    :func:`spec_cost` (a scan of ``Kd in [-5, 5] / G(1)`` [N m s/rad], then a
    bounded scalar refinement), since the other closed-loop poles decide
    whether z_d actually dominates the step response.
    """
    from scipy.optimize import minimize_scalar

    z = pole.z
    Ts = plant.Ts
    p = math.exp(-1.0 / filter_time_factor)
    w = -1.0 / plant(z)
    alpha = Ts * z / (z - 1.0)
    beta = (1.0 - p) * (z - 1.0) / (Ts * (z - p))

    def member(kd: float) -> ControllerDesign:
        rhs = w - kd * beta
        ki = rhs.imag / alpha.imag
        kp = rhs.real - ki * alpha.real
        return pid_design(kp, ki, kd, p, Ts, name=name)

    def cost(kd: float) -> float:
        d = member(kd)
        return min(spec_cost(plant, d.num, d.den, spec), 1e6)

    g1 = abs(plant(1.0 + 0j))
    scan = np.linspace(-5.0 / g1, 5.0 / g1, grid)
    values = np.array([cost(kd) for kd in scan])
    k = int(np.argmin(values))
    lo, hi = scan[max(k - 1, 0)], scan[min(k + 1, len(scan) - 1)]
    res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    kd = float(res.x) if res.fun <= values[k] else float(scan[k])
    d = member(kd)
    poles = closed_loop_poles(plant, d.num, d.den)
    others = [q for q in poles if min(abs(q - z), abs(q - z.conjugate())) > 1e-6]
    band = f"{spec.settling_band:.0%}"
    placement = (f"root locus: C(z_d) = -1/G(z_d) fixes Kp, Ki for each Kd; Kd from a scan + bounded search "
                 f"of the cost t_s({band} band)/ts + overshoot penalty = {cost(kd):.3f}; "
                 f"other poles' largest |z| = {max(abs(q) for q in others):.4f}; "
                 f"derivative filter Tf = {filter_time_factor:g} Ts, p = {p:.4f}")
    return pid_design(d.Kp, d.Ki, kd, p, Ts, name=name, placement=placement)
