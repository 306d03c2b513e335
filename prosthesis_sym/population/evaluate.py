"""Evaluate the knee controllers on one subject: linear and nonlinear loops, every design metric.

Runs inside the Dask workers; never imports SymPy. Per subject:

1. the Winter-scaled leg is linearized at the hanging equilibrium
   (:func:`~prosthesis_sym.simulate.leg.linear_model`) and the knee channel
   discretized by a ZOH at Ts (:func:`~prosthesis_sym.design.knee_plant`);
2. every controller of the :class:`SweepContext` (the nominal designs, made
   once for the paper's subject, and optionally the root-locus PID redesigned
   for this subject) is judged as in the design report: closed-loop poles,
   gain and phase margins, the step and the disturbance run on the linear
   discrete loop and on the nonlinear leg, sampled and held, with the metrics
   of :mod:`prosthesis_sym.design.metrics` and the verdict of
   :func:`~prosthesis_sym.design.meets_sampled_specs` (at the samples) and the full
   specification over the continuous knee angle (``K_*_meets_specs``);
3. a failure (an integrator that gives up, a singular model) becomes the
   row's ``error`` text; the other controllers are still evaluated.

The nonlinear loop runs, by default, as the controller's difference
equation and ``substeps`` steps of the generated ``leg_rk4_step`` per
sampling period in a compiled C loop (:func:`simulate_loops_dense`, many legs
per call); without a C compiler, as one CasADi call per run: the same steps
unrolled into one SX function of the state, the disturbance samples, the leg
parameters and the controller coefficients, repeated with ``mapaccum`` over
the horizon, built once per process (:func:`loop_function`). ``nonlinear="cvodes"`` instead steps CVODES over each sampling
period as :class:`~prosthesis_sym.simulate.leg.LegStepper` does (the design
report's integrator, about 20 times slower), with one integrator per process
whose leg parameters are an input.

The step metrics of the design issue compare the active knee loop; the
damper enters only the optional swing-phase check (:func:`swing_metrics`: one swing
phase with the semi-active controller of ``simulate.swing``).

The nominal subject comes from a :class:`~prosthesis_sym.parameters.ParameterSet`
(:func:`nominal_context`; the paper's set by default, a parameter file with
``prosthesis-sym sweep --params``): its leg is the subject the nominal
controllers are designed for, its knee mount is the one of the swing-phase
check, and its damper is the nominal damper the population's tolerance draws
around (:attr:`~prosthesis_sym.population.sampling.PopulationSpec.damper`).
Every subject's own leg is Winter-scaled from its height and body mass
(:meth:`~prosthesis_sym.population.sampling.Subject.leg`), never the file's.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validate
from ..design import (
    ControllerDesign,
    DesignSpec,
    assess_linear,
    assess_nonlinear,
    closed_loop_poles,
    desired_pole,
    disturbance_metrics,
    knee_plant,
    meets_sampled_specs,
    rootlocus_pid,
    search_pi,
    step_metrics,
)
from ..design.family import LegTolerance, device_tolerance, perturbed_family
from ..design.loop import DenseResponse, GainLoops, Loop, LoopMetrics, dense_metrics, intersample
from ..design.margins import loop_margins
from ..design.metrics import StepMetrics
from ..design.nonlinear import simulate_loop, simulate_loop_dense
from ..design.patient import PatientSearch, patient_designs
from ..design.patient_report import VerifiedDesign, check_family, choose, verify_design
from ..design.requirements import failing_requirements
from ..design.rootlocus import DiscretePlant
from ..errors import InputError
from ..parameters import PAPER_BODY_MASS, PAPER_HEIGHT, KneeMount, LegParams, ParameterSet, leg_preset, load_parameters
from ..runtime.functions import generated_dir
from ..simulate.knee_loop import (
    DEFAULT_SUBSTEPS,
    INPUT_INDEX,
    LEG_INPUT,
    LEG_STATE,
    OUTPUT_INDEX,
    CvodesStepper,
)
from ..simulate.leg import linear_model
from .sampling import PERTURBED_DAMPER, Subject

__all__ = [
    "SweepContext",
    "nominal_context",
    "check_nominal",
    "PER_SUBJECT_CONTROLLERS",
    "IDENTIFY_CONTROLLERS",
    "IdentifyOptions",
    "patient_columns",
    "controller_columns",
    "evaluate_subject",
    "evaluate_batch",
    "use_generated",
    "band_suffix",
    "NONLINEAR_METHODS",
    "swing_metrics",
    "warm_up",
]

log = logging.getLogger(__name__)

NONLINEAR_METHODS = ("rk4", "cvodes")
PER_SUBJECT_CONTROLLERS = {"pid_redesign": "root-locus PID redesigned per subject", "patient": "per-patient rule"}
"""Column prefix and name (in the summary and the figures) of the controllers ``redesign`` designs per subject."""
IDENTIFY_CONTROLLERS = {
    "true_leg": "per-patient rule on the true leg",
    "identified": "per-patient rule on the identified leg",
    "table_rule": "per-patient rule on the Winter-scaled leg",
}
"""Column prefix and name of the three designs of the end to end (``redesign`` with ``identify``,
:mod:`.identified`): on the subject's hidden true leg, on the leg its pendulum test identified with the identified
family, and today's rule (the Winter-scaled nominal leg with the table family); each verified on the true leg."""


@dataclass(frozen=True)
class IdentifyOptions:
    """The end to end's settings (:mod:`.identified`).

    Attributes
    ----------
    seed : int
        Seed of the hidden true legs and the records' noise (the population's seed: subject ``i`` of a seed is the
        same person whatever the number of subjects).
    noise : float [-]
        The pendulum record's noise, a fraction of the knee angle's range (``simulate pendulum --noise``).
    """

    seed: int = 1
    noise: float = 0.01

    def __post_init__(self) -> None:
        validate.integer("identify seed", self.seed, minimum=0)
        object.__setattr__(self, "noise", validate.in_range("--noise", self.noise, 0.0, 1.0))


@dataclass(frozen=True)
class SweepContext:
    """What every worker needs to evaluate a subject (small, pickled once per batch).

    Attributes
    ----------
    spec : DesignSpec
    controllers : tuple of (str, ControllerDesign)
        Column prefix and design of each nominal controller.
    redesign : bool
        Also design for each subject: the root-locus PID (prefix ``pid_redesign``) and the
        per-patient rule's controller (prefix ``patient``, :func:`patient_controller`).
    nonlinear : {"rk4", "cvodes"}
        Integrator of the nonlinear loop (see the module docstring).
    substeps : int
        RK4 steps per sampling period.
    margins : bool
        Compute gain and phase margins (python-control, about 30 ms per controller).
    swing : bool
        Add the swing phase with the semi-active damper controller (needs ``simulate.swing``).
    generated : str or None
        The client's ``generated/`` folder, used by workers that would not find one themselves.
    nominal_source : str
        How the nominal controllers were obtained (for the report).
    nominal_leg : LegParams
        The nominal subject's leg, the one the nominal controllers were designed for (for the report).
    knee : KneeMount
        The damper's mounting at the knee in the swing-phase check.
    parameters_source : str
        Where the nominal subject came from: ``"defaults"`` (the paper's set), a file, ``"<stdin>"``.
    tolerance : LegTolerance
        The perturbed family each subject's per-patient designs are checked on (with ``redesign``); a subject who
        wears a device gets the device's family of the same size and seed (:func:`_family_tolerance`).
    identify : IdentifyOptions, optional
        The end to end with a pendulum test (``sweep --redesign --identify``, :mod:`.identified`): each subject's
        row is then its hidden true leg's, and the per-patient controllers are the three of
        :data:`~.identified.IDENTIFY_CONTROLLERS` instead of :data:`PER_SUBJECT_CONTROLLERS`.
    """

    spec: DesignSpec
    controllers: tuple[tuple[str, ControllerDesign], ...]
    redesign: bool = False
    nonlinear: str = "rk4"
    substeps: int = DEFAULT_SUBSTEPS
    margins: bool = True
    swing: bool = False
    generated: str | None = None
    nominal_source: str = ""
    nominal_leg: LegParams = field(default_factory=leg_preset)
    knee: KneeMount = field(default_factory=KneeMount)
    parameters_source: str = "defaults"
    tolerance: LegTolerance = field(default_factory=LegTolerance)
    identify: IdentifyOptions | None = None

    def __post_init__(self) -> None:
        if self.identify is not None and not self.redesign:
            raise InputError("the end to end with a pendulum test designs per subject: it needs redesign (--redesign)")
        if self.nonlinear not in NONLINEAR_METHODS:
            raise ValueError(f"unknown nonlinear method {self.nonlinear!r}; choose {', '.join(NONLINEAR_METHODS)}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps must be a positive integer, got {self.substeps!r}")

    @property
    def per_subject_controllers(self) -> dict[str, str]:
        """Column prefix -> name of the controllers designed per subject (none without ``redesign``)."""
        if not self.redesign:
            return {}
        return dict(IDENTIFY_CONTROLLERS) if self.identify is not None else dict(PER_SUBJECT_CONTROLLERS)

    @property
    def controller_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.controllers) + tuple(self.per_subject_controllers)

    @property
    def controller_names(self) -> dict[str, str]:
        """Column prefix -> the controller's name in the summary and the figures (``pid`` -> "root-locus PID")."""
        names = {k: d.name for k, d in self.controllers}
        names.update(self.per_subject_controllers)
        return names


def check_nominal(parameters: ParameterSet, swing: bool = False) -> None:
    """Raise :class:`~prosthesis_sym.errors.InputError` if a sweep cannot take this nominal subject.

    The knee loop is the two-segment leg's (thigh and shank); ``swing`` needs
    Cheap: a command checks it before it starts a cluster.
    """
    if parameters.leg.segments != 2:
        raise InputError(
            f"the sweep's knee loop is the two-segment leg (thigh and shank); the nominal subject "
            f"({parameters.source}) has {parameters.leg.segments} segments"
        )


def nominal_context(
    spec: DesignSpec | None = None,
    redesign: bool = False,
    nonlinear: str = "rk4",
    substeps: int = DEFAULT_SUBSTEPS,
    margins: bool = True,
    swing: bool = False,
    parameters: ParameterSet | None = None,
) -> SweepContext:
    """The nominal controllers, designed once for the nominal subject (by default the paper's).

    As in ``scripts/design_pi.py``: the root-locus PID (``pid``), the design the
    paper report recommends because it meets the specifications, and the
    searched PI (``pi``), the best PI the search finds (on the paper's subject
    it narrowly misses them). The root-locus PI is not swept: no K > 0 PI
    satisfies the angle condition and its K < 0 substitute is unstable.

    Parameters
    ----------
    spec : DesignSpec, optional
        Specifications and sampling time (default: the paper's).
    redesign, nonlinear, substeps, margins :
        See :class:`SweepContext`.
    swing : bool
        Add one swing phase with the semi-active controller per subject
        (``simulate.swing.simulate_swing`` with its default integrator).
    parameters : ParameterSet, optional
        The nominal subject (:func:`~prosthesis_sym.parameters.load_parameters`;
        default: the paper's set): its leg, two segments, is the one the
        controllers are designed for, its knee mount the swing check's. Its
        damper is not used here: it is the population's
        (:attr:`~prosthesis_sym.population.sampling.PopulationSpec.damper`).

    Raises
    ------
    InputError
        A leg of other than two segments (the knee loop is the thigh and shank's),
        ``swing`` without the gait simulation, a nominal leg the designs refuse.
    """
    spec = spec or DesignSpec()
    parameters = parameters or load_parameters()
    check_nominal(parameters, swing)
    leg = parameters.leg
    plant = knee_plant(linear_model(leg), spec.sample_time_s)
    pid = rootlocus_pid(plant, desired_pole(spec), spec)
    pi = search_pi(plant, spec).design
    return SweepContext(
        spec,
        (("pid", pid), ("pi", pi)),
        redesign=redesign,
        nonlinear=nonlinear,
        substeps=substeps,
        margins=margins,
        swing=bool(swing),
        generated=str(generated_dir()),
        nominal_source=f"designed for the nominal subject, the {leg.name!r} leg",
        nominal_leg=leg,
        knee=parameters.knee,
        parameters_source=parameters.source,
    )


# --------------------------------------------------------------------------- worker-side caches


def use_generated(ctx: SweepContext) -> None:
    """Point a worker without its own ``generated/`` at the client's (a shared file system)."""
    if ctx.generated and "PROSTHESIS_SYM_GENERATED" not in os.environ:
        here = generated_dir()
        if not (here / "manifest.json").exists() and (Path(ctx.generated) / "manifest.json").exists():
            os.environ["PROSTHESIS_SYM_GENERATED"] = ctx.generated


def _nonlinear(p, design: ControllerDesign, ctx: SweepContext) -> tuple[LoopMetrics, StepMetrics | None]:
    """The nonlinear step and disturbed runs, and the step run's metrics over the continuous knee angle
    (None with CVODES, which steps from sample to sample)."""
    spec = ctx.spec
    if ctx.nonlinear == "cvodes":
        return assess_nonlinear(
            CvodesStepper(p, spec.sample_time_s),
            design.num,
            design.den,
            spec,
            np.zeros(LEG_STATE.size),
            np.zeros(LEG_INPUT.size),
            OUTPUT_INDEX,
            INPUT_INDEX,
        ), None
    dense = simulate_loop_dense(p, design, spec, 0.0, ctx.substeps)
    step = dense.sampled
    dist = simulate_loop(p, design, spec, spec.disturbance_Nm, ctx.substeps)
    return (
        LoopMetrics(
            step,
            dist,
            step_metrics(step.t, step.y, step.u, spec.reference_rad),
            disturbance_metrics(
                dist.t, dist.y, spec.reference_rad, spec.disturbance_Nm, spec.disturbance_time_s, spec.settling_band
            ),
        ),
        dense_metrics(dense),
    )


# --------------------------------------------------------------------------- metrics


def _margins(plant: DiscretePlant, design: ControllerDesign) -> dict[str, float]:
    """Gain margin [dB] and phase margin [deg] (:func:`prosthesis_sym.design.margins.loop_margins`)."""
    margins = loop_margins(plant, design)
    return {"gain_margin_dB": margins["gain_margin_dB"], "phase_margin_deg": margins["phase_margin_deg"]}


_STEP_FIELDS = (
    "overshoot_pct",
    "settling_time_2pct_s",
    "settling_time_5pct_s",
    "rise_time_s",
    "steady_state_error",
    "peak_torque_Nm",
    "final_value",
)


def _loop_columns(prefix: str, loop: LoopMetrics | None, spec: DesignSpec, stable: bool) -> dict:
    if loop is None:
        row = {f"{prefix}_{k}": math.nan for k in _STEP_FIELDS}
        row.update(
            {
                f"{prefix}_dist_peak_deviation_rad": math.nan,
                f"{prefix}_dist_recovery_time_s": math.nan,
                f"{prefix}_meets_sampled_specs": False,
            }
        )
        return row
    m = loop.step_metrics.as_dict()
    row = {f"{prefix}_{k}": float(m[k]) for k in _STEP_FIELDS}
    row[f"{prefix}_dist_peak_deviation_rad"] = loop.disturbance.peak_deviation_rad
    row[f"{prefix}_dist_recovery_time_s"] = loop.disturbance.recovery_time_s
    row[f"{prefix}_meets_sampled_specs"] = meets_sampled_specs(loop.step_metrics, spec, stable)
    return row


def band_suffix(settling_band: float) -> str:
    """The settling band's suffix in the table's column names: ``"2pct"`` for 0.02, else ``"5pct"``."""
    return "2pct" if settling_band == 0.02 else "5pct"


def _full_spec_columns(
    prefix: str, metrics: StepMetrics | None, margins: dict | None, spec: DesignSpec, stable: bool
) -> dict:
    """Continuous-trajectory OV and ts and the verdict of the full specification (OV, ts, both margins)."""
    band = band_suffix(spec.settling_band)
    if metrics is None:
        return {
            f"{prefix}_cont_overshoot_pct": math.nan,
            f"{prefix}_cont_settling_time_{band}_s": math.nan,
            f"{prefix}_meets_specs": False,
        }
    full = margins is not None and not failing_requirements(metrics, margins, spec, stable)
    return {
        f"{prefix}_cont_overshoot_pct": float(metrics.overshoot_pct),
        f"{prefix}_cont_settling_time_{band}_s": float(metrics.settling_time(spec.settling_band)),
        f"{prefix}_meets_specs": bool(full),
    }


def controller_columns(
    key: str, design: ControllerDesign, plant: DiscretePlant, p, ctx: SweepContext, maps=None
) -> dict:
    """``{key}_*`` columns of ``design`` judged on the leg of ``plant`` (its discrete knee channel) and ``p`` (its
    parameter vector): poles, margins, the linear loop (at the samples and by the exact read between them) and
    the nonlinear leg (at the samples and over its dense output), each with its verdict."""
    spec = ctx.spec
    poles = closed_loop_poles(plant, design.num, design.den)
    largest = float(np.max(np.abs(poles)))
    stable = largest < 1.0
    row: dict = {f"{key}_stable": stable, f"{key}_max_pole": largest}
    margins = None
    if ctx.margins:
        margins = _margins(plant, design)
        row.update({f"{key}_{k}": v for k, v in margins.items()})
    row.update(_loop_columns(f"{key}_lin", assess_linear(plant, design.num, design.den, spec), spec, stable))
    lin_c = Loop(plant, design, maps).metrics(spec)[1] if stable else None
    row.update(_full_spec_columns(f"{key}_lin", lin_c, margins, spec, stable))
    nl, nl_c = _nonlinear(p, design, ctx) if stable else (None, None)
    row.update(_loop_columns(f"{key}_nl", nl, spec, True))
    row.update(_full_spec_columns(f"{key}_nl", nl_c, margins, spec, stable))
    row[f"{key}_nl_diverged"] = bool(
        nl is not None and not (np.all(np.isfinite(nl.step.y)) and np.all(np.isfinite(nl.disturbed.y)))
    )
    return row


def _family_tolerance(subject, ctx: SweepContext) -> LegTolerance:
    """The subject's perturbed family: a device wearer's from the device's tolerances and the residual thigh's
    anthropometric ranges (:func:`~prosthesis_sym.design.family.device_tolerance`, as ``design --device``), with
    ``ctx.tolerance``'s size and seed; else ``ctx.tolerance``."""
    if subject.device is None:
        return ctx.tolerance
    return device_tolerance(subject.device, ctx.tolerance.legs, ctx.tolerance.seed)


def patient_controller(
    plant: DiscretePlant,
    p,
    ctx: SweepContext,
    start: ControllerDesign | None = None,
    maps=None,
    leg: LegParams | None = None,
    tolerance: LegTolerance | None = None,
) -> tuple[ControllerDesign, PatientSearch, VerifiedDesign]:
    """The per-patient rule (:func:`prosthesis_sym.design.patient.patient_designs`) on one subject.

    The nonlinear leg is the compiled RK4 loop (the continuous knee angle at
    Ts/substeps). With the subject's ``leg`` the rule also gets the leg's
    perturbed family (``ctx.tolerance``), and every patient design is verified
    there as ``prosthesis-sym design`` verifies it; the design kept is the one
    :func:`~prosthesis_sym.design.patient_report.choose` picks among the rule's
    designs (the nominal specification first, then the most perturbed legs,
    then the score).
    """
    spec = ctx.spec

    def run(design: ControllerDesign, disturbance: float) -> DenseResponse:
        return simulate_loop_dense(p, design, spec, disturbance, ctx.substeps)

    family = perturbed_family(leg, spec, tolerance or ctx.tolerance, ctx.substeps) if leg is not None else None
    loops = GainLoops(family.plants(spec.sample_time_s), spec) if family is not None else None
    search = patient_designs(
        plant, spec, lambda d: run(d, 0.0), start=start, maps=maps, perturbed=loops if loops is not None else ()
    )
    verified = [verify_design(plant, d, spec, run, maps) for d in search.designs]
    if family is not None and loops is not None:  # both or neither
        # A design failing on the nominal leg cannot be chosen while another meets it: its perturbed legs
        # would not change the choice, so only the contenders are checked there.
        contenders = [i for i, r in enumerate(verified) if r.meets_specs] or list(range(len(verified)))
        for i in contenders:
            verified[i] = dataclasses.replace(verified[i], family=check_family(loops, verified[i].design, spec, family))
        verified = [verified[i] for i in contenders]
    chosen = verified[choose(verified)]
    return chosen.design, search, chosen


# --------------------------------------------------------------------------- swing phase


@functools.cache
def _gait_reference():
    from ..simulate.swing import load_reference

    return load_reference()


SWING_CONTROLLER = "semi-active"
_SWING_FIELDS = (
    ("rms_error_deg", "rms_error_deg"),
    ("peak_error_deg", "peak_error_deg"),
    ("peak_voltage", "peak_voltage_V"),
    ("mean_voltage", "mean_voltage_V"),
    ("dissipated", "dissipated_J"),
    ("work", "work_J"),
    ("passive", "passive"),
    ("peak_torque", "peak_torque_Nm"),
)


def swing_metrics(subject: Subject, knee: KneeMount | None = None) -> dict:
    """One swing phase (toe-off to heel strike) with the semi-active damper controller.

    :func:`prosthesis_sym.simulate.swing.simulate_swing` with the subject's leg
    and tolerance-perturbed damper on the knee mount ``knee`` (default
    :class:`~prosthesis_sym.parameters.KneeMount`: a 1 cm moment arm), following
    Winter's normal-gait knee reference (the same for every subject: the
    table is not scaled with height); the controller's swing PI and inverse
    damper law are made from the subject's own parameters, as the gait module
    does. Columns ``swing_*``: tracking error, voltages, damper energy, the
    passivity check and the peak knee torque.
    """
    from ..simulate.swing import simulate_swing
    from ..simulate.swing import swing_metrics as gait_metrics

    params = ParameterSet(
        leg=subject.leg(), damper=subject.damper(), knee=knee or KneeMount(), source=f"subject {subject.index}"
    )
    m = gait_metrics(simulate_swing(params, SWING_CONTROLLER, 1, _gait_reference()))
    return {
        f"swing_{out}": (bool(getattr(m, attr)) if attr == "passive" else float(getattr(m, attr)))
        for attr, out in _SWING_FIELDS
    }


# --------------------------------------------------------------------------- subjects


def _slack_columns(verified: VerifiedDesign) -> dict[str, float]:
    """``{overshoot_pct, settling_time_s, gain_margin_dB, phase_margin_deg}`` slacks of a verified design."""
    slack = verified.slack or {}
    units = {"overshoot": "pct", "settling_time": "s", "gain_margin": "dB", "phase_margin": "deg"}
    return {f"{k}_{u}": float(slack.get(k, math.nan)) for k, u in units.items()}


def patient_columns(
    chosen: ControllerDesign, search: PatientSearch, verified: VerifiedDesign, prefix: str = "patient"
) -> dict:
    """The per-patient rule's own columns, ``{prefix}_*``: the chosen design, its global stage, its perturbed legs."""
    stage = search.stage(chosen.kind)
    row = {
        f"{prefix}_design": chosen.name,
        f"{prefix}_is_pid": chosen.kind == "PID",
        f"{prefix}_Kp": chosen.Kp,
        f"{prefix}_Ki": chosen.Ki,
        f"{prefix}_Kd": chosen.Kd if chosen.Kd is not None else math.nan,
        f"{prefix}_score": verified.score,
        f"{prefix}_meets_specs": verified.meets_specs,
        # How far inside each limit the chosen design is (the linear loop's exact read and the nonlinear
        # leg's dense output, the smaller of the two), in the limit's units.
        **{f"{prefix}_slack_{k}": v for k, v in _slack_columns(verified).items()},
        f"{prefix}_searched_on_nonlinear": chosen.name in search.nonlinear_searched,
        f"{prefix}_box_meets_specs": bool(stage.met) if stage is not None else None,
        f"{prefix}_global_statement": stage.statement() if stage is not None and not stage.met else None,
    }
    family = verified.family
    if family is not None:
        row.update(
            {
                f"{prefix}_perturbed_legs": len(family.labels),
                f"{prefix}_perturbed_meets": family.passes,
                f"{prefix}_perturbed_all": family.passes == len(family.labels),
                f"{prefix}_perturbed_failing": ";".join(f"{i}:{'+'.join(req)}" for i, req in family.failing) or None,
            }
        )
    return row


def evaluate_subject(subject: Subject, ctx: SweepContext) -> dict:
    """One row of the results table: the subject's sample columns, then every controller's metrics.

    Never raises for a subject: a failure is logged and kept in the ``error``
    column (``"<controller>: <Exception>: <message>"``, several joined by
    ``"; "``), the metrics it prevented stay NaN.
    """
    if ctx.identify is not None:
        raise ValueError("the end to end's rows are population.identified.evaluate_identified's, not these")
    row = subject.as_row()
    errors: list[str] = []
    spec = ctx.spec
    try:
        leg = subject.leg()
        p = np.asarray(leg.vector())
        plant = knee_plant(linear_model(leg), spec.sample_time_s)
    except Exception as exc:  # a subject the model cannot take: record, do not stop the sweep
        log.warning("subject %d: linearization failed: %s", subject.index, exc)
        row["error"] = f"linearize: {type(exc).__name__}: {exc}"
        return row
    controllers = list(ctx.controllers)
    maps = intersample(plant)
    if ctx.redesign:
        pid = None
        try:
            pid = rootlocus_pid(plant, desired_pole(spec), spec, name="redesigned root-locus PID")
            controllers.append(("pid_redesign", pid))
            row.update({"pid_redesign_Kp": pid.Kp, "pid_redesign_Ki": pid.Ki, "pid_redesign_Kd": pid.Kd})
        except Exception as exc:
            log.warning("subject %d: redesign failed: %s", subject.index, exc)
            errors.append(f"pid_redesign: {type(exc).__name__}: {exc}")
        try:
            chosen, search, verified = patient_controller(
                plant, p, ctx, start=pid, maps=maps, leg=leg, tolerance=_family_tolerance(subject, ctx)
            )
            controllers.append(("patient", chosen))
            row.update(patient_columns(chosen, search, verified))
        except Exception as exc:
            log.warning("subject %d: per-patient design failed: %s", subject.index, exc)
            errors.append(f"patient: {type(exc).__name__}: {exc}")
    for key, design in controllers:
        try:
            row.update(controller_columns(key, design, plant, p, ctx, maps))
        except Exception as exc:  # e.g. CVODES giving up (RuntimeError from CasADi)
            log.warning("subject %d, %s: %s", subject.index, key, exc)
            errors.append(f"{key}: {type(exc).__name__}: {exc}")
    if ctx.swing:
        try:
            row.update(swing_metrics(subject, ctx.knee))
        except Exception as exc:
            log.warning("subject %d, swing: %s", subject.index, exc)
            errors.append(f"swing: {type(exc).__name__}: {exc}")
    row["error"] = "; ".join(errors) if errors else None
    return row


def warm_up(ctx: SweepContext) -> None:
    """Load the generated functions and build the compiled loop in this process (e.g. on every worker).

    Evaluates one subject of the paper's build; a sweep does this implicitly on
    its first subject, a benchmark calls it to time only the steady state.
    """
    use_generated(ctx)
    h, m = PAPER_HEIGHT, PAPER_BODY_MASS
    evaluate_subject(Subject(-1, h, m, m / h**2, (1.0,) * len(PERTURBED_DAMPER)), ctx)


def evaluate_batch(subjects: list[Subject], ctx: SweepContext) -> list[dict]:
    """Rows of a batch of subjects, in the batch's order (the Dask task)."""
    use_generated(ctx)
    return [evaluate_subject(s, ctx) for s in subjects]
