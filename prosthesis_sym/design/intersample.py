"""The knee angle between the samples: the sampled-and-held loop on its continuous trajectory.

A digital controller only sees theta2 at t = k Ts, but the knee moves in
between: with the torque held by a zero-order hold over ``[k Ts, (k+1) Ts)``
the continuous plant ``x' = A_c x + B_c u`` gives, exactly,

    x(k Ts + tau) = Phi(tau) x[k] + Gamma(tau) (u[k] + d[k]),
    Phi(tau) = exp(A_c tau),  Gamma(tau) = int_0^tau exp(A_c s) ds B_c,

so the continuous response at ``tau_j = j Ts / N`` (j = 1..N, the last one
the next sample) is a fixed linear function of the sampled state and the
held input. This module closes the linear loop in state space (plant and
controller together, one matrix-vector product per sample), evaluates the
trajectory at N points per sample and takes the overshoot and the settling
time over it: the metrics of :mod:`.metrics` applied to the finer time grid.
The nonlinear leg's trajectory between samples comes from a
:class:`DenseStepper` (e.g. the generated ``leg_rk4_step`` at Ts/N, every
substep's state kept).

A test checks this trajectory against python-control's ``forced_response``
of the continuous plant driven by the held input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.signal import tf2ss

from ..control.laws import DifferenceEquation
from .metrics import StepMetrics, step_metrics
from .rootlocus import DiscretePlant, closed_loop_dc_gain, closed_loop_poles
from .specs import DesignSpec
from .verify import LoopResponse

__all__ = ["INTERSAMPLE_POINTS", "Intersample", "intersample", "DenseStepper", "DenseResponse",
           "simulate_linear_dense", "simulate_nonlinear_dense", "continuous_metrics", "ClosedLoop",
           "linear_final_value"]

INTERSAMPLE_POINTS = 20
"""Points per sampling period N: Ts/20 = 5 ms at Ts = 0.1 s, the RK4 step of the population sweep's
nonlinear loop (``population.evaluate.DEFAULT_SUBSTEPS``); the knee's fastest closed-loop mode
(~20 rad/s) turns by 0.1 rad between two points, so the peak is missed by less than 0.1 % of it."""


@dataclass(frozen=True)
class Intersample:
    """``y(k Ts + tau_j) = c_phi[j] x[k] + c_gamma[j] (u[k] + d[k])``.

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
    from scipy.linalg import expm

    a, b, c, _ = plant.continuous
    n = a.shape[0]
    h = plant.Ts / points
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = a * h, b * h
    e = expm(aug)
    phi_h, gam_h = e[:n, :n], e[:n, n]
    phi, gam = np.eye(n), np.zeros(n)
    c_phi, c_gam = np.empty((points, n)), np.empty(points)
    for j in range(points):
        gam = phi_h @ gam + gam_h  # Gamma((j+1) h) = Phi(h) Gamma(j h) + Gamma(h)
        phi = phi_h @ phi
        c_phi[j], c_gam[j] = c[0] @ phi, c[0] @ gam
    return Intersample(h * np.arange(1, points + 1), c_phi, c_gam)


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


def _fine_grid(sample_time_s: float, samples: int, tau: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], (np.arange(samples)[:, None] * sample_time_s + tau[None, :]).ravel()])


class ClosedLoop:
    """The linear loop (ZOH plant and controller) in state space, with its intersample outputs.

    State ``z = (x, x_c)``: the plant's (n) and the controller's (m, a
    realization of ``C(z) = num/den``); ``e = r - y``, ``u = C_c x_c + D_c e``.
    Builds in about 0.1 ms and runs a 200-sample horizon in about 0.5 ms,
    which the gain searches of :mod:`.patient` rely on.
    """

    def __init__(self, plant: DiscretePlant, num, den, maps: Intersample):
        if abs(float(plant.D[0, 0])) > 0.0:
            raise ValueError("the ZOH plant of a mechanical model has D = 0")
        num, den = np.asarray(num, float), np.asarray(den, float)
        ac, bc, cc, dc = tf2ss(num, den)
        n, m = plant.A.shape[0], ac.shape[0]
        cp, bp = plant.C[0], plant.B[:, 0]
        self.n, self.m = n, m
        dc = float(np.squeeze(dc)) if np.size(dc) else 0.0
        cc = np.asarray(cc, float).reshape(-1) if m else np.zeros(0)
        bcv = np.asarray(bc, float).reshape(-1) if m else np.zeros(0)
        M = np.zeros((n + m, n + m))
        M[:n, :n] = plant.A - dc * np.outer(bp, cp)
        if m:
            M[:n, n:] = np.outer(bp, cc)
            M[n:, :n] = -np.outer(bcv, cp)
            M[n:, n:] = ac
        self.M = M
        self.b_r = np.concatenate([bp * dc, bcv])
        self.b_d = np.concatenate([bp, np.zeros(m)])
        self.cp, self.cc, self.dc = cp, cc, dc
        self.maps = maps
        self.Ts = plant.Ts

    def run(self, reference: float, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(y[k], u[k], y_fine)`` from rest, ``d[k]`` added to the plant input; y_fine has N per period."""
        steps = d.size
        z = np.zeros(self.n + self.m)
        Z = np.empty((steps, z.size))
        br = self.b_r * reference
        M, bd = self.M, self.b_d
        for k in range(steps):
            Z[k] = z
            z = M @ z + br + bd * d[k]
        x = Z[:, :self.n]
        y = x @ self.cp
        u = (Z[:, self.n:] @ self.cc if self.m else 0.0) + self.dc * (reference - y)
        fine = x[:-1] @ self.maps.c_phi.T + (u + d)[:-1, None] * self.maps.c_gamma[None, :]
        return y, u, np.concatenate([[y[0]], fine.ravel()])


def _disturbance(spec: DesignSpec, magnitude: float) -> np.ndarray:
    d = np.zeros(spec.samples + 1)
    d[spec.disturbance_sample:] = magnitude
    return d


def simulate_linear_dense(plant: DiscretePlant, num, den, spec: DesignSpec, disturbance: float = 0.0,
                          maps: Intersample | None = None) -> DenseResponse:
    """The linear loop of :func:`~.verify.simulate_linear`, also between the samples."""
    maps = maps or intersample(plant)
    d = _disturbance(spec, disturbance)
    y, u, fine = ClosedLoop(plant, num, den, maps).run(spec.reference_rad, d)
    t = np.arange(d.size) * spec.sample_time_s
    return DenseResponse(LoopResponse(t, y, u, d, spec.reference_rad),
                         _fine_grid(spec.sample_time_s, spec.samples, maps.tau), fine)


class DenseStepper(Protocol):
    """A leg integrator over one period Ts that keeps the state at N points inside it."""

    points: int

    def step_dense(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """States at ``j Ts / N``, j = 1..N, shape (N, nx); the last row is the state at Ts."""


def simulate_nonlinear_dense(stepper: DenseStepper, num, den, spec: DesignSpec, output_index: int,
                             input_index: int, n_inputs: int, disturbance: float = 0.0, x_eq=None,
                             u_eq=None) -> DenseResponse:
    """The loop of :func:`~.verify.simulate_nonlinear` (from the equilibrium), also between the samples."""
    ctrl = DifferenceEquation(num, den)
    n = spec.samples
    d = _disturbance(spec, disturbance)
    x_eq = np.zeros(2 * n_inputs) if x_eq is None or len(x_eq) == 0 else np.asarray(x_eq, float)
    u_eq = np.zeros(n_inputs) if u_eq is None or len(u_eq) == 0 else np.asarray(u_eq, float)
    x = x_eq.copy()
    points = int(stepper.points)
    ys, us = np.full(n + 1, np.nan), np.full(n + 1, np.nan)
    fine = np.full(1 + n * points, np.nan)
    for k in range(n + 1):
        y = float(x[output_index] - x_eq[output_index])
        u = ctrl.update(spec.reference_rad - y)
        ys[k], us[k] = y, u
        if k == 0:
            fine[0] = y
        if k == n or not (np.isfinite(y) and abs(y) < 1e3):
            break  # the horizon's end, or diverged: the rest stays NaN
        forces = u_eq.copy()
        forces[input_index] += u + d[k]
        states = np.asarray(stepper.step_dense(x, forces), float)
        fine[1 + k * points:1 + (k + 1) * points] = states[:, output_index] - x_eq[output_index]
        x = states[-1]
    t = np.arange(n + 1) * spec.sample_time_s
    tau = spec.sample_time_s / points * np.arange(1, points + 1)
    return DenseResponse(LoopResponse(t, ys, us, d, spec.reference_rad),
                         _fine_grid(spec.sample_time_s, n, tau), fine)


def continuous_metrics(response: DenseResponse, final_value: float | None = None) -> StepMetrics:
    """:func:`~.metrics.step_metrics` over the continuous trajectory (settling judged at every point).

    ``final_value``: the exact DC gain times r for a linear loop; the last
    sample when omitted (a nonlinear run).
    """
    s = response.sampled
    final = float(s.y[-1]) if final_value is None else float(final_value)
    return step_metrics(response.t, response.y, s.u, s.reference, final)


def linear_final_value(plant: DiscretePlant, num, den, spec: DesignSpec) -> float:
    """``r T(1)`` of a stable loop, NaN otherwise."""
    stable = bool(np.max(np.abs(closed_loop_poles(plant, num, den))) < 1.0)
    return spec.reference_rad * closed_loop_dc_gain(plant, num, den) if stable else math.nan
