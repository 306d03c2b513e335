"""How a design is evaluated: the closed knee loop of a plant and a controller, its runs, metrics, margins, score.

Every number :mod:`prosthesis_sym.design` gives about a design's linear loop
comes from here. The loop is the sampled-and-held one: sample
``theta2[k]``, compute ``u[k]`` from ``e[k] = r - theta2[k]``, hold
``u[k] + d[k]`` on the knee torque until ``(k + 1) Ts``; the plant is the ZOH
discretization of the knee channel (:func:`~.rootlocus.knee_plant`), which
keeps its continuous channel, so the knee angle is known between the samples
too (:class:`Intersample`).

**One design, exactly** (:class:`Loop`: a plant and a :class:`~.controller.ControllerDesign`),
what the verification, the reports and the figures use:

* :meth:`Loop.run`: the step (and disturbed) run from rest by the recursion
  of plant and controller in state space (:func:`closed_loop_recursion`), the
  knee angle at N points per sample; :func:`simulate_linear` and
  :func:`assess_linear` are its samples and their metrics;
* :meth:`Loop.metrics`: the metrics of :mod:`.metrics` at the samples and
  over the continuous knee angle, normalised by the exact final value
  ``r T(1)``;
* :meth:`Loop.margins`: :func:`~.margins.loop_margins`, every crossover from
  python-control's polynomial method (restated in numpy), checked on the unit circle;
* :meth:`Loop.ratios`, :meth:`Loop.score`, :meth:`Loop.failing`: the
  requirements of :mod:`.requirements` (continuous OV and ts, both margins).

**Many gain sets at once** (:class:`GainLoops`: the PI/PID forms of
:mod:`.controller` on one or several plants), what the searches use, each
part the fast variant of an exact one above:

* the step run: the modal closed form ``z[k] = z_ss - V diag(lambda^k) V^-1 z_ss``
  of the same state-space loop, for every gain set in one numpy call and
  without a loop over the samples, formed only until the modes certify the
  run inside the band (:meth:`GainLoops.evaluate`); the recursion where V is
  ill-conditioned;
* the settling time: :func:`~.metrics.settling_time_interpolated` (continuous in the gains);
* the margins: :func:`~.margins.grid_margins` on a frequency grid, interpolated, or refined on the unit circle.

``tests/design/test_fast_paths_agree.py`` checks each fast variant against its exact
version: the runs to 1e-12, the margins to 1e-6, the settling times within one grid step.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .controller import DEFAULT_FILTER_TIME_FACTOR, ControllerDesign
from .exact import ExactRead, exact_maps, exact_maps_many, exact_read
from .exact import exact_reads as batch_exact_reads
from .margins import grid_margins, loop_margins, margin_grid
from .metrics import DisturbanceMetrics, StepMetrics, disturbance_metrics, settling_time_interpolated, step_metrics
from .requirements import REQUIREMENTS, UNMET, failing_requirements, ratio_margin, spec_ratios, spec_score
from .rootlocus import DiscretePlant, zoh
from .specs import DesignSpec

__all__ = [
    "INTERSAMPLE_POINTS",
    "MARGIN_GRID_POINTS",
    "LoopResponse",
    "DenseResponse",
    "LoopMetrics",
    "Intersample",
    "intersample",
    "closed_loop_recursion",
    "controller_realization",
    "Loop",
    "simulate_linear",
    "assess_linear",
    "exact_reads",
    "continuous_metrics",
    "DenseRead",
    "dense_read",
    "dense_metrics",
    "linear_final_value",
    "GainLoops",
    "GainEvaluation",
    "disturbance_samples",
]

INTERSAMPLE_POINTS = 20
"""Points per sampling period N: Ts/20 = 5 ms at Ts = 0.1 s, the RK4 step of the population sweep's
nonlinear loop (``simulate.knee_loop.DEFAULT_SUBSTEPS``); the knee's fastest closed-loop mode
(~20 rad/s) turns by 0.1 rad between two points, so the peak is missed by less than 0.1 % of it."""
STEP_BANDS = (0.02, 0.05)
"""The settling bands of :class:`~.metrics.StepMetrics` [-]."""
MARGIN_GRID_POINTS = 1000
"""Frequencies of the searches' margin grid (:func:`~.margins.margin_grid`, 1e-3 pi/Ts to pi/Ts): a step
of 0.7 % in frequency, where linear interpolation reads the margins to about 1e-3 dB and 3e-3 deg (median
over random PIDs on three legs; at most 0.06 dB and 0.13 deg); refined on the unit circle, to rounding."""
MODAL_CONDITION = 1e8
"""Largest condition number of the eigenvector matrix the modal closed form is trusted with (its error is
about this times the machine epsilon); a loop above it is run by the recursion instead."""


# --------------------------------------------------------------------------- what a run gives


@dataclass(frozen=True)
class LoopResponse:
    """Samples of one closed-loop run at t = k Ts.

    Attributes
    ----------
    t : ndarray [s]
    y : ndarray [rad]
        theta2[k].
    u : ndarray [N m]
        Controller torque u[k] (without the disturbance).
    d : ndarray [N m]
        Disturbance d[k].
    reference : float [rad]
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    d: np.ndarray
    reference: float


@dataclass(frozen=True)
class DenseResponse:
    """A closed-loop run at the samples and on the continuous trajectory.

    Attributes
    ----------
    sampled : LoopResponse
        theta2[k], u[k], d[k] at t = k Ts.
    t : ndarray [s]
        Fine time grid: 0, then ``k Ts + tau_j`` for every sampling period of the horizon.
    y : ndarray [rad]
        theta2 on that grid (NaN after a divergence).
    """

    sampled: LoopResponse
    t: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class LoopMetrics:
    """The step run (Figure 7) and the disturbed run (Figure 8) with their metrics."""

    step: LoopResponse
    disturbed: LoopResponse
    step_metrics: StepMetrics
    disturbance: DisturbanceMetrics


def disturbance_samples(spec: DesignSpec, magnitude: float) -> np.ndarray:
    """``d[k]``, k = 0..samples: the step disturbance on the plant input, from its first sample on [N m]."""
    d = np.zeros(spec.samples + 1)
    d[spec.disturbance_sample :] = magnitude
    return d


def fine_grid(sample_time_s: float, samples: int, tau: np.ndarray) -> np.ndarray:
    """0, then ``k Ts + tau_j`` for k = 0..samples-1 [s]: the grid of :attr:`DenseResponse.t`."""
    return np.concatenate([[0.0], (np.arange(samples)[:, None] * sample_time_s + tau[None, :]).ravel()])


# --------------------------------------------------------------------------- between the samples


@dataclass(frozen=True)
class Intersample:
    """``y(k Ts + tau_j) = c_phi[j] x[k] + c_gamma[j] (u[k] + d[k])``.

    With the torque held over ``[k Ts, (k+1) Ts)`` the continuous plant
    ``x' = A_c x + B_c u`` gives, exactly, ``x(k Ts + tau) = Phi(tau) x[k] +
    Gamma(tau) (u[k] + d[k])`` with ``Phi(tau) = exp(A_c tau)`` and ``Gamma(tau)
    = int_0^tau exp(A_c s) ds B_c``: the continuous knee angle at ``tau_j = j
    Ts / N`` (j = 1..N, the last one the next sample) is a fixed linear
    function of the sampled state and the held input.

    Attributes
    ----------
    tau : ndarray, shape(N,) [s]
        ``j Ts / N``, j = 1..N.
    c_phi : ndarray, shape(N, n)
        ``C_c Phi(tau_j)``.
    c_gamma : ndarray, shape(N,)
        ``C_c Gamma(tau_j)`` [rad/(N m)].
    """

    tau: np.ndarray
    c_phi: np.ndarray
    c_gamma: np.ndarray


def intersample(plant: DiscretePlant, points: int = INTERSAMPLE_POINTS) -> Intersample:
    """The intersample output maps of ``plant`` (which must carry its continuous channel)."""
    if plant.continuous is None:
        raise ValueError("the plant has no continuous channel; build it with design.knee_plant")
    a, b, c, _ = plant.continuous
    n = a.shape[0]
    phi_h, gam = zoh(a, b, plant.Ts / points)
    gam_h = gam[:, 0]
    h = plant.Ts / points
    phi, gam = np.eye(n), np.zeros(n)
    c_phi, c_gam = np.empty((points, n)), np.empty(points)
    for j in range(points):
        gam = phi_h @ gam + gam_h  # Gamma((j+1) h) = Phi(h) Gamma(j h) + Gamma(h)
        phi = phi_h @ phi
        c_phi[j], c_gam[j] = c[0] @ phi, c[0] @ gam
    return Intersample(h * np.arange(1, points + 1), c_phi, c_gam)


# --------------------------------------------------------------------------- the recursion


def closed_loop_recursion(
    M: np.ndarray, b_r: np.ndarray, b_d: np.ndarray, reference: float, d: np.ndarray
) -> np.ndarray:
    """States ``z[0..K-1]`` of ``z[k+1] = M z[k] + b_r r + b_d d[k]`` from rest, for many loops at once.

    Parameters
    ----------
    M : ndarray, shape(L, m, m)
        Closed-loop state matrices of L loops.
    b_r, b_d : ndarray, shape(L, m)
        Input columns of the reference and of the disturbance.
    reference : float [rad]
    d : ndarray, shape(K,) [N m]
        Disturbance samples (their count sets the number of states returned).

    Returns
    -------
    ndarray, shape(L, K, m)
    """
    loops, size = b_r.shape
    out = np.empty((d.size, loops, size))
    br = b_r * reference
    if loops == 1:  # one loop (an exact run): a plain matrix-vector product per sample
        m = M[0]
        inputs = br[0][None, :] + b_d[0][None, :] * d[:, None]
        z = np.zeros(size)
        rows = out[:, 0]
        for k in range(d.size):
            rows[k] = z
            z = m @ z + inputs[k]
        return out.transpose(1, 0, 2)
    z = np.zeros((loops, size))
    for k in range(d.size):
        out[k] = z
        z = np.einsum("lij,lj->li", M, z) + br + b_d * d[k]
    return out.transpose(1, 0, 2)


# --------------------------------------------------------------------------- one design, exactly


_BLOCK = 16
"""Samples per block of :func:`_step_states`."""


def _step_states(M: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    """States ``z[0..count-1]`` of ``z[k+1] = M z[k] + b`` from rest: ``z[k] = sum_(j<k) M^j b``.

    The terms ``M^j b`` are formed a block of :data:`_BLOCK` at a time (the next block is ``M^BLOCK`` times
    the last), then summed in order: the recursion's sums, in a few matrix products instead of one a sample. An
    unstable loop's states grow past the largest double into inf and NaN, as its recursion's would: no warning, the
    callers judge them (a response that is not finite meets nothing).
    """
    size = b.size
    terms = np.empty((count, size))
    block = np.empty((_BLOCK, size))
    with np.errstate(over="ignore", invalid="ignore"):
        block[0] = b
        for j in range(1, _BLOCK):
            block[j] = M @ block[j - 1]
        power = np.linalg.matrix_power(M, _BLOCK)
        for start in range(0, count, _BLOCK):
            stop = min(count, start + _BLOCK)
            terms[start:stop] = block[: stop - start]
            block = block @ power.T
        out = np.zeros((count, size))
        np.cumsum(terms[:-1], axis=0, out=out[1:])
    return out


def controller_realization(num, den) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(A_c, b_c, c_c, d_c)`` of ``C(z) = num/den``: the controllable canonical form scipy.signal.tf2ss builds.

    ``x_c[k+1] = A_c x_c[k] + b_c e[k]``, ``u[k] = c_c x_c[k] + d_c e[k]``; a static gain has no state.
    """
    num, den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))
    den = np.trim_zeros(den, "f")
    num = num / den[0]
    den = den / den[0]
    order = den.size - 1
    if num.size > den.size:
        raise ValueError("an improper controller has no state-space realization")
    num = np.concatenate([np.zeros(den.size - num.size), num])
    if order == 0:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), float(num[0])
    a = np.zeros((order, order))
    a[0] = -den[1:]
    a[1:, :-1] = np.eye(order - 1)
    b = np.zeros(order)
    b[0] = 1.0
    return a, b, num[1:] - num[0] * den[1:], float(num[0])


def _polymul(a, b) -> np.ndarray:
    """``np.polymul(a, b)`` of coefficient sequences: the convolution of both without their leading zeros."""
    return np.convolve(_without_leading_zeros(a), _without_leading_zeros(b))


def _without_leading_zeros(c) -> np.ndarray:
    """What ``np.poly1d(c)`` keeps of ``c``: at least one coefficient, no leading zero (``[0]`` if all are)."""
    c = np.atleast_1d(c)
    nonzero = np.flatnonzero(c)
    return c[nonzero[0] :] if nonzero.size else np.zeros(1, c.dtype)


def _polyadd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.polyadd(a, b)``: the shorter padded with leading zeros."""
    diff = b.size - a.size
    if diff > 0:
        return np.concatenate((np.zeros(diff, a.dtype), a)) + b
    if diff < 0:
        return a + np.concatenate((np.zeros(-diff, b.dtype), b))
    return a + b


def _trim_leading(poly: np.ndarray, rel: float = 1e-12) -> np.ndarray:
    """The leading coefficients that are round-off dropped, as :func:`~.rootlocus.closed_loop_poles` does
    before its roots (e.g. the z^n term of a strictly proper plant)."""
    poly = np.atleast_1d(np.asarray(poly, float).ravel())
    scale = np.max(np.abs(poly)) if poly.size else 0.0
    k = 0
    while k < poly.size - 1 and abs(poly[k]) <= rel * scale:
        k += 1
    return poly[k:]


def _polynomial_design(plant: DiscretePlant, num, den) -> ControllerDesign:
    """A controller given only by its polynomials (the ``simulate_linear(plant, num, den, ...)`` calls)."""
    return ControllerDesign(
        "C(z)",
        "given",
        math.nan,
        math.nan,
        plant.Ts,
        tuple(map(float, num)),
        tuple(map(float, den)),
        "given polynomials",
    )


class Loop:
    """The linear loop of one design: plant and controller, sampled and held, evaluated exactly.

    State ``z = (x, x_c)``: the plant's (n) and the controller's (m, a
    realization of ``C(z) = num/den``); ``e = r - y``, ``u = C_c x_c + D_c e``.

    Parameters
    ----------
    plant : DiscretePlant
        With its continuous channel (for the knee angle between the samples).
    design : ControllerDesign
    maps : Intersample, optional
        The plant's intersample maps, when already made (they depend on the plant alone).
    """

    def __init__(self, plant: DiscretePlant, design: ControllerDesign, maps: Intersample | None = None):
        if abs(float(plant.D[0, 0])) > 0.0:
            raise ValueError("the ZOH plant of a mechanical model has D = 0")
        self.plant, self.design = plant, design
        self._maps = maps
        self._poles: np.ndarray | None = None
        self._characteristic: tuple[np.ndarray, np.ndarray] | None = None
        self._runs: dict[tuple[DesignSpec, float], tuple[np.ndarray, ...]] = {}
        self._margins: dict[str, float] | None = None

    @classmethod
    def of_polynomials(cls, plant: DiscretePlant, num, den, maps: Intersample | None = None) -> Loop:
        """The loop of a controller given as ``C(z) = num/den`` (descending powers of z)."""
        return cls(plant, _polynomial_design(plant, num, den), maps)

    @property
    def maps(self) -> Intersample:
        if self._maps is None:
            self._maps = intersample(self.plant)
        return self._maps

    def _polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num_c num_g, den_c den_g + num_c num_g)``: the open loop's numerator and the characteristic
        polynomial, as :func:`~.rootlocus.closed_loop_poles` and :func:`~.rootlocus.closed_loop_dc_gain`
        form them (the same convolutions and sums, without np.polymul's poly1d objects: they cost most of
        a read of a perturbed leg)."""
        if self._characteristic is None:
            ng = _polymul(self.design.num, self.plant.num)
            self._characteristic = ng, _polyadd(_polymul(self.design.den, self.plant.den), ng)
        return self._characteristic

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles, largest modulus first (the values of :func:`~.rootlocus.closed_loop_poles`)."""
        if self._poles is None:
            roots = np.roots(_trim_leading(self._polynomials()[1]))
            self._poles = roots[np.argsort(-np.abs(roots), kind="stable")]
        return self._poles

    @property
    def stable(self) -> bool:
        """Every closed-loop pole strictly inside the unit circle."""
        return bool(np.max(np.abs(self.poles)) < 1.0)

    def final_value(self, reference: float) -> float:
        """``r T(1)`` of the stable loop [rad] (exact for an integrating controller), NaN if unstable."""
        if not self.stable:
            return math.nan
        ng, char = self._polynomials()  # closed_loop_dc_gain's arithmetic
        return reference * float(np.polyval(ng, 1.0) / np.polyval(char, 1.0))

    def _state_space(self):
        ac, bcv, cc, dc = controller_realization(self.design.num, self.design.den)
        plant = self.plant
        n, m = plant.A.shape[0], ac.shape[0]
        cp, bp = plant.C[0], plant.B[:, 0]
        M = np.zeros((n + m, n + m))
        M[:n, :n] = plant.A - dc * np.outer(bp, cp)
        if m:
            M[:n, n:] = np.outer(bp, cc)
            M[n:, :n] = -np.outer(bcv, cp)
            M[n:, n:] = ac
        return M, np.concatenate([bp * dc, bcv]), np.concatenate([bp, np.zeros(m)]), cp, cc, dc, n

    def _states(self, spec: DesignSpec, disturbance: float = 0.0):
        """``(x (K+1, n), y, u, d)`` of the run from rest: the plant's states, the samples and the inputs.

        Kept per (spec, disturbance): :meth:`metrics` reads the step run on the grid and exactly.
        """
        key = (spec, float(disturbance))
        if key not in self._runs:
            self._runs[key] = self._run_states(spec, disturbance)
        return tuple(a.copy() for a in self._runs[key])  # the caller's own arrays (responses keep them)

    def _run_states(self, spec: DesignSpec, disturbance: float):
        M, b_r, b_d, cp, cc, dc, n = self._state_space()
        d = disturbance_samples(spec, disturbance)
        r = spec.reference_rad
        if disturbance == 0.0:
            Z = _step_states(M, b_r * r, d.size)
        else:
            Z = closed_loop_recursion(M[None], b_r[None], b_d[None], r, d)[0]
        x = Z[:, :n]
        y = x @ cp
        u = Z[:, n:] @ cc + dc * (r - y)
        return x, y, u, d

    def run(self, spec: DesignSpec, disturbance: float = 0.0) -> DenseResponse:
        """The run from rest over the horizon, the step ``spec.reference_rad`` and a step disturbance [N m].

        The disturbance starts on a sample (``spec.disturbance_sample``), so its step is exact.
        """
        x, y, u, d = self._states(spec, disturbance)
        maps = self.maps
        fine = x[:-1] @ maps.c_phi.T + (u + d)[:-1, None] * maps.c_gamma[None, :]
        t = np.arange(d.size) * spec.sample_time_s
        return DenseResponse(
            LoopResponse(t, y, u, d, spec.reference_rad),
            fine_grid(spec.sample_time_s, spec.samples, maps.tau),
            np.concatenate([[y[0]], fine.ravel()]),
        )

    def exact(self, spec: DesignSpec) -> ExactRead:
        """The exact read of the step run (:func:`~.exact.exact_read`): OV and ts of the continuous knee angle.

        NaN for an unstable loop.
        """
        final = self.final_value(spec.reference_rad)
        if self.plant.continuous is None:
            raise ValueError("the plant has no continuous channel; build it with design.knee_plant")
        a, b, c, _ = self.plant.continuous
        x, _, u, d = self._states(spec) if math.isfinite(final) else (np.full((1, 1), np.nan),) * 4
        return exact_read(exact_maps(a, b, c, self.plant.Ts), x, u + d, final, STEP_BANDS, self.plant.Ts)

    def metrics(self, spec: DesignSpec, response: DenseResponse | None = None) -> tuple[StepMetrics, StepMetrics]:
        """``(at the samples, over the continuous knee angle)`` of the step run, normalised by ``r T(1)``.

        The continuous OV and settling times are the exact read's (:meth:`exact`); its rise time, peak
        torque and final value those of the run on the grid of :meth:`run`.
        """
        response = response or self.run(spec)
        final = self.final_value(spec.reference_rad)
        s = response.sampled
        sampled, grid = step_metrics(s.t, s.y, s.u, spec.reference_rad, final), continuous_metrics(response, final)
        if not math.isfinite(grid.final_value) or not math.isfinite(grid.overshoot_pct):
            return sampled, grid
        read = self.exact(spec)
        return sampled, dataclasses.replace(
            grid,
            overshoot_pct=read.overshoot_pct,
            settling_time_2pct_s=read.settling_time_s[0.02],
            settling_time_5pct_s=read.settling_time_s[0.05],
        )

    def assess(self, spec: DesignSpec) -> LoopMetrics:
        """The step and the disturbed run with their metrics at the samples (the design report's)."""
        final = self.final_value(spec.reference_rad)
        step = self.run(spec).sampled
        dist = self.run(spec, spec.disturbance_Nm).sampled
        return LoopMetrics(
            step,
            dist,
            step_metrics(step.t, step.y, step.u, spec.reference_rad, final),
            disturbance_metrics(
                dist.t, dist.y, spec.reference_rad, spec.disturbance_Nm, spec.disturbance_time_s, spec.settling_band
            ),
        )

    def margins(self) -> dict[str, float]:
        """:func:`~.margins.loop_margins` (python-control's polynomial method, the crossovers checked on the unit circle)."""
        if self._margins is None:
            self._margins = loop_margins(self.plant, self.design)
        return self._margins

    def ratios(self, spec: DesignSpec, continuous: StepMetrics | None = None) -> dict[str, float]:
        """Each requirement's ratio (:func:`~.requirements.spec_ratios`), OV and ts over the continuous angle."""
        if continuous is None and self.stable:
            continuous = self.metrics(spec)[1]
        return spec_ratios(continuous, self.margins(), spec, self.stable)

    def score(self, spec: DesignSpec) -> float:
        """The worst requirement ratio; below 1 when the design meets the specification on this loop."""
        return spec_score(self.ratios(spec))

    def failing(self, spec: DesignSpec, continuous: StepMetrics | None = None, where: str = "") -> list[str]:
        """:func:`~.requirements.failing_requirements` of this loop (OV and ts over the continuous angle)."""
        if continuous is None and self.stable:
            continuous = self.metrics(spec)[1]
        return failing_requirements(continuous, self.margins(), spec, self.stable, where)


def simulate_linear(plant: DiscretePlant, num, den, spec: DesignSpec, disturbance: float = 0.0) -> LoopResponse:
    """The samples of :meth:`Loop.run` for ``C(z) = num/den``."""
    return Loop.of_polynomials(plant, num, den).run(spec, disturbance).sampled


def assess_linear(plant: DiscretePlant, num, den, spec: DesignSpec) -> LoopMetrics:
    """:meth:`Loop.assess` for ``C(z) = num/den``: the final value is the exact ``r T(1)`` (NaN if unstable)."""
    return Loop.of_polynomials(plant, num, den).assess(spec)


def exact_reads(plants: Sequence[DiscretePlant], design: ControllerDesign, spec: DesignSpec) -> list[ExactRead]:
    """:meth:`Loop.exact` of one design on many plants (a leg's perturbed family), the reads in one batch.

    Each read is the one :meth:`Loop.exact` gives, bit for bit (:func:`~.exact.exact_reads`); a loop without
    a finite final value (unstable) is read alone, to NaN.
    """
    loops = [Loop(p, design) for p in plants]
    reads: list[ExactRead | None] = [None] * len(loops)
    batch, channels, xs, vs, finals = [], [], [], [], []
    for i, loop in enumerate(loops):
        final = loop.final_value(spec.reference_rad)
        if loop.plant.continuous is None or not math.isfinite(final):
            reads[i] = loop.exact(spec)
            continue
        x, _, u, d = loop._states(spec)
        batch.append(i)
        channels.append(loop.plant.continuous[:3])
        xs.append(x)
        vs.append(u + d)
        finals.append(final)
    if batch:
        Ts = loops[batch[0]].plant.Ts
        if any(loops[i].plant.Ts != Ts for i in batch):
            raise ValueError("the plants of one batch of exact reads share their sampling period")
        maps = exact_maps_many(channels, Ts)
        for i, read in zip(batch, batch_exact_reads(maps, np.stack(xs), np.stack(vs), finals, STEP_BANDS, Ts)):
            reads[i] = read
    return [r for r in reads if r is not None]


def continuous_metrics(response: DenseResponse, final_value: float | None = None) -> StepMetrics:
    """:func:`~.metrics.step_metrics` over the continuous trajectory (settling judged at every point).

    ``final_value``: the exact DC gain times r for a linear loop; the last
    sample when omitted (a nonlinear run).
    """
    s = response.sampled
    final = float(s.y[-1]) if final_value is None else float(final_value)
    return step_metrics(response.t, response.y, s.u, s.reference, final)


@dataclass(frozen=True)
class DenseRead:
    """Overshoot and settling times of a run known at points only (the nonlinear leg), read between them.

    Attributes
    ----------
    overshoot_pct : float [%]
    settling_time_s : dict of float to float [s]
        Per band, the last crossing of the dense output (NaN if outside at the horizon).
    tolerance_rad : float [rad]
        Estimated error of the dense output: the gap between the spline and the one through every other
        point, at the points left out, over 16 (the splines' error falls as ``h^4``).
    settling_tolerance_s : dict of float to float [s]
        ``tolerance_rad`` over the knee rate at each band's last crossing.
    """

    overshoot_pct: float
    settling_time_s: dict[float, float]
    tolerance_rad: float
    settling_tolerance_s: dict[float, float]


def dense_read(response: DenseResponse, final_value: float | None = None, bands=STEP_BANDS) -> DenseRead:
    """The continuous knee angle of a run at N points per period, read between the points.

    The dense output is, in each sampling period, the not-a-knot cubic spline through its N + 1 points
    (one spline per period: the held torque jumps at the samples, so the acceleration does). Each
    piece's extrema are the roots of its derivative (a quadratic, solved in closed form) and each band's
    last crossing a root of the last piece whose range (its ends and extrema) reaches outside the band:
    to rounding on the spline, whose own error is :attr:`DenseRead.tolerance_rad`.

    ``final_value``: the last sample when omitted (a nonlinear run).
    """
    s = response.sampled
    final = float(s.y[-1]) if final_value is None else float(final_value)
    nan = {b: math.nan for b in bands}
    K = s.y.size - 1
    y = np.asarray(response.y, float)
    if K < 1 or (y.size - 1) % K or not (np.all(np.isfinite(y)) and math.isfinite(final)) or final == 0.0:
        return DenseRead(math.nan, nan, math.nan, dict(nan))
    N = (y.size - 1) // K
    sgn = math.copysign(1.0, final)
    Y = sgn * y[np.arange(K)[:, None] * N + np.arange(N + 1)[None, :]]  # (K, N + 1): each period's points
    h = float(response.t[1] - response.t[0])
    coefficients, coarse = _spline_maps(N, h)
    # (K, 4, N): piece j of period k is c0 s^3 + c1 s^2 + c2 s + c3, 0 <= s <= h
    c = (Y @ coefficients.reshape(4 * N, N + 1).T).reshape(K, 4, N)
    c0, c1, c2 = (np.ascontiguousarray(c[:, i]).reshape(-1) for i in range(3))
    # Extrema: 3 c0 s^2 + 2 c1 s + c2 = 0.
    qa, qb = 3.0 * c0, 2.0 * c1
    disc = qb * qb - 4.0 * qa * c2
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = -0.5 * (qb + np.copysign(root, qb))
        r1 = np.where(qa != 0.0, q / qa, np.where(qb != 0.0, -c2 / qb, np.nan))
        r2 = np.where(q != 0.0, c2 / q, np.nan)
    crit = np.stack([r1, r2], axis=1)
    crit = np.where((disc[:, None] >= 0.0) & (crit > 0.0) & (crit < h), crit, np.nan)
    start = Y[:, :-1].reshape(-1)
    at_crit = ((c0[:, None] * crit + c1[:, None]) * crit + c2[:, None]) * crit + start[:, None]
    ends = np.stack([start, Y[:, 1:].reshape(-1)], axis=1)
    valid = ~np.isnan(at_crit)
    # The largest and smallest of two columns, as np.maximum and np.minimum (a reduction along an axis of two
    # is many times slower, and gives the same values).
    above, below = np.where(valid, at_crit, -np.inf), np.where(valid, at_crit, np.inf)
    top = np.maximum(np.maximum(ends[:, 0], ends[:, 1]), np.maximum(above[:, 0], above[:, 1]))
    bottom = np.minimum(np.minimum(ends[:, 0], ends[:, 1]), np.minimum(below[:, 0], below[:, 1]))
    overshoot = max(0.0, 100.0 * (float(np.max(top)) - abs(final)) / abs(final))
    tolerance = math.nan
    if coarse is not None:
        tolerance = float(np.max(np.abs(Y @ coarse.T - Y[:, 1::2]))) / 16.0
    ts, ts_tol = {}, {}
    t_piece = (np.arange(K)[:, None] * s.t[1] + h * np.arange(N)[None, :]).reshape(-1) if K else np.zeros(0)
    for band in bands:
        hi, lo = abs(final) * (1.0 + band), abs(final) * (1.0 - band)
        if Y[-1, -1] >= hi or Y[-1, -1] <= lo:
            ts[band], ts_tol[band] = math.nan, math.nan
            continue
        reach = np.nonzero((top >= hi) | (bottom <= lo))[0]
        i = int(reach[-1])
        p = (float(c0[i]), float(c1[i]), float(c2[i]), float(start[i]))
        last = _last_crossing(p, sorted(float(r) for r in crit[i] if not math.isnan(r)), h, hi, lo)
        ts[band] = float(t_piece[i] + last)
        rate = abs((3.0 * p[0] * last + 2.0 * p[1]) * last + p[2])
        ts_tol[band] = tolerance / rate if rate > 0.0 else math.inf
    return DenseRead(overshoot, ts, tolerance, ts_tol)


def _last_crossing(
    p: tuple[float, float, float, float], critical: list[float], h: float, hi: float, lo: float
) -> float:
    """The last ``s`` in ``[0, h]`` where the cubic ``p`` is outside ``(lo, hi)``, it being inside at ``h``.

    Between consecutive critical points the cubic is monotone, so the last segment with an end outside holds
    exactly one crossing of the level it is outside of, found by bisection to rounding.
    """

    def at(x: float) -> float:
        return ((p[0] * x + p[1]) * x + p[2]) * x + p[3]

    edges = [0.0] + critical + [h]
    for a, b in zip(reversed(edges[:-1]), reversed(edges[1:])):
        fa = at(a)
        if fa < hi and fa > lo:
            continue
        level = hi if fa >= hi else lo
        outside = a  # the cubic crosses ``level`` once in (a, b]: bisect, keeping ``outside`` outside
        inside = b
        for _ in range(60):
            mid = 0.5 * (outside + inside)
            if mid in (outside, inside):
                break
            if (at(mid) >= level) == (level == hi):
                outside = mid
            else:
                inside = mid
        return outside
    return 0.0


@functools.lru_cache(maxsize=8)
def _spline_maps(points: int, step: float) -> tuple[np.ndarray, np.ndarray | None]:
    """The not-a-knot cubic spline through ``points + 1`` equally spaced values (step [s]) as linear maps.

    Returns the piece coefficients ``(4, points, points + 1)`` (highest power first, the layout of scipy's
    ``CubicSpline.c``) and, for an even number of points, the map from the values to the spline through
    every other one at the points left out, ``(points / 2, points + 1)`` (None otherwise).
    """
    coefficients = _not_a_knot(points, step)
    coarse = None
    if points % 2 == 0 and points >= 4:
        half = _not_a_knot(points // 2, 2.0 * step)  # (4, points / 2, points / 2 + 1)
        at_middle = half[0] * step**3 + half[1] * step**2 + half[2] * step + half[3]  # (points / 2, points / 2 + 1)
        coarse = np.zeros((points // 2, points + 1))
        coarse[:, ::2] = at_middle
    return coefficients, coarse


def _not_a_knot(pieces: int, step: float) -> np.ndarray:
    """``(4, pieces, pieces + 1)``: each piece's ``(a, b, c, d)`` of ``a s^3 + b s^2 + c s + d`` as a linear map of
    the values, for the not-a-knot spline (the third derivative continuous at the second and the last but one
    knot) on a uniform grid; from the knots' second derivatives ``m``, ``m[i-1] + 4 m[i] + m[i+1] =
    6 (y[i-1] - 2 y[i] + y[i+1]) / step^2`` inside."""
    n = pieces + 1
    A, B = np.zeros((n, n)), np.zeros((n, n))
    for i in range(1, n - 1):
        A[i, i - 1 : i + 2] = (1.0, 4.0, 1.0)
        B[i, i - 1 : i + 2] = np.array([1.0, -2.0, 1.0]) * 6.0 / step**2
    if pieces >= 3:
        A[0, :3], A[-1, -3:] = (1.0, -2.0, 1.0), (1.0, -2.0, 1.0)
    else:  # two pieces: one cubic through the three knots (the parabola), m constant
        A[0, :2], A[-1, -2:] = (1.0, -1.0), (-1.0, 1.0)
    m = np.linalg.solve(A, B)  # (n, n): second derivatives of the values
    y = np.eye(n)
    out = np.empty((4, pieces, n))
    out[0] = (m[1:] - m[:-1]) / (6.0 * step)
    out[1] = m[:-1] / 2.0
    out[2] = (y[1:] - y[:-1]) / step - step * (2.0 * m[:-1] + m[1:]) / 6.0
    out[3] = y[:-1]
    return out


def dense_metrics(
    response: DenseResponse, final_value: float | None = None, continuous: StepMetrics | None = None
) -> StepMetrics:
    """:func:`continuous_metrics` with OV and ts of :func:`dense_read` (between the points).

    ``continuous``: the response's :func:`continuous_metrics` (with the same ``final_value``), when made.
    """
    grid = continuous if continuous is not None else continuous_metrics(response, final_value)
    if not (math.isfinite(grid.final_value) and math.isfinite(grid.overshoot_pct)):
        return grid
    read = dense_read(response, final_value)
    return dataclasses.replace(
        grid,
        overshoot_pct=read.overshoot_pct,
        settling_time_2pct_s=read.settling_time_s[0.02],
        settling_time_5pct_s=read.settling_time_s[0.05],
    )


def linear_final_value(plant: DiscretePlant, num, den, spec: DesignSpec) -> float:
    """``r T(1)`` of a stable loop, NaN otherwise (:meth:`Loop.final_value`)."""
    return Loop.of_polynomials(plant, num, den).final_value(spec.reference_rad)


# --------------------------------------------------------------------------- many gain sets at once


@dataclass(frozen=True)
class GainEvaluation:
    """The step runs of many gain sets on several plants, read as the specification reads them.

    Arrays have shape ``(B, S)``: B gain sets, S plants.

    Attributes
    ----------
    stable : ndarray of bool
        Closed loop stable and integrating (Ki > 0, so that the final value is the reference).
    overshoot_pct : ndarray [%]
        Over the continuous knee angle (NaN where not stable).
    settling_time_s : ndarray [s]
        Over the continuous knee angle, in ``spec.settling_band``: :func:`~.metrics.settling_time` of the
        grid, NaN where not settled; ``settling_time_interpolated_s`` is the search's variant.
    settling_time_interpolated_s : ndarray [s]
    gain_margin_dB, phase_margin_deg : ndarray [dB, deg]
        From :func:`~.margins.grid_margins`.
    """

    stable: np.ndarray
    overshoot_pct: np.ndarray
    settling_time_s: np.ndarray
    settling_time_interpolated_s: np.ndarray
    gain_margin_dB: np.ndarray
    phase_margin_deg: np.ndarray

    def ratios(self, spec: DesignSpec, interpolated: bool = True) -> np.ndarray:
        """Requirement ratios, shape ``(B, S, 4)`` in the order of :data:`~.requirements.REQUIREMENTS`.

        As :func:`~.requirements.spec_ratios`: below 1 when met, :data:`~.requirements.UNMET` for
        every requirement of an unstable loop and for an unsettled one's settling time (when not
        ``interpolated``, the search's variant, which stays finite).
        """
        ts = self.settling_time_interpolated_s if interpolated else self.settling_time_s
        out = np.empty(self.stable.shape + (len(REQUIREMENTS),))
        with np.errstate(invalid="ignore"):
            out[..., 0] = np.where(np.isfinite(self.overshoot_pct), self.overshoot_pct / spec.overshoot_pct, UNMET)
            out[..., 1] = np.where(np.isfinite(ts), ts / spec.settling_time_s, UNMET)
        out[..., 2] = ratio_margin(spec.gain_margin_dB, self.gain_margin_dB)
        out[..., 3] = ratio_margin(spec.phase_margin_deg, self.phase_margin_deg)
        out[~self.stable] = UNMET
        return out


class GainLoops:
    """The PI/PID forms of :mod:`.controller` on one or several plants, for many gain sets at once.

    What the gain searches evaluate (see the module docstring): a gain set
    ``(Kp, Ki, Kd)`` (Kd = 0 for a PI) closes the loop through the
    realization ``u[k] = (Kp + Ki Ts + c) e[k] + Ki q1[k] + q2[k]``,
    ``q1[k+1] = q1[k] + Ts e[k]`` (the integrator before this sample's
    error), ``q2[k+1] = p q2[k] - c (1 - p) e[k]`` (the derivative filter),
    ``c = Kd (1 - p)/Ts``: the transfer function of the forms, written in the
    gains so that one set of arrays holds every candidate.

    Parameters
    ----------
    plants : sequence of DiscretePlant
        Plants of one state dimension, with their continuous channels (one leg's, or a leg and its scenario legs).
    spec : DesignSpec
    filter_pole : float
        p of the PID's derivative filter (default ``exp(-1 / DEFAULT_FILTER_TIME_FACTOR)``).
    points : int
        Points per sampling period of the continuous knee angle.
    grid : int
        Frequencies of the margin grid.
    maps : sequence of Intersample, optional
        The plants' intersample maps, when already made.
    """

    def __init__(
        self,
        plants: Sequence[DiscretePlant],
        spec: DesignSpec,
        filter_pole: float = math.exp(-1.0 / DEFAULT_FILTER_TIME_FACTOR),
        points: int = INTERSAMPLE_POINTS,
        grid: int = MARGIN_GRID_POINTS,
        maps: Sequence[Intersample] | None = None,
    ):
        plants = tuple(plants)
        if not plants:
            raise ValueError("GainLoops needs at least one plant")
        n = plants[0].A.shape[0]
        if any(p.A.shape != (n, n) or abs(float(p.D[0, 0])) > 0.0 for p in plants):
            raise ValueError("GainLoops takes ZOH plants (D = 0) of one state dimension")
        self.plants, self.spec = plants, spec
        self.Ts = float(spec.sample_time_s)
        if any(abs(p.Ts - self.Ts) > 1e-12 * self.Ts for p in plants):
            raise ValueError("the plants' sampling period differs from the specification's")
        self.p = float(filter_pole)
        maps = tuple(maps) if maps is not None else tuple(intersample(p, points) for p in plants)
        self.points = maps[0].tau.size
        self.n = n
        self.A = np.stack([p.A for p in plants])
        self.Bp = np.stack([p.B[:, 0] for p in plants])
        self.Cp = np.stack([p.C[0] for p in plants])
        self.c_phi = np.stack([m.c_phi for m in maps])
        self.c_gamma = np.stack([m.c_gamma for m in maps])
        self.w = margin_grid(self.Ts, grid)
        z = np.exp(1j * self.w * self.Ts)
        self._num, self._den = _stacked([p.num for p in plants]), _stacked([p.den for p in plants])
        response = _horner(self._num, z[None, :]) / _horner(self._den, z[None, :])
        # L = G (Kp + Ki Ts z/(z - 1) + Kd (1 - p)/Ts (z - 1)/(z - p)): linear in the gains.
        self._basis = response[:, None, :] * self._shapes(z)[None, :, :]
        minus_one = np.full((len(plants), 1), -1.0)
        at_nyquist = (_horner(self._num, minus_one) / _horner(self._den, minus_one))[:, 0].real
        self._nyquist = at_nyquist[:, None] * self._shapes(np.array([-1.0 + 0j]))[:, 0].real[None, :]
        self.static_gain = np.array([abs(p(1.0 + 0j)) for p in plants])

    def _shapes(self, z: np.ndarray) -> np.ndarray:
        """The three gains' shares of ``C(z)``: ``1``, ``Ts z/(z - 1)``, ``(1 - p)/Ts (z - 1)/(z - p)``."""
        Ts, p = self.Ts, self.p
        return np.stack([np.ones_like(z), Ts * z / (z - 1.0), (1.0 - p) / Ts * (z - 1.0) / (z - p)])

    @property
    def size(self) -> int:
        """Number of plants S."""
        return len(self.plants)

    def matrices(self, gains: np.ndarray):
        """``(M, b_r, H, h_r)`` of every (gain set, plant), shapes ``(B, S, m, m)``, ``(B, S, m)``, ``(B, S, N, m)``,
        ``(B, S, N)``: ``z[k+1] = M z[k] + b_r r`` and the knee angle at ``k Ts + tau_j`` is ``H_j z[k] + h_r,j r``."""
        g = np.asarray(gains, float).reshape(-1, 3)
        kp, ki, kd = g[:, 0, None], g[:, 1, None], g[:, 2, None]  # (B, 1): broadcast over the plants
        Ts, p, n = self.Ts, self.p, self.n
        c = kd * (1.0 - p) / Ts
        dc = kp + ki * Ts + c
        B, S = g.shape[0], self.size
        bc = np.einsum("si,sj->sij", self.Bp, self.Cp)
        M = np.zeros((B, S, n + 2, n + 2))
        M[:, :, :n, :n] = self.A[None] - dc[..., None, None] * bc[None]
        M[:, :, :n, n] = ki[..., None] * self.Bp[None]
        M[:, :, :n, n + 1] = self.Bp[None]
        M[:, :, n, :n] = -Ts * self.Cp[None]
        M[:, :, n + 1, :n] = (c * (1.0 - p))[..., None] * self.Cp[None]
        M[:, :, n, n] = 1.0
        M[:, :, n + 1, n + 1] = p
        b_r = np.empty((B, S, n + 2))
        b_r[:, :, :n] = dc[..., None] * self.Bp[None]
        b_r[:, :, n] = Ts
        b_r[:, :, n + 1] = -c * (1.0 - p)
        N = self.points
        H = np.empty((B, S, N, n + 2))
        gamma = self.c_gamma[None]  # (1, S, N)
        H[..., :n] = self.c_phi[None] - (gamma * dc[..., None])[..., None] * self.Cp[None, :, None, :]
        H[..., n] = gamma * ki[..., None]
        H[..., n + 1] = gamma
        return M, b_r, H, gamma * dc[..., None]

    def loop_values(self, gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(L on the margin grid, L(-1))`` of every (gain set, plant): shapes ``(B, S, W)``, ``(B, S)``."""
        g = np.asarray(gains, float).reshape(-1, 3)
        return np.einsum("bk,skw->bsw", g, self._basis), np.einsum("bk,sk->bs", g, self._nyquist)

    def _evaluate_at(self, gains: np.ndarray):
        """``evaluate(omega, rows)`` of :func:`~.margins.grid_margins` for these gain sets (rows = b S + s)."""
        g = np.asarray(gains, float).reshape(-1, 3)
        S = self.size

        def evaluate(omega: np.ndarray, rows: np.ndarray) -> np.ndarray:
            z = np.exp(1j * omega * self.Ts)
            b, s = np.divmod(rows, S)
            plant = _horner(self._num[s], z[:, None])[:, 0] / _horner(self._den[s], z[:, None])[:, 0]
            return plant * np.einsum("mk,km->m", g[b], self._shapes(z))

        return evaluate

    def margins(self, gains: np.ndarray, iterations: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(gain margin [dB], phase margin [deg])``, shape ``(B, S)``, by :func:`~.margins.grid_margins`
        (refined on the unit circle by ``iterations`` steps when given)."""
        loop, nyquist = self.loop_values(gains)
        return grid_margins(loop, self.w, nyquist, self._evaluate_at(gains) if iterations else None, iterations)

    def _modes(self, gains: np.ndarray):
        """The flattened loops of ``gains`` (L = B S), their stability and, where trusted, their modal form.

        Returns ``(M, b_r, H, h_r, stable, modal, lam, out_modes, steady)``: the closed loop, the loops
        stable and integrating, the stable loops whose modal form is trusted (eigenvectors well
        conditioned), and for those (in the order of ``np.nonzero(modal)``) the eigenvalues, the mode
        weights of every intersample output ``(l, N, m)`` and the outputs' steady state ``(l, N)``.
        """
        g = np.asarray(gains, float).reshape(-1, 3)
        M, b_r, H, h_r = self.matrices(g)
        B, S, m = b_r.shape
        L = B * S
        M, b_r, H, h_r = M.reshape(L, m, m), b_r.reshape(L, m), H.reshape(L, self.points, m), h_r.reshape(L, -1)
        lam, V = np.linalg.eig(M)
        stable = (np.max(np.abs(lam), axis=-1) < 1.0) & np.repeat(g[:, 1] != 0.0, S)
        # With unit columns, |det V| >= m^(m/2) / MODAL_CONDITION bounds cond(V) by MODAL_CONDITION
        # (Hadamard's inequality): an LU instead of an SVD per loop.
        modal = stable & (np.abs(np.linalg.det(V)) >= m ** (m / 2) / MODAL_CONDITION)
        i = np.nonzero(modal)[0]
        r = self.spec.reference_rad
        z_ss = np.linalg.solve(np.eye(m)[None] - M[i], (b_r[i] * r)[..., None])[..., 0]
        weights = np.linalg.solve(V[i], z_ss[..., None].astype(complex))[..., 0]
        out_modes = (H[i] @ V[i]) * weights[:, None, :]
        steady = np.einsum("ljm,lm->lj", H[i], z_ss) + h_r[i] * r
        return M, b_r, H, h_r, stable, modal, lam[i], out_modes, steady

    @staticmethod
    def _modal_outputs(lam: np.ndarray, out_modes: np.ndarray, steady: np.ndarray, periods: int) -> np.ndarray:
        """Intersample outputs ``(l, periods, N)`` of the modal form, periods 0..periods-1."""
        k = np.arange(periods)
        with np.errstate(divide="ignore"):
            log_lam = np.log(lam.astype(complex))
        powers = np.exp(k[None, :, None] * log_lam[:, None, :])  # lambda^k; a zero eigenvalue gives 0 (k > 0)
        powers[:, 0, :] = 1.0
        return steady[:, None, :] - np.real(powers @ out_modes.transpose(0, 2, 1))

    def _recursion_outputs(self, M, b_r, H, h_r) -> np.ndarray:
        """Intersample outputs ``(l, K, N)`` of loops by :func:`closed_loop_recursion` (the exact runs' algorithm)."""
        K, r = self.spec.samples, self.spec.reference_rad
        Z = closed_loop_recursion(M, b_r, np.zeros_like(b_r), r, np.zeros(K))
        return Z @ H.transpose(0, 2, 1) + (h_r * r)[:, None, :]

    def fine_responses(self, gains: np.ndarray, method: str = "modal") -> tuple[np.ndarray, np.ndarray]:
        """``(stable (B, S), knee angle on the whole fine grid (B, S, 1 + K N))`` of the step runs from rest.

        ``method``: ``"modal"`` (the closed form of the module docstring; the recursion where its
        eigenvectors are ill-conditioned) or ``"recursion"`` (:func:`closed_loop_recursion`). NaN where
        not stable. :meth:`evaluate` reads the same runs without forming the settled tail.
        """
        if method not in ("modal", "recursion"):
            raise ValueError(f"unknown method {method!r}")
        g = np.asarray(gains, float).reshape(-1, 3)
        M, b_r, H, h_r, stable, modal, lam, out_modes, steady = self._modes(g)
        L, K = stable.size, self.spec.samples
        fine = np.full((L, K, self.points), np.nan)
        if method == "recursion":
            modal = np.zeros(L, bool)
        else:
            fine[modal] = self._modal_outputs(lam, out_modes, steady, K)
        rest = np.nonzero(stable & ~modal)[0]
        if rest.size:
            fine[rest] = self._recursion_outputs(M[rest], b_r[rest], H[rest], h_r[rest])
        y = np.concatenate([np.zeros((L, 1)), fine.reshape(L, -1)], axis=1)
        y[~stable] = np.nan
        B = g.shape[0]
        return stable.reshape(B, -1), y.reshape(B, self.size, -1)

    def _read(self, y: np.ndarray):
        """``(OV [%], ts on the grid [s], ts interpolated [s])`` of step runs ``y (l, n)`` that reach r."""
        spec = self.spec
        r = spec.reference_rad
        h = self.Ts / self.points
        ov = np.maximum(0.0, 100.0 * (np.max(np.sign(r) * y, axis=-1) - abs(r)) / abs(r))
        err = np.abs(y / r - 1.0)
        band = spec.settling_band
        outside = err >= band
        n = err.shape[-1]
        last = n - 1 - np.argmax(outside[..., ::-1], axis=-1)
        exact = np.where(outside.any(axis=-1), (last + 1) * h, 0.0)
        exact = np.where(outside[..., -1], math.nan, exact)
        assert spec.horizon_s is not None, "DesignSpec.__post_init__ fills the horizon"
        return ov, exact, settling_time_interpolated(err, band, h, spec.horizon_s)

    def evaluate(self, gains: np.ndarray, margin_iterations: int = 0) -> GainEvaluation:
        """OV and ts over the continuous knee angle and the margins of every (gain set, plant).

        The runs are those of :meth:`fine_responses`, read without forming their settled tails: the
        outputs of period k deviate from r by at most ``sum_i max_j |w_ji| |lambda_i|^k`` (the modes'
        envelope, decreasing in k), so from the first period where that bound is below half the band
        on, every point is inside the band and the tail changes neither ts nor, when the overshoot is
        at least half the band, OV (otherwise the bound is lowered to the overshoot and the run read
        further). The numbers are those of the whole runs.
        """
        g = np.asarray(gains, float).reshape(-1, 3)
        spec = self.spec
        M, b_r, H, h_r, stable, modal, lam, out_modes, steady = self._modes(g)
        L, K = stable.size, spec.samples
        r = spec.reference_rad
        ov, exact, interp = (np.full(L, math.nan) for _ in range(3))
        i = np.nonzero(modal)[0]
        if i.size:
            amplitude = np.max(np.abs(out_modes), axis=1)  # (l, m)
            rho = np.abs(lam)
            bound = np.full(i.size, 0.5 * spec.settling_band * abs(r))
            todo = np.arange(i.size)
            for _ in range(2):  # the band's bound, then the overshoot's where it is smaller
                periods = np.minimum(_first_below(amplitude[todo], rho[todo], bound[todo], K) + 1, K)
                for chunk in _chunks_by(periods):
                    sel = todo[chunk]
                    kc = int(periods[chunk].max())
                    out = self._modal_outputs(lam[sel], out_modes[sel], steady[sel], kc)
                    out[np.arange(kc)[None, :] >= periods[chunk][:, None]] = r  # certified inside the bound
                    y = np.concatenate([np.zeros((sel.size, 1)), out.reshape(sel.size, -1)], axis=1)
                    ov[i[sel]], exact[i[sel]], interp[i[sel]] = self._read(y)
                lower = np.maximum(ov[i[todo]] * abs(r) / 100.0, 1e-12 * abs(r))
                again = lower < bound[todo]
                bound[todo[again]] = lower[again]
                todo = todo[again]
                if not todo.size:
                    break
        rest = np.nonzero(stable & ~modal)[0]
        if rest.size:
            out = self._recursion_outputs(M[rest], b_r[rest], H[rest], h_r[rest])
            y = np.concatenate([np.zeros((rest.size, 1)), out.reshape(rest.size, -1)], axis=1)
            ov[rest], exact[rest], interp[rest] = self._read(y)
        gm, pm = self.margins(g, margin_iterations)
        B = g.shape[0]
        shape = (B, self.size)
        return GainEvaluation(
            stable.reshape(shape), ov.reshape(shape), exact.reshape(shape), interp.reshape(shape), gm, pm
        )

    def scores(self, gains: np.ndarray) -> np.ndarray:
        """Worst requirement ratio over the plants, shape ``(B,)``: what the searches minimise.

        ``10 UNMET`` where any plant's loop is unstable (so that a search sees every stable loop as better).
        """
        e = self.evaluate(gains)
        worst = np.max(e.ratios(self.spec), axis=(1, 2))
        return np.where(np.all(e.stable, axis=1), worst, 10.0 * UNMET)


def _first_below(amplitude: np.ndarray, rho: np.ndarray, bound: np.ndarray, periods: int) -> np.ndarray:
    """Per loop, the first k in [0, periods] with ``sum_i a_i rho_i^k < bound`` (``periods`` if none).

    The envelope decreases, so it is evaluated every :data:`_COARSE` periods first and then period by
    period inside the coarse step where it falls below the bound.
    """
    loops = bound.size
    coarse = np.arange(0, periods, _COARSE)
    env = np.einsum("lkm,lm->lk", rho[:, None, :] ** coarse[None, :, None], amplitude)
    above = np.sum(env >= bound[:, None], axis=1)  # coarse points still at or above the bound
    start = np.maximum(above - 1, 0) * _COARSE  # the last coarse point above it (or 0)
    fine = np.minimum(start[:, None] + np.arange(_COARSE + 1)[None, :], periods)
    env = np.einsum("lkm,lm->lk", rho[:, None, :] ** fine[:, :, None], amplitude)
    first = start + np.sum(env >= bound[:, None], axis=1)
    return np.where(above == 0, 0, np.minimum(first, periods)).astype(int) if loops else np.zeros(0, int)


_COARSE = 8
"""Periods between the envelope's coarse evaluations in :func:`_first_below`."""


def _stacked(polynomials) -> np.ndarray:
    """Polynomials (descending powers) as the rows of one array, shorter ones padded with leading zeros."""
    polynomials = [np.asarray(c, float) for c in polynomials]
    width = max(c.size for c in polynomials)
    return np.stack([np.concatenate([np.zeros(width - c.size), c]) for c in polynomials])


def _horner(coefficients: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Row i's polynomial at the points of row i of ``z``: ``coefficients (R, d+1)``, ``z (R, P)`` -> ``(R, P)``."""
    out = np.zeros(np.broadcast_shapes(z.shape, (coefficients.shape[0], 1)), complex)
    for k in range(coefficients.shape[1]):
        out = out * z + coefficients[:, k : k + 1]
    return out


def _chunks_by(periods: np.ndarray, size: int = 64):
    """Index chunks of at most ``size`` loops of similar ``periods`` (sorted), so each chunk forms few extra periods."""
    order = np.argsort(periods, kind="stable")
    return [order[k : k + size] for k in range(0, order.size, size)]
