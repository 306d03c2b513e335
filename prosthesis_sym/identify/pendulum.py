"""Identification from the pendulum test: the knee's friction, the damper, and the shank as a check.

The model is the one :mod:`prosthesis_sym.simulate.pendulum` simulates: the generated ``knee_mr_ode``
with the thigh held (``alpha1 = 0``, ``omega1 = 0``) and the coil at each run's constant voltage
(``u = v``: the filter has settled before the release, so its rate ``eta`` does not enter).

The fit is a CasADi nonlinear least-squares problem solved by IPOPT, by direct collocation: a node of the
shank and damper state ``(theta2, omega2, y, z)`` at every sample and :data:`COLLOCATION_DEGREE` Radau IIA
points per sample interval (one SX function of an interval's defects, mapped over all the intervals of all
runs). The residuals are the measured knee angle minus ``theta1 - theta2`` at the nodes, so the objective is
quadratic and the model's nonlinearity sits in the collocation constraints; IPOPT runs on the exact Hessian of
the Lagrangian. An interval's defects depend only on its own nodes, inner points and the parameters, so the
constraints' Jacobian and the Hessian are assembled from each interval's (mapped) blocks instead of being
coloured over the whole problem by CasADi. Each run starts at rest with the damper relaxed (``omega2 = 0``,
``y = x``, ``z`` at :data:`RELAXED_Z`); its release angle is a free parameter.

The free parameters are :data:`CANDIDATES`, each scaled by its prior value (the ``--params`` file, the
device as built or as last identified). After the fit the covariance (:mod:`.statistics`) of a single
shooting's Jacobian (the parameters and each run's release angle) says which are identifiable; the
poorly identifiable ones are fixed at their prior values and the rest refitted, until every free one is
identifiable (subset selection). Each parameter is bounded by its plausible range (what a parameter file
accepts); an estimate a solve leaves at a bound is poorly identifiable too, and fixed first: the data push it
out of the range (on the records of a device whose unfitted damper terms differ from the prior's, ``c0a``
driven to 1e-3 of its unit, ``alpha_b`` below zero), and no interval describes it.

No SymPy here.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import validate
from ..errors import InputError, ParameterError, ResultError
from ..model import layout
from ..parameters import DAMPER_TOLERANCE_GROUPS, PLAUSIBLE, DamperParams, LegParams, ParameterSet
from ..runtime.functions import load_function
from ..simulate.pendulum import pendulum_states
from .collocation import radau_defects
from .profile import ProfileEnd, profile_end, with_profile
from .records import Record
from .statistics import Z95, Estimate, FitStatistics, fit_statistics, with_consider

__all__ = [
    "CANDIDATES",
    "COLLOCATION_DEGREE",
    "RESIDUAL_SCALE",
    "MAX_RATIO",
    "MAX_ITERATIONS",
    "PendulumFit",
    "Uncertainty",
    "device_uncertainty",
    "fit_pendulum",
    "candidate_scale",
    "with_values",
]

log = logging.getLogger(__name__)

CANDIDATES = ("beta2", "r2", "I2", "c0a", "c0b", "alpha_a", "alpha_b")
"""What the pendulum test may identify: the knee's friction on the shank, the shank's CoM and inertia
(its mass is weighed), the damper's high-velocity viscous term and its hysteretic stiffness, each with its
growth with the voltage. The damper's series viscous term c1, its stiffnesses k0 and k1, the accumulator's
x0, the hysteresis shape (gamma, beta, A, n) and the coil's rate eta stay at their prior values (the bench
test measures them): with c1a, c1b, k0, k1 and x0 free as well, the covariance of a 1 % noise record of the
paper's damper at 0, 1 and 2 V calls every parameter poorly identifiable (intervals of several hundred
per cent, correlations above 0.99), and each IPOPT solve takes minutes instead of seconds."""

COLLOCATION_DEGREE = 3
"""Radau IIA points per sample interval (order 5 at the samples, L-stable). The pendulum's stiffest
eigenvalue of ``knee_mr_ode`` is about -4.3e3 1/s (the paper's damper at 0 V, just after release): an
explicit method would need ~40 RK4 steps per 10 ms sample; the implicit collocation damps that mode at
any step and resolves the slow motion (seconds) the record samples: on a noise-free record it recovers
the parameters to 1e-4 relative, the knee angle to 1e-6 rad."""

MAX_ITERATIONS = 100
"""IPOPT iterations of one solve: a record the prior explains converges in 10 to 40; beyond, the prior is too
far from the device (give a better ``--params``) and the fit says so instead of running for minutes."""

STALL_STEP = 0.1
"""A solve stopped at the iteration limit is at a minimum when the Gauss-Newton step from its iterate moves every
estimate (and every release) by at most this fraction of its standard error (:func:`_stalled_at_minimum`): where
the damper's hysteresis switches branch inside a sample interval the collocation equations have a kink at the
optimum and IPOPT's steps cross it back and forth while the parameters no longer move (docs/identify.md)."""

STALL_AGREEMENT = 1e-2
"""... and when the knee angle CVODES simulates at the estimates differs from the collocation's by at most this
fraction of the residuals' norm: the iterate is the model's solution, not an artefact of the discretization
(at the stalled estimates of three end-to-end fits that were not at a minimum, the simulated record's RMS residual
was 3.0 to 3.3 times the collocation's)."""

SCOUT_ITERATIONS = 10
"""IPOPT iterations of a subset's first solve (:func:`fit_pendulum`). A solve with a parameter the record does not
determine crawls along it (subject 1 of the end-to-end sweep, every candidate free: 89 iterations, the residual
sum of squares falling by 0.05 of the residual variance after the 10th); the covariance at the 10th iterate, when
that iterate is near its minimum (:data:`SCOUT_STEP`) or the parameter's interval is beyond doubt
(:data:`DECISIVE_HALF_WIDTH`), already names that parameter, which the subset selection drops. When the scout's
iterate is at a minimum (:func:`_stalled_at_minimum`) with every parameter identifiable, it is the fit's end.
When it is not near its minimum, when its collocation Jacobian is singular there (no covariance), or when every
parameter is identifiable there but the iterate is not yet at a minimum, a full solve of up to
:data:`MAX_ITERATIONS` starts from it (a fresh IPOPT run: its barrier and multipliers start again), so a subset may
take 10 + 100 iterations. 20 until the scouts were shortened; on subjects 0 to 39 of the end-to-end sweep the
shorter scouts, with the two rules that judge them, took 1.9 times less CPU (docs/identify.md)."""

PROFILE_ITERATIONS = 20
"""IPOPT iterations of a profile likelihood's refit (:func:`_profiled`)."""

DECISIVE_HALF_WIDTH = 50.0
"""A scout's iterate that is not near its minimum (:data:`SCOUT_STEP`) still drops its worst parameter when that
one's 95 % interval (the noise's) is wider than this many times its scale, +-5000 %: 100 times the widest an
identifiable one may be (:data:`~prosthesis_sym.identify.statistics.MAX_RELATIVE_HALF_WIDTH`). No step of the
iterate toward its minimum narrows an interval a hundredfold: at the scouts of subjects 0 to 39 of the end-to-end
sweep the parameters so dropped (``c0b`` 27 times, ``alpha_b`` 4 times, +-5468 % to +-3.8e8 %) were ones the
converged solves without the rule called poorly identifiable too, and the widest interval the rule left alone was
+-1238 % (``alpha_b``). Before this rule such scouts went on as full solves of up to 100 iterations, most of a
fit's time. Judged on the noise's interval (a consider covariance only widens it), which is the reason the dropped
estimate carries."""

SCOUT_STEP = 1.0
"""A scout's iterate is judged only when the Gauss-Newton step from it moves every estimate and release by at most
this many of its standard errors (the noise's, before any consider covariance; :func:`_gauss_newton_moves`): near
its minimum. Farther, the covariance there would judge a parameter on an estimate still on its way (subjects 11
and 16 of the end-to-end sweep, steps of 11 standard errors, dropped ``alpha_a`` that the converged solve keeps;
subject 608, 18, ended far from its minimum with two damper terms dropped), and a full solve starts from it."""

MAX_RATIO = 1e3
"""A fitted parameter stays below this multiple of its scale (:func:`candidate_scale`): a direction the data
do not determine must not carry the iterations off to where the model overflows."""
BOUND_TOLERANCE = 1e-6
"""An estimate within this of a bound (relative, in scaled units) is at it (:func:`_at_bound`)."""

RELAXED_Z = 1e-12
"""The hysteretic variable at release [m]: relaxed, but not exactly 0, where the second derivative of
``|z|^(n-1)`` in the exact Hessian is 0 * inf = NaN and IPOPT's first step fails (a displacement of 1e-12 m
changes the force by 1e-8 N)."""

RESIDUAL_SCALE = 1e-2
"""The residuals [rad] are divided by this in the objective (conditioning only; the estimate does not change)."""

_STATE = layout.knee_state(2)
_NODE = ("theta2", "omega2", "y", "z")
_PARAMS = layout.knee_parameters(2)
_MAX_SUBSET_ROUNDS = 6


def candidate_scale(params: ParameterSet, name: str) -> float:
    """The scale of a candidate parameter: its prior value; for a prior of 0, the value it is measured against.

    A zero inertia about the CoM is scaled by the point mass's ``m2 r2^2``; a zero voltage growth by its
    0 V value times 1/V; a zero friction by the damper's torque rate ``c0a a^2``.
    """
    p = dict(zip(_PARAMS.names, params.knee_vector()))
    value = p[name]
    if value != 0:
        return abs(value)
    fallback = {
        "I2": p["m2"] * p["r2"] ** 2,
        "c0b": p["c0a"],
        "c1b": p["c1a"],
        "alpha_b": max(p["alpha_a"], p["c0a"]),
        "beta2": p["c0a"] * p["moment_arm"] ** 2,
        "k1": p["k0"],
        "x0": p["moment_arm"],
        "alpha_a": p["c0a"],
        "beta1": p["c0a"] * p["moment_arm"] ** 2,
    }
    return float(fallback.get(name, 1.0))


def with_values(params: ParameterSet, values: dict[str, float], source: str) -> ParameterSet:
    """``params`` with the knee parameters ``values`` [their units] replaced (leg, damper or mount)."""
    leg_values = params.leg.as_dict()
    damper_values = params.damper.as_dict()
    knee_values = dict(zip(layout.KNEE_MOUNT.names, params.knee.vector()))
    for name, value in values.items():
        if name in leg_values:
            leg_values[name] = value
        elif name in damper_values:
            damper_values[name] = value
        elif name in knee_values:
            knee_values[name] = value
        else:
            raise KeyError(name)
    leg = LegParams.from_dict(leg_values, params.leg.segments, name=f"{params.leg.name} + {source}")
    damper = DamperParams(**damper_values, name=f"{params.damper.name} + {source}")
    knee = dataclasses.replace(params.knee, **knee_values)
    return dataclasses.replace(params, leg=leg, damper=damper, knee=knee, source=source)


def _node_rate(p_vector, free: Sequence[str], scale) -> ca.Function:
    """``(s, v, theta1, theta) -> sdot``: the held-thigh knee's rate of ``(theta2, omega2, y, z)``.

    The knee parameters are ``p_vector`` but for ``free``, which are ``scale * theta``: only they are
    symbols, so no derivative with respect to a fixed one is ever formed (that of ``|z|^n`` by ``n`` is
    ``log|z| |z|^n``, NaN at the relaxed ``z = 0``).
    """
    ode = load_function("knee_mr_ode", "serialized")
    s = ca.SX.sym("s", len(_NODE))
    v, theta1 = ca.SX.sym("v"), ca.SX.sym("theta1")
    theta = ca.SX.sym("theta", len(free))
    entries = [ca.SX(float(value)) for value in np.asarray(p_vector, float).ravel()]
    for j, name in enumerate(free):
        entries[_PARAMS.index(name)] = float(scale[j]) * theta[j]
    values = {"theta1": theta1, "omega1": 0.0, "u": v, **{name: s[i] for i, name in enumerate(_NODE)}}
    x = ca.vertcat(*[values[name] for name in _STATE.names])
    rate = ode(x, 0.0, v, ca.vertcat(*entries))[[_STATE.index(name) for name in _NODE]]
    return ca.Function("pendulum_rate", [s, v, theta1, theta], [rate], ["s", "v", "theta1", "theta"], ["sdot"])


def _collocation_function(rate: ca.Function, n_theta: int) -> ca.Function:
    """``(s0, sc, s1, dt, v, theta1, theta) -> defect``: the Radau IIA defects of one interval.

    ``s0`` and ``s1`` are the nodes at its start and end (the last Radau point), ``sc`` its inner points.
    """
    d = COLLOCATION_DEGREE
    s0, s1 = ca.SX.sym("s0", len(_NODE)), ca.SX.sym("s1", len(_NODE))
    sc = ca.SX.sym("sc", len(_NODE), d - 1)
    dt, v, theta1 = ca.SX.sym("dt"), ca.SX.sym("v"), ca.SX.sym("theta1")
    theta = ca.SX.sym("theta", n_theta)
    points = [s0] + [sc[:, j] for j in range(d - 1)] + [s1]
    defects = radau_defects(points, dt, lambda j, state: rate(state, v, theta1, theta))
    return ca.Function(
        "pendulum_collocation",
        [s0, sc, s1, dt, v, theta1, theta],
        [defects],
        ["s0", "sc", "s1", "dt", "v", "theta1", "theta"],
        ["defect"],
    )


def _interval_derivatives(collocation: ca.Function, n_theta: int):
    """The Jacobian of one interval's defects and the Hessian of ``lam . defect``, with respect to the interval's
    own variables ``(s0, sc, s1, theta)``.

    Returns the functions ``(s0, sc, s1, dt, v, theta1, theta) -> jac`` and ``(..., lam) -> hess`` of their
    structural nonzeros, and each one's local (row, column) indices; the variables are ordered ``s0`` (4),
    ``vec(sc)`` (4 (degree - 1)), ``s1`` (4), ``theta``. An interval couples only these, so the NLP's Jacobian
    and Hessian are these blocks put in their places (:func:`_interval_placement`, :func:`_assembled`):
    CasADi's own derivatives of the whole NLP colour a pattern with the parameters' dense rows and columns,
    which took ~9 s (the Hessian) for a 9 s record, and its Jacobian took 50 ms an evaluation.
    """
    d = COLLOCATION_DEGREE
    ns = len(_NODE)
    s0, s1 = ca.SX.sym("s0", ns), ca.SX.sym("s1", ns)
    sc = ca.SX.sym("sc", ns, d - 1)
    dt, v, theta1 = ca.SX.sym("dt"), ca.SX.sym("v"), ca.SX.sym("theta1")
    theta = ca.SX.sym("theta", n_theta)
    lam = ca.SX.sym("lam", ns * d)
    local = ca.vertcat(s0, ca.vec(sc), s1, theta)
    defect = collocation(s0, sc, s1, dt, v, theta1, theta)
    args, names = [s0, sc, s1, dt, v, theta1, theta], ["s0", "sc", "s1", "dt", "v", "theta1", "theta"]
    out = []
    for name, matrix, extra in (
        ("pendulum_interval_jacobian", ca.jacobian(defect, local), []),
        ("pendulum_interval_hessian", ca.hessian(ca.dot(lam, defect), local)[0], [lam]),
    ):
        rows, cols = (np.asarray(i, int) for i in matrix.sparsity().get_triplet())
        function = ca.Function(
            name, args + extra, [ca.vertcat(*matrix.nonzeros())], names + ["lam"] * len(extra), ["nonzeros"]
        )
        out.append((function, rows, cols))
    return out


def _assembled(shape: tuple[int, int], rows, cols, nonzeros: ca.MX) -> ca.MX:
    """The sparse ``shape`` matrix whose entry (rows[e], cols[e]) is the sum of ``nonzeros[e]`` over every e
    that lands there (indices as integer arrays, ``nonzeros`` a column)."""
    keys, place = np.unique(np.asarray(cols) * shape[0] + np.asarray(rows), return_inverse=True)
    summation = ca.DM(ca.Sparsity.triplet(keys.size, len(rows), place.tolist(), list(range(len(rows)))), 1.0)
    colind = np.searchsorted(keys // shape[0], np.arange(shape[1] + 1)).tolist()
    pattern = ca.Sparsity(shape[0], shape[1], colind, (keys % shape[0]).tolist())
    return ca.MX(pattern, ca.mtimes(summation, nonzeros))


def _interval_placement(n: int, n_theta: int, offset: int) -> np.ndarray:
    """``(n - 1, locals)``: the decision variable of each local variable of each interval of a run of ``n``
    samples whose nodes start at ``offset`` (the nodes (4 x n), then the inner points, as :class:`_Problem`)."""
    d = COLLOCATION_DEGREE
    ns = len(_NODE)
    i = np.arange(n - 1)[:, None]
    s0 = offset + ns * i + np.arange(ns)
    sc = offset + ns * n + ns * (d - 1) * i + np.arange(ns * (d - 1))
    s1 = s0 + ns
    theta = np.broadcast_to(np.arange(n_theta), (n - 1, n_theta))
    return np.hstack([s0, sc, s1, theta])


@dataclass(frozen=True)
class PendulumFit:
    """The pendulum test identified.

    Attributes
    ----------
    params : ParameterSet
        The prior with the identifiable parameters replaced by their estimates.
    statistics : FitStatistics
        The estimates of the last fit (all identifiable) and their correlations.
    poorly_identifiable : tuple of Estimate
        The candidates fixed at their prior values, each as the fit that flagged it estimated it.
    prior : dict of str to float
        The candidates' prior values.
    time, measured, predicted : tuple of ndarray
        Per run: the samples [s], the recorded and the fitted knee angle [rad].
    voltages : tuple of float [V]
    iterations : int
        IPOPT iterations of the fit's solves over all rounds (not of the profile's refits: :attr:`profile_refits`).
    seconds : float [s]
        Wall time of the identification (all rounds, covariance and profile included).
    considered : tuple of str
        The fixed parameters whose uncertainty the intervals carry.
    convergence : str
        ``"converged"``, or how a last solve that stopped at the iteration limit was recovered
        (:func:`fit_pendulum`, "A solve that stops at the iteration limit"): a restart that converged, or an iterate
        shown to be at a minimum, or a full solve from a profile refit's lower minimum (``profile=True``).
    profile_refits : int
        Refits of the profile likelihood (``profile=True``, :func:`_profiled`); 0 without it.
    """

    params: ParameterSet
    statistics: FitStatistics
    poorly_identifiable: tuple[Estimate, ...]
    prior: dict[str, float]
    time: tuple[np.ndarray, ...]
    measured: tuple[np.ndarray, ...]
    predicted: tuple[np.ndarray, ...]
    voltages: tuple[float, ...]
    iterations: int
    seconds: float
    considered: tuple[str, ...] = ()
    convergence: str = "converged"
    profile_refits: int = 0


@dataclass(frozen=True)
class Uncertainty:
    """What is known of the knee parameters a fit holds fixed: a covariance over some of them.

    Attributes
    ----------
    names : tuple of str
        Knee parameters (:func:`~prosthesis_sym.model.layout.knee_parameters`).
    covariance : ndarray, shape (len(names), len(names))
        In their units squared.
    source : str
        Where it comes from, for the report.
    """

    names: tuple[str, ...]
    covariance: np.ndarray
    source: str

    def restricted_to(self, names: Sequence[str]) -> np.ndarray:
        """The covariance of ``names`` (a subset of :attr:`names`), in that order."""
        index = [self.names.index(name) for name in names]
        return self.covariance[np.ix_(index, index)]


def device_uncertainty(params: ParameterSet) -> Uncertainty | None:
    """The uncertainty a device file states (:attr:`~prosthesis_sym.parameters.ParameterSet.device`'s
    tolerances), None without a device: each tolerance ``+-t`` of a value ``v`` a uniform error, variance
    ``(t v)^2 / 3``; the shank's mass, CoM, inertia and the knee's friction, and the damper's coefficients in
    their tolerance groups (:data:`~prosthesis_sym.parameters.DAMPER_TOLERANCE_GROUPS`, one factor per group:
    ``gamma`` and ``beta`` fully correlated)."""
    device = params.device
    if device is None:
        return None
    tol = device.tolerance
    values = dict(zip(_PARAMS.names, params.knee_vector()))
    n = params.leg.segments
    groups = [
        ((f"m{n}",), tol.shank_mass),
        ((f"r{n}",), tol.shank_com),
        ((f"I{n}",), tol.shank_inertia),
        ((f"beta{n}",), tol.knee_friction),
        *((group, tol.damper) for group in DAMPER_TOLERANCE_GROUPS),
    ]
    names = tuple(name for group, _ in groups for name in group)
    covariance = np.zeros((len(names), len(names)))
    at = 0
    for group, t in groups:
        spread = np.array([t * values[name] for name in group])
        covariance[at : at + len(group), at : at + len(group)] = np.outer(spread, spread) / 3.0
        at += len(group)
    return Uncertainty(names, covariance, f"the tolerances of device {device.name}")


def _considered(
    problem: _Problem,
    statistics: FitStatistics,
    jacobian: np.ndarray,
    theta: dict[str, float],
    releases: np.ndarray,
    states: np.ndarray,
    uncertainty: Uncertainty,
) -> tuple[FitStatistics, tuple[str, ...]]:
    """``statistics`` with the uncertainty of the fixed parameters of ``uncertainty`` added (consider covariance,
    :func:`~.statistics.with_consider`), and their names. ``problem`` (built once per fit, ``solver=False``) has
    every candidate and every parameter of ``uncertainty`` free; ``theta`` holds the free parameters' estimates
    [their units], the rest are at the prior; ``jacobian`` the statistics' columns (the free parameters, then each
    run's release)."""
    consider = tuple(name for name in uncertainty.names if name not in theta)
    if not consider:
        return statistics, ()
    scaled = np.array(
        [theta[name] / problem.scale[i] if name in theta else problem.theta0[i] for i, name in enumerate(problem.free)]
    )
    _, full = problem.jacobian(scaled, releases, states)
    consider_jacobian = full[:, [problem.free.index(name) for name in consider]]
    return with_consider(statistics, jacobian, consider_jacobian, uncertainty.restricted_to(consider)), consider


class _Problem:
    """The collocation NLP of one subset of free parameters over one record.

    Decision variables: the scaled parameters ``theta``, each run's release flexion, then per run its
    nodes (4 x n) and the inner collocation points (4 x (degree - 1) per interval). Constraints: the
    collocation defects and each run's release state.
    """

    def __init__(self, record: Record, prior: ParameterSet, free: Sequence[str], solver: bool = True):
        """``solver`` False builds only what :meth:`jacobian` needs (no Hessian, no IPOPT, no start)."""
        self.record, self.prior, self.free = record, prior, tuple(free)
        p_prior = np.array(prior.knee_vector(), float)
        self.scale = np.array([candidate_scale(prior, name) for name in self.free])
        # what each unknown's interval is judged against (statistics.Estimate.scale): a candidate's scale, and NaN
        # (its own value) for each run's release, which has no prior
        self.verdict_scale = np.concatenate([self.scale, np.full(len(record.runs), math.nan)])
        index = [_PARAMS.index(name) for name in self.free]
        collocation = _collocation_function(_node_rate(p_prior, self.free, self.scale), len(self.free))
        d = COLLOCATION_DEGREE
        ns = len(_NODE)
        theta = ca.MX.sym("theta", len(self.free))
        release = ca.MX.sym("release", len(record.runs))
        knee = prior.knee
        states, defects, initial, residuals = [], [], [], []
        (jac_fn, jac_rows, jac_cols), (hess_fn, hess_rows, hess_cols) = _interval_derivatives(
            collocation, len(self.free)
        )
        lam_g = ca.MX.sym("lam_g", sum(ns * d * (run.time.size - 1) for run in record.runs) + ns * len(record.runs))
        jac_blocks, jac_at, hess_blocks, hess_at = [], [], [], []
        defect_offset = 0
        self.node_slices = []
        offset = 0
        for j, run in enumerate(record.runs):
            n = run.time.size
            nodes = ca.MX.sym(f"nodes{j}", ns, n)
            inner = ca.MX.sym(f"inner{j}", ns, (d - 1) * (n - 1))
            states += [ca.vec(nodes), ca.vec(inner)]
            self.node_slices.append(slice(offset, offset + ns * n))
            offset += ns * n + ns * (d - 1) * (n - 1)
            dt = np.diff(run.time)[None, :]
            mapped = collocation.map(n - 1, "serial")
            defects.append(ca.vec(mapped(nodes[:, :-1], inner, nodes[:, 1:], dt, run.voltage, run.thigh_angle, theta)))
            interval = (nodes[:, :-1], inner, nodes[:, 1:], dt, run.voltage, run.thigh_angle, theta)
            lam = ca.reshape(lam_g[defect_offset : defect_offset + ns * d * (n - 1)], ns * d, n - 1)
            jac_blocks.append(ca.vec(jac_fn.map(n - 1, "serial")(*interval)))
            hess_blocks.append(ca.vec(hess_fn.map(n - 1, "serial")(*interval, lam)))
            place = _interval_placement(
                n, len(self.free), len(self.free) + len(record.runs) + self.node_slices[-1].start
            )
            defect_rows = defect_offset + ns * d * np.arange(n - 1)[:, None]
            jac_at.append(((defect_rows + jac_rows).ravel(), place[:, jac_cols].ravel()))
            hess_at.append((place[:, hess_rows].ravel(), place[:, hess_cols].ravel()))
            defect_offset += ns * d * (n - 1)
            theta2 = nodes[0, 0]
            initial.append(
                ca.vertcat(
                    theta2 - (run.thigh_angle - release[j]),
                    nodes[1, 0],  # released at rest
                    nodes[2, 0] - (knee.x_mid + knee.moment_arm * (theta2 - run.thigh_angle)),  # y = x
                    nodes[3, 0] - RELAXED_Z,  # the hysteresis relaxed
                )
            )
            measured = run.signals["knee_angle_rad"]
            residuals.append((measured - (run.thigh_angle - nodes[0, :].T)) / RESIDUAL_SCALE)
        if solver:
            self.states_guess = self.guess(prior, self.recorded_releases())
        w_states = ca.vertcat(*states)
        z = ca.vertcat(theta, release)
        g = ca.vertcat(*defects, *initial)
        r = ca.vertcat(*residuals) * RESIDUAL_SCALE
        self.nz = z.size1()
        bounds = np.array([_bounds(name) for name in self.free]).reshape(-1, 2) / self.scale[:, None]
        self.lbx = np.concatenate(
            [bounds[:, 0], np.full(len(record.runs), -np.inf), np.full(w_states.size1(), -np.inf)]
        )
        self.ubx = np.full(self.lbx.size, np.inf)
        self.ubx[: len(self.free)] = np.minimum(bounds[:, 1], MAX_RATIO)
        self.theta0 = p_prior[index] / self.scale
        self.x = x = ca.vertcat(z, w_states)
        self.f = f = 0.5 * ca.sumsqr(r / RESIDUAL_SCALE)
        self.g = g
        releases = ca.vertcat(*initial)
        rows, cols = (np.concatenate(i) for i in zip(*jac_at))
        jacobian = ca.vertcat(
            _assembled((defect_offset, x.size1()), rows, cols, ca.vertcat(*jac_blocks)), ca.jacobian(releases, x)
        )
        jac_g = ca.Function("pendulum_jac_g", [x, ca.MX.sym("p", 0)], [g, jacobian], ["x", "p"], ["g", "jac_g_x"])
        # The residuals and their Jacobian w.r.t. the states, and the constraints' Jacobian (its first columns
        # the parameters and the releases): the sensitivities through the constraints.
        self.jac_g = jac_g
        self.residuals = ca.Function("pendulum_residuals", [x], [r, ca.jacobian(r, w_states)])
        if not solver:
            return
        lam_f = ca.MX.sym("lam_f")
        rows, cols = (np.concatenate(i) for i in zip(*hess_at))
        upper = np.flatnonzero(rows <= cols)  # a symmetric block holds each off-diagonal pair twice: keep one
        hessian = _assembled((x.size1(), x.size1()), rows[upper], cols[upper], ca.vertcat(*hess_blocks)[upper.tolist()])
        # the objective and the release constraints: a diagonal, no dense rows, CasADi's own Hessian
        hessian += ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g[defect_offset:], releases), x)[0])
        hess_lag = ca.Function(
            "pendulum_hess_lag",
            [x, ca.MX.sym("p", 0), lam_f, lam_g],
            [hessian],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        self.hess_lag = hess_lag
        self._nlp = (x, f, g, hess_lag, jac_g)
        self._solvers: dict[int, ca.Function] = {}

    def _solver(self, iterations: int) -> ca.Function:
        """IPOPT stopping after ``iterations`` (built on first use: the profile's refits have their own limit)."""
        if iterations not in self._solvers:
            self._solvers[iterations] = self._ipopt(*self._nlp, iterations)
        return self._solvers[iterations]

    @staticmethod
    def _ipopt(x, f, g, hess_lag, jac_g, iterations: int):
        """IPOPT on the collocation NLP, stopping after ``iterations``."""
        return ca.nlpsol(
            "pendulum_fit",
            "ipopt",
            {"x": x, "f": f, "g": g},
            {
                "ipopt.print_level": 5 if log.isEnabledFor(logging.DEBUG) else 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.max_iter": iterations,
                # the subset selection fixes parameters by lbx = ubx; as IPOPT's parameters (its default) the
                # refit's restoration failed at its first step on the paper's record, with the bounds relaxed it converges
                "ipopt.fixed_variable_treatment": "relax_bounds",
                # the monotone barrier cycled at mu = 3e-3 on several 1 % records (a direction the data hardly
                # determine, steps of several times a parameter's prior and back) until the iteration limit; the
                # adaptive one converged on them in 20 to 50 iterations
                "ipopt.mu_strategy": "adaptive",
                "ipopt.tol": 1e-10,
                "ipopt.acceptable_tol": 1e-7,
                # MUMPS's MC64 permutation and scaling of the KKT matrix cost ~0.9 s in each solve's analysis (a
                # third of a fit) and changed neither the iterations nor the estimate on the 1 % records measured
                "ipopt.mumps_permuting_scaling": 0,
                "hess_lag": hess_lag,
                "jac_g": jac_g,
            },
        )

    def recorded_releases(self) -> np.ndarray:
        """Each run's first recorded knee angle [rad]: the release a fit starts from."""
        return np.array([run.signals["knee_angle_rad"][0] for run in self.record.runs])

    def guess(self, params: ParameterSet, releases: np.ndarray) -> np.ndarray:
        """States of each run's release simulated by CVODES with ``params`` from ``releases`` [rad]: an
        iterate whose defects are the discretization's only (IPOPT's restoration fails from far outside)."""
        return np.concatenate([self._guess(params, run, release) for run, release in zip(self.record.runs, releases)])

    def _guess(self, params: ParameterSet, run, release: float) -> np.ndarray:
        d = COLLOCATION_DEGREE
        release = float(np.clip(release, -math.pi / 2, math.pi))
        full = pendulum_states(params, run.voltage, run.thigh_angle, release, run.time)
        nodes = full[:, [_STATE.index(name) for name in _NODE]].T
        nodes[_NODE.index("z"), 0] = RELAXED_Z
        tau = np.asarray(ca.collocation_points(d, "radau"))[:-1]
        inner = np.concatenate(
            [nodes[:, :-1, None] + tau[None, None, :] * np.diff(nodes, axis=1)[:, :, None]], axis=0
        ).reshape(nodes.shape[0], -1)
        return np.concatenate([nodes.ravel(order="F"), inner.ravel(order="F")])

    def solve(
        self,
        theta0: np.ndarray,
        release0: np.ndarray,
        states0: np.ndarray,
        fixed: Sequence[str] = (),
        scout: bool = False,
        iterations: int | None = None,
    ):
        """IPOPT from the given start, the parameters ``fixed`` held at ``theta0``, for at most ``iterations``
        (by default :data:`MAX_ITERATIONS`; ``scout``: :data:`SCOUT_ITERATIONS`); (theta, releases, states, stats)."""
        w0 = np.concatenate([theta0, release0, states0])
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        for name in fixed:
            i = self.free.index(name)
            lbx[i] = ubx[i] = theta0[i]
        if iterations is None:
            iterations = min(SCOUT_ITERATIONS, MAX_ITERATIONS) if scout else MAX_ITERATIONS
        solver = self._solver(iterations)
        out = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        w = np.array(out["x"]).ravel()
        k, r = len(self.free), len(self.record.runs)
        # IPOPT relaxes every bound by its bound_relax_factor (1e-8): a friction at its bound 0 came back as
        # -1.7e-9, which the parameter set of the refit's first iterate refuses (a short record, seed 0)
        w[:k] = np.clip(w[:k], self.lbx[:k], self.ubx[:k])
        return w[:k], w[k : k + r], w[k + r :], solver.stats()

    def values(self, theta: np.ndarray, names: Sequence[str]) -> dict[str, float]:
        """The parameters ``names`` (of :attr:`free`) of the scaled ``theta``, in their units."""
        return {name: float(theta[self.free.index(name)] * self.scale[self.free.index(name)]) for name in names}

    def jacobian(self, theta: np.ndarray, releases: np.ndarray, states: np.ndarray):
        """Residuals [rad] and their Jacobian w.r.t. (free parameters in their units, releases [rad])."""
        from scipy.sparse import csc_matrix
        from scipy.sparse.linalg import splu

        x = np.concatenate([theta, releases, states])
        r, r_w = self.residuals(x)
        g_x = self.jac_g(x, [])[1]
        g_z, g_w = g_x[:, : self.nz], g_x[:, self.nz :]

        def sparse(m):
            colind, row = m.sparsity().get_ccs()
            return csc_matrix((np.array(m.nonzeros()), row, colind), shape=m.shape)

        dw_dz = -splu(sparse(g_w)).solve(np.array(g_z))
        jac = sparse(r_w) @ dw_dz
        jac[:, : len(self.free)] /= self.scale
        return np.array(r).ravel(), jac


def _bounds(name: str) -> tuple[float, float]:
    """The bounds [unit] of candidate ``name`` in the fit: its plausible range
    (:data:`~prosthesis_sym.parameters.PLAUSIBLE`, what a parameter file accepts), its sign's where tighter (a
    positive parameter above 1e-6 of its unit)."""
    entry = _PARAMS.entry(name)
    if entry.field is not None and entry.index is not None:
        key = entry.field  # a leg segment's (m2 -> m)
    else:
        key = "damper.beta" if name == "beta" else name  # the damper's beta, not the leg's friction
    plausible = PLAUSIBLE[key]
    low = max(plausible.low, 1e-6 if entry.sign == "positive" else 0.0 if entry.sign == "nonnegative" else -np.inf)
    return low, plausible.high


def _at_bound(problem: _Problem, theta: np.ndarray, free: Sequence[str]) -> list[tuple[str, str]]:
    """``(name, reason)`` of the free parameters a solve left at one of their bounds (:func:`_bounds`, relative
    :data:`BOUND_TOLERANCE` of the scale): there the data push the estimate out of the plausible range, and the
    Gauss-Newton covariance of an interior minimum does not apply."""
    out = []
    for name in free:
        i = problem.free.index(name)
        unit = _PARAMS.entry(name).unit
        for bound, end in ((problem.lbx[i], "lower"), (problem.ubx[i], "upper")):
            if np.isfinite(bound) and abs(theta[i] - bound) <= BOUND_TOLERANCE * max(1.0, abs(bound)):
                out.append((name, f"at the {end} end of its range in the fit ({bound * problem.scale[i]:.4g} {unit})"))
    return out


def _fitted(prior: ParameterSet, values: dict[str, float], source: str) -> ParameterSet:
    """:func:`with_values` of the fit's ``values``; values outside the plausible ranges are a failed fit
    (ResultError), not bad input: a solve stopped at its iteration limit can leave a parameter the data do not
    determine at its bound (a short record: c0a at 1e-6 of its prior)."""
    try:
        return with_values(prior, values, source)
    except ParameterError as exc:
        raise ResultError(
            f"the pendulum fit's estimates are not a valid device ({exc}); "
            "start from a prior closer to the device (--params, --height, --mass)"
        ) from None


def fit_pendulum(
    record: Record,
    prior: ParameterSet,
    candidates: Sequence[str] = CANDIDATES,
    uncertainty: Uncertainty | None | str = "device",
    profile: bool = False,
) -> PendulumFit:
    """Identify ``candidates`` from a pendulum record, starting from (and fixing the rest at) ``prior``.

    The intervals are the noise's, given the fixed parameters' values; with ``uncertainty`` they also carry
    what is known of the fixed ones (a consider covariance, :func:`~.statistics.with_consider`): a fixed
    damper coefficient 10 % off moves the shank's estimates by several of their noise-only intervals. The
    subset selection then judges each estimate on that sum: a parameter the fixed ones' errors leave undetermined
    is fixed at its prior value (and its own uncertainty considered) like one the noise leaves undetermined.

    Each subset's first solve is a scout of at most :data:`SCOUT_ITERATIONS`: judged at its last iterate when that
    is within :data:`SCOUT_STEP` of the noise's standard errors of its minimum, it drops the parameter it shows to
    be poorly identifiable, or, all identifiable there and the iterate at a minimum (:func:`_stalled_at_minimum`),
    ends the fit (not with ``profile``, whose refits start from a converged optimum: its estimates may then differ
    from the plain fit's by up to :data:`STALL_STEP` of their standard errors); farther, it drops a parameter only
    when its interval is wider than :data:`DECISIVE_HALF_WIDTH`, and the next subset starts from the prior;
    otherwise (all identifiable there but not yet at a minimum, not near its minimum, or a singular collocation
    Jacobian) a full solve starts from that iterate. A full solve that stops at the iteration limit: one that leaves
    a parameter poorly identifiable drops it, as any solve does; the last one (every free parameter identifiable) is
    accepted when :func:`_stalled_at_minimum` shows its iterate to be a minimum (the hysteresis's kink inside a
    sample interval stalls IPOPT there), and otherwise restarts, from the stalled estimates and then from the prior,
    each from the release CVODES simulates at those parameters; still stalled, the fit fails (ResultError). A solve
    that fails in IPOPT's restoration phase (:data:`RESTARTED_STATUSES`) restarts the same way, from its estimates
    and then from the prior (the two restarts are one budget). :attr:`PendulumFit.convergence` says which.

    Parameters
    ----------
    record : Record
        A pendulum record (:func:`~prosthesis_sym.identify.records.read_record`).
    prior : ParameterSet
        The device as known before the test; every voltage of the record must lie in [0, v_max].
    candidates : sequence of str
        Knee parameters to fit (default :data:`CANDIDATES`).
    uncertainty : Uncertainty, None or "device"
        The fixed parameters' uncertainty; ``"device"`` (the default): the prior's device file's tolerances
        (:func:`device_uncertainty`; none without a device); None: the intervals given the fixed values.
    profile : bool
        Judge each interval's ends by the profile likelihood of the noise (:mod:`.profile`, ``identify
        --profile``; a refit per end at least) and replace those where the model is not quadratic, with the
        fixed parameters' uncertainty added to the profiled end as the consider covariance adds it
        (:func:`_profiled`); a parameter whose profile does not close a 95 % interval is poorly identifiable,
        fixed at its prior, and the rest refitted; a refit below the fit's optimum (:data:`BETTER_MINIMUM`)
        starts a full solve from its iterate, the fit having stopped at a minimum that is not the lowest.

    Returns
    -------
    PendulumFit

    Raises
    ------
    InputError
        A record that is not a pendulum test, a voltage above the damper's v_max, an unknown candidate.
    ResultError
        IPOPT fails, no candidate is identifiable, or the collocation equations are singular at the estimates.
    """
    if record.kind != "pendulum":
        raise InputError(f"{validate.quote(record.source)} is a {record.kind} record, not a pendulum test")
    if prior.rotary_knee is not None:
        raise InputError("the pendulum fit models the paper's linear damper; the rotary knee is not supported")
    for run in record.runs:
        prior.damper.check_voltage(run.voltage)
        if run.thigh_angle is None:
            raise InputError(f"{validate.quote(record.source)} run {run.number} has no thigh angle")
    candidates = list(dict.fromkeys(candidates))
    unknown = [name for name in candidates if name not in CANDIDATES]
    if unknown:
        raise InputError(f"unknown candidate parameter(s) {', '.join(unknown)}; choose from {', '.join(CANDIDATES)}")
    if isinstance(uncertainty, str):
        if uncertainty != "device":
            raise InputError(f"unknown uncertainty {uncertainty!r}: give an Uncertainty, None or 'device'")
        uncertainty = device_uncertainty(prior)
    start = time.perf_counter()
    problem = _Problem(record, prior, candidates)
    considered: tuple[str, ...] = ()
    consider_problem: _Problem | None = None
    free = list(candidates)
    flagged: list[Estimate] = []
    iterations = 0
    theta = problem.theta0.copy()
    releases = problem.recorded_releases()
    states = problem.states_guess
    convergence = "converged"
    restarts = ["the stalled estimates", "the prior"]
    scouting = True  # each subset's first solve: at most SCOUT_ITERATIONS
    profile_refits = 0
    lower_minima = 0  # full solves started from a profile refit below the optimum
    for _ in range(2 * len(candidates) + len(restarts) + MAX_LOWER_MINIMA):
        fixed = [name for name in candidates if name not in free]
        for name in fixed:
            theta[candidates.index(name)] = problem.theta0[candidates.index(name)]
        theta, releases, states, stats = problem.solve(theta, releases, states, fixed, scout=scouting)
        iterations += int(stats.get("iter_count", 0))
        converged = bool(stats.get("success", False))
        status = stats.get("return_status")
        if not converged and status in RESTARTED_STATUSES and restarts:
            theta, releases, states, start_from = _restart(problem, prior, free, theta, releases, restarts)
            scouting = False
            convergence = f"converged from a restart at {start_from} (a solve had failed: IPOPT {status})"
            log.info("pendulum fit: IPOPT %s; restarting from %s", status, start_from)
            continue
        if not converged and status != "Maximum_Iterations_Exceeded":
            raise ResultError(
                f"the pendulum fit did not converge (IPOPT: {status}); "
                "start from a prior closer to the device (--params, --height, --mass)"
            )
        try:
            residuals, jacobian = problem.jacobian(theta, releases, states)
        except RuntimeError as exc:  # SuperLU: the collocation equations' Jacobian is singular at the iterate
            if "singular" not in str(exc):
                raise
            if not scouting or converged:
                raise ResultError(
                    "the pendulum fit's collocation equations are singular at its last iterate (no covariance); "
                    "start from a prior closer to the device (--params, --height, --mass)"
                ) from None
            scouting = False  # a scout's iterate that cannot be judged: a full solve starts from it
            continue
        columns = [candidates.index(name) for name in free] + [len(candidates) + j for j in range(len(record.runs))]
        names = [*free, *(f"release{run.number}" for run in record.runs)]
        values = np.concatenate([theta * problem.scale, releases])[columns]
        statistics = fit_statistics(names, values, jacobian[:, columns], residuals, problem.verdict_scale[columns])
        noise_statistics = statistics
        if (
            scouting
            and not converged
            and not _gauss_newton_moves(residuals, jacobian[:, columns], statistics) <= SCOUT_STEP
        ):
            decisive = statistics.worst_unidentifiable(free)
            if decisive is not None and decisive.relative_half_width > DECISIVE_HALF_WIDTH:
                # an interval no step toward the minimum narrows enough: dropped, and the next subset starts from
                # the prior (the iterate's other estimates lean on the dropped one's value, far from its minimum)
                decisive = dataclasses.replace(decisive, reason=f"{decisive.reason}, at a scout's iterate")
                flagged.append(decisive)
                free.remove(decisive.name)
                if not free:
                    raise ResultError("no parameter is identifiable from this pendulum record")
                theta, releases, states = problem.theta0.copy(), problem.recorded_releases(), problem.states_guess
                log.info(
                    "pendulum fit: %s poorly identifiable at a scout (%s); refitting without it",
                    decisive.name,
                    decisive.reason,
                )
                continue
            scouting = False  # a scout's iterate more than a standard error from its minimum: a full solve from it
            continue
        if uncertainty is not None:  # judged with what the fixed parameters leave unknown
            estimated = problem.values(theta, free)
            if consider_problem is None:  # the parameters the fit may hold fixed do not change: one problem
                extra = tuple(name for name in uncertainty.names if name not in candidates)
                consider_problem = _Problem(record, prior, (*candidates, *extra), solver=False)
            statistics, considered = _considered(
                consider_problem, statistics, jacobian[:, columns], estimated, releases, states, uncertainty
            )
        at_bound = _at_bound(problem, theta, free)
        worst: Estimate | None
        if at_bound:  # fixed first: no interval describes an estimate the bounds hold
            name, reason = at_bound[0]
            worst = dataclasses.replace(statistics.estimate(name), identifiable=False, reason=reason)
        else:
            worst = statistics.worst_unidentifiable(free)
        if worst is None:
            if not converged:
                # what shows the iterate at a minimum: it, its residuals and Jacobian, their statistics, the solve's
                # iteration count (the estimates as a device are built only where the check runs: they may fail)
                evidence = (
                    theta,
                    releases,
                    residuals,
                    jacobian[:, columns],
                    noise_statistics,
                    int(stats.get("iter_count", 0)),
                )
                if scouting:  # every free parameter identifiable: a full solve starts from the scout's iterate
                    if not profile:  # unless the scout is at a minimum (the profile's refits need an optimum)
                        at = _fitted(prior, problem.values(theta, free), "fit")
                        ended = _stalled_at_minimum(problem, at, *evidence, scout=True)
                        if ended is not None:  # the fit's end, as a stalled full solve's
                            convergence = ended
                            break
                    scouting = False
                    continue
                at = _fitted(prior, problem.values(theta, free), "fit")
                stalled = _stalled_at_minimum(problem, at, *evidence)
                if stalled is None:
                    if not restarts:
                        raise ResultError(
                            f"the pendulum fit did not converge in {MAX_ITERATIONS} IPOPT iterations, nor from two "
                            "restarts: its estimates are not reported (a prior far from the device: --params, "
                            "--height, --mass)"
                        )
                    theta, releases, states, start_from = _restart(problem, prior, free, theta, releases, restarts)
                    convergence = (
                        f"converged from a restart at {start_from} (a solve had stopped at {MAX_ITERATIONS} iterations)"
                    )
                    log.info("pendulum fit: stopped at the iteration limit; restarting from %s", start_from)
                    continue
                convergence = stalled
            if not profile:
                break
            try:
                statistics, refits = _profiled(
                    problem, candidates, free, (theta, releases, states), noise_statistics, statistics, residuals
                )
            except _BetterMinimum as better:  # a minimum that is not the lowest: a full solve from the refit
                profile_refits += better.refits
                lower_minima += 1
                if lower_minima > MAX_LOWER_MINIMA:
                    raise ResultError(
                        f"the pendulum fit's profile found a lower minimum {lower_minima} times: the least squares "
                        "has several minima here and its estimates are not reported"
                    ) from None
                theta, releases, states = better.optimum
                scouting = False
                convergence = "converged from a profile refit's lower minimum"
                log.info("pendulum fit: a profile refit found a lower minimum; a full solve starts from it")
                continue
            profile_refits += refits
            worst = statistics.worst_unidentifiable(free)
            if worst is None:
                break
            convergence = "converged"  # the next subset's solves say how it converged
        # A solve stopped by the iteration limit with a direction the data do not determine (IPOPT wanders
        # along it) is judged at its last iterate: the covariance says which direction, and the refit without it
        # must converge.
        flagged.append(worst)
        scouting = True
        free.remove(worst.name)
        if not free:
            raise ResultError("no parameter is identifiable from this pendulum record")
        theta[candidates.index(worst.name)] = problem.theta0[candidates.index(worst.name)]
        current = problem.values(theta, free)
        states = problem.guess(_fitted(prior, current, "fit"), releases)
        log.info("pendulum fit: %s poorly identifiable (%s); refitting without it", worst.name, worst.reason)
    else:  # every pass used (each subset's two solves, the restarts, the lower minima): never reached, by the count
        raise ResultError("the pendulum fit did not settle on a subset of identifiable parameters")
    estimates = {e.name: e.value for e in statistics.estimates if e.name in free}
    params = _fitted(prior, estimates, "identified")
    predicted = []
    for j, run in enumerate(record.runs):
        nodes = states[problem.node_slices[j]].reshape(len(_NODE), -1, order="F")
        predicted.append(run.thigh_angle - nodes[0])
    final = statistics.restricted_to(free)
    prior_values = dict(zip(_PARAMS.names, prior.knee_vector()))
    return PendulumFit(
        params=params,
        statistics=final,
        poorly_identifiable=tuple(flagged),
        prior={name: float(prior_values[name]) for name in candidates},
        time=tuple(run.time for run in record.runs),
        measured=tuple(run.signals["knee_angle_rad"] for run in record.runs),
        predicted=tuple(predicted),
        voltages=tuple(run.voltage for run in record.runs),
        iterations=iterations,
        seconds=time.perf_counter() - start,
        considered=considered,
        convergence=convergence,
        profile_refits=profile_refits,
    )


RESTARTED_STATUSES = ("Restoration_Failed",)
"""IPOPT's failures after which a fit restarts (:func:`_restart`) instead of failing, while it has restarts left (the
two a fit has, shared with the solves stopped at the iteration limit). Subject 64 of the end-to-end sweep (seed 1):
the full solve from its scout's iterate, every candidate free, failed in IPOPT's restoration phase after 67
iterations; restarted from its estimates with the states CVODES simulates there, it converged in 21 and the subset
selection went on to ``r2``, ``I2`` and ``alpha_a``. Before, 6 of the sweep's 1000 fits failed so. (Since a scout
drops a parameter whose interval is beyond doubt, :data:`DECISIVE_HALF_WIDTH`, subject 64's scout drops ``c0b`` and
that full solve is not run.)"""


def _restart(
    problem: _Problem, prior: ParameterSet, free: Sequence[str], theta: np.ndarray, releases: np.ndarray, restarts: list
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """The restart of a solve that failed (:data:`RESTARTED_STATUSES`) or stalled away from a minimum:
    ``(theta, releases, states, where)`` from the next of ``restarts`` ("the stalled estimates" with their
    releases, then "the prior" with the recorded ones, the prior itself; popped), and the states those give
    (CVODES, :meth:`_Problem.guess`). Estimates that are not a valid device (a failed solve can leave them anywhere)
    are passed over for the prior."""
    start_from = restarts.pop(0)
    if start_from == "the stalled estimates":
        try:
            return (
                theta,
                releases,
                problem.guess(_fitted(prior, problem.values(theta, free), "fit"), releases),
                start_from,
            )
        except ResultError:
            if not restarts:
                raise
            start_from = restarts.pop(0)
    releases = problem.recorded_releases()
    return problem.theta0.copy(), releases, problem.guess(prior, releases), start_from


BETTER_MINIMUM = 0.01
"""A profile refit whose likelihood-ratio statistic ``(S_i(v) - S) / s^2`` is below ``-BETTER_MINIMUM`` has found
a lower minimum than the fit's (IPOPT's tolerance puts the optimum's own statistic within 1e-6 of 0)."""
MAX_LOWER_MINIMA = 2
"""Full solves a fit starts from profile refits below its optimum; one more and the fit fails (ResultError)."""


class _BetterMinimum(Exception):
    """A profile refit below the fit's optimum (:data:`BETTER_MINIMUM`): its iterate, and the refits so far."""

    def __init__(self, optimum: tuple[np.ndarray, np.ndarray, np.ndarray], refits: int):
        super().__init__("a profile refit found a lower minimum")
        self.optimum, self.refits = optimum, refits


def _profiled(
    problem: _Problem,
    candidates: Sequence[str],
    free: Sequence[str],
    optimum: tuple[np.ndarray, np.ndarray, np.ndarray],
    noise: FitStatistics,
    total: FitStatistics,
    residuals: np.ndarray,
) -> tuple[FitStatistics, int]:
    """``total`` (the statistics of ``free`` and the runs' releases, the noise's ``noise`` with any consider
    covariance added) with the profile likelihood's interval of each free parameter where the model is not
    quadratic about the estimate (:mod:`.profile`), and the refits it took.

    A refit holds the parameter at ``v`` and refits every other free parameter and the releases (IPOPT, every
    state free) from the quadratic model's conditional optimum ``z + C e_i (v - theta_i) / sigma_i^2``, ``C`` the
    noise's covariance, and the collocation states of the ``optimum`` (scaled parameters, releases [rad],
    states), in at most :data:`PROFILE_ITERATIONS` IPOPT iterations: from there a refit converges in 6 to 8 on
    the default record, and one that does not stalls (at the hysteresis's kink: 100 iterations to the limit on
    two refits of seed 19, 4 s each). A refit IPOPT does not solve within them leaves that end the Gauss-Newton
    one. The profile is the noise's likelihood, given the fixed parameters' values. Where the intervals carry
    their uncertainty too (``total`` not ``noise``), it is added to a profiled end as the consider covariance
    adds it to a Gauss-Newton one, in quadrature: the end's distance from the estimate becomes
    ``sqrt(d^2 + Z95^2 (sigma_total^2 - sigma_noise^2))``, ``d`` the profile's distance. That is exact for a
    quadratic model and to first order in the fixed parameters' errors otherwise; a likelihood that carries the
    device's prior for them is not built.

    ``v`` is in the parameter's unit, ``S`` and ``s^2`` (from ``residuals`` [rad]) in rad^2.

    Raises
    ------
    _BetterMinimum
        A refit's statistic is below ``-BETTER_MINIMUM``: the fit stopped at a higher minimum (seed 26 of the
        default record: the refit of ``I2`` at its Gauss-Newton end, 14 below). The fit then solves again from the
        refit's iterate, every free parameter free (at most :data:`MAX_LOWER_MINIMA` times).
    """
    theta, releases, states = optimum
    fixed = [name for name in candidates if name not in free]
    columns = [candidates.index(name) for name in free]
    units = np.concatenate([problem.scale[columns], np.ones(releases.size)])  # each unknown's unit per scaled value
    best = float(residuals @ residuals)
    variance = best / max(residuals.size - len(noise.estimates), 1)
    refits = 0
    estimates = list(total.estimates)

    def profile(v: float, i: int, j: int) -> float:
        nonlocal refits
        refits += 1
        e = noise.estimates[j]
        step = noise.covariance[:, j] * (v - e.value) / e.std**2 / units
        held = theta.copy()
        held[columns] += step[: len(free)]
        held = np.clip(held, problem.lbx[: len(candidates)], problem.ubx[: len(candidates)])
        held[i] = v / problem.scale[i]
        t, r0, w, stats = problem.solve(
            held, releases + step[len(free) :], states, [*fixed, candidates[i]], iterations=PROFILE_ITERATIONS
        )
        if not stats.get("success", False):
            return math.nan
        r = np.array(problem.residuals(np.concatenate([t, r0, w]))[0]).ravel()
        sum_of_squares = float(r @ r)
        if (sum_of_squares - best) / variance < -BETTER_MINIMUM:
            raise _BetterMinimum((t, r0, w), refits)
        return sum_of_squares

    for j, name in enumerate(free):
        i = candidates.index(name)
        e = noise.estimates[j]
        refit = functools.partial(profile, i=i, j=j)
        ends = (
            profile_end(refit, e.value, start, bound * problem.scale[i], best, variance)
            for start, bound in ((e.low, problem.lbx[i]), (e.high, problem.ubx[i]))
        )
        extra = max(total.estimates[j].std ** 2 - e.std**2, 0.0)
        low, high = (_with_consider(end, e.value, extra) for end in ends)
        estimates[j] = with_profile(total.estimates[j], low, high)
    return dataclasses.replace(total, estimates=tuple(estimates)), refits


def _with_consider(end: ProfileEnd | None, value: float, extra: float) -> ProfileEnd | None:
    """A profiled ``end`` of the estimate ``value`` with the consider variance ``extra`` [unit^2] added in
    quadrature (:func:`_profiled`); a quadratic end (the consider's Gauss-Newton end stays), a bound, an unbounded
    end and no end are left as they are."""
    if end is None or end.quadratic or end.at_bound or not math.isfinite(end.value) or extra == 0.0:
        return end
    distance = end.value - value
    return dataclasses.replace(end, value=value + math.copysign(math.sqrt(distance**2 + Z95**2 * extra), distance))


def _gauss_newton_moves(residuals: np.ndarray, jacobian: np.ndarray, statistics: FitStatistics) -> float:
    """The largest move of an estimate (or a release) by the Gauss-Newton step ``-J^+ r`` from the iterate, in its
    standard errors in ``statistics``: how far the iterate is from the minimum of the linearized least squares."""
    step = np.linalg.lstsq(jacobian, -residuals, rcond=None)[0]
    std = np.array([e.std for e in statistics.estimates])
    return float(np.max(np.abs(step) / std))


def _stalled_at_minimum(
    problem: _Problem,
    params: ParameterSet,
    theta: np.ndarray,
    releases: np.ndarray,
    residuals: np.ndarray,
    jacobian: np.ndarray,
    statistics: FitStatistics,
    iterations: int,
    scout: bool = False,
) -> str | None:
    """Whether a solve stopped at its iteration limit after ``iterations`` (a full solve, or a ``scout``) is at a
    minimum of the least squares, and how it was judged (None: it is not; a scout's verdict begins "a scout
    stopped at", a full solve's "stopped at").

    Two checks of the iterate, both outside the collocation whose kink stalls IPOPT: CVODES simulates each run at
    the estimates ``params`` from the fitted releases, and its knee angle must differ from the collocation's by at
    most :data:`STALL_AGREEMENT` of the residuals' norm; the Gauss-Newton step ``-J^+ r`` of the residuals
    ``residuals`` and their Jacobian ``jacobian`` (the statistics' columns, in their units) must move every
    estimate by at most :data:`STALL_STEP` of its standard error in ``statistics`` (the noise's, before any
    consider covariance).
    """
    simulated = problem.guess(params, releases)
    shot, _ = problem.residuals(np.concatenate([theta, releases, simulated]))
    disagreement = float(np.linalg.norm(np.array(shot).ravel() - residuals) / np.linalg.norm(residuals))
    moved = _gauss_newton_moves(residuals, jacobian, statistics)
    log.info(
        "pendulum fit: %s at its iteration limit; simulation differs by %.3g of the residuals, Gauss-Newton step %.3g sd",
        "a scout" if scout else "stalled",
        disagreement,
        moved,
    )
    if disagreement > STALL_AGREEMENT or not moved <= STALL_STEP:
        return None
    return (
        f"{'a scout stopped' if scout else 'stopped'} at {iterations} IPOPT iterations at a minimum: the Gauss-Newton step from it moves each "
        f"estimate by at most {moved:.2g} of its standard error, and the simulated record agrees with the fitted one "
        f"to {disagreement:.1g} of the residuals"
    )
