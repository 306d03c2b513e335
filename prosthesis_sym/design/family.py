"""A patient's estimated leg and the legs it may be: a seeded family of perturbed legs around it.

A patient's leg is estimated (Winter's table is a population average; the
design's leg has point masses, so a real segment's own inertia is not in it
at all), and the friction is the paper's guess. A controller is therefore
verified on a family of legs around the estimate, and the per-patient search
maximises its worst case over the few of them where its nominal design does
worst (``design.patient``, the robust polish).

Ranges (:class:`LegTolerance`, every one an option of ``prosthesis-sym design``):

* **segment masses** ``m_i * (1 + U(-0.15, 0.15))``: the published tables
  differ by about this much for the thigh and shank of one subject (Winter
  2009, Table 4.1, after Dempster 1955: thigh 10.0 %, shank 4.65 % of body
  mass; de Leva 1996: thigh 14.2 / 14.8 %, shank 4.33 / 4.81 % for men /
  women), and a socket and a prosthetic shank replace the biological ones;
* **centres of mass** ``r_i * (1 + U(-0.10, 0.10))``: the same tables put the
  CoM at 43.3 % (Winter) and 41.0 / 36.1 % (thigh) or 44.6 / 44.2 % (shank,
  de Leva) of the segment from its proximal joint;
* **inertias** ``I_i = U(0, 1) m_i (k_i L_i)^2``: from the design's point mass
  up to Winter's radius of gyration about the CoM (``k`` of
  :data:`~prosthesis_sym.parameters.WINTER_SEGMENTS`: 0.323 thigh, 0.302
  shank), with the segment length ``L_i = r_i / c_i`` from the leg's CoM and
  Winter's CoM fraction c (as the ``paper`` preset's three-segment leg does);
* **friction** ``beta_i * (1 + U(-0.5, 0.5))``: the paper gives its viscous
  coefficients without a source; +-50 % says that only their order of
  magnitude is known.

The magnitudes are the ones the robust design is specified for; the sources above say why
they are of that size, not that a population was measured. Lengths ``l`` and
gravity stay the estimate's (a prosthetist measures the thigh).

Leg ``i`` of the family draws from child ``i`` of
``numpy.random.SeedSequence(seed)`` (the same family for any family size),
in this order: the mass factors (thigh first), the CoM factors, the inertia
fractions, the friction factors.

**A measured device** (:func:`device_tolerance`, ``design --device``): when the shank is the prosthesis, weighed
and measured, each segment has its own ranges (:class:`SegmentTolerance`) and the family says where each came
from. The shank's are the device file's tolerances (:class:`~prosthesis_sym.parameters.DeviceTolerance`: a scale,
a balance and a pendulum test); the thigh is the residual limb and its socket, whose inertial properties tables
predict with errors of 10 to 40 % (Durkin and Dowling 2003; Rossi et al. 2013, as quoted, not checked here):
:data:`RESIDUAL_THIGH` (masses +-30 %, CoM +-15 %, inertia +-40 %) and the hip's friction the paper's guess
(+-50 %). Both segments then carry their own inertia (the device's measured one, the residual limb's from
Winter's radius of gyration), so the inertia too is a factor ``I_i * (1 + U(-t, t))`` on the estimate's, not an
added fraction of Winter's. The draws keep the order above, one value per segment each.

**An identified leg** (:class:`IdentifiedTolerance`, ``design --identified``): the parameters a test identified
(a pendulum test's ``r2`` and ``I2``, its ``beta2`` when the decay determines it) are drawn jointly, uniformly
within their 95 % confidence ellipsoid ``(x - x_hat)^T S^-1 (x - x_hat) <= chi2_k(0.95)`` of the fit's covariance
``S`` (``k`` of them), after the segments' draws and from the same generator (a direction from ``k`` normal
draws, then a radius ``U(0, 1)^(1/k)``); each replaces its uniform draw as a factor on the estimate, so the
correlations the test measured are kept (a pendulum determines ``m2 r2`` and ``I2 + m2 r2^2``, not ``r2`` and
``I2`` apart). A bounded region, as the other ranges are: the family is the legs the test leaves possible, not a
sample of a distribution's tails. Parameters the fit could not identify keep their segment's ranges.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import InputError, ParameterError
from ..linear import LinearModel
from ..parameters import WINTER_SEGMENTS, LegParams
from ..simulate.knee_loop import DEFAULT_SUBSTEPS
from ..simulate.leg import linear_models
from .controller import ControllerDesign
from .loop import DenseResponse
from .nonlinear import simulate_loops_dense
from .rootlocus import DiscretePlant, knee_plant
from .specs import DesignSpec

__all__ = [
    "LegTolerance",
    "SegmentTolerance",
    "RESIDUAL_THIGH",
    "IdentifiedTolerance",
    "device_tolerance",
    "identified_tolerance",
    "identified_ellipsoid",
    "PerturbedLeg",
    "perturb",
    "perturbed_legs",
    "check_tolerance",
    "DEFAULT_FAMILY",
    "DEFAULT_SEED",
    "MAX_FAMILY",
    "PerturbedFamily",
    "FamilyRuns",
    "perturbed_family",
]

DEFAULT_FAMILY = 64
"""Perturbed legs each design is verified on."""
DEFAULT_SEED = 23
"""Seed of the family (any patient gets the same factors; the legs differ with the estimate they scale)."""
MAX_FAMILY = 1024
"""A bound on ``--legs``: each leg costs a linear and a nonlinear run per design."""


@dataclass(frozen=True)
class SegmentTolerance:
    """One segment's ranges in a family whose segments differ (a measured device's, :func:`device_tolerance`).

    Attributes
    ----------
    mass, com, inertia, friction : float [-]
        Relative half-ranges of the segment's mass, CoM distance, inertia about its CoM and friction coefficient.
    source : str
        Where the ranges come from, for the report (``"the device, measured"``).
    """

    mass: float
    com: float
    inertia: float
    friction: float
    source: str

    def __post_init__(self) -> None:
        for name in ("mass", "com", "inertia", "friction"):
            v = validate.number(f"{name} tolerance", getattr(self, name))
            if not 0.0 <= v < 0.9:
                raise InputError(f"the {name} tolerance must lie in [0, 0.9), got {v:g}")
            object.__setattr__(self, name, v)

    def as_dict(self) -> dict:
        return {
            "mass": self.mass,
            "com": self.com,
            "inertia": self.inertia,
            "friction": self.friction,
            "source": self.source,
        }

    def describe(self) -> str:
        return (
            f"{self.source}: mass +-{100 * self.mass:g} %, centre of mass +-{100 * self.com:g} %, inertia "
            f"+-{100 * self.inertia:g} %, friction +-{100 * self.friction:g} %"
        )


RESIDUAL_THIGH = SegmentTolerance(0.30, 0.15, 0.40, 0.5, "thigh (residual limb and socket, anthropometric)")
"""The residual thigh's ranges when the shank is a measured device (see the module docstring): what a table
cannot say of a residual limb and its socket; the hip's friction the paper's guess."""


CONFIDENCE = 0.95
"""The identified parameters' region in a family: their 95 % confidence ellipsoid."""
_PERTURBED = {"m": "mass", "r": "com", "I": "inertia", "beta": "friction"}
"""The leg parameters a family perturbs (by the prefix of their name) and the factor each one's draw sets."""


def _quantity(name: str) -> tuple[str, int]:
    """``("com", 1)`` for ``"r2"``: the family's factor a leg parameter sets and its segment's index."""
    prefix = name.rstrip("0123456789")
    if prefix not in _PERTURBED or prefix == name:
        raise InputError(f"{name} is not a parameter the family perturbs (masses m, CoMs r, inertias I, friction beta)")
    return _PERTURBED[prefix], int(name[len(prefix) :]) - 1


@dataclass(frozen=True)
class IdentifiedTolerance:
    """Leg parameters a test identified, drawn jointly within their confidence ellipsoid (module docstring).

    Attributes
    ----------
    names : tuple of str
        Leg parameter names (``"r2"``, ``"I2"``, ``"beta2"``; masses ``m``, CoMs ``r``, inertias ``I``,
        friction ``beta``).
    values : tuple of float
        The estimates, each in its parameter's unit: the leg the family is drawn around must hold them.
    covariance : tuple of tuple of float
        Their covariance (units squared), rows in the order of ``names``; symmetric positive semidefinite.
    source : str
        The test and file they come from, for the report.
    """

    names: tuple[str, ...]
    values: tuple[float, ...]
    covariance: tuple[tuple[float, ...], ...]
    source: str

    def __post_init__(self) -> None:
        k = len(self.names)
        if k == 0 or len(self.values) != k:
            raise InputError("an identified family needs one value per identified parameter, and at least one")
        for name in self.names:
            _quantity(name)
        cov = np.asarray(self.covariance, float)
        if cov.shape != (k, k) or not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T, rtol=1e-9, atol=0):
            raise InputError(f"the identified covariance must be a finite symmetric {k} x {k} matrix")
        scale = float(np.max(np.diag(cov)))
        if np.min(np.linalg.eigvalsh(cov)) < -1e-9 * scale:
            raise InputError("the identified covariance is not positive semidefinite")
        for v in self.values:
            validate.number("identified value", v)

    def radius(self) -> float:
        """``sqrt(chi2_k(0.95))``: the ellipsoid's radius in standard deviations (1.96 for one parameter)."""
        from scipy.stats import chi2

        return float(math.sqrt(chi2.ppf(CONFIDENCE, len(self.names))))

    def semi_axes(self) -> np.ndarray:
        """The ellipsoid's map from the unit ball: ``x = x_hat + A u`` with ``|u| <= 1`` (``A A^T = r^2 S``)."""
        lam, vec = np.linalg.eigh(np.asarray(self.covariance, float))
        return self.radius() * vec * np.sqrt(np.clip(lam, 0.0, None))[None, :]

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One point uniform in the ellipsoid (a direction from ``k`` normals, a radius ``U(0, 1)^(1/k)``)."""
        k = len(self.names)
        direction = rng.standard_normal(k)
        direction /= np.linalg.norm(direction)
        u = direction * rng.uniform() ** (1.0 / k)
        return np.asarray(self.values, float) + self.semi_axes() @ u

    def extremes(self) -> np.ndarray:
        """Each parameter's smallest and largest value in the ellipsoid, ``(k, 2)``."""
        half = self.radius() * np.sqrt(np.diag(np.asarray(self.covariance, float)))
        values = np.asarray(self.values, float)
        return np.stack([values - half, values + half], axis=1)

    def as_dict(self) -> dict:
        return {
            "names": list(self.names),
            "values": list(self.values),
            "covariance": [list(row) for row in self.covariance],
            "confidence": CONFIDENCE,
            "source": self.source,
        }

    def describe(self) -> str:
        sd = np.sqrt(np.diag(np.asarray(self.covariance, float)))
        spread = ", ".join(
            f"{n} +-{100 * self.radius() * s / abs(v):.2g} %" for n, v, s in zip(self.names, self.values, sd)
        )
        return (
            f"{', '.join(self.names)} {self.source}: within the fit's 95 % confidence ellipsoid ({spread}), "
            "in place of their ranges"
        )


@dataclass(frozen=True)
class LegTolerance:
    """How far a patient's real leg may lie from its estimate, and how the family is drawn.

    Attributes
    ----------
    mass : float [-]
        Relative half-range of each segment mass (0.15: +-15 %).
    com : float [-]
        Relative half-range of each CoM distance r_i (0.10: +-10 %).
    inertia : float [-]
        Largest segment inertia as a fraction of Winter's, ``m (k L)^2`` (1: up to Winter's radius of gyration;
        0: point masses only).
    friction : float [-]
        Relative half-range of each friction coefficient (0.5: +-50 %).
    legs : int
        Size of the family.
    seed : int
        Seed of the family.
    segments : tuple of SegmentTolerance, optional
        Each segment's own ranges (a measured device's family, :func:`device_tolerance`): then ``mass``, ``com``,
        ``inertia`` and ``friction`` are unused and every inertia is a factor on the estimate's own.
    identified : IdentifiedTolerance, optional
        Parameters a test identified, drawn within their confidence ellipsoid instead of their segment's ranges
        (needs ``segments``).
    """

    mass: float = 0.15
    com: float = 0.10
    inertia: float = 1.0
    friction: float = 0.5
    legs: int = DEFAULT_FAMILY
    seed: int = DEFAULT_SEED
    segments: tuple[SegmentTolerance, ...] | None = None
    identified: IdentifiedTolerance | None = None

    def __post_init__(self) -> None:
        if self.identified is not None and self.segments is None:
            raise InputError("an identified family needs each segment's own ranges (segments)")
        for name, value, high in (("mass", self.mass, 0.9), ("com", self.com, 0.9), ("friction", self.friction, 1.0)):
            v = validate.number(f"{name} tolerance", value)
            if not 0.0 <= v < high:
                raise InputError(f"the {name} tolerance must lie in [0, {high:g}), got {v:g}")
            # The checked value is kept: -0 becomes 0 (NumPy's uniform(-t, t) refuses t = -0 as high < low).
            object.__setattr__(self, name, v)
        v = validate.number("inertia fraction", self.inertia)
        if not 0.0 <= v <= 4.0:
            raise InputError(f"the inertia fraction must lie in [0, 4] (of Winter's), got {v:g}")
        object.__setattr__(self, "inertia", v)
        validate.integer("legs", self.legs, minimum=1, maximum=MAX_FAMILY)
        validate.integer("seed", self.seed, minimum=0)

    def as_dict(self) -> dict:
        if self.segments is not None:
            out = {"segments": [seg.as_dict() for seg in self.segments], "legs": self.legs, "seed": self.seed}
            if self.identified is not None:
                out["identified"] = self.identified.as_dict()
            return out
        return {
            "mass": self.mass,
            "com": self.com,
            "inertia_of_winter": self.inertia,
            "friction": self.friction,
            "legs": self.legs,
            "seed": self.seed,
        }

    def describe(self) -> str:
        """One line for reports: the ranges (of each segment, and where they come from), the family size and its
        seed."""
        if self.segments is not None:
            parts = [seg.describe() for seg in self.segments]
            if self.identified is not None:
                parts.append(self.identified.describe())
            return "; ".join(parts) + f"; {self.legs} legs, seed {self.seed}"
        return (
            f"masses +-{100 * self.mass:g} %, centres of mass +-{100 * self.com:g} %, inertias 0 to "
            f"{'' if self.inertia == 1 else f'{self.inertia:g} x '}Winter's radius of gyration, friction "
            f"+-{100 * self.friction:g} %; {self.legs} legs, seed {self.seed}"
        )


def device_tolerance(device, legs: int = DEFAULT_FAMILY, seed: int = DEFAULT_SEED) -> LegTolerance:
    """The family of a leg whose shank is the measured ``device`` (a :class:`~prosthesis_sym.parameters.
    DeviceParams`): the residual thigh's :data:`RESIDUAL_THIGH`, the shank's the device file's tolerances."""
    shank = _measured_shank(device.tolerance, f"device {device.name}, measured")
    return LegTolerance(legs=legs, seed=seed, segments=(RESIDUAL_THIGH, shank))


def _measured_shank(tol, source: str) -> SegmentTolerance:
    """The shank's ranges of a prosthesis weighed and measured to ``tol`` (a
    :class:`~prosthesis_sym.parameters.DeviceTolerance`), ``source`` naming it."""
    return SegmentTolerance(tol.shank_mass, tol.shank_com, tol.shank_inertia, tol.knee_friction, f"shank ({source})")


def identified_tolerance(
    identified: IdentifiedTolerance | None, device=None, legs: int = DEFAULT_FAMILY, seed: int = DEFAULT_SEED
) -> LegTolerance:
    """The family of a leg a test identified: the identified parameters within their ellipsoid, the shank's other
    values within the device's tolerances (``device``, a :class:`~prosthesis_sym.parameters.DeviceParams`; None:
    the default :class:`~prosthesis_sym.parameters.DeviceTolerance`, a prosthesis weighed and measured on the
    bench), the residual thigh's :data:`RESIDUAL_THIGH`. ``identified`` None (a test that identified no leg
    parameter, a damper bench test): the device's family."""
    from ..parameters import DeviceTolerance

    if device is not None:
        tol, name = device.tolerance, f"device {device.name}, measured"
    else:
        tol, name = DeviceTolerance(), "the fitted prosthesis, weighed: the default device tolerances"
    return LegTolerance(
        legs=legs, seed=seed, segments=(RESIDUAL_THIGH, _measured_shank(tol, name)), identified=identified
    )


def identified_ellipsoid(fit) -> IdentifiedTolerance | None:
    """The :class:`IdentifiedTolerance` of the leg parameters an identified file holds (an
    :class:`~prosthesis_sym.identify.fitfile.IdentifiedFile`: its ``leg_names()``, ``covariance(names)``,
    ``value_of(name)`` and ``test()``); None when it identified none (a damper bench test)."""
    names = fit.leg_names()
    if not names:
        return None
    cov = fit.covariance(names)
    return IdentifiedTolerance(
        names,
        tuple(fit.value_of(n) for n in names),
        tuple(tuple(float(c) for c in row) for row in cov),
        f"(identified from the {fit.test()})",
    )


@dataclass(frozen=True)
class PerturbedLeg:
    """One leg of the family: its parameters and the factors that made it from the estimate.

    Attributes
    ----------
    index : int
        Position in the family.
    leg : LegParams
    mass, com, friction : tuple of float [-]
        Factors on m_i, r_i, beta_i.
    inertia : tuple of float [-]
        I_i as a fraction of Winter's ``m_i (k_i L_i)^2`` of this leg added to the estimate's (or, with
        ``inertia_is_factor``, factors on the estimate's own I_i).
    inertia_is_factor : bool
        A measured device's family (:func:`perturb`'s ``inertia_is_factor``).
    """

    index: int
    leg: LegParams
    mass: tuple[float, ...]
    com: tuple[float, ...]
    inertia: tuple[float, ...]
    friction: tuple[float, ...]
    inertia_is_factor: bool = False

    def describe(self) -> str:
        """``"leg 17 (m x0.91/1.12, r x1.04/0.97, I 0.31/0.88 of Winter's, beta x1.40/0.62)"``."""

        def pair(values, fmt):
            return "/".join(fmt.format(v) for v in values)

        inertia = (
            f"I x{pair(self.inertia, '{:.2f}')}"
            if self.inertia_is_factor
            else f"I {pair(self.inertia, '{:.2f}')} of Winter's"
        )
        return (
            f"leg {self.index} (m x{pair(self.mass, '{:.2f}')}, r x{pair(self.com, '{:.2f}')}, "
            f"{inertia}, beta x{pair(self.friction, '{:.2f}')})"
        )

    def as_dict(self) -> dict:
        return {
            "index": self.index,
            "mass_factor": list(self.mass),
            "com_factor": list(self.com),
            ("inertia_factor" if self.inertia_is_factor else "inertia_of_winter"): list(self.inertia),
            "friction_factor": list(self.friction),
        }


def _winter_inertia(leg: LegParams, com_factors, mass_factors) -> np.ndarray:
    """Winter's ``m (k L)^2`` of each segment of the perturbed leg, ``L = r / c`` [kg m^2]."""
    if leg.segments > len(WINTER_SEGMENTS):
        raise InputError(f"Winter's table covers {len(WINTER_SEGMENTS)} segments, the leg has {leg.segments}")
    rows = WINTER_SEGMENTS[: leg.segments]
    m = np.asarray(leg.m, float) * np.asarray(mass_factors, float)
    r = np.asarray(leg.r, float) * np.asarray(com_factors, float)
    length = r / np.array([row.com_fraction for row in rows])
    return m * (np.array([row.gyration_fraction for row in rows]) * length) ** 2


def perturb(leg: LegParams, index: int, mass, com, inertia, friction, inertia_is_factor: bool = False) -> PerturbedLeg:
    """The leg with these factors (see the module docstring); its CoMs stay within its segments.

    ``inertia`` is each segment's added fraction of Winter's ``m (k L)^2``, or with ``inertia_is_factor`` (a
    measured device's family) a factor on the segment's own inertia."""
    mass, com, inertia, friction = (tuple(float(v) for v in a) for a in (mass, com, inertia, friction))
    if inertia_is_factor:
        inertias = tuple(float(v) for v in np.asarray(leg.inertia) * inertia)
    else:
        winter = _winter_inertia(leg, com, mass)
        inertias = tuple(float(leg.inertia[i] + inertia[i] * winter[i]) for i in range(leg.segments))
    r = np.asarray(leg.r, float) * com
    carried = np.asarray(leg.l, float)
    r[: carried.size] = np.minimum(r[: carried.size], carried)  # r_i <= l_i (a CoM on its segment)
    new = dataclasses.replace(
        leg,
        m=tuple(float(v) for v in np.asarray(leg.m) * mass),
        r=tuple(float(v) for v in r),
        inertia=inertias,
        beta=tuple(float(v) for v in np.asarray(leg.beta) * friction),
        name=f"{leg.name}, perturbed {index}",
    )
    return PerturbedLeg(index, new, mass, com, inertia, friction, inertia_is_factor)


def perturbed_legs(leg: LegParams, tolerance: LegTolerance | None = None) -> tuple[PerturbedLeg, ...]:
    """The family of ``tolerance.legs`` legs around ``leg`` (module docstring), seeded by ``tolerance.seed``.

    The inertia is added to the estimate's own (zero for the Winter-scaled point masses).
    """
    tol = tolerance or LegTolerance()
    n = leg.segments
    if tol.segments is not None:
        return _perturbed_by_segment(leg, tol)
    out = []
    for i, child in enumerate(np.random.SeedSequence(tol.seed).spawn(tol.legs)):
        rng = np.random.default_rng(child)
        mass = 1.0 + rng.uniform(-tol.mass, tol.mass, n)
        com = 1.0 + rng.uniform(-tol.com, tol.com, n)
        inertia = tol.inertia * rng.uniform(0.0, 1.0, n)
        friction = 1.0 + rng.uniform(-tol.friction, tol.friction, n)
        out.append(perturb(leg, i, mass, com, inertia, friction))
    return tuple(out)


def _segment_ranges(leg: LegParams, tol: LegTolerance) -> dict[str, np.ndarray]:
    """Each quantity's half-range per segment of a family with :attr:`LegTolerance.segments`."""
    segments = tol.segments or ()
    if len(segments) != leg.segments:
        raise InputError(f"the family has ranges for {len(segments)} segments, the leg has {leg.segments}")
    return {k: np.array([getattr(seg, k) for seg in segments]) for k in ("mass", "com", "inertia", "friction")}


def _perturbed_by_segment(leg: LegParams, tol: LegTolerance) -> tuple[PerturbedLeg, ...]:
    """:func:`perturbed_legs` of a family whose segments have their own ranges; the inertia a factor.

    With :attr:`LegTolerance.identified` the identified parameters' factors are then drawn from their ellipsoid
    (module docstring), from the same generator."""
    half = _segment_ranges(leg, tol)
    targets = _identified_targets(leg, tol.identified)
    out = []
    for i, child in enumerate(np.random.SeedSequence(tol.seed).spawn(tol.legs)):
        rng = np.random.default_rng(child)
        factors = {k: 1.0 + rng.uniform(-half[k], half[k]) for k in half}
        if tol.identified is not None:
            for (quantity, segment, centre), value in zip(targets, tol.identified.draw(rng)):
                factors[quantity][segment] = value / centre
        out.append(perturb(leg, i, factors["mass"], factors["com"], factors["inertia"], factors["friction"], True))
    return tuple(out)


def _identified_targets(leg: LegParams, identified: IdentifiedTolerance | None) -> list[tuple[str, int, float]]:
    """``(factor, segment index, the leg's value)`` of each identified parameter; the leg must hold the
    estimates, since each draw becomes a factor on the leg's value."""
    if identified is None:
        return []
    values = leg.as_dict()
    out = []
    for name, estimate in zip(identified.names, identified.values):
        quantity, segment = _quantity(name)
        if name not in values:
            raise InputError(f"the identified {name} is not a parameter of the {leg.segments}-segment leg")
        centre = values[name]
        if centre == 0 or abs(centre - estimate) > 1e-12 * abs(estimate):
            raise InputError(
                f"the leg's {name} = {centre:.6g} is not the identified estimate {estimate:.6g}: design on the "
                "identified leg"
            )
        out.append((quantity, segment, centre))
    return out


def check_tolerance(leg: LegParams, tolerance: LegTolerance) -> None:
    """Raise InputError if the corners of the box around ``leg`` leave the physical parameter ranges."""
    n = leg.segments
    for sign in (-1.0, 1.0):
        try:
            if tolerance.segments is not None:
                half = _segment_ranges(leg, tolerance)
                factors = {k: 1 + sign * half[k] for k in half}
                ellipsoid = tolerance.identified
                if ellipsoid is not None:  # each parameter's extreme in the ellipsoid, with the others' corner
                    targets = _identified_targets(leg, ellipsoid)
                    for (quantity, segment, centre), ends in zip(targets, ellipsoid.extremes()):
                        factors[quantity][segment] = ends[int(sign > 0)] / centre
                perturb(leg, 0, factors["mass"], factors["com"], factors["inertia"], factors["friction"], True)
                continue
            perturb(
                leg,
                0,
                [1 + sign * tolerance.mass] * n,
                [1 + sign * tolerance.com] * n,
                [tolerance.inertia if sign > 0 else 0.0] * n,
                [1 + sign * tolerance.friction] * n,
            )
        except ParameterError as exc:  # naming the key
            raise InputError(f"the leg tolerance ({tolerance.describe()}) leaves the physical range: {exc}") from None
    if not math.isfinite(float(np.sum(leg.vector()))):
        raise InputError("the leg has non-finite parameters")


FamilyRuns = Callable[[ControllerDesign, Sequence[int] | np.ndarray], Sequence[DenseResponse]]
"""The step runs of a design on the perturbed nonlinear legs of the given indices (a sequence or an integer
array), in that order."""


@dataclass(frozen=True)
class PerturbedFamily:
    """A patient's perturbed legs as the design layer takes them (:func:`perturbed_family`).

    Attributes
    ----------
    models : tuple of LinearModel
        Each perturbed leg linearized at its hanging equilibrium.
    labels : tuple of str
        One description per leg (its factors), for the reports.
    details : tuple of dict
        The same as JSON (factors of each leg).
    description : str
        The ranges, the size and the seed of the family.
    nonlinear : FamilyRuns or None
        Step runs on the perturbed nonlinear legs; without it the family is checked on the linear loops only.
    tolerance : dict
        The ranges as JSON.
    """

    models: tuple[LinearModel, ...]
    labels: tuple[str, ...]
    details: tuple[dict, ...]
    description: str
    nonlinear: FamilyRuns | None = None
    tolerance: dict | None = None

    def plants(self, sample_time_s: float) -> tuple[DiscretePlant, ...]:
        """The knee plants of the perturbed legs (ZOH at Ts)."""
        return tuple(knee_plant(m, sample_time_s) for m in self.models)


def perturbed_family(
    leg: LegParams,
    spec: DesignSpec,
    tolerance: LegTolerance | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    nonlinear: bool = True,
) -> PerturbedFamily:
    """The leg's perturbed family (:func:`perturbed_legs`) as the design takes it.

    Each perturbed leg is linearized at its hanging equilibrium; with ``nonlinear`` the family's step runs
    are :func:`~.nonlinear.simulate_loops_dense` on every perturbed leg at once.
    """
    tolerance = tolerance or LegTolerance()
    legs = perturbed_legs(leg, tolerance)
    models = tuple(linear_models([p.leg for p in legs]))
    ps = np.array([p.leg.vector() for p in legs], float)

    def runs(design: ControllerDesign, legs) -> list[DenseResponse]:
        return simulate_loops_dense(ps[np.asarray(legs, int)], design, spec, 0.0, substeps)

    return PerturbedFamily(
        models,
        tuple(p.describe() for p in legs),
        tuple(p.as_dict() for p in legs),
        tolerance.describe(),
        runs if nonlinear else None,
        tolerance.as_dict(),
    )
