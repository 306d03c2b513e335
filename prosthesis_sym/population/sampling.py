"""A reproducible population of subjects: height, body mass and a damper within its tolerance.

Every subject ``i`` draws from its own generator, seeded by child ``i`` of
``numpy.random.SeedSequence(seed).spawn(...)``. Child ``i`` depends only on the
sweep seed and ``i``, so subject ``i`` is the same whatever the number of
subjects, the batching or the worker that evaluates it.

Per subject, in this order of draws:

1. height ``H ~ U(height_range)`` [m];
2. body-mass index ``BMI ~ U(bmi_range)`` [kg/m^2], body mass ``BMI H^2`` [kg];
3. one factor ``1 + U(-tol, tol)`` per entry of :data:`PERTURBED_DAMPER`, in
   that order, multiplying the nominal damper's value.

The nominal damper is :attr:`PopulationSpec.damper`: the ``paper`` preset by
default, or the ``[damper]`` of a parameter file (``prosthesis-sym sweep
--params``). The draws do not depend on it, so the same seed gives the same
heights, body masses and tolerance factors around any nominal damper.

The leg follows from Winter's table (:func:`~prosthesis_sym.parameters.scaled_leg`,
point masses as in the paper, the paper's friction) for every subject, whatever
the nominal subject: the population is anthropometric. With a device
(:attr:`PopulationSpec.device`, ``sweep --device`` or the ``[device]`` of ``--params``) every subject wears
it: the device's shank on the subject's own Winter-scaled residual thigh
(:func:`~prosthesis_sym.parameters.device_leg`), and its damper is the nominal damper; the draws are the
same. The damper's ``gamma`` and ``beta`` share one
factor: the paper has ``gamma = beta``, and the model is dissipative only for
``gamma >= |beta|``, so independent factors would make half the dampers
non-physical. The exponent ``n`` (a model order, not a tolerance-bearing
coefficient), the accumulator offset ``x0`` and ``v_max`` stay nominal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, ParameterError
from ..parameters import (
    DAMPER_TOLERANCE_GROUPS,
    PLAUSIBLE,
    DamperParams,
    DeviceParams,
    LegParams,
    damper_preset,
    device_leg,
    scaled_leg,
)

__all__ = [
    "PopulationSpec",
    "Subject",
    "sample_population",
    "perturbed_damper",
    "PERTURBED_DAMPER",
    "DEFAULT_HEIGHT_RANGE",
    "DEFAULT_BMI_RANGE",
    "DEFAULT_DAMPER_TOLERANCE",
    "MAX_SUBJECTS",
]

DEFAULT_HEIGHT_RANGE = (1.50, 1.95)
"""Adult body heights [m]."""
DEFAULT_BMI_RANGE = (18.5, 35.0)
"""Body-mass index from the lower limit of normal weight to class-I obesity [kg/m^2]."""
DEFAULT_DAMPER_TOLERANCE = 0.10
"""Relative tolerance of each damper coefficient [-] (+-10 %)."""
MAX_SUBJECTS = 100_000
"""Most subjects of one sweep: about an hour on two cores (30 subjects/s) and 100 MB of table; more is
almost certainly a typo, and would hold every subject in memory."""

PERTURBED_DAMPER = DAMPER_TOLERANCE_GROUPS
"""Groups of damper coefficients that receive one tolerance factor each, in the order of the draws
(:data:`~prosthesis_sym.parameters.DAMPER_TOLERANCE_GROUPS`)."""


def _pair(name: str, value, lo_limit: float, hi_limit: float, unit: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be two numbers (low, high), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"{name} must be finite, got {lo:g} to {hi:g}")
    if lo > hi:
        raise InputError(f"{name} is upside down: {lo:g} > {hi:g} {unit}; give the low end first")
    if lo < lo_limit or hi > hi_limit:
        raise InputError(
            f"{name} {lo:g} to {hi:g} {unit} lies outside the plausible {lo_limit:g} to {hi_limit:g} {unit}"
        )
    return lo, hi


def perturbed_damper(nominal: DamperParams, factors, name: str) -> DamperParams:
    """``nominal`` with each group of :data:`PERTURBED_DAMPER` multiplied by its factor of ``factors``."""
    changes = {}
    for group, factor in zip(PERTURBED_DAMPER, factors, strict=True):
        for key in group:
            changes[key] = getattr(nominal, key) * factor
    return dataclasses.replace(nominal, **changes, name=name)


def _check_tolerance_box(nominal: DamperParams, tol: float) -> None:
    """Every damper the tolerance can draw around ``nominal`` is physical and plausible.

    The checks of :class:`~prosthesis_sym.parameters.DamperParams` are an
    interval per coefficient (its sign and :data:`~prosthesis_sym.parameters.PLAUSIBLE`
    range) and ``gamma >= |beta|``, which a shared factor keeps; so the two
    corners of the box, every factor at ``1 - tol`` and every factor at
    ``1 + tol``, stand for every draw. Checked here, before any subject is
    drawn, so that no worker meets a damper the parameter checks refuse.
    """
    for end, factor in (("low", 1.0 - tol), ("high", 1.0 + tol)):
        try:
            perturbed_damper(nominal, (factor,) * len(PERTURBED_DAMPER), name=f"{nominal.name}, {end} end")
        except ParameterError as exc:
            raise InputError(
                f"the damper tolerance +-{100 * tol:g} % around the nominal damper "
                f"({nominal.name}) leaves the physical range at its {end} end: {exc}"
            ) from None


@dataclass(frozen=True)
class PopulationSpec:
    """Ranges the population is drawn from, and the seed.

    Attributes
    ----------
    subjects : int
        Number of subjects (>= 1).
    seed : int
        Root of the per-subject seeds (>= 0).
    height_range : (float, float) [m]
        Body height, uniform.
    bmi_range : (float, float) [kg/m^2]
        Body-mass index, uniform; body mass = BMI height^2.
    damper_tolerance : float [-]
        Each group of :data:`PERTURBED_DAMPER` is scaled by ``1 + U(-tol, tol)``; in [0, 1).
    damper : DamperParams
        The nominal damper the tolerance draws around (default: the ``paper`` preset).
    device : DeviceParams or None
        The prosthesis every subject wears (:func:`~prosthesis_sym.parameters.device_leg`); None (default):
        every subject's leg is Winter-scaled whole.

    Raises
    ------
    InputError
        Zero subjects, a range upside down or implausible, a tolerance outside [0, 1),
        a tolerance that would draw a non-physical damper around ``damper``.
    """

    subjects: int = 1000
    seed: int = 1
    height_range: tuple[float, float] = DEFAULT_HEIGHT_RANGE
    bmi_range: tuple[float, float] = DEFAULT_BMI_RANGE
    damper_tolerance: float = DEFAULT_DAMPER_TOLERANCE
    damper: DamperParams = field(default_factory=damper_preset)
    device: DeviceParams | None = None

    def __post_init__(self) -> None:
        subjects = validate.integer("the number of subjects", self.subjects)
        if not 1 <= subjects <= MAX_SUBJECTS:
            raise InputError(f"the number of subjects must be between 1 and {MAX_SUBJECTS}, got {subjects}")
        seed = validate.integer("the seed", self.seed)
        if seed < 0:
            raise InputError(f"the seed must be a non-negative integer, got {seed}")
        object.__setattr__(self, "subjects", subjects)
        object.__setattr__(self, "seed", seed)
        height, bmi = PLAUSIBLE["height"], PLAUSIBLE["bmi"]
        object.__setattr__(self, "height_range", _pair("height range", self.height_range, height.low, height.high, "m"))
        object.__setattr__(
            self, "bmi_range", _pair("body-mass index range", self.bmi_range, bmi.low, bmi.high, "kg/m^2")
        )
        tol = validate.number("the damper tolerance", self.damper_tolerance)
        if not 0.0 <= tol < 1.0:  # half-open: validate.in_range is closed
            raise InputError(f"the damper tolerance must lie in [0, 1) (a fraction, 0.1 = 10 %), got {tol:g}")
        object.__setattr__(self, "damper_tolerance", tol)
        if not isinstance(self.damper, DamperParams):
            raise InputError(f"the nominal damper must be a DamperParams, got {type(self.damper).__name__}")
        _check_tolerance_box(self.damper, tol)
        if self.device is not None and not isinstance(self.device, DeviceParams):
            raise InputError(f"the device must be a DeviceParams, got {type(self.device).__name__}")

    def as_dict(self) -> dict:
        out = {
            "subjects": self.subjects,
            "seed": self.seed,
            "height_range_m": list(self.height_range),
            "bmi_range_kg_m2": list(self.bmi_range),
            "damper_tolerance": self.damper_tolerance,
            "perturbed_damper": [list(g) for g in PERTURBED_DAMPER],
        }
        if self.device is not None:
            out["device"] = self.device.as_dict()
        return out


@dataclass(frozen=True)
class Subject:
    """One sampled subject.

    Attributes
    ----------
    index : int
        Position in the population (0-based); child ``index`` of the seed sequence.
    height_m : float [m]
    body_mass_kg : float [kg]
    bmi : float [kg/m^2]
    damper_factors : tuple of float [-]
        One factor per group of :data:`PERTURBED_DAMPER`.
    nominal_damper : DamperParams
        The damper the factors multiply (:attr:`PopulationSpec.damper`; default the ``paper`` preset).
    device : DeviceParams or None
        The prosthesis the subject wears (:attr:`PopulationSpec.device`); None: a whole Winter-scaled leg.
    """

    index: int
    height_m: float
    body_mass_kg: float
    bmi: float
    damper_factors: tuple[float, ...]
    nominal_damper: DamperParams = field(default_factory=damper_preset)
    device: DeviceParams | None = None

    def leg(self) -> LegParams:
        """Winter-scaled two-segment leg (point masses, the paper's friction); with a device, the device's shank on
        the subject's Winter-scaled residual thigh (:func:`~prosthesis_sym.parameters.device_leg`)."""
        if self.device is None:
            return scaled_leg(self.height_m, self.body_mass_kg, segments=2, name=f"subject {self.index}")
        leg = device_leg(self.height_m, self.body_mass_kg, self.device)
        return dataclasses.replace(leg, name=f"subject {self.index}, device {self.device.name}")

    def damper(self) -> DamperParams:
        """The nominal damper with this subject's tolerance factors applied."""
        base = self.nominal_damper
        return perturbed_damper(base, self.damper_factors, name=f"{base.name} +- tolerance, subject {self.index}")

    def as_row(self) -> dict[str, Any]:
        """The sample columns of the results table: subject, body, leg and damper values."""
        # The sample's numbers; the evaluation adds its columns to the row (strings, flags and None among them).
        row: dict[str, Any] = {
            "subject": self.index,
            "height_m": self.height_m,
            "body_mass_kg": self.body_mass_kg,
            "bmi": self.bmi,
        }
        row.update({f"leg_{k}": v for k, v in self.leg().as_dict().items() if k[0] in "mlr"})
        damper = self.damper()
        for group, factor in zip(PERTURBED_DAMPER, self.damper_factors):
            for key in group:
                row[f"damper_{key}"] = getattr(damper, key)
            row[f"damper_factor_{'_'.join(group)}"] = factor
        return row


def _draw(index: int, child: np.random.SeedSequence, spec: PopulationSpec) -> Subject:
    rng = np.random.default_rng(child)
    height = float(rng.uniform(*spec.height_range))
    bmi = float(rng.uniform(*spec.bmi_range))
    tol = spec.damper_tolerance
    factors = tuple(float(f) for f in 1.0 + rng.uniform(-tol, tol, len(PERTURBED_DAMPER)))
    return Subject(index, height, bmi * height**2, bmi, factors, spec.damper, spec.device)


def sample_population(spec: PopulationSpec) -> list[Subject]:
    """Draw ``spec.subjects`` subjects; subject ``i`` depends only on ``spec.seed`` and ``i``.

    >>> a = sample_population(PopulationSpec(subjects=3, seed=7))
    >>> b = sample_population(PopulationSpec(subjects=10, seed=7))
    >>> a == b[:3]
    True
    """
    children = np.random.SeedSequence(spec.seed).spawn(spec.subjects)
    return [_draw(i, child, spec) for i, child in enumerate(children)]
