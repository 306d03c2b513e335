"""The honest end to end (``sweep --redesign --identify``): a hidden true leg, its pendulum test, the fit, three designs.

Each subject wears a prosthesis (the sweep's device, ``--device``; without one the ``typical`` preset,
:func:`~prosthesis_sym.parameters.device_preset`: a pendulum test is a test of a fitted prosthesis). Per subject:

1. **the true leg**, hidden from every design: the device on the subject's residual thigh
   (:func:`~prosthesis_sym.parameters.device_leg`), perturbed once within the uncertainty a prosthetist faces, the
   residual thigh's anthropometric ranges and the device's tolerances
   (:func:`~prosthesis_sym.design.family.device_tolerance`, one leg drawn from the subject's own seed,
   :func:`true_leg_seed`); the true damper is the subject's damper (the nominal damper within its tolerance, as in
   every sweep);
2. **its pendulum test**: ``simulate pendulum``'s default record (the socket held horizontal, the shank released
   at 0, 1 and 2 V, 3 s each at 100 Hz) simulated from the true leg and damper, with
   :attr:`~.evaluate.IdentifyOptions.noise` of the range as noise (its seed the subject's);
3. **the fit**: :func:`~prosthesis_sym.identify.pendulum.fit_pendulum` from the nominal device leg and damper (what
   the prosthetist knows before the test), its result read back as ``identify --out`` writes it
   (:func:`~prosthesis_sym.identify.output.parameter_toml`, :func:`~prosthesis_sym.identify.fitfile.
   identified_from_mapping`): the sweep designs from exactly what a user's ``design --identified`` would read;
4. **three designs**, each the per-patient rule of ``design`` (:func:`~.evaluate.patient_controller`: its global
   search, its robust polish and its choice among the rule's designs):

   - ``true_leg``: on the true leg itself, with no family (nothing is unknown): the best any estimate can do.
     For some subjects no design in the rule's box meets the specification at all
     (``true_leg_box_has_design`` false): those are reported as such, and never count as met;
   - ``identified``: on the identified leg (:func:`~prosthesis_sym.identify.fitfile.with_identified`) with the
     identified family (:func:`~prosthesis_sym.design.family.identified_tolerance`: the estimates within their
     95 % ellipsoid, the shank's other values within the device's tolerances, the residual thigh within its
     anthropometric ranges), as ``design --identified`` designs;
   - ``table_rule``: today's rule, on the Winter-scaled nominal leg (point masses, the paper's friction,
     :func:`~prosthesis_sym.parameters.scaled_leg`) with the table family
     (:class:`~prosthesis_sym.design.family.LegTolerance`);

5. every design, and the nominal controllers, **verified on the true leg** (:func:`~.evaluate.controller_columns`:
   the linear loop by the exact read between samples, the nonlinear leg over its dense output, the margins).

A subject's true leg *meets* with a design when both the linear loop and the nonlinear leg meet the full
specification (``K_lin_meets_specs`` and ``K_nl_meets_specs``; ``K_meets_specs`` is the verdict on the leg the
design was made for). A fit that fails (``ResultError``: IPOPT did not converge, an estimate outside the plausible
ranges) leaves the identified design undone: the subject's ``error`` says so, and it counts as not met.

Columns besides the sweep's: ``true_*`` (the true leg's ``m``, ``r``, ``I``, ``beta`` of both segments and its
factors), ``fit_*`` (converged, identified and poorly identifiable names, residual RMS [rad], IPOPT iterations,
CPU seconds), per identified leg parameter ``fit_<name>_error`` (estimate over truth minus 1) and
``fit_<name>_covered`` (the truth inside its 95 % interval; the truth of the shank's ``r2`` and ``I2`` is the
true leg's, against a fit that assumes the nominal shank mass), and per design ``K_box_has_design``.
"""

from __future__ import annotations

import logging
import math
import time
import tomllib

import numpy as np

from ..design import desired_pole, knee_plant, rootlocus_pid
from ..design.family import LegTolerance, device_tolerance, identified_ellipsoid, identified_tolerance, perturbed_legs
from ..design.loop import intersample
from ..errors import ResultError
from ..identify import records
from ..identify.fitfile import identified_from_mapping, with_identified
from ..identify.output import parameter_toml
from ..identify.pendulum import fit_pendulum
from ..identify.records import Record, with_noise
from ..parameters import DeviceParams, LegParams, ParameterSet, device_leg, device_preset, scaled_leg
from ..simulate.leg import linear_model
from ..simulate.pendulum import DEFAULT_VOLTAGES, pendulum_runs
from .evaluate import (
    IDENTIFY_CONTROLLERS,
    SweepContext,
    controller_columns,
    patient_columns,
    patient_controller,
    use_generated,
)
from .sampling import Subject

__all__ = [
    "TRUE_LEG_STREAM",
    "NOISE_STREAM",
    "subject_device",
    "true_leg_seed",
    "true_leg",
    "pendulum_record",
    "identify_subject",
    "evaluate_identified",
    "evaluate_identified_batch",
]

log = logging.getLogger(__name__)

TRUE_LEG_STREAM = 1
NOISE_STREAM = 2
"""The subject's seeds (:func:`true_leg_seed`) are ``SeedSequence([seed, subject, stream])``: one stream for the
true leg's draw, one for the record's noise, neither the population's own draws."""


def subject_device(subject: Subject) -> DeviceParams:
    """The prosthesis the subject wears in the end to end: the sweep's device, else the ``typical`` preset."""
    return subject.device if subject.device is not None else device_preset()


def true_leg_seed(seed: int, subject: int, stream: int) -> int:
    """A seed [0, 2**32) of subject ``subject`` of the sweep seed ``seed`` for one ``stream`` (deterministic)."""
    return int(np.random.SeedSequence([seed, subject, stream]).generate_state(1)[0])


def true_leg(subject: Subject, seed: int) -> tuple[LegParams, str]:
    """The subject's hidden true leg and how it was drawn: the nominal device leg, perturbed once by the residual
    thigh's ranges and the device's tolerances (module docstring, step 1)."""
    device = subject_device(subject)
    nominal = device_leg(subject.height_m, subject.body_mass_kg, device)
    drawn = perturbed_legs(nominal, device_tolerance(device, 1, true_leg_seed(seed, subject.index, TRUE_LEG_STREAM)))[0]
    return drawn.leg, drawn.describe()


def pendulum_record(truth: ParameterSet, noise: float, seed: int) -> Record:
    """``simulate pendulum``'s default record of the device ``truth``, with ``noise`` [-] of the range (seed)."""
    return with_noise(records.pendulum_record(pendulum_runs(truth, DEFAULT_VOLTAGES)), noise, seed, ["knee_angle_rad"])


def identify_subject(prior: ParameterSet, record: Record, label: str):
    """Fit the pendulum record from ``prior``; returns ``(IdentifiedFile, PendulumFit, cpu seconds)`` (the fit read
    back as ``identify --out`` writes it). Raises ResultError for a fit that fails."""
    started = time.process_time()
    fit = fit_pendulum(record, prior)
    cpu = time.process_time() - started
    identified = identified_from_mapping(tomllib.loads(parameter_toml(fit, label)), label)
    return identified, fit, cpu


def _leg_columns(prefix: str, leg: LegParams) -> dict[str, float]:
    return {f"{prefix}_{k}": float(v) for k, v in leg.as_dict().items() if k[0] in "mrIb"}


def _fit_columns(identified, fit, cpu: float, truth: LegParams) -> dict:
    row: dict = {
        "fit_converged": True,
        "fit_parameters": " ".join(identified.names),
        "fit_poorly_identifiable": " ".join(identified.poorly_identifiable) or None,
        "fit_residual_rms_rad": float(fit.statistics.residual_rms),
        "fit_iterations": int(fit.iterations),
        "fit_convergence": fit.convergence,
        "fit_cpu_s": float(cpu),
    }
    true_values = truth.as_dict()
    for e in fit.statistics.estimates:
        if e.name in true_values:
            t = float(true_values[e.name])
            row[f"fit_{e.name}_error"] = float(e.value / t - 1.0) if t != 0 else math.nan
            row[f"fit_{e.name}_covered"] = bool(e.low <= t <= e.high)
    return row


def _design(key: str, estimate: LegParams, tolerance: LegTolerance | None, ctx: SweepContext, row: dict):
    """The per-patient rule on the leg ``estimate`` with the family ``tolerance`` (None: none); its columns go into
    ``row``; returns the chosen design."""
    spec = ctx.spec
    plant = knee_plant(linear_model(estimate), spec.sample_time_s)
    start = rootlocus_pid(plant, desired_pole(spec), spec, name="redesigned root-locus PID")
    chosen, search, verified = patient_controller(
        plant,
        np.asarray(estimate.vector()),
        ctx,
        start=start,
        maps=intersample(plant),
        leg=estimate if tolerance is not None else None,
        tolerance=tolerance,
    )
    row.update(patient_columns(chosen, search, verified, prefix=key))
    row[f"{key}_box_has_design"] = any(stage.met for stage in search.stages)
    return chosen


def evaluate_identified(subject: Subject, ctx: SweepContext) -> dict:
    """One row of the end to end (module docstring): never raises for a subject; failures go into ``error``."""
    assert ctx.identify is not None, "the end to end needs ctx.identify"
    options = ctx.identify
    spec = ctx.spec
    row = subject.as_row()
    errors: list[str] = []
    device = subject_device(subject)
    try:
        truth, drawn = true_leg(subject, options.seed)
        true_params = ParameterSet(
            truth, subject.damper(), ctx.knee, source=f"subject {subject.index}, true", device=device
        )
        p = np.asarray(truth.vector())
        plant = knee_plant(linear_model(truth), spec.sample_time_s)
        maps = intersample(plant)
    except Exception as exc:  # a true leg the model cannot take: record, do not stop the sweep
        log.warning("subject %d: true leg failed: %s", subject.index, exc)
        row["error"] = f"true leg: {type(exc).__name__}: {exc}"
        return row
    row.update(_leg_columns("true", truth))
    row["true_draw"] = drawn
    designs = list(ctx.controllers)
    estimates: list[tuple[str, LegParams | None, LegTolerance | None]] = [("true_leg", truth, None)]
    label = f"subject {subject.index}'s pendulum test"
    prior = ParameterSet(
        device_leg(subject.height_m, subject.body_mass_kg, device),
        subject.nominal_damper,
        ctx.knee,
        source=f"subject {subject.index}, nominal device",
        device=device,
    )
    try:
        record = pendulum_record(true_params, options.noise, true_leg_seed(options.seed, subject.index, NOISE_STREAM))
        identified, fit, cpu = identify_subject(prior, record, label)
        row.update(_fit_columns(identified, fit, cpu, truth))
        leg = with_identified(prior, identified).leg
        family = identified_tolerance(identified_ellipsoid(identified), device, ctx.tolerance.legs, ctx.tolerance.seed)
        estimates.append(("identified", leg, family))
    except ResultError as exc:
        row["fit_converged"] = False
        errors.append(f"identify: {exc}")
        estimates.append(("identified", None, None))
    except Exception as exc:
        row["fit_converged"] = False
        log.warning("subject %d: identification failed: %s", subject.index, exc)
        errors.append(f"identify: {type(exc).__name__}: {exc}")
        estimates.append(("identified", None, None))
    table = scaled_leg(subject.height_m, subject.body_mass_kg, segments=2, name=f"subject {subject.index}, Winter")
    estimates.append(("table_rule", table, ctx.tolerance))
    for key, estimate, tolerance in estimates:
        if estimate is None:
            continue
        try:
            designs.append((key, _design(key, estimate, tolerance, ctx, row)))
        except Exception as exc:
            log.warning("subject %d: %s design failed: %s", subject.index, key, exc)
            errors.append(f"{key}: {type(exc).__name__}: {exc}")
    for key, design in designs:
        try:
            row.update(controller_columns(key, design, plant, p, ctx, maps))
        except Exception as exc:
            log.warning("subject %d, %s: %s", subject.index, key, exc)
            errors.append(f"{key}: {type(exc).__name__}: {exc}")
    assert set(IDENTIFY_CONTROLLERS) == {key for key, _, _ in estimates}
    row["error"] = "; ".join(errors) if errors else None
    return row


def evaluate_identified_batch(subjects: list[Subject], ctx: SweepContext) -> list[dict]:
    """Rows of a batch of subjects, in the batch's order (the Dask task of ``sweep --redesign --identify``)."""
    use_generated(ctx)
    return [evaluate_identified(s, ctx) for s in subjects]
