"""Digital PI (and PID) knee controllers: root-locus placement and gain search.

The controller forms (:mod:`.controller`, the control layer's laws) in
descending powers of z, sampling period Ts:

    PI    C(z) = Kp + Ki Ts z / (z - 1)
               = (Kp + Ki Ts) (z - a) / (z - 1),      a = Kp / (Kp + Ki Ts)

    PID   C(z) = Kp + Ki Ts z / (z - 1) + Kd (1 - p)/Ts (z - 1) / (z - p)

This module chooses their gains the paper's way: the root-locus conditions at
the desired pole, and a search of the PI gains on the paper's two
specifications at the samples (:func:`spec_cost`). Every candidate's step run
comes from :mod:`.loop` (many candidates at once through
:class:`~.loop.GainLoops`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .controller import DEFAULT_FILTER_TIME_FACTOR, ControllerDesign, pi_design, pid_design
from .loop import GainLoops, Loop
from .neldermead import minimize_many, scipy_simplex
from .rootlocus import DesiredPole, DiscretePlant, closed_loop_poles, required_controller_angle_deg, wrap_deg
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
    "DEFAULT_FILTER_TIME_FACTOR",
    "bounded_minimum",
]

log = logging.getLogger(__name__)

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
    comp = None
    if a is not None:
        exists = True
        gain = abs(z - 1.0) / (abs(z - a) * abs(g))
        placement = (
            f"root locus (K > 0): zero a = {a:.4f} from the angle condition, "
            f"K = {gain:.4f} from the magnitude condition at z_d"
        )
    else:
        exists = False
        comp = _zero_for_angle(z, math.radians(theta - 180.0))
        if comp is None:
            # theta at 0 or 180 deg: z_d - a would have to be real, which no real a gives for Im z_d > 0.
            raise ValueError(
                f"no real PI zero places z_d = {z:.6g} on either root locus (required zero angle {theta:.6g} deg)"
            )
        a = comp
        gain = -abs(z - 1.0) / (abs(z - a) * abs(g))
        placement = (
            f"complementary root locus (K < 0, 0 deg condition): no real zero gives -180 deg; "
            f"zero a = {a:.4f}, K = {gain:.4f} place z_d"
        )
    kp = gain * a
    ki = gain * (1.0 - a) / plant.Ts
    design = pi_design(kp, ki, plant.Ts, name=name, placement=placement)
    return RootLocusPI(
        math.degrees(np.angle(g)), abs(g), phi_c, integ, theta, exists, a if exists else None, comp, gain, design
    )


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


OVERSHOOT_MARGIN = 0.99
"""The searches aim at OV <= 0.99 OV_spec, so that no design sits on the strict limit."""


def sampled_cost(y: np.ndarray, spec: DesignSpec) -> np.ndarray:
    """:func:`spec_cost` of unit-step samples ``y[..., 0..K]`` of stable integrating loops (final value 1).

    ``t_s`` is interpolated between the last sample outside ``spec.settling_band``
    and the next one (:func:`~.metrics.settling_time_interpolated` on the samples).
    """
    from .metrics import settling_time_interpolated

    y = np.asarray(y, float)
    overshoot = np.maximum(0.0, (np.max(y, axis=-1) - 1.0) * 100.0)
    assert spec.horizon_s is not None, "DesignSpec.__post_init__ fills the horizon"
    t_settle = settling_time_interpolated(np.abs(y - 1.0), spec.settling_band, spec.sample_time_s, spec.horizon_s)
    penalty = 100.0 * np.maximum(0.0, overshoot / (OVERSHOOT_MARGIN * spec.overshoot_pct) - 1.0)
    cost = t_settle / spec.settling_time_s + penalty
    return np.where(np.all(np.isfinite(y), axis=-1), cost, math.inf)


def spec_cost(plant: DiscretePlant, num_c, den_c, spec: DesignSpec) -> float:
    """Search cost ``t_s / ts_spec + 100 max(0, OV / (0.99 OV_spec) - 1)`` (inf if unstable).

    ``t_s`` is the settling time in ``spec.settling_band``, interpolated
    between the last sample outside the band and the next one so that the cost
    varies smoothly with the gains; whether a design meets the specifications
    is always decided by the sample-based metrics of :mod:`.metrics`. The
    searches evaluate the same cost for many gains at once (:func:`_costs`).
    """
    loop = Loop.of_polynomials(plant, num_c, den_c)
    if not loop.stable:
        return math.inf
    return float(sampled_cost(loop.run(spec).sampled.y / spec.reference_rad, spec))


def _costs(loops: GainLoops, gains: np.ndarray) -> np.ndarray:
    """:func:`spec_cost` of many gain sets on ``loops`` (one plant, one point per sample: the samples' OV and
    interpolated ts, read by :meth:`~.loop.GainLoops.evaluate` without forming the settled tails)."""
    spec = loops.spec
    e = loops.evaluate(gains)
    ov, ts = e.overshoot_pct[:, 0], e.settling_time_interpolated_s[:, 0]
    with np.errstate(invalid="ignore"):
        cost = ts / spec.settling_time_s + 100.0 * np.maximum(0.0, ov / (OVERSHOOT_MARGIN * spec.overshoot_pct) - 1.0)
    return np.where(e.stable[:, 0], cost, math.inf)


def _sample_loops(plant: DiscretePlant, spec: DesignSpec, filter_pole: float = math.exp(-1.0)) -> GainLoops:
    """The loop of ``plant`` read at the samples only (one intersample point: the next sample)."""
    return GainLoops([plant], spec, filter_pole=filter_pole, points=1, grid=2)


def search_pi(plant: DiscretePlant, spec: DesignSpec, name: str = "searched PI", grid: int = 61) -> PISearch:
    """Search (Kp, Ki) for a PI meeting OV and ts (in ``spec.settling_band``) on the linear loop.

    A ``grid x grid`` scan of ``Kp in [-2, 12] / G(1)`` and ``Ki in [0, 40] / (G(1) ts)``
    (a box scaled by the plant's static gain G(1), so that it does not depend on
    the units of a particular leg), then Nelder-Mead from the five best points.
    """
    g1 = abs(plant(1.0 + 0j))
    kp_range = (-2.0 / g1, 12.0 / g1)
    ki_range = (0.0, 40.0 / (g1 * spec.settling_time_s))
    loops = _sample_loops(plant, spec)
    kp, ki = (v.ravel() for v in np.meshgrid(np.linspace(*kp_range, grid), np.linspace(*ki_range, grid), indexing="ij"))
    costs = _costs(loops, np.stack([kp, ki, np.zeros_like(kp)], axis=1))
    count = costs.size
    finite = np.nonzero(np.isfinite(costs))[0]
    best = sorted(zip(costs[finite], kp[finite], ki[finite]))

    def cost(points) -> np.ndarray:
        g = np.array([[v[0], v[1], 0.0] for v in points])
        return np.minimum(_costs(loops, g), 1e6)

    # Nelder-Mead from the five best points (scipy's default simplex, every start in one batch per iteration).
    starts = [np.array([kp0, ki0]) for _, kp0, ki0 in best[:5]]
    results = minimize_many(cost, [scipy_simplex(x) for x in starts], np.inf, xatol=1e-4, fatol=1e-6, maxiter=400)
    candidates = [(float(c), float(a), float(b)) for c, a, b in best[:5]]
    for res in results:
        count += res.nfev
        candidates.append((float(res.fun), float(res.x[0]), float(res.x[1])))
    c, best_kp, best_ki = min(candidates)
    log.info("PI search: best cost %.4f at Kp=%.4f Ki=%.4f (%d evaluations)", c, best_kp, best_ki, count)
    best_design = pi_design(best_kp, best_ki, plant.Ts)
    m = Loop(plant, best_design).assess(spec).step_metrics
    found = bool(m.overshoot_pct < spec.overshoot_pct and m.settling_time(spec.settling_band) < spec.settling_time_s)
    band = f"{spec.settling_band:.0%}"
    placement = (
        f"grid {grid}x{grid} over Kp in [{kp_range[0]:.3g}, {kp_range[1]:.3g}], "
        f"Ki in [{ki_range[0]:.3g}, {ki_range[1]:.3g}] + Nelder-Mead; "
        f"cost t_s({band} band)/ts + overshoot penalty = {c:.3f}"
    )
    return PISearch(
        pi_design(best_kp, best_ki, plant.Ts, name=name, placement=placement), c, found, count, (*kp_range, *ki_range)
    )


# --------------------------------------------------------------------------- root-locus PID


def bounded_minimum(func, lo: float, hi: float, xatol: float = 1e-5, maxiter: int = 500) -> tuple[float, float]:
    """``(x, f(x))`` minimising ``func`` on ``[lo, hi]``: Brent's golden-section and parabolic search.

    Line for line the algorithm of ``scipy.optimize.minimize_scalar(method="bounded")`` (its
    ``_minimize_scalar_bounded``, after Forsythe, Malcolm and Moler's ``fmin``), so that the root-locus
    PID is the same as before without importing scipy.optimize (a second of a patient's run).
    """
    sqrt_eps = math.sqrt(2.2e-16)
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    a, b = lo, hi
    fulc = a + golden_mean * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    fx = func(xf)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # a parabola through the three best points
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 * (np.sign(xm - xf) + ((xm - xf) == 0))
            else:
                golden = True
        if golden:
            e = (a - xf) if xf >= xm else (b - xf)
            rat = golden_mean * e
        x = xf + (np.sign(rat) + (rat == 0)) * max(abs(rat), tol1)
        fu = func(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc == xf or fulc == nfc:
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxiter:
            break
    return float(xf), float(fx)


def rootlocus_pid(
    plant: DiscretePlant,
    pole: DesiredPole,
    spec: DesignSpec,
    filter_time_factor: float = DEFAULT_FILTER_TIME_FACTOR,
    name: str = "root-locus PID",
    grid: int = 401,
) -> ControllerDesign:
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
    z = pole.z
    Ts = plant.Ts
    p = math.exp(-1.0 / filter_time_factor)
    w = -1.0 / plant(z)
    alpha = Ts * z / (z - 1.0)
    beta = (1.0 - p) * (z - 1.0) / (Ts * (z - p))

    def gains(kd: npt.ArrayLike) -> np.ndarray:
        rhs = w - np.asarray(kd, float) * beta
        ki = rhs.imag / alpha.imag
        kp = rhs.real - ki * alpha.real
        return np.stack([kp, ki, np.asarray(kd, float)], axis=-1).reshape(-1, 3)

    def member(kd: float) -> ControllerDesign:
        kp, ki, _ = gains(kd)[0]
        return pid_design(kp, ki, kd, p, Ts, name=name)

    loops = _sample_loops(plant, spec, p)

    def cost(kd: float) -> float:
        return min(float(_costs(loops, gains(kd))[0]), 1e6)

    g1 = abs(plant(1.0 + 0j))
    scan = np.linspace(-5.0 / g1, 5.0 / g1, grid)
    values = np.minimum(_costs(loops, gains(scan)), 1e6)
    k = int(np.argmin(values))
    lo, hi = scan[max(k - 1, 0)], scan[min(k + 1, len(scan) - 1)]
    x_best, f_best = bounded_minimum(cost, lo, hi, xatol=1e-6)
    kd = float(x_best) if f_best <= values[k] else float(scan[k])
    d = member(kd)
    poles = closed_loop_poles(plant, d.num, d.den)
    others = [q for q in poles if min(abs(q - z), abs(q - z.conjugate())) > 1e-6]
    band = f"{spec.settling_band:.0%}"
    placement = (
        f"root locus: C(z_d) = -1/G(z_d) fixes Kp, Ki for each Kd; Kd from a scan + bounded search "
        f"of the cost t_s({band} band)/ts + overshoot penalty = {cost(kd):.3f}; "
        f"other poles' largest |z| = {max(abs(q) for q in others):.4f}; "
        f"derivative filter Tf = {filter_time_factor:g} Ts, p = {p:.4f}"
    )
    return pid_design(d.Kp, d.Ki, kd, p, Ts, name=name, placement=placement)
