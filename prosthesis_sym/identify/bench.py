"""Identification from the damper bench test: the modified Bouc-Wen parameters from force, displacement, voltage.

The bench drives the piston through a recorded displacement ``x(t)`` at a constant coil voltage per run
and a load cell measures the force. The model is the damper's internal state ``(y, z)`` of the generated
``damper_ode`` driven by that displacement, and its force is the generated ``damper_force``; the coil's
filter has settled (``u = v``: its rate ``eta`` does not enter). Nothing of the Bouc-Wen equations is
written here again. The piston's rate is the derivative of a cubic spline through the recorded
displacement, evaluated at the samples and at the collocation points between them.

The fit is a nonlinear least-squares problem on the Radau IIA collocation of that model on the samples'
grid (:data:`COLLOCATION_DEGREE` points per sample interval; the hysteresis is stiff: ``gamma``, ``beta`` ~
1e6 1/m^2): the unknowns are the parameters and each run's initial internal state (a bench record may start
anywhere on the hysteresis loop; ``simulate bench`` writes the settled cycle), the collocation equations are
solved one interval at a time (Newton on its defects, CasADi), and the residuals are the recorded force minus
``damper_force`` at the nodes. Their Jacobian is the response's sensitivity carried through the intervals by
the implicit function theorem on the collocation equations (the same derivative that a collocation NLP's
reduced Hessian sees), and scipy's trust-region reflective least squares takes the Gauss-Newton steps within
bounds (the parameters' signs, ``n >= 1``, ``gamma >= |beta|``). The pendulum's full-space form (every node a
variable of IPOPT with the exact Hessian) took 25 to 70 s only to build that Hessian for a 1.6 s bench record
(the 13 parameters couple every node); this form builds in 0.4 s and evaluates the residuals and the
Jacobian in about 0.05 s.

The free parameters are :data:`CANDIDATES`, each scaled by its prior value. Which are identifiable is judged
by the covariance (:mod:`.statistics`) with respect to the parameters and each run's initial state: first
at the prior, linearized (:func:`fit_bench`'s screening: a direction the data do not determine is then never
searched along), then at the estimate; a poorly identifiable parameter is fixed at its prior value and the
rest refitted, until every free one is identifiable.

No SymPy here.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from .. import validate
from ..errors import InputError, ParameterError, ResultError
from ..model import layout
from ..parameters import ParameterSet
from ..runtime.functions import load_function
from .collocation import radau_defects
from .pendulum import with_values
from .profile import profile_end, with_profile
from .records import Record
from .statistics import Estimate, FitStatistics, fit_statistics

__all__ = [
    "CANDIDATES",
    "COLLOCATION_DEGREE",
    "MAX_EVALUATIONS",
    "TOLERANCE",
    "MAX_DEFECT",
    "MIN_EXPONENT",
    "MAX_RATIO",
    "BenchFit",
    "fit_bench",
    "bench_scale",
    "saturated_z",
]

log = logging.getLogger(__name__)

CANDIDATES = ("c0a", "c0b", "c1a", "c1b", "alpha_a", "alpha_b", "k0", "k1", "x0", "gamma", "beta", "A", "n")
"""What the bench test may identify: every modified Bouc-Wen parameter but the coil's rate ``eta``, which a
record at constant voltages cannot see."""

COLLOCATION_DEGREE = 3
"""Radau IIA points per sample interval (order 5 at the samples for a smooth solution, L-stable: the
hysteretic variable's rate of decay near saturation, at most (gamma + |beta|) n z_s^(n-1) |xdot|, is up to
2e4 1/s for the paper's damper at its peak piston rate of 0.24 m/s, twenty times the 1 kHz sampling of
``simulate bench``). At the loop's reversals the model is not smooth (``|z|``, ``|xdot - ydot|``): halving
the sample period divides the noise-free fit's error by about 8, not 32."""

MAX_EVALUATIONS = 100
"""Residual evaluations of one least-squares solve (each a simulation of the record): fits of
``simulate bench``'s record with 1 % noise took 5 to 34 (mean 8, 50 seeds) from a prior 5 to 10 % off; beyond
the limit the prior is too far from the device (give a better ``--params``) and the fit says so instead of
running on."""

TOLERANCE = 1e-10
"""The least squares' relative tolerances on the cost, the step and the gradient (scipy's ``ftol``, ``xtol``,
``gtol``): far below the noise, so the estimate is the optimum's to the digits the intervals print."""

MAX_DEFECT = 1e-8
"""Largest collocation defect of the fitted response (state over its scale): a Newton step of an interval
that did not converge shows here, not as a wrong estimate."""

MIN_EXPONENT = 1.0
"""The hysteresis exponent's lower bound [-] (:class:`~prosthesis_sym.parameters.DamperParams` requires n >= 1)."""

MAX_RATIO = 1e3
"""A fitted parameter stays below this multiple of its scale (:func:`bench_scale`): a direction the data
do not determine must not carry the iterations off to where the model overflows."""

RELAXED_Z = 1e-12
"""The hysteretic variable of a relaxed damper [m], where the first iterate starts: not exactly 0, where the
derivative of ``|z|^n`` by ``n`` (``log|z| |z|^n``) is NaN."""

_DAMPER = layout.DAMPER_PARAMETERS
_STATE = layout.DAMPER_STATE
_NODE = ("y", "z")
_CLOSED_LOOP = 1e-6


def saturated_z(params: ParameterSet) -> float:
    """``z_s = (A / (gamma + |beta|))^(1/n)`` [m]: the hysteretic variable's magnitude on the loading branch.

    The scale of ``z`` in the collocation problem (the paper's damper: 6.4e-3 m).
    """
    d = params.damper
    return float((d.A / (d.gamma + abs(d.beta))) ** (1.0 / d.n))


def bench_scale(params: ParameterSet, name: str, amplitude: float) -> float:
    """The scale of a candidate: its prior value; for a prior of 0, the value it is measured against.

    A zero voltage growth is scaled by its 0 V value times 1/V, a zero accumulator stiffness by ``k0``, a
    zero accumulator offset by the piston's ``amplitude`` [m], a zero hysteresis shape by the other one.
    """
    p = params.damper.as_dict()
    if p[name] != 0:
        return abs(float(p[name]))
    fallback = {
        "c0b": p["c0a"],
        "c1b": p["c1a"],
        "alpha_b": p["alpha_a"] or p["c0a"],
        "alpha_a": p["c0a"],
        "k1": p["k0"],
        "x0": amplitude,
        "gamma": abs(p["beta"]),
        "beta": p["gamma"],
    }
    return float(fallback.get(name) or 1.0)


@dataclass(frozen=True)
class BenchFit:
    """The damper bench test identified.

    Attributes
    ----------
    params : ParameterSet
        The prior with the identifiable parameters replaced by their estimates.
    statistics : FitStatistics
        The estimates of the last fit (all identifiable), their correlations, the force residuals' RMS [N].
    poorly_identifiable : tuple of Estimate
        The candidates fixed at their prior values, in the order they were flagged, each as the judgement that
        flagged it estimated it (the screening's Gauss-Newton step from the prior, or a fit).
    prior : dict of str to float
        The candidates' prior values.
    time, displacement, measured, predicted : tuple of ndarray
        Per run: the samples [s], the piston's displacement [m], the recorded and the fitted force [N].
    voltages : tuple of float [V]
    initial_states : tuple of ndarray
        Per run: the estimated internal state ``(y [m], z [m])`` at the first sample.
    iterations : int
        Least-squares iterations (Jacobian evaluations) over all rounds.
    evaluations : int
        Residual evaluations (simulations of the record) of the least squares over all rounds.
    profile_refits : int
        Refits of the profile likelihood (:func:`_profiled`): the ends of intervals where the model is not
        quadratic.
    seconds : float [s]
        Wall time of the identification (all rounds, covariance included).
    cpu_seconds : float [s]
        Process CPU time of the same.
    """

    experiment: ClassVar[str] = "bench"
    residual_unit: ClassVar[str] = "N"

    params: ParameterSet
    statistics: FitStatistics
    poorly_identifiable: tuple[Estimate, ...]
    prior: dict[str, float]
    time: tuple[np.ndarray, ...]
    displacement: tuple[np.ndarray, ...]
    measured: tuple[np.ndarray, ...]
    predicted: tuple[np.ndarray, ...]
    voltages: tuple[float, ...]
    initial_states: tuple[np.ndarray, ...]
    iterations: int
    evaluations: int
    profile_refits: int
    seconds: float
    cpu_seconds: float

    @property
    def loop_rms(self) -> tuple[float, ...]:
        """Per run: the RMS of recorded minus fitted force over the fitted loop's peak ``max |F|`` [-]."""
        return tuple(
            float(np.sqrt(np.mean((m - p) ** 2)) / np.max(np.abs(p))) for m, p in zip(self.measured, self.predicted)
        )


def _damper_model(p_prior: np.ndarray, free: Sequence[str], scale: np.ndarray, state_scale: np.ndarray):
    """``(rate, force)``: the generated damper's scaled ``(y, z)`` rate and its force at a constant voltage.

    ``rate(s, x, xdot, v, theta) -> sdot`` and ``force(s, x, xdot, v, theta) -> F``, with ``s`` the state
    over ``state_scale`` and the damper parameters ``p_prior`` but for ``free``, which are ``scale * theta``:
    only they are symbols, so no derivative with respect to a fixed one is ever formed.
    """
    ode = load_function("damper_ode", "serialized")
    force = load_function("damper_force", "serialized")
    s = ca.SX.sym("s", len(_NODE))
    x, xdot, v = ca.SX.sym("x"), ca.SX.sym("xdot"), ca.SX.sym("v")
    theta = ca.SX.sym("theta", len(free))
    entries = [ca.SX(float(value)) for value in p_prior]
    for j, name in enumerate(free):
        entries[_DAMPER.index(name)] = float(scale[j]) * theta[j]
    p = ca.vertcat(*entries)
    values = {"y": state_scale[0] * s[0], "z": state_scale[1] * s[1], "u": v}
    full = ca.vertcat(*[values[name] for name in _STATE.names])
    drive = ca.vertcat(x, xdot)
    sdot = ode(full, drive, v, p)[[_STATE.index(name) for name in _NODE]] / ca.DM(state_scale)
    args, names = [s, x, xdot, v, theta], ["s", "x", "xdot", "v", "theta"]
    return (
        ca.Function("bench_rate", args, [sdot], names, ["sdot"]),
        ca.Function("bench_force", args, [force(full, drive, v, p)], names, ["F"]),
    )


def _collocation_function(rate: ca.Function, n_theta: int) -> ca.Function:
    """``(s0, sc, s1, xc, xdotc, dt, v, theta) -> defect``: the Radau IIA defects of one sample interval.

    ``s0`` and ``s1`` are the nodes at its start and end (the last Radau point), ``sc`` its inner points,
    ``xc`` and ``xdotc`` the piston's displacement [m] and rate [m/s] at the interval's Radau points.
    """
    d = COLLOCATION_DEGREE
    ns = len(_NODE)
    s0, s1 = ca.SX.sym("s0", ns), ca.SX.sym("s1", ns)
    sc = ca.SX.sym("sc", ns, d - 1)
    xc, xdotc = ca.SX.sym("xc", d), ca.SX.sym("xdotc", d)
    dt, v = ca.SX.sym("dt"), ca.SX.sym("v")
    theta = ca.SX.sym("theta", n_theta)
    points = [s0] + [sc[:, j] for j in range(d - 1)] + [s1]
    defects = radau_defects(points, dt, lambda j, state: rate(state, xc[j], xdotc[j], v, theta))
    return ca.Function(
        "bench_collocation",
        [s0, sc, s1, xc, xdotc, dt, v, theta],
        [defects],
        ["s0", "sc", "s1", "xc", "xdotc", "dt", "v", "theta"],
        ["defect"],
    )


def _interval_functions(collocation: ca.Function, n_theta: int):
    """``(step, sensitivity)`` of one sample interval.

    ``step(s0, xc, xdotc, dt, v, theta) -> (s1, w)``: Newton on the interval's defects from its start, ``s1``
    the end node and ``w`` the inner points then the end node (scaled). ``sensitivity(S0, s0, w, xc, xdotc, dt, v, theta) -> S1``: the
    end node's derivative with respect to ``(theta, the run's initial state)`` from the start's ``S0``, by the
    implicit function theorem on the defects (a 6 x 6 solve, all SX).
    """
    d = COLLOCATION_DEGREE
    ns = len(_NODE)
    m = n_theta + ns
    w = ca.SX.sym("w", ns * d)
    s0 = ca.SX.sym("s0", ns)
    xc, xdotc = ca.SX.sym("xc", d), ca.SX.sym("xdotc", d)
    dt, v = ca.SX.sym("dt"), ca.SX.sym("v")
    theta = ca.SX.sym("theta", n_theta)
    defect = collocation(s0, ca.reshape(w[: ns * (d - 1)], ns, d - 1), w[ns * (d - 1) :], xc, xdotc, dt, v, theta)
    q = ca.vertcat(s0, xc, xdotc, dt, v, theta)
    g = ca.Function("bench_interval", [w, q], [defect])
    newton = ca.rootfinder("bench_interval_solve", "newton", g, {"max_iter": 50, "error_on_fail": False})
    s0_mx, theta_mx = ca.MX.sym("s0", ns), ca.MX.sym("theta", n_theta)
    xc_mx, xdotc_mx, dt_mx, v_mx = ca.MX.sym("xc", d), ca.MX.sym("xdotc", d), ca.MX.sym("dt"), ca.MX.sym("v")
    w_mx = newton(ca.repmat(s0_mx, d, 1), ca.vertcat(s0_mx, xc_mx, xdotc_mx, dt_mx, v_mx, theta_mx))
    step = ca.Function(
        "bench_step",
        [s0_mx, xc_mx, xdotc_mx, dt_mx, v_mx, theta_mx],
        [w_mx[ns * (d - 1) :], w_mx],
        ["s0", "xc", "xdotc", "dt", "v", "theta"],
        ["s1", "w"],
    )
    start = ca.SX.sym("S0", ns, m)
    rhs = ca.jacobian(defect, s0) @ start + ca.horzcat(ca.jacobian(defect, theta), ca.SX(ns * d, ns))
    end = -ca.solve(ca.jacobian(defect, w), rhs)[ns * (d - 1) :, :]
    sensitivity = ca.Function(
        "bench_sensitivity",
        [start, s0, w, xc, xdotc, dt, v, theta],
        [end],
        ["S0", "s0", "w", "xc", "xdotc", "dt", "v", "theta"],
        ["S1"],
    )
    return step, sensitivity


def _force_sensitivity(force: ca.Function, n_theta: int) -> ca.Function:
    """``(S, s, x, xdot, v, theta) -> dF``: the force's derivative w.r.t. ``(theta, initial state)`` [N]."""
    ns = len(_NODE)
    s, x, xdot, v = ca.SX.sym("s", ns), ca.SX.sym("x"), ca.SX.sym("xdot"), ca.SX.sym("v")
    theta = ca.SX.sym("theta", n_theta)
    sens = ca.SX.sym("S", ns, n_theta + ns)
    f = force(s, x, xdot, v, theta)
    df = ca.jacobian(f, s) @ sens + ca.horzcat(ca.jacobian(f, theta), ca.SX(1, ns))
    return ca.Function(
        "bench_force_sensitivity", [sens, s, x, xdot, v, theta], [df], ["S", "s", "x", "xdot", "v", "theta"], ["dF"]
    )


@dataclass(frozen=True)
class _Response:
    """One run's collocation response: the nodes (2 x n) and the intervals' unknowns (6 x (n - 1)), scaled."""

    nodes: np.ndarray
    unknowns: np.ndarray


class _Problem:
    """The least-squares problem over one bench record, with every candidate a variable.

    Variables: the scaled parameters ``theta`` and each run's scaled initial state ``(y0, z0)``. The
    residuals are the recorded force minus the force of the collocation response from that state, solved
    one interval at a time; their Jacobian is the response's sensitivity carried through the intervals by
    the implicit function theorem on the collocation equations.
    """

    def __init__(self, record: Record, prior: ParameterSet, free: Sequence[str]):
        from scipy.interpolate import CubicSpline

        self.record, self.prior, self.free = record, prior, tuple(free)
        amplitude = max(float(np.max(np.abs(run.signals["displacement_m"]))) for run in record.runs)
        self.state_scale = np.array([amplitude, saturated_z(prior)])
        p_prior = np.array(prior.damper.vector(), float)
        self.scale = np.array([bench_scale(prior, name, amplitude) for name in self.free])
        # what each unknown's interval is judged against (statistics.Estimate.scale): a candidate's scale, and NaN
        # (its own value) for each run's initial (y, z), which has no prior
        self.verdict_scale = np.concatenate([self.scale, np.full(self.state_scale.size * len(record.runs), math.nan)])
        rate, force = _damper_model(p_prior, self.free, self.scale, self.state_scale)
        self.collocation = _collocation_function(rate, len(self.free))
        step, sensitivity = _interval_functions(self.collocation, len(self.free))
        force_sensitivity = _force_sensitivity(force, len(self.free))
        tau = np.asarray(ca.collocation_points(COLLOCATION_DEGREE, "radau"))
        self.drives, self.steps, self.sensitivities, self.forces, self.force_sensitivities = [], [], [], [], []
        for run in record.runs:
            n = run.time.size
            spline = CubicSpline(run.time, run.signals["displacement_m"])
            points = run.time[:-1, None] + np.diff(run.time)[:, None] * tau[None, :]
            self.drives.append(
                (
                    spline(points).T,
                    spline(points, 1).T,
                    np.diff(run.time)[None, :],
                    run.signals["displacement_m"][None, :],
                    spline(run.time, 1)[None, :],
                )
            )
            self.steps.append(step.mapaccum("bench_steps", n - 1, ["s0"], ["s1"]))
            self.sensitivities.append(sensitivity.mapaccum("bench_sensitivities", n - 1))
            self.forces.append(force.map(n))
            self.force_sensitivities.append(force_sensitivity.map(n))
        k = len(self.free)
        lower = []
        for name in self.free:
            sign = _DAMPER.entry(name).sign
            bound = 1e-6 if sign == "positive" else 0.0 if sign == "nonnegative" else -MAX_RATIO
            lower.append(MIN_EXPONENT / self.scale[self.free.index("n")] if name == "n" else bound)
        self.lower = np.concatenate([lower, np.full(2 * len(record.runs), -np.inf)])
        self.upper = np.concatenate([np.full(k, MAX_RATIO), np.full(2 * len(record.runs), np.inf)])
        self.theta0 = p_prior[[_DAMPER.index(name) for name in self.free]] / self.scale
        self._cache: tuple[bytes, list[_Response]] | None = None

    def response(self, z: np.ndarray) -> list[_Response]:
        """Each run's collocation response for ``z = (theta, initial states)``, scaled (the last one cached)."""
        key = np.asarray(z, float).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        k, ns = len(self.free), len(_NODE)
        theta = z[:k]
        out = []
        for j, run in enumerate(self.record.runs):
            s0 = z[k + ns * j : k + ns * (j + 1)]
            xc, xdotc, dt, _, _ = self.drives[j]
            unknowns = np.array(self.steps[j](s0, xc, xdotc, dt, run.voltage, theta)[1])
            nodes = np.hstack([s0[:, None], unknowns[-ns:, :]])
            out.append(_Response(nodes, unknowns))
        self._cache = (key, out)
        return out

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """Recorded minus fitted force [N], all runs in order."""
        k = len(self.free)
        out = []
        for j, (run, response) in enumerate(zip(self.record.runs, self.response(z))):
            _, _, _, x, xdot = self.drives[j]
            predicted = np.array(self.forces[j](response.nodes, x, xdot, run.voltage, z[:k])).ravel()
            out.append(run.signals["force_N"] - predicted)
        return np.concatenate(out)

    def jacobian_scaled(self, z: np.ndarray) -> np.ndarray:
        """d residual / dz [N per scaled unit], shape (samples, len(z))."""
        k, ns = len(self.free), len(_NODE)
        theta = z[:k]
        blocks = []
        for j, (run, response) in enumerate(zip(self.record.runs, self.response(z))):
            xc, xdotc, dt, x, xdot = self.drives[j]
            start = np.hstack([np.zeros((ns, k)), np.eye(ns)])
            carried = self.sensitivities[j](
                start, response.nodes[:, :-1], response.unknowns, xc, xdotc, dt, run.voltage, theta
            )
            sens = np.hstack([start, np.array(carried)])
            df = np.array(self.force_sensitivities[j](sens, response.nodes, x, xdot, run.voltage, theta))
            df = df.reshape(run.time.size, k + ns)
            block = np.zeros((run.time.size, z.size))
            block[:, :k] = -df[:, :k]
            block[:, k + ns * j : k + ns * (j + 1)] = -df[:, k:]
            blocks.append(block)
        return np.vstack(blocks)

    def initial_guess(self, theta: np.ndarray) -> np.ndarray:
        """Each run's scaled initial state: a relaxed damper (``y = x``, ``z`` ~ 0), or, where the run's drive
        ends where it began (a closed loop: the record of a settled cycle), the state that the collocation
        with ``theta`` reaches from there at the run's end."""
        out = []
        for j, run in enumerate(self.record.runs):
            xc, xdotc, dt, x, xdot = self.drives[j]
            x, xdot = x.ravel(), xdot.ravel()
            start = np.array([x[0] / self.state_scale[0], RELAXED_Z / self.state_scale[1]])
            closed = abs(x[-1] - x[0]) <= _CLOSED_LOOP * self.state_scale[0] and abs(xdot[-1] - xdot[0]) <= (
                _CLOSED_LOOP * np.max(np.abs(xdot))
            )
            if closed:
                start = np.array(self.steps[j](start, xc, xdotc, dt, run.voltage, theta)[0])[:, -1]
            out.append(start)
        return np.concatenate(out)

    def solve(self, theta0: np.ndarray, initial0: np.ndarray, fixed: Sequence[str] = ()):
        """Trust-region least squares from the given start, ``fixed`` held at ``theta0``; (theta, initial, result).

        The model's dissipation condition ``gamma >= |beta|`` (:class:`~prosthesis_sym.parameters.DamperParams`)
        is kept by bounds: with both free, the solver's variables are ``gamma + beta >= 0`` and
        ``gamma - beta >= 0`` (the hysteresis's decay on loading and on unloading) in gamma's scale; with one
        of them fixed, the other is bounded by it.
        """
        from scipy.optimize import least_squares

        k = len(self.free)
        active = np.array([i for i in range(k) if self.free[i] not in fixed] + list(range(k, k + initial0.size)))
        z0 = np.concatenate([theta0, initial0])
        lower, upper = self.lower[active].copy(), self.upper[active].copy()
        to_active = np.eye(active.size)  # z[active] = to_active @ v
        position = {self.free[i]: int(np.nonzero(active == i)[0][0]) for i in active[active < k]}
        scale = dict(zip(self.free, self.scale))
        value = {name: z0[i] * self.scale[i] for i, name in enumerate(self.free)}
        prior = self.prior.damper
        if "gamma" in position and "beta" in position:
            g, b = position["gamma"], position["beta"]
            # gamma = (u + w) / 2, beta = (u - w) / 2, u and w in gamma's scale
            to_active[np.ix_([g, b], [g, b])] = [
                [0.5, 0.5],
                [0.5 * scale["gamma"] / scale["beta"], -0.5 * scale["gamma"] / scale["beta"]],
            ]
            lower[[g, b]], upper[[g, b]] = 0.0, 2 * MAX_RATIO
        elif "gamma" in position:
            beta = value.get("beta", prior.beta)
            lower[position["gamma"]] = max(lower[position["gamma"]], abs(beta) / scale["gamma"])
        elif "beta" in position:
            gamma = value.get("gamma", prior.gamma)
            i = position["beta"]
            lower[i], upper[i] = max(lower[i], -gamma / scale["beta"]), min(upper[i], gamma / scale["beta"])
        from_active = np.linalg.inv(to_active)

        def full(v):
            z = z0.copy()
            z[active] = to_active @ v
            return z

        result = least_squares(
            lambda v: self.residuals(full(v)) / self.force_scale,
            np.clip(from_active @ z0[active], lower, upper),
            jac=lambda v: self.jacobian_scaled(full(v))[:, active] @ to_active / self.force_scale,
            bounds=(lower, upper),
            method="trf",
            x_scale="jac",
            ftol=TOLERANCE,
            xtol=TOLERANCE,
            gtol=TOLERANCE,
            max_nfev=MAX_EVALUATIONS,
        )
        z = full(result.x)
        return z[:k], z[k:], result

    @property
    def force_scale(self) -> float:
        """The largest force range of a run [N]: the residuals' unit in the solver (conditioning only)."""
        return max(float(np.ptp(run.signals["force_N"])) for run in self.record.runs)

    def jacobian(self, theta: np.ndarray, initial: np.ndarray):
        """Force residuals [N] and their Jacobian w.r.t. (free parameters in their units, initial states [m])."""
        z = np.concatenate([theta, initial])
        jac = self.jacobian_scaled(z)
        k = len(self.free)
        jac[:, :k] /= self.scale
        jac[:, k:] /= np.tile(self.state_scale, len(self.record.runs))
        return self.residuals(z), jac

    def nodes(self, theta: np.ndarray, initial: np.ndarray) -> tuple[list[np.ndarray], float]:
        """Each run's nodes ``(y, z)`` [m], shape (2, n), and the largest collocation defect (scaled)."""
        z = np.concatenate([theta, initial])
        k, ns, d = len(self.free), len(_NODE), COLLOCATION_DEGREE
        out, defect = [], 0.0
        for j, (run, response) in enumerate(zip(self.record.runs, self.response(z))):
            xc, xdotc, dt, _, _ = self.drives[j]
            n = run.time.size
            inner = response.unknowns[: ns * (d - 1), :].reshape(ns, (d - 1) * (n - 1), order="F")
            mapped = self.collocation.map(n - 1)
            g = mapped(response.nodes[:, :-1], inner, response.nodes[:, 1:], xc, xdotc, dt, run.voltage, z[:k])
            defect = max(defect, float(np.max(np.abs(np.array(g)))))
            out.append(response.nodes * self.state_scale[:, None])
        return out, defect


def _screen(
    problem: _Problem, theta: np.ndarray, initial: np.ndarray, candidates: Sequence[str], initial_names: Sequence[str]
) -> list[Estimate]:
    """The candidates poorly identifiable already at the prior, worst first (:func:`fit_bench`'s first step).

    The residuals linearized at the prior's response, ``r + J delta``, give the Gauss-Newton step ``delta`` of
    the free parameters and initial states and the residual variance after it; their covariance judges each
    parameter as the fitted one would (:mod:`.statistics`): the worst is dropped and the rest judged again,
    until every one left is identifiable. A direction the data do not determine is then never searched along
    (the least squares would spend its evaluations wandering on it).
    """
    residuals, jacobian = problem.jacobian(theta, initial)
    values = np.concatenate([theta * problem.scale, initial * np.tile(problem.state_scale, len(problem.record.runs))])
    k = len(candidates)
    free = list(candidates)
    flagged: list[Estimate] = []
    # The normal equations once, on unit-norm columns (as the covariance's); each subset is a slice of them.
    norms = np.linalg.norm(jacobian, axis=0)
    norms[norms == 0] = 1.0
    scaled = jacobian / norms
    normal, gradient = scaled.T @ scaled, scaled.T @ residuals
    while free:
        columns = [candidates.index(name) for name in free] + list(range(k, jacobian.shape[1]))
        j = jacobian[:, columns]
        step = -np.linalg.pinv(normal[np.ix_(columns, columns)], rcond=1e-14) @ gradient[columns]
        delta = step / norms[columns]
        statistics = fit_statistics(
            [*free, *initial_names], values[columns] + delta, j, residuals + j @ delta, problem.verdict_scale[columns]
        )
        worst = statistics.worst_unidentifiable(free)
        if worst is None:
            break
        flagged.append(worst)
        free.remove(worst.name)
        log.info("bench fit: %s poorly identifiable at the prior (%s)", worst.name, worst.reason)
    return flagged


def _profiled(
    problem: _Problem,
    theta: np.ndarray,
    initial: np.ndarray,
    candidates: Sequence[str],
    free: Sequence[str],
    statistics: FitStatistics,
    residuals: np.ndarray,
) -> tuple[FitStatistics, int]:
    """``statistics`` (of ``free`` and the runs' initial states) with the profile likelihood's interval of each
    free parameter where the model is not quadratic about the estimate (:mod:`.profile`), and the refits it took.

    A refit holds the parameter at ``v`` and refits every other free parameter and the initial states, within
    their bounds, from the quadratic model's conditional optimum ``z + C e_i (v - theta_i) / sigma_i^2`` (``C``
    the covariance of every unknown), where it converges in a few steps.
    """
    fixed = [name for name in candidates if name not in free]
    columns = [candidates.index(name) for name in free]
    tiles = np.tile(problem.state_scale, len(problem.record.runs))
    units = np.concatenate([problem.scale[columns], tiles])  # every unknown's unit over its scaled value
    best = float(residuals @ residuals)
    variance = best / max(residuals.size - len(statistics.estimates), 1)
    covariance = statistics.covariance
    std = np.array([e.std for e in statistics.estimates])
    refits = [0]
    estimates = list(statistics.estimates)
    for j, name in enumerate(free):
        i = candidates.index(name)

        def profile(v: float, i: int = i, j: int = j, name: str = name) -> float:
            refits[0] += 1
            step = covariance[:, j] * (v - statistics.estimates[j].value) / std[j] ** 2 / units
            held, start = theta.copy(), initial + step[len(free) :]
            held[columns] += step[: len(free)]
            held = np.clip(held, problem.lower[: len(candidates)], problem.upper[: len(candidates)])
            held[i] = v / problem.scale[i]
            try:
                t, s0, _ = problem.solve(held, start, [*fixed, name])
                r = problem.residuals(np.concatenate([t, s0]))
            except RuntimeError:  # a collocation step that fails: no profile at v
                return math.nan
            return float(r @ r)

        estimate = statistics.estimate(name)
        low, high = (
            profile_end(profile, estimate.value, start, bound * problem.scale[i], best, variance)
            for start, bound in ((estimate.low, problem.lower[i]), (estimate.high, problem.upper[i]))
        )
        estimates[j] = with_profile(estimate, low, high)
    return dataclasses.replace(statistics, estimates=tuple(estimates)), refits[0]


def fit_bench(
    record: Record, prior: ParameterSet, candidates: Sequence[str] = CANDIDATES, profile: bool = False
) -> BenchFit:
    """Identify ``candidates`` from a damper bench record, starting from (and fixing the rest at) ``prior``.

    Parameters
    ----------
    record : Record
        A bench record (:func:`~prosthesis_sym.identify.records.read_record`).
    prior : ParameterSet
        The device as known before the test (only its damper enters); every voltage of the record must lie
        in [0, v_max].
    candidates : sequence of str
        Damper parameters to fit (default :data:`CANDIDATES`).
    profile : bool
        Judge each interval's ends by the profile likelihood and replace those where the model is not quadratic
        (:mod:`.profile`, ``identify --profile``; a refit per end at least); a parameter whose profile does
        not close its interval is then poorly identifiable, and the fit goes on without it.

    Returns
    -------
    BenchFit

    Raises
    ------
    InputError
        A record that is not a bench test, a voltage above the damper's v_max, an unknown candidate.
    ResultError
        The least squares or a collocation step fails, no candidate is identifiable, or the estimates break
        the model's own conditions (``n >= 1``, ``gamma >= |beta|``).
    """
    if record.kind != "bench":
        raise InputError(f"{validate.quote(record.source)} is a {record.kind} record, not a damper bench test")
    for run in record.runs:
        prior.damper.check_voltage(run.voltage)
    candidates = list(dict.fromkeys(candidates))
    unknown = [name for name in candidates if name not in CANDIDATES]
    if unknown:
        raise InputError(f"unknown candidate parameter(s) {', '.join(unknown)}; choose from {', '.join(CANDIDATES)}")
    if not candidates:
        raise InputError("give at least one candidate parameter")
    start, cpu_start = time.perf_counter(), time.process_time()
    problem = _Problem(record, prior, candidates)
    theta = problem.theta0.copy()
    initial = problem.initial_guess(theta)
    initial_names = [f"{name}0_run{run.number}" for run in record.runs for name in _NODE]
    k = len(candidates)
    flagged = _screen(problem, theta, initial, candidates, initial_names)
    free = [name for name in candidates if name not in {e.name for e in flagged}]
    if not free:
        raise ResultError("no parameter is identifiable from this bench record")
    iterations = evaluations = profile_refits = 0
    for _ in range(k):
        fixed = [name for name in candidates if name not in free]
        theta, initial, result = problem.solve(theta, initial, fixed)
        iterations += int(result.njev)
        evaluations += int(result.nfev)
        converged = result.status > 0
        residuals, jacobian = problem.jacobian(theta, initial)
        columns = [candidates.index(name) for name in free] + list(range(k, jacobian.shape[1]))
        values = np.concatenate([theta * problem.scale, initial * np.tile(problem.state_scale, len(record.runs))])
        statistics = fit_statistics(
            [*free, *initial_names], values[columns], jacobian[:, columns], residuals, problem.verdict_scale[columns]
        )
        worst = statistics.worst_unidentifiable(free)
        if worst is None and converged and profile:
            statistics, refits = _profiled(problem, theta, initial, candidates, free, statistics, residuals)
            profile_refits += refits
            worst = statistics.worst_unidentifiable(free)
        if worst is None:
            if not converged:
                raise ResultError(
                    f"the bench fit did not converge in {MAX_EVALUATIONS} evaluations; "
                    "start from a prior closer to the damper (--params)"
                )
            break
        # A solve stopped by the evaluation limit along a direction the data do not determine is judged at
        # its last iterate: the covariance names the direction, and the refit without it must converge.
        flagged.append(worst)
        free.remove(worst.name)
        if not free:
            raise ResultError("no parameter is identifiable from this bench record")
        theta[candidates.index(worst.name)] = problem.theta0[candidates.index(worst.name)]
        log.info("bench fit: %s poorly identifiable (%s); refitting without it", worst.name, worst.reason)
    nodes, defect = problem.nodes(theta, initial)
    if not defect <= MAX_DEFECT:
        raise ResultError(
            f"a collocation step of the bench fit did not converge (defect {defect:.3g}); "
            "start from a prior closer to the damper (--params)"
        )
    estimates = {e.name: e.value for e in statistics.estimates if e.name in free}
    final = statistics.restricted_to(free)
    measured = tuple(run.signals["force_N"] for run in record.runs)
    predicted, offset = [], 0
    for run in record.runs:
        predicted.append(run.signals["force_N"] - residuals[offset : offset + run.time.size])
        offset += run.time.size
    try:
        params = with_values(prior, estimates, "identified")
    except ParameterError as exc:
        raise ResultError(f"the bench fit's estimates are not a valid damper ({exc})") from None
    prior_values = prior.damper.as_dict()
    return BenchFit(
        params=params,
        statistics=final,
        poorly_identifiable=tuple(flagged),
        prior={name: float(prior_values[name]) for name in candidates},
        time=tuple(run.time for run in record.runs),
        displacement=tuple(run.signals["displacement_m"] for run in record.runs),
        measured=measured,
        predicted=tuple(predicted),
        voltages=tuple(run.voltage for run in record.runs),
        initial_states=tuple(m[:, 0] for m in nodes),
        iterations=iterations,
        evaluations=evaluations,
        profile_refits=profile_refits,
        seconds=time.perf_counter() - start,
        cpu_seconds=time.process_time() - cpu_start,
    )
