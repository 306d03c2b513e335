"""The population that walks: ten strides of every subject on the loaded leg, one row each (runs in the workers).

Per subject (``prosthesis-sym sweep --walk``):

1. the walking subject: Winter's three segments with their inertias scaled to
   the subject's height and body mass, the body and ground of
   :func:`~prosthesis_sym.parameters.walking_parameters`
   (:func:`~prosthesis_sym.simulate.walk.walking_subject`), the subject's damper
   (the nominal damper with its tolerance factors,
   :meth:`~prosthesis_sym.population.sampling.Subject.damper`), the default
   knee mount and wearer (a hip of
   :data:`~prosthesis_sym.simulate.walk.HIP_STIFFNESS`), Winter's cadence;
   with ``--knee rotary`` (:attr:`WalkSweepContext.knee`) the rotary MR knee's
   preset walks in place of the damper, the same brake for every subject, its
   controller's settings the schedule's at the subject's stature and body-mass
   index (:func:`~prosthesis_sym.simulate.walk.schedule.rotary_walk_settings`),
   then fitted on the subject's own walk: a fitting session
   (:func:`~prosthesis_sym.design.walk_fitting.fit_walk_settings`, at most
   :attr:`WalkSweepContext.fitting_walks` settings tried, seeded by the
   subject's index)
   moves them until the walk meets every gait target, and the subject walks on
   the settings it kept (columns ``semi_active_scheduled_within_targets``, the
   schedule's own verdict, ``semi_active_fitting_walks``,
   ``semi_active_fitting_strides``, ``semi_active_settings_moved`` and
   ``semi_active_setting_<name>``);
2. :data:`WALK_STRIDES` strides from one heel strike with each controller of
   :data:`WALK_SWEEP_CONTROLLERS`: the phase-aware ``semi-active`` knee (the
   generated C ``psym_walk_step``, configured for the subject's weight and
   knee by :func:`~prosthesis_sym.simulate.walk.knee_controller_config`, or on
   the rotary knee by the fitted settings, safe voltage the default) and the passive baselines ``passive-0`` and
   ``passive-max``; the loop is :mod:`prosthesis_sym.simulate.walk.c_loop`, equal
   to the bit to :func:`~prosthesis_sym.simulate.walk.simulate_walk`;
3. the sensor fault at heel strike: the ``semi-active`` walk with the knee
   encoder reading NaN from the heel strike of stride
   :data:`~prosthesis_sym.simulate.walk.FIRST_STEADY_STRIDE` on (``fault_at =
   0`` %, on the limit cycle), walked to the heel strike after that stride
   (resumed from the walk without the fault at that heel strike, which is
   the same walk until then, :func:`~prosthesis_sym.simulate.walk.c_loop.walk_and_fault`).

What a row says, per controller key ``K`` (:data:`COLUMN_KEYS`: ``semi_active``,
``passive_0``, ``passive_max``):

- ``K_walks``: walks without buckling: the body did not fall (hip below
  :data:`~prosthesis_sym.simulate.walk.FALLEN` of its height at the first heel
  strike, or the simulation diverged), all :data:`WALK_STRIDES` strides were
  walked, and the stance knee stayed at most
  :data:`~prosthesis_sym.simulate.walk.SAFE_STANCE_KNEE` (25 deg) in every
  stride: ``K_max_stance_knee_deg`` is the largest knee flexion over the first
  :data:`~prosthesis_sym.simulate.walk.STANCE_WINDOW` % of every complete stride
  (the stance window of ``walk_metrics`` and ``stance_after``), the settling
  strides included (a knee that buckles in the second stride has buckled);
- ``K_within_targets``: walks (above) and meets every target of
  :data:`GAIT_TARGETS`, the gait targets that are a property of one walk
  (:func:`~prosthesis_sym.simulate.walk.walk_targets`, on the strides after
  :data:`~prosthesis_sym.simulate.walk.FIRST_STEADY_STRIDE`): the stance
  flexion peak (10 to 25 deg at 8 to 20 %), the swing flexion peak (55 to 70
  deg at 65 to 78 %), the knee within 5 deg of full extension at heel strike,
  the knee's RMS against Winter's mean (at most 8 deg), loading within 3 % of
  the cycle, both vertical ground reaction peaks in 0.9 to 1.3 body weights,
  its RMS against Winter's over stance (at most 0.2 body weights) and the
  stride-to-stride change (at most 1 deg RMS). ``K_target_<key>`` says which
  are met, for every key of :data:`~prosthesis_sym.simulate.walk.WALK_TARGETS`:
  passivity and the support's RMS too, which are reported and not part of
  ``K_within_targets`` (one is the damper's physics, the other what the
  simulated wearer had to add, neither the gait's shape). Targets that
  compare walks (0 V against the semi-active knee, a weak hip, other
  cadences) are not a subject's;
- ``fault_walks``: still walks after the fault at heel strike: the faulted
  walk did not fall, reached the heel strike after the faulted stride, and the
  knee stayed at most 25 deg in the stance after the fault
  (``fault_stance_knee_deg``,
  :func:`~prosthesis_sym.simulate.walk.stance_after`). A subject that fell
  before the fault's stride does not walk after it either;
- the metrics of :class:`~prosthesis_sym.simulate.walk.WalkMetrics`
  (``K_knee_rms_deg``, ``K_swing_peak_deg``, ...), and ``error`` when the
  subject could not be evaluated.

No SymPy.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

from ..design.walk_fitting import FITTING_WALKS, FittedSettings, fit_walk_settings
from ..parameters import KNEE_ACTUATORS, walking_subject, with_knee
from ..simulate.walk.c_loop import FaultBranch, simulate_walk_c, walk_and_fault
from ..simulate.walk.simulation import (
    CONTROLLER_NAMES,
    FIRST_STEADY_STRIDE,
    GAIT_TARGETS,
    SAFE_STANCE_KNEE,
    STANCE_WINDOW,
    WALK_TARGETS,
    WalkMetrics,
    WalkRun,
    default_safe_voltage,
    knee_controller_config,
    max_stance_knee,
    rotary_walk_config,
    stance_after,
    walk_metrics,
    walk_ok,
    walk_targets,
)
from .sampling import Subject

__all__ = [
    "WalkSweepContext",
    "WALK_STRIDES",
    "WALK_SWEEP_CONTROLLERS",
    "COLUMN_KEYS",
    "GAIT_TARGETS",
    "FAULT_AT",
    "walk_row",
    "evaluate_walk_batch",
    "walk_ok",
    "WALK_MAX_BATCH",
]

log = logging.getLogger(__name__)

WALK_STRIDES = 10
"""Strides per walk (ten strides of each subject)."""
WALK_SWEEP_CONTROLLERS = ("semi-active", "passive-0", "passive-max")
"""The controllers walked, by name of :data:`~prosthesis_sym.simulate.walk.WALK_CONTROLLERS`."""
COLUMN_KEYS = {name: name.replace("-", "_") for name in WALK_SWEEP_CONTROLLERS}
"""The column prefix of each controller (``semi_active_walks``, ...)."""
WALK_MAX_BATCH = 5
"""Largest batch of ``sweep --walk`` by default: about 4 s of work (0.7 s a subject on one core), so the last
batches leave no worker idle for long."""
FAULT_AT = 0.0
"""The fault's point in its stride [%]: at heel strike, the knee's first load after the fault."""
_METRICS = (
    "strides",
    "stride_time",
    "toe_off_pct",
    "stance_peak_deg",
    "stance_peak_pct",
    "swing_peak_deg",
    "swing_peak_pct",
    "heel_strike_knee_deg",
    "knee_rms_deg",
    "loading_pct",
    "vgrf_rms_bw",
    "stride_change_deg",
    "hip_torque_rms",
)


@dataclass(frozen=True)
class WalkSweepContext:
    """What every subject's walks share.

    Attributes
    ----------
    strides : int
        Strides per walk.
    fault_at : float [%]
        Where in stride ``fault_stride`` the sensor fault begins.
    fault_stride : int
        The faulted stride (counted from 0).
    precision : {"double", "float"}
        The phase-aware controller's arithmetic (double: as ``prosthesis-sym simulate walk``'s Python controller;
        float: as the device).
    knee : str
        The knee every subject walks on, a key of :data:`~prosthesis_sym.parameters.KNEE_ACTUATORS` (``--knee``):
        ``"paper"``, the subject's damper (the nominal damper with its tolerance factors), or a rotary MR knee
        preset, the same nominal brake for every subject (the damper's draws then do not walk).
    fitting_walks : int
        On a rotary knee, the settings each subject's fitting session tries at most
        (:func:`~prosthesis_sym.design.walk_fitting.fit_walk_settings`, ``--fitting-walks``): the semi-active
        knee walks on the settings the session kept, from the schedule's; 0: on the schedule's settings alone.
        The paper's damper has no settings to fit (its controller's defaults).
    """

    strides: int = WALK_STRIDES
    fault_at: float = FAULT_AT
    fault_stride: int = FIRST_STEADY_STRIDE
    precision: str = "double"
    knee: str = "paper"
    fitting_walks: int = FITTING_WALKS

    def __post_init__(self) -> None:
        if self.knee not in KNEE_ACTUATORS:
            raise ValueError(f"knee must be one of {', '.join(KNEE_ACTUATORS)}, got {self.knee!r}")
        if isinstance(self.fitting_walks, bool) or not isinstance(self.fitting_walks, int) or self.fitting_walks < 0:
            raise ValueError(f"fitting_walks must be an integer >= 0, got {self.fitting_walks!r}")

    @property
    def fits_settings(self) -> bool:
        """Each subject's settings are fitted (a rotary knee and a session of at least one walk)."""
        return self.knee != "paper" and self.fitting_walks > 0

    @property
    def controller_names(self) -> dict[str, str]:
        """Column key -> the name tables and figures use."""
        return {COLUMN_KEYS[n]: CONTROLLER_NAMES[n] for n in WALK_SWEEP_CONTROLLERS}

    def as_dict(self) -> dict:
        return {
            "strides": self.strides,
            "controllers": list(WALK_SWEEP_CONTROLLERS),
            "fault_at_pct": self.fault_at,
            "fault_stride": self.fault_stride,
            "precision": self.precision,
            "knee": self.knee,
            "fitting_walks": self.fitting_walks if self.fits_settings else 0,
            "stance_knee_limit_deg": SAFE_STANCE_KNEE,
            "stance_window_pct": STANCE_WINDOW,
            "gait_targets": list(GAIT_TARGETS),
            "reported_targets": list(WALK_TARGETS),
        }


def _columns(key: str, run: WalkRun, metrics: WalkMetrics, wanted: int) -> dict:
    stance = max_stance_knee(run)
    complete = run.complete_strides
    walks = walk_ok(run.fell, complete, wanted, stance)
    targets = walk_targets(metrics, key)
    row: dict[str, Any] = {
        f"{key}_walks": walks,
        f"{key}_fell": bool(run.fell),
        f"{key}_complete_strides": complete,
        f"{key}_max_stance_knee_deg": stance,
    }
    row[f"{key}_within_targets"] = walks and all(targets[t].met for t in GAIT_TARGETS)
    row.update({f"{key}_target_{t}": bool(targets[t].met) for t in WALK_TARGETS})
    values = metrics.as_dict()
    for name in _METRICS:
        value = values[name]
        row[f"{key}_{name}"] = math.nan if value is None else float(value)
    peaks = metrics.vgrf_peaks_bw
    row[f"{key}_vgrf_peak1_bw"], row[f"{key}_vgrf_peak2_bw"] = (float(v) for v in peaks)
    return row


def _fitting_columns(fitted: FittedSettings) -> dict[str, Any]:
    """The fitting session's columns: the schedule's verdict, the settings the session tried and the strides it
    walked beyond the sweep's own walk, whether it moved the settings, and the settings kept
    (``semi_active_setting_<name>``, the units of ``ROTARY_WALK_SETTINGS``)."""
    row: dict[str, Any] = {
        "semi_active_scheduled_within_targets": bool(fitted.start_met),
        "semi_active_fitting_walks": int(fitted.walks),
        "semi_active_fitting_strides": int(fitted.strides_walked),
        "semi_active_settings_moved": bool(fitted.moved),
    }
    row.update({f"semi_active_setting_{name}": float(value) for name, value in fitted.settings.items()})
    return row


def walk_row(subject: Subject, ctx: WalkSweepContext) -> dict:
    """One row of the results table (see the module docstring); never raises for a subject (``error``)."""
    # the sample's columns without the swing model's 2-segment leg, which is not the walking subject's
    row: dict[str, Any] = {k: v for k, v in subject.as_row().items() if not k.startswith("leg_")}
    try:
        params = with_knee(walking_subject(subject.height_m, subject.body_mass_kg, damper=subject.damper()), ctx.knee)
        branch = walk_and_fault(
            params,
            ctx.strides,
            fault_at=ctx.fault_at,
            fault_stride=ctx.fault_stride,
            config=knee_controller_config(params),
            precision=ctx.precision,
        )
        if ctx.fits_settings:
            fitted = fit_walk_settings(
                params, ctx.fitting_walks, subject.index, ctx.strides, start_walk=branch.walk, precision=ctx.precision
            )
            row.update(_fitting_columns(fitted))
            if fitted.moved:  # the session's walk, and the fault walked afresh on its settings
                config = rotary_walk_config(params, fitted.settings, default_safe_voltage(params))
                fault = simulate_walk_c(
                    params,
                    "semi-active",
                    ctx.fault_stride + 1,
                    config=config,
                    fault_at=ctx.fault_at,
                    fault_stride=ctx.fault_stride,
                    precision=ctx.precision,
                )
                branch = FaultBranch(fitted.walk, fault, resumed=False)
        runs = {"semi-active": branch.walk}
        for name in WALK_SWEEP_CONTROLLERS[1:]:
            runs[name] = simulate_walk_c(params, name, ctx.strides)
        for name, run in runs.items():
            row.update(_columns(COLUMN_KEYS[name], run, walk_metrics(run), ctx.strides))
        reached = branch.fault.fault_time is not None
        peak, fell = stance_after(branch.fault) if reached else (math.nan, True)
        row["fault_reached"] = reached
        row["fault_fell"] = bool(fell)
        row["fault_stance_knee_deg"] = peak
        row["fault_walks"] = reached and walk_ok(fell, branch.fault.complete_strides, ctx.fault_stride + 1, peak)
        row["error"] = None
    except Exception as exc:  # a subject the model cannot walk: record it, do not stop the sweep
        log.warning("subject %d: walk failed: %s", subject.index, exc)
        row["error"] = f"walk: {type(exc).__name__}: {exc}"
    return row


def evaluate_walk_batch(subjects: list[Subject], ctx: WalkSweepContext) -> list[dict]:
    """Rows of a batch of subjects, in the batch's order (the Dask task)."""
    return [walk_row(s, ctx) for s in subjects]
