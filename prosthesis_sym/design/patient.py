"""The per-patient rule: a minimax search of the PID and PI gains against the full specification.

Rule ("minimax-spec search"), for one subject's plant:

1. **Score.** A design's score is the worst of its requirement ratios
   (:func:`~.requirements.spec_score`): ``OV / OV_spec`` and ``ts / ts_spec``
   over the *continuous* knee angle of the linear sampled-and-held loop
   (:mod:`.intersample`, N points per sample), ``GM_spec / GM`` and
   ``PM_spec / PM``. Below 1 means the specification holds; the lower, the
   larger the relative slack of the tightest requirement.
2. **Linear search.** Nelder-Mead minimises the score over (Kp, Ki, Kd) of the
   filtered PID of :mod:`.pi` (derivative filter Tf = Ts), with Ki >= 0 (the
   embedded controller's own check of its gains; Kp and Kd take either sign), started from the
   subject's root-locus PID (:func:`~.pi.rootlocus_pid`) and from a
   proportional-derivative start scaled by the plant's static gain; then over
   (Kp, Ki) of the PI, started from the best PID's Kp and Ki. Inside the
   search the margins come from a frequency grid (:func:`~.requirements.fast_margins`);
   minimising the worst ratio rather than ts alone keeps every requirement
   away from its limit, which is what lets a linear design survive the
   nonlinear leg.
3. **Nonlinear check, searched again if needed.** When a nonlinear loop is
   given and the best design's nonlinear score (continuous OV and ts on the
   leg, the linear margins) is not below 1, Nelder-Mead continues from it on
   the nonlinear score, a bounded number of runs.

The result is checked again by python-control's margins and the exact
metrics, never by the search's own numbers.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import minimize

from .intersample import (ClosedLoop, DenseResponse, Intersample, continuous_metrics, intersample,
                          linear_final_value)
from .metrics import step_metrics
from .pi import DEFAULT_FILTER_TIME_FACTOR, ControllerDesign, pi_design, pid_design, rootlocus_pid
from .requirements import UNMET, fast_margins, spec_ratios, spec_score
from .rootlocus import DiscretePlant, closed_loop_poles, desired_pole
from .specs import DesignSpec

__all__ = ["PatientSearch", "patient_designs", "linear_score", "NonlinearStep", "RULE_NAME",
           "NONLINEAR_EVALUATIONS", "LINEAR_EVALUATIONS"]

log = logging.getLogger(__name__)

RULE_NAME = "minimax-spec search"
LINEAR_EVALUATIONS = 400
"""Nelder-Mead evaluations per start on the linear loop (about 1 ms each)."""
NONLINEAR_EVALUATIONS = 60
"""Largest number of nonlinear step runs of the second search (about 10 ms each with the compiled loop)."""

NonlinearStep = Callable[[ControllerDesign], DenseResponse]
"""The nonlinear leg's step run (no disturbance) of a design, with the continuous trajectory."""


def _embeddable(v: np.ndarray) -> np.ndarray:
    """Gains ``(Kp, Ki[, Kd])`` with Ki >= 0, the sign rule of the embedded controller's check."""
    v = np.array(v, float)
    v[1] = abs(v[1])
    return v


class _Evaluator:
    """Scores of candidate gains on one plant, the intersample maps and the frequency grid made once."""

    def __init__(self, plant: DiscretePlant, spec: DesignSpec, maps: Intersample | None = None,
                 embeddable: bool = True):
        self.plant, self.spec = plant, spec
        self.embeddable = embeddable
        self.maps = maps or intersample(plant)
        self.w = np.logspace(math.log10(1e-3 * math.pi / plant.Ts), math.log10(math.pi / plant.Ts), 3000)
        self.d = np.zeros(spec.samples + 1)
        self.g1 = abs(plant(1.0 + 0j))
        self.p = math.exp(-1.0 / DEFAULT_FILTER_TIME_FACTOR)
        self.count = 0

    def design(self, v, kind: str) -> ControllerDesign:
        # The embedded controller takes Ki >= 0 (control.knee.config_checks): the search runs on |Ki|,
        # so that every candidate is one the C can run.
        if self.embeddable:
            v = _embeddable(v)
        if kind == "PID":
            return pid_design(v[0], v[1], v[2], self.p, self.plant.Ts)
        return pi_design(v[0], v[1], self.plant.Ts)

    def margins(self, d: ControllerDesign) -> dict[str, float]:
        gm, pm = fast_margins(np.polymul(d.num, self.plant.num), np.polymul(d.den, self.plant.den),
                              self.plant.Ts, self.w)
        return {"gain_margin_dB": gm, "phase_margin_deg": pm}

    def linear(self, d: ControllerDesign) -> float:
        self.count += 1
        if np.max(np.abs(closed_loop_poles(self.plant, d.num, d.den))) >= 1.0:
            return 10 * UNMET
        y, u, fine = ClosedLoop(self.plant, d.num, d.den, self.maps).run(self.spec.reference_rad, self.d)
        with np.errstate(divide="ignore", invalid="ignore"):  # a pole on z = 1 (Ki = 0): scored as unmet
            final = linear_final_value(self.plant, d.num, d.den, self.spec)
        return self._score(fine, final, self.margins(d))

    def _score(self, fine: np.ndarray, final: float, margins: dict) -> float:
        spec = self.spec
        if not (np.all(np.isfinite(fine)) and math.isfinite(final) and final != 0.0):
            return 10 * UNMET
        ratios = spec_ratios(_smooth_metrics(fine, final, spec, self.maps.tau.size), margins, spec)
        return spec_score(ratios)

    def nonlinear(self, d: ControllerDesign, run: NonlinearStep) -> float:
        if np.max(np.abs(closed_loop_poles(self.plant, d.num, d.den))) >= 1.0:
            return 10 * UNMET
        r = run(d)
        return self._score(r.y, float(r.sampled.y[-1]), self.margins(d))


@dataclass(frozen=True)
class _Smooth:
    overshoot_pct: float
    ts: float

    def settling_time(self, band: float) -> float:
        return self.ts


def _smooth_metrics(fine: np.ndarray, final: float, spec: DesignSpec, points: int) -> _Smooth:
    """Overshoot and a settling time interpolated between grid points, so that the score is continuous."""
    h = spec.sample_time_s / points
    sgn = math.copysign(1.0, final)
    ov = max(0.0, 100.0 * (float(np.max(sgn * fine)) - abs(final)) / abs(final))
    err = np.abs(fine / final - 1.0)
    band = spec.settling_band
    outside = np.nonzero(err >= band)[0]
    if outside.size == 0:
        ts = 0.0
    elif outside[-1] + 1 >= err.size:
        ts = spec.horizon_s * (1.0 + err[-1])
    else:
        k = outside[-1]
        frac = (err[k] - band) / max(err[k] - err[k + 1], 1e-12)
        ts = (k + min(frac, 1.0)) * h
    return _Smooth(ov, ts)


def linear_score(plant: DiscretePlant, design: ControllerDesign, spec: DesignSpec) -> float:
    """The search's score of ``design`` on the linear loop (grid margins, interpolated ts)."""
    return _Evaluator(plant, spec).linear(design)


def linear_scorer(plant: DiscretePlant, spec: DesignSpec) -> Callable[[ControllerDesign], float]:
    """:func:`linear_score` for many designs on one plant (the intersample maps and grids built once)."""
    return _Evaluator(plant, spec).linear


@dataclass(frozen=True)
class PatientSearch:
    """What the rule found for one subject.

    Attributes
    ----------
    pid, pi : ControllerDesign
        The best PID and the best PI (names ``patient PID``, ``patient PI``).
    pid_score, pi_score : float
        Their final search scores (nonlinear where searched again there, else linear).
    nonlinear_searched : tuple of str
        Kinds ("PID", "PI") that failed on the nonlinear leg and were searched again there.
    evaluations : int
        Linear and nonlinear runs of the search.
    """

    pid: ControllerDesign
    pi: ControllerDesign
    pid_score: float
    pi_score: float
    nonlinear_searched: tuple[str, ...]
    evaluations: int


def _minimize(cost, x0: np.ndarray, scale: np.ndarray, maxfev: int) -> tuple[float, np.ndarray, int]:
    simplex = np.vstack([x0] + [x0 + np.eye(x0.size)[i] * scale[i] for i in range(x0.size)])
    res = minimize(cost, x0, method="Nelder-Mead",
                   options={"initial_simplex": simplex, "maxfev": maxfev, "xatol": 1e-6, "fatol": 1e-5})
    return float(res.fun), np.asarray(res.x, float), int(res.nfev)


def patient_designs(plant: DiscretePlant, spec: DesignSpec, nonlinear: NonlinearStep | None = None,
                    start: ControllerDesign | None = None, maps: Intersample | None = None,
                    embeddable: bool = True) -> PatientSearch:
    """Apply the rule of the module docstring to one plant.

    Parameters
    ----------
    plant : DiscretePlant
        The subject's ZOH knee plant (with its continuous channel).
    spec : DesignSpec
    nonlinear : callable, optional
        The nonlinear leg's step run of a design (:data:`NonlinearStep`); without it
        the rule stops after the linear search.
    start : ControllerDesign, optional
        The PID to start from; the subject's root-locus PID when omitted.
    embeddable : bool
        Keep Ki >= 0, the gains the embedded controller accepts (default); False searches
        every sign, for designs the generated C refuses.
    """
    ev = _Evaluator(plant, spec, maps, embeddable)
    Ts = plant.Ts
    g1, ts = ev.g1, spec.settling_time_s
    # Gains in units of the plant's static gain: Kp G(1), Ki G(1) ts, Kd G(1) / ts.
    unit = np.array([1.0 / g1, 1.0 / (g1 * ts), ts / g1])
    start = start or rootlocus_pid(plant, desired_pole(spec), spec)
    rl = np.array([start.Kp, start.Ki, start.Kd]) / unit
    starts = [_embeddable(rl) if embeddable else rl, np.array([4.0, 4.0, 0.2]), np.array([0.1, 4.0, 0.04])]

    def pid_cost(x):
        return ev.linear(ev.design(x * unit, "PID"))

    best = None
    for x0 in starts:
        scale = 0.25 * np.maximum(np.abs(x0), 0.5)
        c, x, _ = _minimize(pid_cost, x0, scale, LINEAR_EVALUATIONS)
        if best is None or c < best[0]:
            best = (c, x)
    pid_score, pid_x = best
    unit_pi = unit[:2]

    def pi_cost(x):
        return ev.linear(ev.design(x * unit_pi, "PI"))

    x0 = pid_x[:2]
    pi_score, pi_x, _ = _minimize(pi_cost, x0, 0.25 * np.maximum(np.abs(x0), 0.5), LINEAR_EVALUATIONS)
    searched = []
    if nonlinear is not None:
        for kind in ("PID", "PI"):
            x, u = (pid_x, unit) if kind == "PID" else (pi_x, unit_pi)
            nl = ev.nonlinear(ev.design(x * u, kind), nonlinear)
            if nl < 1.0:
                if kind == "PID":
                    pid_score = nl
                else:
                    pi_score = nl
                continue
            searched.append(kind)

            def nl_cost(v, kind=kind, u=u):
                return ev.nonlinear(ev.design(v * u, kind), nonlinear)

            c, xn, _ = _minimize(nl_cost, x, 0.05 * np.maximum(np.abs(x), 0.5), NONLINEAR_EVALUATIONS)
            if c < nl:
                x = xn
            else:
                c = nl
            if kind == "PID":
                pid_x, pid_score = x, c
            else:
                pi_x, pi_score = x, c
    k = (_embeddable(pid_x) if embeddable else pid_x) * unit
    kpi = (_embeddable(pi_x) if embeddable else pi_x) * unit_pi
    band = f"{spec.settling_band:.0%}"
    how = (f"{RULE_NAME}: Nelder-Mead on max(OV/OV_spec, ts/ts_spec, GM_spec/GM, PM_spec/PM), OV and ts "
           f"({band} band) over the continuous knee angle ({ev.maps.tau.size} points per sample)")
    pid = pid_design(k[0], k[1], k[2], ev.p, Ts, name="patient PID",
                     placement=how + f", from the root-locus PID; score {pid_score:.3f}"
                     + ("; searched again on the nonlinear leg" if "PID" in searched else ""))
    pi = pi_design(kpi[0], kpi[1], Ts, name="patient PI",
                   placement=how + f", from the patient PID's Kp, Ki; score {pi_score:.3f}"
                   + ("; searched again on the nonlinear leg" if "PI" in searched else ""))
    log.info("patient search: PID score %.4f, PI score %.4f, %d evaluations", pid_score, pi_score, ev.count)
    return PatientSearch(pid, pi, float(pid_score), float(pi_score), tuple(searched), ev.count)


def dense_step_metrics(response: DenseResponse, final_value: float | None = None):
    """Sampled and continuous step metrics of one run ``(sampled, continuous)``."""
    s = response.sampled
    return (step_metrics(s.t, s.y, s.u, s.reference, final_value),
            continuous_metrics(response, final_value))
