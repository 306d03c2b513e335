"""One patient's knee controller: every design verified against the full specification, one chosen.

:func:`design_patient` designs the paper's root-locus PI and PID and the
searched PI (:func:`~.report.build_report`) and the per-patient designs of
:mod:`.patient`, then verifies each one

* on the linear loop, sampled and held: metrics at the samples and over the
  continuous knee angle (:mod:`.intersample`);
* on the nonlinear leg, when a nonlinear run is given: the same two sets of
  metrics, the trajectory between samples from the integrator's dense output;
* by python-control's gain and phase margins (:func:`~.margins.loop_margins`).

A design meets the specification when the continuous-trajectory OV and ts and
both margins hold (:mod:`.requirements`), on the nonlinear leg when it was
simulated. ``chosen`` is, among the designs the embedded controller accepts
(:func:`embeddable`: Ki >= 0 and finite gains; the per-patient designs always are), the one with the
lowest score (the worst requirement ratio) there: the one with the most
slack, which meets the specification whenever any of them does; otherwise
the best compromise, with its failing requirements named.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..control.knee import law_accepted
from ..errors import InputError
from ..files import write_atomic
from ..linear import LinearModel
from .intersample import DenseResponse, Intersample, continuous_metrics, intersample, linear_final_value
from .margins import loop_margins
from .metrics import StepMetrics, disturbance_metrics, step_metrics
from .patient import PatientSearch, patient_designs
from .pi import ControllerDesign
from .report import DesignReport, _metrics_json, _round, build_report, margin_text
from .requirements import failing_requirements, spec_ratios, spec_score
from .rootlocus import DiscretePlant, closed_loop_poles
from .specs import DesignSpec
from .verify import LoopMetrics, assess_linear

__all__ = ["NonlinearRun", "VerifiedDesign", "PatientReport", "verify_design", "design_patient", "embeddable"]

NonlinearRun = Callable[[ControllerDesign, float], DenseResponse]
"""The nonlinear leg's closed loop of a design with a step disturbance [N m] (0: the step run)."""


@dataclass(frozen=True)
class VerifiedDesign:
    """A design with every check of the module docstring.

    Attributes
    ----------
    design : ControllerDesign
    poles : ndarray
        Closed-loop poles of the linear loop, largest modulus first.
    stable : bool
    linear : LoopMetrics
        Step and disturbed runs on the linear loop, metrics at the samples.
    linear_continuous : StepMetrics
        The linear step run's metrics over the continuous knee angle.
    nonlinear : LoopMetrics or None
    nonlinear_continuous : StepMetrics or None
    margins : dict
        :func:`~.margins.loop_margins`.
    failing_linear, failing_nonlinear : tuple of str
        Unmet requirements (continuous OV and ts, margins); empty when met.
    score : float
        Worst requirement ratio where the verdict is taken (nonlinear leg if simulated).
    """

    design: ControllerDesign
    poles: np.ndarray
    stable: bool
    linear: LoopMetrics
    linear_continuous: StepMetrics
    nonlinear: LoopMetrics | None
    nonlinear_continuous: StepMetrics | None
    margins: dict[str, float]
    failing_linear: tuple[str, ...]
    failing_nonlinear: tuple[str, ...] | None
    score: float

    @property
    def meets_specs_linear(self) -> bool:
        return not self.failing_linear

    @property
    def meets_specs_nonlinear(self) -> bool | None:
        return None if self.failing_nonlinear is None else not self.failing_nonlinear

    @property
    def meets_specs(self) -> bool:
        """The verdict: on the nonlinear leg when simulated, else on the linear loop."""
        return self.meets_specs_linear if self.failing_nonlinear is None else not self.failing_nonlinear

    @property
    def failing(self) -> tuple[str, ...]:
        return self.failing_linear if self.failing_nonlinear is None else self.failing_nonlinear

    @property
    def verdict(self) -> str:
        largest = float(np.max(np.abs(self.poles)))
        parts = [f"{'stable' if self.stable else 'UNSTABLE'} (largest |pole| {largest:.4f})",
                 f"margins GM {margin_text(self.margins['gain_margin_dB'], ' dB', 'phase')}, "
                 f"PM {margin_text(self.margins['phase_margin_deg'], ' deg', 'gain')}"]
        for where, sampled, cont, failing in (
                ("linear loop", self.linear.step_metrics, self.linear_continuous, self.failing_linear),
                ("nonlinear leg", self.nonlinear.step_metrics if self.nonlinear else None,
                 self.nonlinear_continuous, self.failing_nonlinear)):
            if cont is None or failing is None:
                continue
            parts.append(f"{where}: OV {_num(cont.overshoot_pct)} % continuous ({_num(sampled.overshoot_pct)} % "
                         f"at the samples), ts {_num(cont.settling_time_2pct_s)} s / {_num(cont.settling_time_5pct_s)} s "
                         f"(2 % / 5 % band, continuous): "
                         + ("meets the specification" if not failing else "FAILS: " + "; ".join(failing)))
        return "; ".join(parts)


def _num(v: float, digits: int = 4) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}g}"


def _loop_metrics(step: DenseResponse, dist: DenseResponse, spec: DesignSpec,
                  final: float | None) -> tuple[LoopMetrics, StepMetrics]:
    s, d = step.sampled, dist.sampled
    sampled = step_metrics(s.t, s.y, s.u, spec.reference_rad, final)
    loop = LoopMetrics(s, d, sampled, disturbance_metrics(d.t, d.y, spec.reference_rad, spec.disturbance_Nm,
                                                          spec.disturbance_time_s, spec.settling_band))
    return loop, continuous_metrics(step, final)


def verify_design(plant: DiscretePlant, design: ControllerDesign, spec: DesignSpec,
                  nonlinear: NonlinearRun | None = None, maps: Intersample | None = None) -> VerifiedDesign:
    """Every check of the module docstring for one design."""
    from .intersample import simulate_linear_dense

    maps = maps or intersample(plant)
    poles = closed_loop_poles(plant, design.num, design.den)
    stable = bool(np.max(np.abs(poles)) < 1.0)
    linear = assess_linear(plant, design.num, design.den, spec)
    final = linear_final_value(plant, design.num, design.den, spec)
    lin_c = continuous_metrics(simulate_linear_dense(plant, design.num, design.den, spec, 0.0, maps), final)
    margins = loop_margins(plant, design)
    failing_lin = tuple(failing_requirements(lin_c, margins, spec, stable, "continuous, linear loop"))
    nl = nl_c = failing_nl = None
    where = lin_c
    if nonlinear is not None and stable:
        nl, nl_c = _loop_metrics(nonlinear(design, 0.0), nonlinear(design, spec.disturbance_Nm), spec, None)
        failing_nl = tuple(failing_requirements(nl_c, margins, spec, True, "continuous, nonlinear leg"))
        where = nl_c
    elif nonlinear is not None:
        failing_nl = tuple(failing_requirements(nl_c, margins, spec, False, "nonlinear leg"))
    score = spec_score(spec_ratios(where, margins, spec, stable))
    return VerifiedDesign(design, poles, stable, linear, lin_c, nl, nl_c, margins, failing_lin, failing_nl, score)


@dataclass(frozen=True)
class PatientReport:
    """The designs of one patient, verified, and the recommendation.

    Attributes
    ----------
    spec : DesignSpec
    subject : dict
        ``height_m`` [m] and ``body_mass_kg`` [kg] (None when the leg came from a parameter file).
    plant : DiscretePlant
    base : DesignReport
        The paper's root-locus designs and the searched PI (linear report).
    search : PatientSearch
    designs : tuple of VerifiedDesign
        Root-locus PI, searched PI, root-locus PID, patient PID, patient PI.
    chosen : int
        Index of the recommended design.
    """

    spec: DesignSpec
    subject: dict[str, float | None]
    plant: DiscretePlant
    base: DesignReport
    search: PatientSearch
    designs: tuple[VerifiedDesign, ...]
    chosen: int

    @property
    def chosen_design(self) -> VerifiedDesign:
        return self.designs[self.chosen]

    @property
    def meets_specs(self) -> bool:
        return self.chosen_design.meets_specs

    # ------------------------------------------------------------------ JSON
    def to_json_dict(self) -> dict[str, Any]:
        c = self.chosen_design
        return {
            "subject": dict(self.subject),
            "specs": self.spec.as_dict(),
            "rule": self.search.pid.placement.split(":")[0],
            "chosen": c.design.name,
            "meets_specs": c.meets_specs,
            "failing": list(c.failing),
            "plant": {"num": list(map(float, self.plant.num)), "den": list(map(float, self.plant.den)),
                      "Ts": self.plant.Ts, "input": self.plant.input_name, "output": self.plant.output_name},
            "designs": [_design_json(r) for r in self.designs],
        }

    def write_json(self, path: str | Path) -> Path:
        return write_atomic(Path(path), json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n")

    def json_text(self) -> str:
        return json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n"

    # ------------------------------------------------------------------ text
    def format_text(self) -> str:
        s = self.spec
        who = (f"{self.subject['height_m']:g} m, {self.subject['body_mass_kg']:g} kg"
               if self.subject.get("height_m") is not None else "from the parameter file")
        lines = [f"Knee controller for one patient ({who}): OV < {s.overshoot_pct:g} %, ts < {s.settling_time_s:g} s "
                 f"({s.settling_band * 100:g} % band) over the continuous knee angle, GM >= {s.gain_margin_dB:g} dB, "
                 f"PM >= {s.phase_margin_deg:g} deg, Ts = {s.sample_time_s:g} s"]
        for i, r in enumerate(self.designs):
            d = r.design
            gains = f"Kp {d.Kp:.6g}, Ki {d.Ki:.6g}" + (f", Kd {d.Kd:.6g}" if d.Kd is not None else "")
            mark = "  <- chosen" if i == self.chosen else ""
            lines += ["", f"== {d.name} ({d.kind}): {gains}{mark}", f"  placement: {d.placement}",
                      f"  verdict: {r.verdict}"]
        c = self.chosen_design
        lines += ["", f"chosen: {c.design.name} (score {c.score:.3f}): "
                      + ("meets the specification" if c.meets_specs else
                         "NO design meets the specification; best compromise, failing: " + "; ".join(c.failing))]
        return "\n".join(lines)

    # ------------------------------------------------------------------ figures
    def write_figures(self, folder: str | Path, fmt: str = "png") -> list[Path]:
        """rootlocus (every design's locus), step (continuous and sampled), bode and nyquist, in ``fmt``."""
        from . import _figures

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        return _figures.write_patient(self, folder, fmt)


def _metrics_cont_json(m: StepMetrics | None) -> dict[str, Any] | None:
    if m is None:
        return None
    return {"overshoot_pct": _round(m.overshoot_pct), "settling_time_2pct_s": _round(m.settling_time_2pct_s),
            "settling_time_5pct_s": _round(m.settling_time_5pct_s), "rise_time_s": _round(m.rise_time_s),
            "final_value": _round(m.final_value, 9)}


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _design_json(r: VerifiedDesign) -> dict[str, Any]:
    d = r.design
    out = {
        "name": d.name, "kind": d.kind, "Kp": d.Kp, "Ki": d.Ki, "Kd": d.Kd, "filter_pole": d.filter_pole,
        "num": list(d.num), "den": list(d.den), "Ts": d.Ts, "placement": d.placement,
        "closed_loop_poles": [[float(q.real), float(q.imag)] for q in r.poles], "stable": r.stable,
        "metrics": _metrics_json(r.linear), "metrics_continuous": _metrics_cont_json(r.linear_continuous),
        "margins": {"gain_margin_dB": _finite(r.margins["gain_margin_dB"]),
                    "phase_margin_deg": _finite(r.margins["phase_margin_deg"]),
                    "phase_crossover_rad_s": _finite(r.margins["phase_crossover_rad_s"]),
                    "gain_crossover_rad_s": _finite(r.margins["gain_crossover_rad_s"])},
        "meets_specs_linear": r.meets_specs_linear,
        "meets_specs": r.meets_specs, "failing": list(r.failing), "score": _finite(r.score),
        "verdict": r.verdict,
    }
    if r.failing_nonlinear is not None:
        out["nonlinear"] = {"metrics": _metrics_json(r.nonlinear) if r.nonlinear else None,
                            "metrics_continuous": _metrics_cont_json(r.nonlinear_continuous),
                            "meets_specs": r.meets_specs_nonlinear}
    return out


def embeddable(design: ControllerDesign) -> bool:
    """Whether the embedded knee controller accepts the design's gains (``control.knee.law_accepted``)."""
    try:
        return law_accepted(design.law)
    except InputError:  # a law that cannot even be built (non-finite gains)
        return False


def design_patient(model: LinearModel, spec: DesignSpec, nonlinear: NonlinearRun | None = None,
                   subject: dict[str, float | None] | None = None) -> PatientReport:
    """Design, verify and choose the knee controller of one patient.

    Parameters
    ----------
    model : LinearModel
        The patient's leg linearized at the hanging equilibrium (tau2 among the inputs).
    spec : DesignSpec
    nonlinear : NonlinearRun, optional
        The nonlinear leg's closed loop with the continuous trajectory (e.g.
        ``population.evaluate.simulate_loop_dense`` or :func:`~.intersample.simulate_nonlinear_dense`
        on a dense stepper); without it the verdict is the linear loop's.
    subject : dict, optional
        ``height_m``, ``body_mass_kg`` for the report.
    """
    base = build_report(model, spec, None, model_source="linear model")
    plant = base.plant
    maps = intersample(plant)
    step = (lambda d: nonlinear(d, 0.0)) if nonlinear is not None else None
    search = patient_designs(plant, spec, step, start=base.designs[2].design, maps=maps)
    candidates = [r.design for r in base.designs] + [search.pid, search.pi]
    verified = tuple(verify_design(plant, d, spec, nonlinear, maps) for d in candidates)
    runnable = [i for i, r in enumerate(verified) if embeddable(r.design)]
    chosen = min(runnable, key=lambda i: (verified[i].score, i))
    subject = subject or {"height_m": None, "body_mass_kg": None}
    return PatientReport(spec, subject, plant, base, search, verified, chosen)
