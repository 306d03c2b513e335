"""Swing phase of gait with the MR knee: reference, closed-loop simulation, controllers, metrics.

Reference. The normal-gait knee flexion and thigh angle of GAIT.md
(``prosthesis_sym/data/winter_gait.csv``, Winter's Table A.1) are fitted by a
Fourier series of :data:`HARMONICS` harmonics over the stride, so angles,
rates and accelerations are smooth and periodic.

Hip. Prescribed motion: the thigh's angular acceleration from the reference
is the input ``hip`` of the generated ``knee_mr_ode`` and ``knee_torque_ode``
(evaluated at the integrator's own time points, not sampled), so the thigh
follows its reference exactly; the knee is what is controlled.

Swing. The leg has no ground contact, so each simulated gait cycle is its
swing phase, from toe-off to the next heel strike, started on the reference
(angles and rates at toe-off), with the damper relaxed (y = x, z = 0) and its
coil at the voltage of the first sample, and the controller reset (a swing
controller is enabled at toe-off). The stance is not modelled; with
``cycles > 1`` the swings are simulated one after the other, each from its
own toe-off.

Controllers (:data:`CONTROLLERS`), each sampled at Ts with the output held:

- ``pi``: the ideal knee torque actuator driven by the swing PI plus the
  reference's inverse-dynamics feedforward (no damper): what full actuation
  could do;
- ``semi-active``: the same torque demand turned into a coil voltage in
  [0, Vmax] by the inverse damper model of :mod:`prosthesis_sym.control.knee`;
- ``passive-0`` and ``passive-max``: the damper at 0 V and at Vmax.

Controllers are :class:`~prosthesis_sym.control.swing.SwingController`
objects, looked up by name in :data:`~prosthesis_sym.control.swing.SWING_CONTROLLERS`;
the closed-loop ones step :func:`prosthesis_sym.control.knee.controller_step`
(the reference implementation of ``generated/c/knee_controller.c``).
Each sample is integrated with the work ``W = int F xdot dt`` and
``R = int (alpha_dot / 2A) z^2 dt`` as quadratures for the passivity check of
MODEL.md section 5, by one of two integrators (``integrator=``), each one
plant object with one ``advance`` per sample:

- ``rk4`` (the default where a C compiler exists): classical RK4 at
  :data:`RK4_MAX_STEP` in a C loop over the generated ``knee_mr_ode`` and
  ``knee_mr_outputs`` (or ``knee_torque_ode``), with the hip acceleration
  evaluated in C (:class:`~prosthesis_sym.runtime.fastcall.HeldRK4`): one
  ctypes call per sample. The damper is stiff-ish (eigenvalues down to about
  -4e3 1/s), well within RK4's stability region at this step; see
  :data:`RK4_MAX_STEP` for its accuracy.
- ``cvodes``: CVODES (BDF) at rtol 1e-9 with the exact Jacobians of
  ``knee_mr_jacobian``, restarted at every sample.

No SymPy here.
"""

from __future__ import annotations

import logging
import math
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Protocol

import casadi as ca
import numpy as np

from .. import validate
from ..control.knee import SWING_SAMPLE_TIME, KneeControllerConfig
from ..control.swing import SWING_CONTROLLERS, StepFunction, SwingController, swing_controller
from ..errors import InputError
from ..model import layout
from ..parameters import ParameterSet
from ..runtime.compiler import find_compiler
from ..runtime.functions import load_function
from .fourier import fourier_fit, fourier_series
from .leg import check_segments

__all__ = [
    "HARMONICS",
    "CONTROLLERS",
    "GaitReference",
    "load_reference",
    "SwingRun",
    "SwingMetrics",
    "simulate_swing",
    "swing_metrics",
    "compare_controllers",
    "check_cycles",
    "check_controller",
    "PASSIVITY_TOLERANCE",
    "MAX_CYCLES",
    "INTEGRATORS",
    "RK4_MAX_STEP",
    "rk4_substeps",
    "feedforward_torque",
]

log = logging.getLogger(__name__)

HARMONICS = 6
"""Fourier harmonics of the reference fit (GAIT.md: "about 6")."""

CONTROLLERS = tuple(SWING_CONTROLLERS)

_SEGMENTS = 2
_LEG_STATE = layout.leg_state(_SEGMENTS)
_KNEE_STATE = layout.knee_state(_SEGMENTS)
_OUTPUTS = layout.KNEE_OUTPUTS
_QUADRATURES = (_OUTPUTS.index("P"), _OUTPUTS.index("P_alpha"))
"""Outputs of ``knee_mr_outputs`` integrated alongside the state: W = int P dt and R = int P_alpha dt."""

PASSIVITY_TOLERANCE = 1e-6
"""Slack of the passivity check [J]: the integrator's error on W, S and R (tolerances 1e-10)."""

_RELTOL = 1e-9
_ABSTOL = 1e-11

INTEGRATORS = ("auto", "rk4", "cvodes")

RK4_MAX_STEP = 31.25e-6
"""Largest step of the ``rk4`` integrator [s] (32 steps per 1 ms sample). The swing's stiffest
eigenvalue of ``knee_mr_jacobian`` is about -4e3 1/s at a = 1 cm (the piston's hysteretic variable;
larger on a longer moment arm), so the step is well inside RK4's stability bound 2.79/|lambda|.
Against CVODES at rtol 1e-12 the knee angle agrees to about 2e-9 rad at a = 1 cm (CVODES at this
module's rtol 1e-9: 6e-8 rad) and to 1e-8 rad, the damper work W to 4e-7 J (under
:data:`PASSIVITY_TOLERANCE`), at a = 3 cm and Vmax."""


# --------------------------------------------------------------------------- reference


@dataclass(frozen=True)
class GaitReference:
    """Knee flexion and thigh angle over one stride, as Fourier series of the stride phase.

    Attributes
    ----------
    stride_time : float [s]
        From heel strike to heel strike.
    toe_off : float [-]
        Toe-off as a fraction of the stride.
    thigh, flexion : tuple of float [rad]
        Coefficients ``(c0, a1, b1, ..., aH, bH)`` of
        ``c0 + sum_k a_k cos(k w t) + b_k sin(k w t)``, ``w = 2 pi / stride_time``.
    percent, thigh_deg, flexion_deg : tuple of float
        The table the series was fitted to [%, deg, deg].
    source : str
    """

    stride_time: float
    toe_off: float
    thigh: tuple[float, ...]
    flexion: tuple[float, ...]
    percent: tuple[float, ...]
    thigh_deg: tuple[float, ...]
    flexion_deg: tuple[float, ...]
    source: str

    @property
    def omega(self) -> float:
        """Stride frequency [rad/s]."""
        return 2.0 * math.pi / self.stride_time

    @property
    def swing_start(self) -> float:
        """Toe-off time within the stride [s]."""
        return self.toe_off * self.stride_time

    def _series(self, coef, t, derivative: int):
        t = np.asarray(t, float)
        return fourier_series(coef, self.omega, t, derivative) + np.zeros(t.shape)

    def thigh_angle(self, t, derivative: int = 0):
        """theta1 [rad] (or its rate [rad/s], acceleration [rad/s^2]) at time t [s] from heel strike."""
        return self._series(self.thigh, t, derivative)

    def knee_flexion(self, t, derivative: int = 0):
        """phi = theta1 - theta2 [rad] (or its derivatives) at time t [s]."""
        return self._series(self.flexion, t, derivative)

    def leg_state(self, t) -> np.ndarray:
        """The leg state (:func:`~prosthesis_sym.model.layout.leg_state`) of the reference at time t [s]."""
        th1, w1 = self.thigh_angle(t), self.thigh_angle(t, 1)
        values = {
            "theta1": th1,
            "omega1": w1,
            "theta2": th1 - self.knee_flexion(t),
            "omega2": w1 - self.knee_flexion(t, 1),
        }
        return np.array([values[name] for name in _LEG_STATE.names], float)

    def hip_acceleration_mx(self, t: ca.MX) -> ca.MX:
        """The thigh's angular acceleration [rad/s^2] as a CasADi expression of time t [s]."""
        return fourier_series(self.thigh, self.omega, t, 2, ca.cos, ca.sin)


def load_reference(path: str | Path | None = None, harmonics: int = HARMONICS) -> GaitReference:
    """Read the gait table (default: the package's ``winter_gait.csv``) and fit the series.

    The stride time and toe-off come from the frames in the file's header
    (``sample_rate_hz``, ``heel_strike_frames``, ``toe_off_frame``). The 0 %
    and 100 % rows are the same phase; the least-squares fit averages them.
    """
    if path is None:
        text = resources.files("prosthesis_sym.data").joinpath("winter_gait.csv").read_text(encoding="utf-8")
        source = "prosthesis_sym/data/winter_gait.csv"
    else:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise InputError(f"cannot read gait table {validate.quote(path)}: {exc.strerror}") from None
        source = str(path)
    meta, rows = {}, []
    for line in text.splitlines():
        match = re.match(r"#\s*(\w+)\s*=\s*(.+)$", line)
        if match:
            meta[match.group(1)] = match.group(2)
        elif line.strip() and not line.startswith("#") and not line.startswith("percent"):
            rows.append([float(v) for v in line.split(",")])
    try:
        rate = float(meta["sample_rate_hz"])
        strikes = [int(v) for v in meta["heel_strike_frames"].split(",")]
        toe = int(meta["toe_off_frame"])
    except (KeyError, ValueError) as exc:
        raise InputError(
            f"{validate.quote(source)}: header lacks sample_rate_hz, heel_strike_frames or toe_off_frame"
        ) from exc
    table = np.array(rows)
    if table.ndim != 2 or table.shape[1] != 3 or table.shape[0] < 2 * harmonics + 1:
        raise InputError(f"{validate.quote(source)}: need at least {2 * harmonics + 1} rows of percent, knee, thigh")
    phase = table[:, 0] / 100.0
    frames = strikes[1] - strikes[0]
    try:
        thigh = fourier_fit(phase, np.radians(table[:, 2]), harmonics)
        flexion = fourier_fit(phase, np.radians(table[:, 1]), harmonics)
    except ValueError as exc:
        raise InputError(f"{validate.quote(source)}: {exc}") from None
    return GaitReference(
        stride_time=frames / rate,
        toe_off=(toe - strikes[0]) / frames,
        thigh=tuple(float(c) for c in thigh),
        flexion=tuple(float(c) for c in flexion),
        percent=tuple(table[:, 0]),
        thigh_deg=tuple(table[:, 2]),
        flexion_deg=tuple(table[:, 1]),
        source=source,
    )


# --------------------------------------------------------------------------- simulation

MAX_CYCLES = 20
"""Most swings one call simulates (each is the same swing from its own toe-off; 20 take about a second)."""


def check_cycles(cycles) -> int:
    """``cycles`` as an int in [1, :data:`MAX_CYCLES`], else InputError."""
    return validate.integer("cycles", cycles, minimum=1, maximum=MAX_CYCLES)


def check_controller(name: str) -> str:
    """``name`` if it is a registered swing controller, else InputError."""
    return validate.one_of("controller", name, CONTROLLERS)


@dataclass(frozen=True)
class SwingRun:
    """One controller over the swing phase of ``cycles`` strides, sampled at t_k = t_toe + k Ts.

    Attributes
    ----------
    controller : str
    actuator : {"torque", "damper"}
        What the controller drove: the ideal knee torque actuator or the MR damper.
    Ts : float [s]
    moment_arm : float [m]
    time : ndarray [s]
        Time from the first heel strike, samples of all swings one after the other.
    cycle : ndarray of int
        Which swing each sample belongs to.
    state : ndarray, shape(n, nx)
        The knee state (:func:`~prosthesis_sym.model.layout.knee_state`):
        ``(theta1, omega1, theta2, omega2, y, z, u)`` [rad, rad/s, m, m, V]
        (the damper columns are NaN for the torque actuator).
    phi, phi_ref : ndarray [rad]
        Knee flexion and its reference.
    voltage : ndarray [V]
        Commanded coil voltage held from t_k (NaN for the torque actuator).
    torque : ndarray [N m]
        Knee torque on the shank: the actuator's for ``pi``, the damper's
        ``-a F`` otherwise.
    demand : ndarray [N m]
        The controller's torque demand (NaN for the passive baselines).
    work : ndarray [J]
        ``W = int F xdot dt`` from the start of each swing (0 for ``pi``).
    stored : ndarray [J]
        ``S(t) - S(t_toe)`` of the damper.
    alpha_term : ndarray [J]
        ``R = int (alpha_dot / 2A) z^2 dt`` from the start of each swing.
    """

    controller: str
    actuator: str
    Ts: float
    moment_arm: float
    time: np.ndarray
    cycle: np.ndarray
    state: np.ndarray
    phi: np.ndarray
    phi_ref: np.ndarray
    voltage: np.ndarray
    torque: np.ndarray
    demand: np.ndarray
    work: np.ndarray
    stored: np.ndarray
    alpha_term: np.ndarray

    @property
    def error(self) -> np.ndarray:
        """Knee tracking error phi - phi_ref [rad]."""
        return self.phi - self.phi_ref

    @property
    def passivity_margin(self) -> np.ndarray:
        """``W - (S - S0) + R`` [J]: the energy dissipated inside the damper, >= 0 (MODEL.md section 5)."""
        return self.work - self.stored + self.alpha_term


def _mr_rhs(p: np.ndarray) -> ca.Function:
    """``knee_rhs(x, hip, v) -> xdot`` at fixed parameters, with the generated Jacobians attached."""
    ode = load_function("knee_mr_ode")
    jacobians = load_function("knee_mr_jacobian")
    nx = _KNEE_STATE.size
    x, hip, v = ca.MX.sym("x", nx), ca.MX.sym("hip"), ca.MX.sym("v")
    out = ca.MX.sym("out_xdot", nx)
    j_x, j_hip, j_v = jacobians(x, hip, v, p)
    jac = ca.Function(
        "jac_knee_rhs",
        [x, hip, v, out],
        [j_x, j_hip, j_v],
        ["x", "hip", "v", "out_xdot"],
        ["jac_xdot_x", "jac_xdot_hip", "jac_xdot_v"],
    )
    return ca.Function(
        "knee_rhs",
        [x, hip, v],
        [ode(x, hip, v, p)],
        ["x", "hip", "v"],
        ["xdot"],
        {"custom_jacobian": jac, "jac_penalty": 0},
    )


def feedforward_torque(params: ParameterSet, reference: GaitReference, t) -> np.ndarray:
    """Inverse-dynamics shank torque [N m] that makes the hip-held leg follow the reference exactly.

    ``knee_torque_ode`` is affine in the knee torque, so two evaluations give
    ``tau2 = (alpha2_ref - alpha2(tau = 0)) / (d alpha2 / d tau2)`` (each one
    call of the generated function mapped over all the time points).
    """
    f = load_function("knee_torque_ode")
    t = np.atleast_1d(np.asarray(t, float))
    p = np.asarray(params.knee_vector())
    x = reference.leg_state(t)
    hip = reference.thigh_angle(t, 2)
    acc2 = hip - reference.knee_flexion(t, 2)
    mapped = f.map(t.size)
    shank_rate = _LEG_STATE.index("omega2")
    a0 = np.array(mapped(x, hip[None, :], np.zeros((1, t.size)), p))[shank_rate]
    a1 = np.array(mapped(x, hip[None, :], np.ones((1, t.size)), p))[shank_rate]
    return (acc2 - a0) / (a1 - a0)


def _check_integrator(integrator: str) -> str:
    validate.one_of("integrator", integrator, INTEGRATORS)
    if integrator == "auto":
        return "rk4" if find_compiler() is not None else "cvodes"
    return integrator


def rk4_substeps(Ts: float) -> int:
    """RK4 steps per sample: the fewest whose step is at most :data:`RK4_MAX_STEP`."""
    return max(1, math.ceil(Ts / RK4_MAX_STEP - 1e-9))


# --------------------------------------------------------------------------- plants, one per integrator

_RK4_CACHE = threading.local()


def _held_rk4(actuator: str):
    """The per-thread :class:`~prosthesis_sym.runtime.fastcall.HeldRK4` of the MR knee or the torque actuator."""
    from ..runtime.fastcall import HeldRK4

    cache = _RK4_CACHE.__dict__.setdefault("steppers", {})
    if actuator not in cache:
        cache[actuator] = (
            HeldRK4("knee_mr_ode", "knee_mr_outputs", _QUADRATURES, HARMONICS)
            if actuator == "damper"
            else HeldRK4("knee_torque_ode", harmonics=HARMONICS)
        )
    return cache[actuator]


class _RK4Plant:
    """The plant over one sample by fixed-step RK4 in C (:class:`~prosthesis_sym.runtime.fastcall.HeldRK4`)."""

    def __init__(self, actuator: str, params: ParameterSet, reference: GaitReference, Ts: float):
        self.nx = _KNEE_STATE.size if actuator == "damper" else _LEG_STATE.size
        self.quadratures = actuator == "damper"
        self.rk4 = _held_rk4(actuator)
        self.rk4.set_parameters(np.asarray(params.knee_vector()), reference.thigh, reference.omega)
        self.substeps = rk4_substeps(Ts)
        self.h = Ts / self.substeps

    def start(self, x0: np.ndarray) -> None:
        self.rk4.state[:] = 0.0
        self.rk4.state[: self.nx] = x0

    def advance(self, held: float, t0: float) -> tuple[np.ndarray, float, float]:
        """``(x, W, R)`` at ``t0 + Ts`` with ``held`` on the actuator from ``t0`` [s]."""
        self.rk4.held[0] = held
        try:
            xa = self.rk4.advance(self.substeps, self.h, t0)
        except FloatingPointError:
            raise RuntimeError(f"the simulation diverged at t = {t0:.4f} s") from None
        if self.quadratures:
            return xa[: self.nx].copy(), float(xa[self.nx]), float(xa[self.nx + 1])
        return xa[: self.nx].copy(), 0.0, 0.0


class _CvodesPlant:
    """The plant over one sample by CVODES (BDF, exact Jacobians), restarted at every sample."""

    def __init__(self, actuator: str, params: ParameterSet, reference: GaitReference, Ts: float):
        opts = {
            "reltol": _RELTOL,
            "abstol": _ABSTOL,
            "linear_multistep_method": "bdf",
            "newton_scheme": "direct",
            "max_num_steps": 100000,
        }
        t, q = ca.MX.sym("t"), ca.MX.sym("q", 2)  # q = (held input, t0)
        hip = reference.hip_acceleration_mx(q[1] + t)
        self.quadratures = actuator == "damper"
        if self.quadratures:
            p = np.asarray(params.knee_vector())
            x = ca.MX.sym("x", _KNEE_STATE.size)
            y = load_function("knee_mr_outputs")(x, q[0], p)
            dae = {
                "x": x,
                "t": t,
                "p": q,
                "ode": _mr_rhs(p)(x, hip, q[0]),
                "quad": ca.vertcat(*(y[i] for i in _QUADRATURES)),
            }
        else:
            x = ca.MX.sym("x", _LEG_STATE.size)
            ode = load_function("knee_torque_ode")(x, hip, q[0], np.asarray(params.knee_vector()))
            dae = {"x": x, "t": t, "p": q, "ode": ode}
        self.integrator = ca.integrator("knee_step", "cvodes", dae, 0.0, Ts, opts)

    def start(self, x0: np.ndarray) -> None:
        self.x, self.work, self.alpha_term = x0, 0.0, 0.0

    def advance(self, held: float, t0: float) -> tuple[np.ndarray, float, float]:
        res = self.integrator(x0=self.x, p=[held, t0])
        self.x = np.array(res["xf"]).ravel()
        if not np.all(np.isfinite(self.x)):
            raise RuntimeError(f"the simulation diverged at t = {t0:.4f} s")
        if self.quadratures:
            qf = np.array(res["qf"]).ravel()
            self.work += qf[0]
            self.alpha_term += qf[1]
        return self.x, self.work, self.alpha_term


class _Plant(Protocol):
    """What the swing loop needs of an integrator: a start at toe-off and one sample under a held input."""

    def start(self, x0: np.ndarray) -> None: ...

    def advance(self, held: float, t0: float) -> tuple[np.ndarray, float, float]: ...


_PLANTS: dict[str, Callable[[str, ParameterSet, GaitReference, float], _Plant]] = {
    "rk4": _RK4Plant,
    "cvodes": _CvodesPlant,
}


# --------------------------------------------------------------------------- simulation


def _initial_state(controller: SwingController, params: ParameterSet, leg0: np.ndarray) -> np.ndarray:
    """The plant state at toe-off: the reference leg, and for the damper y = x (relaxed), z = 0, u at its coil."""
    if controller.actuator != "damper":
        return leg0.copy()
    th1, th2 = leg0[_LEG_STATE.index("theta1")], leg0[_LEG_STATE.index("theta2")]
    damper = {"y": params.knee.x_mid + params.knee.moment_arm * (th2 - th1), "z": 0.0, "u": controller.initial_voltage}
    return np.concatenate([leg0, [damper[name] for name in layout.DAMPER_STATE.names]])


def simulate_swing(
    params: ParameterSet,
    controller: str | SwingController,
    cycles: int = 1,
    reference: GaitReference | None = None,
    Ts: float = SWING_SAMPLE_TIME,
    config: KneeControllerConfig | None = None,
    step: StepFunction | None = None,
    integrator: str = "auto",
) -> SwingRun:
    """Simulate the swing phase of ``cycles`` strides under one controller.

    Parameters
    ----------
    params : ParameterSet
        Leg (2 segments), damper and mounting.
    controller : str or SwingController
        A name of :data:`CONTROLLERS` (``"pi"``, ``"semi-active"``, ``"passive-0"``,
        ``"passive-max"``), or any :class:`~prosthesis_sym.control.swing.SwingController`.
    cycles : int >= 1
    reference : GaitReference, optional
        Default :func:`load_reference`.
    Ts : float [s]
        Sample time of the controller.
    config : KneeControllerConfig, optional
        For a named closed-loop controller: its configuration, by default
        :func:`~prosthesis_sym.control.knee.controller_config` of the parameters.
    step : callable, optional
        For a named closed-loop controller: ``step(config, state, phi_ref, phi,
        phidot, tau_ff) -> (state, output)``, by default
        :func:`~prosthesis_sym.control.knee.controller_step`; a test passes
        the compiled C controller here.
    integrator : {"auto", "rk4", "cvodes"}
        How each sample is integrated (see the module's docstring): ``rk4``,
        the generated functions in a fixed-step C loop
        (:class:`~prosthesis_sym.runtime.fastcall.HeldRK4`, :func:`rk4_substeps`
        steps per sample); ``cvodes``, CVODES BDF at rtol 1e-9 with the
        generated Jacobians; ``auto``, ``rk4`` where a C compiler exists.
    """
    cycles = check_cycles(cycles)
    check_segments(params.leg)
    if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and 0 < Ts <= 0.05):
        raise InputError(f"sample time must be in (0, 0.05] s, got {Ts!r}")
    if isinstance(controller, str):
        controller = swing_controller(check_controller(controller), params, Ts, config, step)
    reference = reference or load_reference()
    plant = _PLANTS[_check_integrator(integrator)](controller.actuator, params, reference, Ts)
    t_toe = reference.swing_start
    n = int(round((reference.stride_time - t_toe) / Ts))
    m = n + 1
    tk = t_toe + Ts * np.arange(m)
    phi_refs = reference.knee_flexion(tk).tolist()
    tau_ff = (feedforward_torque(params, reference, tk) if controller.uses_feedforward else np.zeros(m)).tolist()
    x0 = _initial_state(controller, params, reference.leg_state(t_toe))
    nx = x0.size
    i1, w1 = _LEG_STATE.index("theta1"), _LEG_STATE.index("omega1")
    i2, w2 = _LEG_STATE.index("theta2"), _LEG_STATE.index("omega2")

    states = np.full((cycles * m, _KNEE_STATE.size), math.nan)
    voltage, demand = np.full(cycles * m, math.nan), np.full(cycles * m, math.nan)
    work, alpha_term = np.zeros(cycles * m), np.zeros(cycles * m)
    for c in range(cycles):
        plant.start(x0)
        x, w_acc, r_acc = x0, 0.0, 0.0
        state = controller.start()
        for k in range(m):
            row = c * m + k
            state, command = controller.step(state, phi_refs[k], x[i1] - x[i2], x[w1] - x[w2], tau_ff[k])
            states[row, :nx] = x
            voltage[row], demand[row] = command.voltage, command.demand
            work[row], alpha_term[row] = w_acc, r_acc
            if k < n:
                try:
                    x, w_acc, r_acc = plant.advance(command.held, tk[k])
                except RuntimeError as exc:
                    raise RuntimeError(f"{controller.name}: {exc}") from None
    return _swing_run(
        controller,
        params,
        reference,
        Ts,
        m,
        cycles,
        states,
        voltage,
        demand,
        work,
        alpha_term,
        np.tile(np.asarray(phi_refs), cycles),
        tk,
    )


def _swing_run(
    controller: SwingController,
    params: ParameterSet,
    reference: GaitReference,
    Ts: float,
    m: int,
    cycles: int,
    states,
    voltage,
    demand,
    work,
    alpha_term,
    phi_ref,
    tk,
) -> SwingRun:
    """The :class:`SwingRun` of the sampled arrays, with the damper's torque and stored energy from its outputs."""
    cycle = np.repeat(np.arange(cycles), m)
    time = cycle * reference.stride_time + np.tile(tk, cycles)
    if controller.actuator == "torque":
        torque, stored = demand.copy(), np.zeros(time.size)
    else:
        outputs = load_function("knee_mr_outputs")
        y = np.array(outputs.map(time.size)(states.T, np.nan_to_num(voltage), np.asarray(params.knee_vector())))
        torque = y[_OUTPUTS.index("tau_d")]
        energy = y[_OUTPUTS.index("S")]
        stored = energy - energy[::m][cycle]
    phi = states[:, _KNEE_STATE.index("theta1")] - states[:, _KNEE_STATE.index("theta2")]
    return SwingRun(
        controller=controller.name,
        actuator=controller.actuator,
        Ts=float(Ts),
        moment_arm=float(params.knee.moment_arm),
        time=time,
        cycle=cycle,
        state=states,
        phi=phi,
        phi_ref=phi_ref,
        voltage=voltage,
        torque=torque,
        demand=demand,
        work=work,
        stored=stored,
        alpha_term=alpha_term,
    )


# --------------------------------------------------------------------------- metrics


@dataclass(frozen=True)
class SwingMetrics:
    """What the comparison table shows for one controller.

    Attributes
    ----------
    controller : str
    rms_error_deg, peak_error_deg : float [deg]
        RMS and largest |phi - phi_ref| over the swing samples.
    peak_voltage, mean_voltage : float [V]
        NaN for the torque actuator.
    dissipated : float [J]
        Energy dissipated inside the damper over all swings, ``W - dS + R``
        at the end of each swing, summed.
    work : float [J]
        ``W``: energy the leg gave the damper (summed over swings).
    max_returned : float [J]
        Largest energy the damper had returned to the leg at any time, ``max(-W)``.
    accumulator_bound : float [J]
        What the springs and the voltage term allow it to return at that time,
        ``S0 - S + R`` (MODEL.md section 5).
    passive : bool
        The passivity check ``W >= S - S0 - R - tolerance`` holds at every sample.
    peak_torque : float [N m]
        Largest |knee torque on the shank|.
    """

    controller: str
    rms_error_deg: float
    peak_error_deg: float
    peak_voltage: float
    mean_voltage: float
    dissipated: float
    work: float
    max_returned: float
    accumulator_bound: float
    passive: bool
    peak_torque: float

    def as_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.__dict__.items()}


def swing_metrics(run: SwingRun) -> SwingMetrics:
    """Metrics of one run (see :class:`SwingMetrics`)."""
    err = np.degrees(run.error)
    is_mr = run.actuator == "damper"
    ends = [np.nonzero(run.cycle == c)[0][-1] for c in np.unique(run.cycle)]
    margin = run.passivity_margin
    k = int(np.argmax(-run.work)) if is_mr else 0
    return SwingMetrics(
        controller=run.controller,
        rms_error_deg=float(np.sqrt(np.mean(err**2))),
        peak_error_deg=float(np.max(np.abs(err))),
        peak_voltage=float(np.max(run.voltage)) if is_mr else math.nan,
        mean_voltage=float(np.mean(run.voltage)) if is_mr else math.nan,
        dissipated=float(sum(margin[e] for e in ends)) if is_mr else 0.0,
        work=float(sum(run.work[e] for e in ends)) if is_mr else 0.0,
        max_returned=float(max(0.0, -run.work[k])) if is_mr else 0.0,
        accumulator_bound=float(run.alpha_term[k] - run.stored[k]) if is_mr else 0.0,
        passive=bool(np.all(margin >= -PASSIVITY_TOLERANCE)) if is_mr else True,
        peak_torque=float(np.max(np.abs(run.torque))),
    )


@dataclass(frozen=True)
class Comparison:
    """Runs and metrics of several controllers, with the settings they share."""

    runs: tuple[SwingRun, ...]
    metrics: tuple[SwingMetrics, ...]
    Ts: float
    moment_arm: float
    cycles: int
    reference: GaitReference = field(repr=False)
    stop_angle: float | None = None
    """Knee flexion of the extension stop [rad] (None without a stop)."""


def compare_controllers(
    params: ParameterSet,
    controllers=CONTROLLERS,
    cycles: int = 1,
    reference: GaitReference | None = None,
    Ts: float = SWING_SAMPLE_TIME,
) -> Comparison:
    """:func:`simulate_swing` and :func:`swing_metrics` for each controller (validated first)."""
    controllers = tuple(check_controller(c) for c in controllers)
    cycles = check_cycles(cycles)
    reference = reference or load_reference()
    runs = tuple(simulate_swing(params, c, cycles, reference, Ts) for c in controllers)
    for run in runs:
        log.info("%s: %d samples", run.controller, run.time.size)
    stop = params.knee.stop_angle if params.knee.stop_stiffness > 0.0 else None
    return Comparison(
        runs, tuple(swing_metrics(r) for r in runs), float(Ts), params.knee.moment_arm, cycles, reference, stop
    )
