"""Physical parameters: frozen dataclasses, named presets, subject scaling and TOML files.

One place for defaults. The names, units, order and physical signs of every
parameter are those of :mod:`prosthesis_sym.model.layout`; models read the
values through :meth:`LegParams.vector`, :meth:`DamperParams.vector` and
:meth:`ParameterSet.knee_vector`, whose order is the public parameter order
of the generated functions (see ``generated/manifest.json``).

A parameter file is TOML with up to four tables (the fourth, ``[device]``, below)::

    [leg]
    preset = "paper"        # or "winter" (scaled from height and body_mass)
    segments = 2            # 2 = thigh + shank (the paper), 3 adds a foot
    height = 1.77           # [m], only with preset = "winter"
    body_mass = 80.0        # [kg], only with preset = "winter"
    m2 = 3.9                # any symbol of MODEL.md overrides the preset

    [damper]
    preset = "paper"        # or "spencer1997"
    v_max = 2.25

    [knee]
    moment_arm = 0.03       # [m]
    actuator = "paper"      # the paper's linear damper (default), or "rotary": a multi-plate MR brake

    [knee.rotary]           # only with actuator = "rotary": any field of RotaryKneeParams overrides the preset
    surfaces = 24

Keys missing from the file are taken from the preset; unknown keys, tables or
non-physical values raise :class:`~prosthesis_sym.errors.ParameterError` with a
message naming the key.

The prosthesis as a measured device (:class:`DeviceParams`) is a fourth table, in the parameter file or alone
in a device file (``--device FILE``, a file of this one table)::

    [device]
    preset = "typical"      # DEVICE_PRESETS; any key below overrides it
    shank_mass = 2.4        # [kg] knee unit, pylon and foot together
    shank_com = 0.24        # [m] the shank's CoM below the knee axis (at most shank_length)
    shank_inertia = 0.085   # [kg m^2] about the shank's CoM
    shank_length = 0.50     # [m] the knee axis to the sole
    knee_friction = 0.175   # [N m s/rad] the leg's beta2
    socket_mass = 0.9       # [kg] >= 0
    residual_fraction = 0.6 # the residual limb's length / the thigh's (hip to knee axis), in (0, 1]

    [device.damper]         # read as [damper]: preset = "paper" and overrides
    c0a = 2.5e3

    [device.tolerance]      # relative tolerance of each measured value, in [0, 1) (DeviceTolerance)
    shank_mass = 0.02
    damper = 0.10

With ``[device]`` the leg is :func:`device_leg` at the subject's ``[leg] height`` and ``body_mass`` [m, kg]
(default the paper's subject; a command's ``--height`` and ``--mass`` with ``--device``): the device's shank on
the residual thigh and its socket. ``[leg]`` may then give only the subject, ``segments = 2`` and overrides of
the thigh (not ``preset`` nor the shank's m2, r2, I2, beta2), and the damper is ``[device.damper]`` (a
``[damper]`` table is refused). Without ``[device]`` nothing changes: the paper's leg stays the default.

Every value must also lie in its plausible range, :data:`PLAUSIBLE` (one
table, keyed by the layout's dataclass field for the indexed leg entries and
by name for the rest): wide enough for any human subject, prosthesis or
laboratory damper (an older child to a heavy adult, the Moon to Jupiter), narrow
enough that the models' numbers stay far from overflow and underflow (a mass
of 1e308 kg or 5e-324 kg is refused with the key, the value and the range,
not turned into NaN). The documentation's trust page renders the table of every range from
:data:`PLAUSIBLE` itself (walking, rotary knee and driver entries included), so no copy of it is kept here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from . import validate
from .errors import ParameterError
from .model import layout

__all__ = [
    "DAMPER_TOLERANCE_GROUPS",
    "LegParams",
    "DamperParams",
    "KneeMount",
    "WalkParams",
    "ParameterSet",
    "walking_parameters",
    "WALKING_FRACTIONS",
    "WINTER_SEGMENTS",
    "GRAVITY",
    "leg_preset",
    "damper_preset",
    "scaled_leg",
    "load_parameters",
    "parameters_from_mapping",
    "LEG_PRESETS",
    "DAMPER_PRESETS",
    "PLAUSIBLE",
    "PlausibleRange",
    "plausible",
    "PAPER_HEIGHT",
    "PAPER_BODY_MASS",
    "walking_subject",
    "subject_stature",
    "PAPER_BMI",
    "load_walking_parameters",
    "ROTARY_CONTROLLER_KEYS",
    "ROTARY_CONTROLLER_UNITS",
    "WALK_CONTROLLER_KEYS",
    "RotaryKneeParams",
    "ROTARY_KNEE_PRESETS",
    "KNEE_ACTUATORS",
    "MRF132DG_YIELD_STRESS",
    "rotary_knee_preset",
    "with_knee",
    "DeviceParams",
    "DeviceTolerance",
    "ShankPart",
    "shank_of_parts",
    "TYPICAL_SHANK_PARTS",
    "DEVICE_PRESETS",
    "device_preset",
    "device_leg",
    "load_device_table",
]

GRAVITY = 9.81
"""Standard gravity used by every preset [m/s^2]."""

PAPER_HEIGHT = 1.77
"""The paper's subject's body height [m] (MODEL.md section 1): the default subject of every command."""
PAPER_BODY_MASS = 80.0
"""The paper's subject's body mass [kg] (MODEL.md section 1)."""


@dataclass(frozen=True)
class WinterSegment:
    """One row of Winter's anthropometric segment table (GAIT.md).

    Attributes
    ----------
    mass_fraction : float [-]
        Segment mass / body mass.
    length_fraction : float [-]
        Segment length / body height.
    com_fraction : float [-]
        Distance of the CoM from the proximal joint / segment length.
    gyration_fraction : float [-]
        Radius of gyration about the CoM / segment length.
    """

    mass_fraction: float
    length_fraction: float
    com_fraction: float
    gyration_fraction: float


WINTER_SEGMENTS: tuple[WinterSegment, ...] = (
    WinterSegment(0.100, 0.245, 0.433, 0.323),  # thigh
    WinterSegment(0.0465, 0.246, 0.433, 0.302),  # shank (leg)
    WinterSegment(0.0145, 0.152, 0.50, 0.475),  # foot (length along the foot)
)
"""Winter's table, proximal to distal, as GAIT.md gives it."""


PlausibleRange = validate.Bound
"""The closed interval [low, high] of plausible values of one parameter, in its SI unit (:class:`~prosthesis_sym.validate.Bound`)."""


PLAUSIBLE: dict[str, PlausibleRange] = {
    # leg, keyed by the LegParams field of the indexed entries (m -> m1..mN, ...)
    "m": PlausibleRange(0.01, 100.0, "kg"),
    "l": PlausibleRange(0.005, 2.0, "m"),
    "r": PlausibleRange(0.005, 2.0, "m"),
    "inertia": PlausibleRange(0.0, 10.0, "kg m^2"),
    "beta": PlausibleRange(0.0, 100.0, "N m s/rad"),
    "g": PlausibleRange(1.0, 25.0, "m/s^2"),
    # a subject (preset = "winter", `design --height/--mass`, the sweep's ranges): the range Winter's
    # proportions are meant for, adults and older children
    "height": PlausibleRange(1.0, 2.3, "m"),
    "body_mass": PlausibleRange(20.0, 250.0, "kg"),
    "bmi": PlausibleRange(10.0, 70.0, "kg/m^2"),
    # damper, keyed by name (the damper's beta is its own entry: "damper.beta")
    "c0a": PlausibleRange(1.0, 1e7, "N s/m"),
    "c0b": PlausibleRange(0.0, 1e7, "N s/(m V)"),
    "c1a": PlausibleRange(1.0, 1e7, "N s/m"),
    "c1b": PlausibleRange(0.0, 1e7, "N s/(m V)"),
    "alpha_a": PlausibleRange(0.0, 1e8, "N/m"),
    "alpha_b": PlausibleRange(0.0, 1e8, "N/(m V)"),
    "k0": PlausibleRange(1.0, 1e7, "N/m"),
    "k1": PlausibleRange(0.0, 1e7, "N/m"),
    "x0": PlausibleRange(-1.0, 1.0, "m"),
    "gamma": PlausibleRange(0.0, 1e10, "1/m^2"),
    "damper.beta": PlausibleRange(-1e10, 1e10, "1/m^2"),
    "A": PlausibleRange(1e-3, 1e6, "-"),
    "n": PlausibleRange(1.0, 10.0, "-"),
    "eta": PlausibleRange(0.1, 1e5, "1/s"),
    "v_max": PlausibleRange(0.01, 50.0, "V"),
    # knee mount
    "moment_arm": PlausibleRange(0.001, 0.2, "m"),
    "x_mid": PlausibleRange(-0.5, 0.5, "m"),
    "stop_angle": PlausibleRange(-0.5, 0.5, "rad"),
    "stop_stiffness": PlausibleRange(0.0, 1e5, "N m/rad"),
    "stop_damping": PlausibleRange(0.0, 1e3, "N m s/rad"),
    "stop_smoothing": PlausibleRange(1e-4, 0.1, "rad"),
    # the loaded leg (WalkParams); body_mass shares the "winter" preset's range above
    "foot_com_x": PlausibleRange(-0.5, 0.5, "m"),
    "foot_com_y": PlausibleRange(-0.5, 0.5, "m"),
    "heel_x": PlausibleRange(-0.5, 0.5, "m"),
    "ball_x": PlausibleRange(0.0, 0.5, "m"),
    "sole_y": PlausibleRange(-0.5, 0.0, "m"),
    "rollover_x": PlausibleRange(-0.5, 0.5, "m"),
    "rollover_radius": PlausibleRange(0.05, 5.0, "m"),
    "knee_friction": PlausibleRange(0.0, 100.0, "N m s/rad"),
    "ankle_stiffness": PlausibleRange(0.0, 1e5, "N m/rad"),
    "ankle_damping": PlausibleRange(0.0, 1e3, "N m s/rad"),
    "ankle_neutral": PlausibleRange(-0.5, 0.5, "rad"),
    "contact_stiffness": PlausibleRange(1e3, 1e12, "N/m^3"),
    "contact_damping": PlausibleRange(0.0, 10.0, "s/m"),
    "friction_coefficient": PlausibleRange(0.0, 5.0, "-"),
    "friction_speed": PlausibleRange(1e-4, 1.0, "m/s"),
    "contact_smoothing": PlausibleRange(1e-6, 1e-2, "m"),
    # the rotary MR knee (RotaryKneeParams)
    "surfaces": PlausibleRange(1.0, 200.0, "-"),
    "r_inner": PlausibleRange(0.002, 0.25, "m"),
    "r_outer": PlausibleRange(0.002, 0.25, "m"),
    "gap": PlausibleRange(1e-5, 5e-3, "m"),
    "plate_thickness": PlausibleRange(1e-4, 0.01, "m"),
    "r_coil": PlausibleRange(0.005, 0.3, "m"),
    "r_housing": PlausibleRange(0.005, 0.3, "m"),
    "housing_wall": PlausibleRange(1e-4, 0.05, "m"),
    "yield_saturation": PlausibleRange(100.0, 2e5, "Pa"),
    "yield_field": PlausibleRange(1e3, 1e6, "A/m"),
    "viscosity": PlausibleRange(1e-3, 10.0, "Pa s"),
    "fluid_permeability": PlausibleRange(1.0, 20.0, "-"),
    "fluid_density": PlausibleRange(500.0, 1e4, "kg/m^3"),
    "yield_rate": PlausibleRange(1e-3, 100.0, "rad/s"),
    "seal_torque": PlausibleRange(0.0, 20.0, "N m"),
    "turns": PlausibleRange(1.0, 1e5, "-"),
    "steel_permeability": PlausibleRange(10.0, 1e5, "-"),
    "steel_saturation": PlausibleRange(0.1, 3.0, "T"),
    "steel_density": PlausibleRange(1e3, 2e4, "kg/m^3"),
    "wire_diameter": PlausibleRange(1e-5, 5e-3, "m"),
    "wire_resistivity": PlausibleRange(1e-9, 1e-5, "ohm m"),
    "copper_density": PlausibleRange(1e3, 2e4, "kg/m^3"),
    "current_max": PlausibleRange(0.01, 50.0, "A"),
    "voltage_max": PlausibleRange(0.1, 100.0, "V"),
}
"""Plausible range of every physical parameter, the one place they live (the trust page of the docs renders its table)."""


def plausible(key: str, name: str, value: Any) -> float:
    """``value`` as a float if it lies in ``PLAUSIBLE[key]``, else ParameterError naming ``name``, value and range."""
    bounds = PLAUSIBLE[key]
    unit = "" if bounds.unit == "-" else bounds.unit
    return validate.in_range(name, value, bounds.low, bounds.high, unit=unit, error=ParameterError)


def _range_key(params: layout.Layout, entry: layout.Entry) -> str:
    if params is layout.DAMPER_PARAMETERS and entry.name == "beta":
        return "damper.beta"
    if entry.index is not None:
        assert entry.field is not None, "an indexed layout entry names the tuple field it indexes"
        return entry.field
    return entry.name


def _check_entries(obj, params: layout.Layout) -> None:
    """Validate every value of ``obj`` against the sign its layout entry declares, then its plausible range."""
    check = {"positive": validate.positive, "nonnegative": validate.nonnegative, "real": validate.number}
    for entry in params:
        value = getattr(obj, entry.field or entry.name)
        value = check[entry.sign](
            entry.name, value if entry.index is None else value[entry.index], error=ParameterError
        )
        key = _range_key(params, entry)
        if key in PLAUSIBLE:
            plausible(key, entry.name, value)


@dataclass(frozen=True)
class LegParams:
    """Parameters of a planar serial chain of N segments hanging from the hip.

    Segment 1 is the thigh, 2 the shank, 3 the foot. Angles are absolute, from
    the downward vertical (MODEL.md section 1).

    Attributes
    ----------
    m : tuple of float [kg]
        Segment masses m1..mN (point masses at the CoMs).
    l : tuple of float [m]
        Lengths l1..l(N-1) of the segments that carry another one (joint to
        joint). The last segment's length does not enter the dynamics.
    r : tuple of float [m]
        Distances r1..rN from each segment's proximal joint to its CoM.
    inertia : tuple of float [kg m^2]
        Moments of inertia I1..IN about each CoM (0 in the paper).
    beta : tuple of float [N m s/rad] (= kg m^2/s)
        Viscous friction on the absolute angular rates, beta1..betaN.
    g : float [m/s^2]
        Gravity.
    name : str
        Where the set came from (for reports).
    """

    m: tuple[float, ...]
    l: tuple[float, ...]
    r: tuple[float, ...]
    inertia: tuple[float, ...]
    beta: tuple[float, ...]
    g: float = GRAVITY
    name: str = "custom"

    def __post_init__(self) -> None:
        n = len(self.m)
        if n < 1:
            raise ParameterError("the leg needs at least one segment, got 0")
        for field, expected in (("l", n - 1), ("r", n), ("inertia", n), ("beta", n)):
            got = len(getattr(self, field))
            if got != expected:
                raise ParameterError(f"{field} must have {expected} entries for {n} segments, got {got}")
        _check_entries(self, layout.leg_parameters(n))
        for i, (r_i, l_i) in enumerate(zip(self.r, self.l), 1):
            if r_i > l_i:
                raise ParameterError(
                    f"r{i} = {r_i} m lies beyond its segment: the CoM must satisfy r{i} <= l{i} = {l_i} m"
                )

    @property
    def segments(self) -> int:
        """Number of segments N."""
        return len(self.m)

    @staticmethod
    def names(segments: int) -> tuple[str, ...]:
        """Parameter names in the public order of the generated functions (:func:`~.model.layout.leg_parameters`).

        ``(m1..mN, l1..l(N-1), r1..rN, I1..IN, beta1..betaN, g)``.

        >>> LegParams.names(2)
        ('m1', 'm2', 'l1', 'r1', 'r2', 'I1', 'I2', 'beta1', 'beta2', 'g')
        """
        return layout.leg_parameters(segments).names

    def vector(self) -> tuple[float, ...]:
        """Values in the order of :meth:`names`."""
        return layout.values_of(layout.leg_parameters(self.segments), self)

    def as_dict(self) -> dict[str, float]:
        """Values keyed by the symbols of MODEL.md (the parameter-file keys)."""
        return dict(zip(self.names(self.segments), self.vector()))

    @classmethod
    def from_dict(cls, values: Mapping[str, float], segments: int, name: str = "custom") -> LegParams:
        """Build from a complete mapping keyed as :meth:`names`."""
        missing = [k for k in cls.names(segments) if k not in values]
        if missing:
            raise ParameterError(f"missing leg parameters: {', '.join(missing)}")
        fields = layout.fields_from(layout.leg_parameters(segments), values)
        fields.setdefault("l", ())  # one segment carries no other: it has no length entry
        return cls(**fields, name=name)


# The paper's friction coefficients have no anthropometric source; extra
# segments beyond the paper's two get the knee's value as a neutral choice.
_PAPER_BETA = (2.288, 0.175)


def scaled_leg(
    height: float, body_mass: float, segments: int = 2, with_inertia: bool = False, name: str | None = None
) -> LegParams:
    """Leg parameters scaled from body height and mass with Winter's table.

    Parameters
    ----------
    height : float [m]
        Body height.
    body_mass : float [kg]
        Body mass.
    segments : int
        2 (thigh, shank) or 3 (thigh, shank, foot).
    with_inertia : bool
        If True, each segment gets ``I = m (k L)^2`` from Winter's radius of
        gyration k; the default False keeps the paper's point masses, so that a
        scaled subject is directly comparable with the ``paper`` preset.

    Returns
    -------
    LegParams
        Friction coefficients are the paper's (they do not scale with Winter's
        table); a foot's friction is the knee's.

    >>> leg = scaled_leg(1.77, 80.0)
    >>> round(leg.m[0], 3), round(leg.r[0], 4)
    (8.0, 0.1878)
    """
    height = plausible("height", "height", height)
    body_mass = plausible("body_mass", "body_mass", body_mass)
    return _winter_leg(height, body_mass, segments, with_inertia, name)


def _winter_leg(height: float, body_mass: float, segments: int, with_inertia: bool, name: str | None) -> LegParams:
    """:func:`scaled_leg` of a height and mass already checked."""
    if segments not in (1, 2, 3):
        raise ParameterError(f"Winter scaling covers 1 to 3 segments (thigh, shank, foot), got {segments}")
    rows = WINTER_SEGMENTS[:segments]
    lengths = [row.length_fraction * height for row in rows]
    masses = [row.mass_fraction * body_mass for row in rows]
    inertia = [
        m * (row.gyration_fraction * length) ** 2 if with_inertia else 0.0
        for m, row, length in zip(masses, rows, lengths)
    ]
    beta = [_PAPER_BETA[min(i, 1)] for i in range(segments)]
    return LegParams(
        m=tuple(masses),
        l=tuple(lengths[:-1]),
        r=tuple(row.com_fraction * length for row, length in zip(rows, lengths)),
        inertia=tuple(inertia),
        beta=tuple(beta),
        g=GRAVITY,
        name=name or f"winter(height={height:g} m, body_mass={body_mass:g} kg)",
    )


def _paper_leg(segments: int) -> LegParams:
    """The paper's subject (1.77 m, 80 kg), MODEL.md section 1.

    For 3 segments a foot is added from Winter's table for the same subject,
    hanging from the ankle at the end of a shank of length r2 / 0.433 (the
    shank length the paper's r2 implies, GAIT.md).
    """
    if segments == 2:
        return LegParams(
            m=(8.0, 3.72), l=(0.45,), r=(0.195, 0.165), inertia=(0.0, 0.0), beta=_PAPER_BETA, g=GRAVITY, name="paper"
        )
    if segments == 3:
        foot = WINTER_SEGMENTS[2]
        shank_length = 0.165 / WINTER_SEGMENTS[1].com_fraction
        return LegParams(
            m=(8.0, 3.72, foot.mass_fraction * PAPER_BODY_MASS),
            l=(0.45, shank_length),
            r=(0.195, 0.165, foot.com_fraction * foot.length_fraction * PAPER_HEIGHT),
            inertia=(0.0, 0.0, 0.0),
            beta=(*_PAPER_BETA, _PAPER_BETA[1]),
            g=GRAVITY,
            name="paper+foot",
        )
    raise ParameterError(f"the paper preset has 2 or 3 segments (with a foot), got {segments}")


LEG_PRESETS = ("paper", "winter")


def leg_preset(
    name: str = "paper", segments: int = 2, height: float = PAPER_HEIGHT, body_mass: float = PAPER_BODY_MASS
) -> LegParams:
    """A named leg parameter set: ``paper`` (default) or ``winter`` (scaled)."""
    _check_segments(segments)
    if name == "paper":
        return _paper_leg(segments)
    if name == "winter":
        return scaled_leg(height, body_mass, segments)
    raise ParameterError(f"unknown leg preset {name!r}; choose one of {', '.join(LEG_PRESETS)}")


MAX_SEGMENTS = len(WINTER_SEGMENTS)
"""Most leg segments a preset can give (thigh, shank, foot)."""


def _check_segments(segments: Any) -> int:
    return validate.integer("segments", segments, minimum=1, maximum=MAX_SEGMENTS, error=ParameterError)


@dataclass(frozen=True)
class DamperParams:
    """Modified Bouc-Wen MR damper (Spencer et al. 1997), MODEL.md section 2, SI units.

    Attributes
    ----------
    c0a : float [N s/m]      viscous damping at large velocity, at 0 V
    c0b : float [N s/(m V)]  its growth with the filtered voltage u
    c1a : float [N s/m]      viscous damping at low velocity, at 0 V
    c1b : float [N s/(m V)]  its growth with u
    alpha_a : float [N/m]    hysteretic stiffness at 0 V
    alpha_b : float [N/(m V)]  its growth with u
    k0 : float [N/m]         stiffness at large velocity
    k1 : float [N/m]         accumulator stiffness
    x0 : float [m]           accumulator spring's initial displacement
    gamma : float [1/m^2]    hysteresis shape
    beta : float [1/m^2]     hysteresis shape
    A : float [-]            hysteresis scale
    n : float [-]            hysteresis exponent
    eta : float [1/s]        rate of the first-order coil filter
    v_max : float [V]        largest allowed coil voltage
    name : str
    """

    c0a: float
    c0b: float
    c1a: float
    c1b: float
    alpha_a: float
    alpha_b: float
    k0: float
    k1: float
    x0: float
    gamma: float
    beta: float
    A: float
    n: float
    eta: float
    v_max: float = 2.25
    name: str = "custom"

    def __post_init__(self) -> None:
        _check_entries(self, layout.DAMPER_PARAMETERS)
        plausible("v_max", "v_max", self.v_max)
        if self.n < 1.0:
            raise ParameterError(f"n must be at least 1 (the model's exponent), got {self.n}")
        if self.gamma < abs(self.beta):
            raise ParameterError(
                f"gamma = {self.gamma} < |beta| = {abs(self.beta)}: the hysteresis would not be dissipative"
            )

    @staticmethod
    def names() -> tuple[str, ...]:
        """Parameter names in the public order of the generated damper functions (v_max excluded)."""
        return layout.DAMPER_PARAMETERS.names

    def vector(self) -> tuple[float, ...]:
        """Values in the order of :meth:`names`."""
        return layout.values_of(layout.DAMPER_PARAMETERS, self)

    def as_dict(self) -> dict[str, float]:
        """Values keyed as the parameter file, ``v_max`` included."""
        values = dict(zip(self.names(), self.vector()))
        values["v_max"] = float(self.v_max)
        return values

    def check_voltage(self, v: float) -> float:
        """Return ``v`` [V] if it lies in [0, v_max], else raise ParameterError."""
        v = validate.number("voltage", v, error=ParameterError)
        if not 0.0 <= v <= self.v_max:
            raise ParameterError(f"voltage {v} V is outside [0, {self.v_max}] V of damper set {self.name!r}")
        return v


_PAPER_DAMPER = dict(
    c0a=2.71e3,
    c0b=3.50e2,
    c1a=2.83e4,
    c1b=2.95e2,
    alpha_a=1.40e4,
    alpha_b=6.95e4,
    k0=4.69e3,
    k1=500.0,
    x0=0.143,
    gamma=3.63e6,
    beta=3.63e6,
    A=301.0,
    n=2.0,
    eta=190.0,
    v_max=2.25,
)

DAMPER_PRESETS: dict[str, dict[str, float]] = {
    "paper": _PAPER_DAMPER,
    "spencer1997": {**_PAPER_DAMPER, "c0a": 2.10e3},
}
"""Named damper sets, keyed by name: the values of :class:`DamperParams` (a new preset is one entry here).

``paper``: the paper's Table 1 (default). ``spencer1997``: the same with
c0a = 2.10e3 N s/m, the value commonly quoted from Spencer et al. (1997).
"""


def damper_preset(name: str = "paper") -> DamperParams:
    """A named damper set from :data:`DAMPER_PRESETS`."""
    if name not in DAMPER_PRESETS:
        raise ParameterError(f"unknown damper preset {name!r}; choose one of {', '.join(DAMPER_PRESETS)}")
    return DamperParams(**DAMPER_PRESETS[name], name=name)


@dataclass(frozen=True)
class KneeMount:
    """The knee: how the linear MR damper is mounted across it (MODEL.md section 5), and its extension stop.

    Attributes
    ----------
    moment_arm : float [m]
        Lever arm of the piston about the knee: piston displacement
        x = x_mid + moment_arm * (theta2 - theta1), i.e. flexing the knee
        pushes the piston in (prosthesis_sym.symbolic.knee).
        Default 0.01 m, sized from the swing-phase torques. Along GAIT.md's
        normal swing the hip-held knee needs a shank torque of at most
        ~6 N m (the reference's inverse dynamics: "a few N m" of braking)
        at knee rates up to ~6.5 rad/s. In steady sliding the damper's
        knee torque is about a * r [alpha(u) z_s + c0(u) a |phidot|] with
        r = c1a/(c0a + c1a) = 0.91 and z_s = (A/(gamma + beta))^(1/n) = 6.4 mm:
        at 6 rad/s and a = 1 cm that is ~2.3 N m at 0 V and ~12 N m at
        Vmax = 2.25 V, a window that brackets the demand, so the passive
        damper does not over-damp the swing and Vmax still has twice the
        braking needed. At 5 mm Vmax gives only ~5 N m (less than the
        demand); at 3 cm the 0 V torque alone (~16 N m) over-damps the
        swing and leaves no room to control (the gait simulation confirms
        both: ``prosthesis-sym simulate gait``).
    x_mid : float [m]
        Piston displacement with the knee straight (theta2 = theta1).
    stop_angle : float [rad]
        Knee flexion at which the extension stop engages (prosthesis_sym.symbolic.knee): -0.035 rad
        (2 deg of hyperextension), so that the stop never fights GAIT.md's normal knee, whose
        Fourier fit reaches -0.65 deg at heel strike, and still catches a knee swinging into
        hyperextension, as a prosthetic knee's bumper does.
    stop_stiffness : float [N m/rad]
        3000 N m/rad: a stiff bumper, which lets a free 0 V knee swinging into it penetrate a few
        degrees; with the shank's inertia about the knee (m2 r2^2 ~ 0.1 kg m^2) its natural
        frequency is ~170 rad/s, still far inside the swing integrators' step (RK4 at 31 us,
        h omega ~ 0.005). 0 removes the stop.
    stop_damping : float [N m s/rad]
        5 N m s/rad while engaged: the bumper's losses (a damping ratio of about 0.15).
    stop_smoothing : float [rad]
        0.005 rad: the width over which the stop engages (a smooth ramp instead of a kink, so
        that the model stays differentiable for the implicit integrators).
    """

    moment_arm: float = 0.01
    x_mid: float = 0.0
    stop_angle: float = -0.035
    stop_stiffness: float = 3000.0
    stop_damping: float = 5.0
    stop_smoothing: float = 0.005

    def __post_init__(self) -> None:
        _check_entries(self, layout.KNEE_MOUNT)

    @staticmethod
    def names() -> tuple[str, ...]:
        """Mounting and stop parameters, in the order they follow the leg and damper parameters."""
        return layout.KNEE_MOUNT.names

    def vector(self) -> tuple[float, ...]:
        """Values in the order of :meth:`names`."""
        return layout.values_of(layout.KNEE_MOUNT, self)


WALKING_FRACTIONS = {
    "foot_com_x": 0.0425,
    "foot_com_y": -0.0195,
    "heel_x": -0.035,
    "ball_x": 0.085,
    "sole_y": -0.039,
    "rollover_x": 0.0128,
    "rollover_radius": 0.22,
}
"""The foot in its own frame as fractions of body height (:class:`WalkParams`): the sole's lowest point 0.039 H
below the ankle (Winter's foot height) and 0.0128 H ahead of it (2.3 cm at 1.77 m), the sole's roll-over arc of
radius 0.22 H (Hansen and Meier's roll-over shapes of walking feet, about 0.2 of stature, quoted, not checked
against the source here), from the heel 0.035 H behind the ankle (6 cm: the calcaneus behind the malleolus) to
the ball 0.085 H ahead of it (0.15 m at 1.77 m, where the foot rolls off: an arc to the toe tip would scuff in
swing); the CoM halfway along the ankle-ball line (Winter's 0.50 of the foot segment). The rotary knee's
controller was tuned on this foot; the lowest point's place, from 0 to 0.0255 H ahead of the ankle, was measured
with it (docs/gait.md, "The roll-over foot")."""


@dataclass(frozen=True)
class WalkParams:
    """The loaded leg's body, foot, ankle and ground (:data:`~.model.layout.WALK_BODY`, :mod:`.symbolic.walk`).

    Defaults are the paper's subject (1.77 m, 80 kg) through :func:`walking_parameters`' rules.

    Attributes
    ----------
    body_mass : float [kg]
        The wearer's body mass, this leg included (the rest sits at the hip).
    foot_com_x, foot_com_y, heel_x, ball_x, sole_y, rollover_x, rollover_radius : float [m]
        The foot's CoM, its sole's ends, the sole's lowest point and its roll-over radius in the foot's frame
        (forward, up) from the ankle (:data:`WALKING_FRACTIONS` of height; :mod:`.symbolic.walk`).
    knee_friction : float [N m s/rad]
        The knee joint's viscous friction on its flexion rate: the paper's knee value, 0.175.
    ankle_stiffness : float [N m/rad]
        The prosthetic foot's rotational stiffness: 5 N m/(rad kg) of body mass (400 N m/rad, 7 N m/deg, at
        80 kg), within the 5 to 10 N m/deg quasi-stiffness of energy-storing feet under body weight.
    ankle_damping : float [N m s/rad]
        0.01 s times the stiffness: the foot's keel losses.
    ankle_neutral : float [rad]
        The ankle angle at which the foot's spring is relaxed: -0.15 rad, 8.6 deg of plantarflexion (0 would be
        the sole square to the pylon). The ankle angle ``theta3 - theta2`` is dorsiflexion positive, so a
        plantarflexed rest angle is negative. On the roll-over sole the spring's plantarflexion moment in terminal
        stance lifts the heel and starts the knee's flexion before toe-off, as Winter's knee flexes (15.2 deg at
        55 % of the cycle, 26.8 in Winter's mean, against 6.3 with the spring relaxed at 0 and the same controller
        settings); the rest angle was chosen by the scan of docs/gait.md ("The ankle's rest angle": 0 to -0.25
        rad). On the two-point foot the roll-over sole replaced, the same rest angles extended the knee instead and
        were rejected.
    contact_stiffness, contact_damping : float [N/m^3], [s/m]
        5e7 N/m^3 and 0.85 s/m: gait2d's Hunt-Crossley contact (Ackermann and van den Bogert 2010), for each of
        its points; the sole's one contact sinks about 2.5 cm under the body weight.
    friction_coefficient : float [-]
        1.0 (gait2d).
    friction_speed : float [m/s]
        0.05 m/s: the sliding speed at which tanh friction reaches 76 % of mu F_n. gait2d's logistic
        friction develops over about 0.01 m/s; at that speed the stuck foot's friction is a damper of
        ~mu F_n / v_s = 4e4 N s/m, too stiff for a fixed step of the explicit RK4. At 0.05 m/s a stance foot
        under a tenth of mu F_n creeps at 5 mm/s.
    contact_smoothing : float [m]
        1e-4 m: the width of the penetration's smooth onset (in the air a point 1 cm up feels 1e-12 N).
    """

    body_mass: float = PAPER_BODY_MASS
    foot_com_x: float = WALKING_FRACTIONS["foot_com_x"] * PAPER_HEIGHT
    foot_com_y: float = WALKING_FRACTIONS["foot_com_y"] * PAPER_HEIGHT
    heel_x: float = WALKING_FRACTIONS["heel_x"] * PAPER_HEIGHT
    ball_x: float = WALKING_FRACTIONS["ball_x"] * PAPER_HEIGHT
    sole_y: float = WALKING_FRACTIONS["sole_y"] * PAPER_HEIGHT
    rollover_x: float = WALKING_FRACTIONS["rollover_x"] * PAPER_HEIGHT
    rollover_radius: float = WALKING_FRACTIONS["rollover_radius"] * PAPER_HEIGHT
    knee_friction: float = 0.175
    ankle_stiffness: float = 5.0 * PAPER_BODY_MASS
    ankle_damping: float = 0.01 * 5.0 * PAPER_BODY_MASS
    ankle_neutral: float = -0.15
    contact_stiffness: float = 5e7
    contact_damping: float = 0.85
    friction_coefficient: float = 1.0
    friction_speed: float = 0.05
    contact_smoothing: float = 1e-4

    def __post_init__(self) -> None:
        _check_entries(self, layout.WALK_BODY)
        if not self.heel_x < self.rollover_x < self.ball_x:
            raise ParameterError(
                f"the sole's lowest point rollover_x = {self.rollover_x:g} m must lie between its heel, heel_x = "
                f"{self.heel_x:g} m, and its ball, ball_x = {self.ball_x:g} m"
            )
        reach = max(self.rollover_x - self.heel_x, self.ball_x - self.rollover_x)
        if not reach < self.rollover_radius:
            raise ParameterError(
                f"rollover_radius = {self.rollover_radius:g} m must exceed the sole's reach from its lowest point "
                f"({reach:g} m): the arc cannot span the sole"
            )

    @staticmethod
    def names() -> tuple[str, ...]:
        return layout.WALK_BODY.names

    def vector(self) -> tuple[float, ...]:
        return layout.values_of(layout.WALK_BODY, self)

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.names(), self.vector()))


def walking_parameters(
    height: float = PAPER_HEIGHT, body_mass: float = PAPER_BODY_MASS, **overrides: float
) -> WalkParams:
    """:class:`WalkParams` scaled for a subject: the foot from :data:`WALKING_FRACTIONS` of ``height`` [m], the
    ankle's stiffness and damping per kg of ``body_mass`` [kg]; keyword ``overrides`` replace single values."""
    height = plausible("height", "height", height)
    body_mass = plausible("body_mass", "body_mass", body_mass)
    return _walking_body(height, body_mass, overrides)


def _walking_body(height: float, body_mass: float, overrides: Mapping[str, float]) -> WalkParams:
    """:func:`walking_parameters` of a height and mass already checked."""
    stiffness = 5.0 * body_mass
    values = {name: fraction * height for name, fraction in WALKING_FRACTIONS.items()}
    values.update(body_mass=body_mass, ankle_stiffness=stiffness, ankle_damping=0.01 * stiffness)
    return WalkParams(**{**values, **overrides})


@dataclass(frozen=True)
class ParameterSet:
    """Everything a model needs: the leg, the damper and its mounting at the knee; for walking, the body."""

    leg: LegParams
    damper: DamperParams
    knee: KneeMount = KneeMount()
    source: str = "defaults"
    walk: WalkParams | None = None
    """The loaded leg's body, foot and ground (:class:`WalkParams`); None where only the swing is modelled."""
    rotary_knee: RotaryKneeParams | None = None
    """The rotary MR knee (``[knee] actuator = "rotary"``); None: the paper's linear damper is the knee."""
    device: DeviceParams | None = None
    """The prosthesis as a measured device (``[device]``): the leg's shank and the damper are its; None: the leg
    is a preset's (the paper's, or Winter-scaled)."""

    @property
    def knee_actuator(self) -> str:
        """The knee's actuator, a key of :data:`KNEE_ACTUATORS`: ``"paper"`` (the linear damper) or ``"rotary"``."""
        return "paper" if self.rotary_knee is None else "rotary"

    def knee_vector(self) -> tuple[float, ...]:
        """``p`` of the generated knee functions (:func:`~.model.layout.knee_parameters`)."""
        return (*self.leg.vector(), *self.damper.vector(), *self.knee.vector())

    @property
    def walking(self) -> WalkParams:
        """:attr:`walk`, which the walking model needs.

        Raises
        ------
        ParameterError
            Without it.
        """
        if self.walk is None:
            raise ParameterError("the walking model needs the body and ground parameters ([walk])")
        return self.walk

    def walk_vector(self) -> tuple[float, ...]:
        """``p`` of the generated walking functions (:func:`~.model.layout.walk_parameters`).

        Raises
        ------
        ParameterError
            Without :attr:`walk`, with a leg of other than three segments, or a body lighter than its leg.
        """
        if self.walk is None:
            raise ParameterError("the walking model needs the body and ground parameters ([walk])")
        if self.leg.segments != layout.WALK_LEG_SEGMENTS:
            raise ParameterError(
                f"the walking leg has {layout.WALK_LEG_SEGMENTS} segments (thigh, shank, foot), got {self.leg.segments}"
            )
        if self.walk.body_mass <= sum(self.leg.m):
            raise ParameterError(
                f"body_mass = {self.walk.body_mass} kg must exceed the leg's mass {sum(self.leg.m):g} kg"
            )
        return (*self.leg.vector(), *self.walk.vector(), *self.damper.vector(), *self.knee.vector())


_LEG_META = ("preset", "segments", "height", "body_mass")


def parameters_from_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> ParameterSet:
    """Build a :class:`ParameterSet` from a parsed parameter file (see module docstring).

    With a ``[device]`` table the leg is :func:`device_leg` of the device at ``[leg] height`` and ``body_mass``
    (default the paper's subject) and the damper is the device's ``[device.damper]``: the file may then set
    neither the shank's ``[leg]`` values nor a ``[damper]`` table.
    """
    unknown_tables = sorted(set(data) - {"leg", "damper", "knee", "device", "identified"})
    if unknown_tables:
        raise ParameterError(
            f"{validate.quote(source)}: unknown table(s) {', '.join(map(validate.quote, unknown_tables))}; "
            "allowed: [leg], [damper], [knee], [device], [identified]"
        )
    # [identified] is what ``prosthesis-sym identify`` says of its estimates (prosthesis_sym.identify.output);
    # the parameters themselves are in the other tables.
    for table in ("leg", "damper", "knee", "device", "identified"):
        if table in data and not isinstance(data[table], Mapping):
            raise ParameterError(f"{validate.quote(source)}: {table} must be a table")
    device = None if "device" not in data else _device_from(data["device"], source)
    if device is None:
        leg = _leg_from(dict(data.get("leg", {})), source)
        damper = _damper_from(dict(data.get("damper", {})), source, "[damper]")
    else:
        if "damper" in data:
            raise ParameterError(
                f"{validate.quote(source)}: [damper] does not apply with [device]: the device's damper is its "
                "[device.damper] table"
            )
        leg = _device_leg_from(dict(data.get("leg", {})), device, source)
        damper = device.damper

    knee_data = dict(data.get("knee", {}))
    rotary = _rotary_knee_from(knee_data, source)
    allowed = set(KneeMount.names())
    unknown = sorted(set(knee_data) - allowed)
    if unknown:
        raise ParameterError(
            f"{validate.quote(source)}: unknown key(s) in [knee]: {', '.join(map(validate.quote, unknown))}; "
            f"allowed: actuator, rotary, {', '.join(sorted(allowed))}"
        )
    knee = KneeMount(**knee_data)
    return ParameterSet(leg=leg, damper=damper, knee=knee, source=source, rotary_knee=rotary, device=device)


def _leg_from(leg_data: dict[str, Any], source: str) -> LegParams:
    """The ``[leg]`` table without a device: a preset and its overrides."""
    preset = validate.one_of("[leg] preset", leg_data.pop("preset", "paper"), LEG_PRESETS, error=ParameterError)
    segments = _check_segments(leg_data.pop("segments", 2))
    if preset != "winter" and ("height" in leg_data or "body_mass" in leg_data):
        raise ParameterError(f'{validate.quote(source)}: [leg] height and body_mass only apply with preset = "winter"')
    height = leg_data.pop("height", PAPER_HEIGHT)
    body_mass = leg_data.pop("body_mass", PAPER_BODY_MASS)
    base = leg_preset(preset, segments, height, body_mass)
    allowed = set(LegParams.names(segments))
    unknown = sorted(set(leg_data) - allowed)
    if unknown:
        raise ParameterError(
            f"{validate.quote(source)}: unknown key(s) in [leg]: {', '.join(map(validate.quote, unknown))}; "
            f"allowed: {', '.join((*_LEG_META, *LegParams.names(segments)))}"
        )
    leg_values = {**base.as_dict(), **leg_data}
    return LegParams.from_dict(leg_values, segments, name=f"{base.name} + {source}" if leg_data else base.name)


def _damper_from(damper_data: dict[str, Any], source: str, table: str) -> DamperParams:
    """The damper of a ``[damper]`` (or ``[device.damper]``) table: a preset and its overrides."""
    damper_base = damper_preset(
        validate.one_of(f"{table} preset", damper_data.pop("preset", "paper"), DAMPER_PRESETS, error=ParameterError)
    )
    allowed = set(DamperParams.names()) | {"v_max"}
    unknown = sorted(set(damper_data) - allowed)
    if unknown:
        raise ParameterError(
            f"{validate.quote(source)}: unknown key(s) in {table}: {', '.join(map(validate.quote, unknown))}; "
            f"allowed: preset, {', '.join(sorted(allowed))}"
        )
    return dataclasses.replace(
        damper_base, **damper_data, name=f"{damper_base.name} + {source}" if damper_data else damper_base.name
    )


def load_parameters(
    path: str | Path | None = None,
    segments: int | None = None,
    device: str | Path | None = None,
    subject: tuple[float, float] | None = None,
) -> ParameterSet:
    """Load a parameter file, or the defaults (``paper`` leg and damper) when ``path`` is None.

    Parameters
    ----------
    path : str or Path, optional
        TOML file (see the module docstring); ``"-"`` reads the TOML from
        standard input (a file named ``-`` is ``./-``).
    segments : int, optional
        Number of leg segments; overrides the file's ``segments`` key if given.
    device : str or Path, optional
        A device file (``--device``): a TOML file of one ``[device]`` table, used as the ``[device]`` of
        ``path``'s (which must not have one).
    subject : (float, float), optional
        The subject's height [m] and body mass [kg] (a command's ``--height`` and ``--mass``): with a device,
        the ``[leg] height`` and ``body_mass`` of the file (which must not set them too).

    Raises
    ------
    ParameterError
        Missing or unreadable file, invalid TOML, unknown key, non-physical value, a device given twice.
    """
    if path is not None and device is not None and str(path) == "-" == str(device):
        raise ParameterError("the parameter file and the device file cannot both be standard input (-)")
    if path is None:
        data: dict[str, Any] = {}
        source = "defaults"
    else:
        data, source = validate.read_toml(path, error=ParameterError)
    if device is not None:
        if "device" in data:
            raise ParameterError(
                f"{validate.quote(source)} has a [device] table and --device gives another: give the device once"
            )
        table, device_source = load_device_table(device)
        data = {**data, "device": table}
        source = device_source if path is None else f"{source} + {device_source}"
    if subject is not None:
        leg_table = data.get("leg", {})
        if isinstance(leg_table, Mapping) and ("height" in leg_table or "body_mass" in leg_table):
            raise ParameterError(
                f"{validate.quote(source)}: [leg] height and body_mass, and --height/--mass: give the subject once"
            )
        if "device" not in data:
            raise ParameterError("a subject's height and mass go with a device here: give --device FILE")
        height, body_mass = subject
        data = {**data, "leg": {**leg_table, "height": height, "body_mass": body_mass}}
    if segments is not None:
        data = {**data, "leg": {**data.get("leg", {}), "segments": _check_segments(segments)}}
    return parameters_from_mapping(data, source)


def walking_subject(
    height: float = PAPER_HEIGHT,
    body_mass: float = PAPER_BODY_MASS,
    damper: DamperParams | None = None,
    knee: KneeMount | None = None,
    source: str | None = None,
    body: Mapping[str, float] | None = None,
    rotary_knee: RotaryKneeParams | None = None,
) -> ParameterSet:
    """The walking subject: Winter's three segments scaled to ``height`` [m] and ``body_mass`` [kg] with their
    moments of inertia (the loaded leg needs them: a point-mass foot has none about its own CoM), the body and
    ground of :func:`walking_parameters` (``body`` overrides single values of :class:`WalkParams`), the damper
    (default: the paper's) and the knee mount (default: :class:`KneeMount`'s); ``rotary_knee``, when given, is the
    knee that walks instead of the damper (:attr:`ParameterSet.rotary_knee`).

    Height and mass are checked once, here; the leg and the body are built from the checked values.

    Raises
    ------
    ParameterError
        A height or mass outside its plausible range, or a body value that is not physical.
    """
    height = plausible("height", "height", height)
    body_mass = plausible("body_mass", "body_mass", body_mass)
    return ParameterSet(
        leg=_winter_leg(height, body_mass, layout.WALK_LEG_SEGMENTS, True, None),
        damper=damper or damper_preset(),
        knee=knee or KneeMount(),
        source=source or f"Winter-scaled subject, {height:g} m, {body_mass:g} kg",
        walk=_walking_body(height, body_mass, body or {}),
        rotary_knee=rotary_knee,
    )


PAPER_BMI = PAPER_BODY_MASS / PAPER_HEIGHT**2
"""The default subject's body-mass index [kg/m^2] (25.5)."""


def subject_stature(params: ParameterSet) -> float:
    """The stature [m] a walking subject's thigh and shank stand for: their lengths over Winter's length fractions
    (:data:`WINTER_SEGMENTS`), the height a Winter-scaled subject was scaled from."""
    thigh, shank = params.leg.l[:2]
    return (thigh + shank) / (WINTER_SEGMENTS[0].length_fraction + WINTER_SEGMENTS[1].length_fraction)


ROTARY_CONTROLLER_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "v_stance_flexion": "Vmax",
        "v_stance_extension": "Vmax",
        "v_preswing": "Vmax",
        "swing_brake_start": "deg",
        "swing_brake_full": "deg",
        "v_terminal": "Vmax",
        "terminal_start": "deg",
        "load_fraction": "BW",
        "unload_fraction": "BW",
    }
)
"""The unit of each of the rotary knee's walking settings, as a parameter file, a schedule and a fitting session
give them: ``Vmax`` a fraction of the knee's largest voltage, ``deg`` an angle in degrees, ``BW`` a fraction of the
body weight (``simulate/walk/simulation.py``'s ``rotary_walk_config`` converts them for the controller)."""

ROTARY_CONTROLLER_KEYS = tuple(ROTARY_CONTROLLER_UNITS)
"""The rotary knee's walking settings (``simulate/walk/schedule.py``: ``SETTING_NAMES``, in the units of
:data:`ROTARY_CONTROLLER_UNITS`), which a walking parameter file's ``[controller]`` may set for a rotary knee, as a
fitting session keeps them (``simulate walk --fitting-walks N --write-settings FILE``)."""

WALK_CONTROLLER_KEYS = ("safe_voltage", *ROTARY_CONTROLLER_KEYS)
"""The keys of a walking parameter file's ``[controller]`` table: the semi-active controller's settings that a
prosthetist configures: ``safe_voltage`` [V], held after a fault (in [0, the knee's v_max], which the controller's
own configuration check enforces), and for the rotary knee :data:`ROTARY_CONTROLLER_KEYS` (the ones not given are
the schedule's at the wearer)."""


def load_walking_parameters(
    path: str | Path, height: float = PAPER_HEIGHT, body_mass: float = PAPER_BODY_MASS
) -> tuple[ParameterSet, dict[str, float] | None]:
    """The walking subject and the ``[controller]`` settings of a parameter file (``-``: standard input).

    The leg is always Winter's, scaled to ``height`` [m] and ``body_mass`` [kg] (``[walk] body_mass`` replaces
    the latter): a ``[leg]`` table is refused (its presets are the swing model's point-mass legs); ``[damper]``
    and ``[knee]`` are read as by :func:`load_parameters`; ``[walk]`` overrides single values of
    :class:`WalkParams`; ``[controller]`` sets the keys of :data:`WALK_CONTROLLER_KEYS`, each a number (None
    without the table: the default configuration).

    Raises
    ------
    ParameterError
        An unknown table or key, a value that is not a number or not physical.
    """
    data, source = validate.read_toml(path, error=ParameterError)
    unknown = sorted(set(data) - {"damper", "knee", "walk", "controller"})
    if unknown:
        raise ParameterError(
            f"{validate.quote(source)}: simulate walk reads [damper], [knee], [walk] and [controller]; "
            f"not {', '.join(map(validate.quote, unknown))} "
            "(the leg is scaled from --height and --mass)"
        )
    swing = parameters_from_mapping({k: data[k] for k in ("damper", "knee") if k in data}, source)
    walk = data.get("walk", {})
    if not isinstance(walk, dict):
        raise ParameterError(f"{validate.quote(source)}: walk must be a table")
    extra = sorted(set(walk) - set(layout.WALK_BODY.names))
    if extra:
        raise ParameterError(
            f"{validate.quote(source)}: unknown key(s) in [walk]: {', '.join(map(validate.quote, extra))}; "
            f"allowed: {', '.join(layout.WALK_BODY.names)}"
        )
    body = {k: v for k, v in walk.items() if k != "body_mass"}
    params = walking_subject(
        height,
        walk.get("body_mass", body_mass),
        swing.damper,
        swing.knee,
        source=source,
        body=body,
        rotary_knee=swing.rotary_knee,
    )
    return params, _controller_table(data.get("controller"), source)


def _controller_table(table: Any, source: str) -> dict[str, float] | None:
    """The ``[controller]`` table's settings, each a number (None without the table)."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ParameterError(f"{validate.quote(source)}: controller must be a table")
    extra = sorted(set(table) - set(WALK_CONTROLLER_KEYS))
    if extra:
        raise ParameterError(
            f"{validate.quote(source)}: unknown key(s) in [controller]: {', '.join(map(validate.quote, extra))}; "
            f"allowed: {', '.join(WALK_CONTROLLER_KEYS)}"
        )
    return {key: validate.number(f"[controller] {key}", value, error=ParameterError) for key, value in table.items()}


# --------------------------------------------------------------------------- the rotary MR knee


MRF132DG_YIELD_STRESS: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (50e3, 15e3),
    (100e3, 30e3),
    (150e3, 38e3),
    (200e3, 43e3),
    (250e3, 47e3),
)
"""LORD MRF-132DG's yield stress against field, ``(H [A/m], tau_y [Pa])``, read from the curve of LORD's product
bulletin (MRF-132DG Magneto-Rheological Fluid, LORD Corporation, DS7015; about +-2 kPa as read). The rotary
preset's ``yield_saturation`` and ``yield_field`` are a least-squares fit of ``tau_s (1 - exp(-H / H_s))`` to it
(``tests/symbolic/test_rotary_knee.py`` refits them)."""


@dataclass(frozen=True)
class RotaryKneeParams:
    """A rotary MR knee: a multi-plate MR brake (:mod:`prosthesis_sym.symbolic.rotary_knee`), SI units.

    Attributes
    ----------
    surfaces : float [-]
        Shear surfaces (fluid films between rotor and stator plates): a whole number >= 1.
    r_inner, r_outer : float [m]
        Inner and outer radius of the sheared annulus (r_inner < r_outer).
    gap : float [m]
        Fluid gap between adjacent plates.
    plate_thickness : float [m]
        Steel plate thickness (surfaces + 1 plates).
    r_coil : float [m]
        Mean radius of the coil, beyond the plates (r_outer < r_coil).
    r_housing : float [m]
        Mean radius of the steel housing wall, beyond the coil (r_coil < r_housing).
    housing_wall : float [m]
        Thickness of the housing wall and its end caps: the flux return, which saturates first.
    yield_saturation, yield_field : float [Pa], [A/m]
        The fluid's yield stress fit ``tau_y = yield_saturation (1 - exp(-|H| / yield_field))``.
    viscosity : float [Pa s]
        The fluid's off-state viscosity.
    fluid_permeability : float [-]
        The fluid's relative permeability.
    fluid_density : float [kg/m^3]
    yield_rate : float [rad/s]
        Knee rate of the smooth yield ``tanh(omega / yield_rate)``.
    seal_torque : float [N m]
        Friction of the seals and bearings.
    turns : float [-]
        Coil turns.
    steel_permeability : float [-]
        Relative permeability of the steel path.
    steel_saturation : float [T]
        Flux density at which the housing wall saturates.
    steel_density : float [kg/m^3]
    wire_diameter : float [m]
        Copper wire diameter.
    wire_resistivity : float [ohm m]
        Copper resistivity.
    copper_density : float [kg/m^3]
    current_max : float [A]
        Largest coil current the driver gives.
    voltage_max : float [V]
        The driver's supply voltage: the largest voltage across the coil.
    name : str
    """

    surfaces: float
    r_inner: float
    r_outer: float
    gap: float
    plate_thickness: float
    r_coil: float
    r_housing: float
    housing_wall: float
    yield_saturation: float
    yield_field: float
    viscosity: float
    fluid_permeability: float
    fluid_density: float
    yield_rate: float
    seal_torque: float
    turns: float
    steel_permeability: float
    steel_saturation: float
    steel_density: float
    wire_diameter: float
    wire_resistivity: float
    copper_density: float
    current_max: float
    voltage_max: float
    name: str = "custom"

    def __post_init__(self) -> None:
        _check_entries(self, layout.ROTARY_KNEE_PARAMETERS)
        plausible("current_max", "current_max", self.current_max)
        plausible("voltage_max", "voltage_max", self.voltage_max)
        if self.surfaces != int(self.surfaces):
            raise ParameterError(f"surfaces must be a whole number of shear surfaces, got {self.surfaces}")
        for inner, outer in (("r_inner", "r_outer"), ("r_outer", "r_coil"), ("r_coil", "r_housing")):
            a, b = getattr(self, inner), getattr(self, outer)
            if not a < b:
                raise ParameterError(f"{inner} = {a:g} m must be less than {outer} = {b:g} m")

    @staticmethod
    def names() -> tuple[str, ...]:
        """Parameter names in the public order of the generated rotary knee functions (driver limits excluded)."""
        return layout.ROTARY_KNEE_PARAMETERS.names

    def vector(self) -> tuple[float, ...]:
        """Values in the order of :meth:`names`."""
        return layout.values_of(layout.ROTARY_KNEE_PARAMETERS, self)

    def as_dict(self) -> dict[str, float]:
        """Values keyed as the parameter file's ``[knee.rotary]``, the driver's limits included."""
        return {
            **dict(zip(self.names(), self.vector())),
            "current_max": self.current_max,
            "voltage_max": self.voltage_max,
        }


_ROTARY_KNEE = dict(
    surfaces=20.0,
    r_inner=0.028,
    r_outer=0.045,
    gap=1e-4,
    plate_thickness=4e-4,
    r_coil=0.048,
    r_housing=0.051,
    housing_wall=3.5e-3,
    yield_saturation=57.4e3,
    yield_field=143e3,
    viscosity=0.112,
    fluid_permeability=5.0,
    fluid_density=3050.0,
    yield_rate=0.5,
    seal_torque=0.3,
    turns=56.0,
    steel_permeability=1000.0,
    steel_saturation=1.5,
    steel_density=7850.0,
    wire_diameter=4e-4,
    wire_resistivity=1.72e-8,
    copper_density=8960.0,
    current_max=3.2,
    voltage_max=24.0,
)

ROTARY_KNEE_PRESETS: dict[str, dict[str, float]] = {"rotary": _ROTARY_KNEE}
"""Named rotary knees, keyed by name: the values of :class:`RotaryKneeParams` (a new preset is one entry here).

``rotary``: LORD MRF-132DG (:data:`MRF132DG_YIELD_STRESS`; off-state viscosity 0.112 Pa s at 40 C, density
3.05 g/cm^3, relative permeability about 5 in its linear range, all from LORD's product bulletin) sheared in
20 films of 0.1 mm between 21 steel plates 0.4 mm thick, an annulus from 28 to 45 mm; 56 turns of 0.4 mm
copper at up to 3.2 A from a 24 V driver, a 3.5 mm low-carbon steel housing of 51 mm mean radius (saturating
at 1.5 T, relative permeability 1000), 0.3 N m of seal friction. Sized for at most 2 N m at 6 rad/s without
current and at least 50 N m of yield torque at 3.2 A, with a coil lag L/R under 15 ms (``prosthesis-sym show
rotary-knee`` prints its figures as the tool computes them; ``tests/symbolic/test_rotary_knee.py`` checks them).
"""

KNEE_ACTUATORS = ("paper", *ROTARY_KNEE_PRESETS)
"""What ``[knee] actuator`` may name: ``paper``, the paper's linear damper (:class:`DamperParams` through the
knee mount; the default of every command that reproduces the paper), or a rotary knee preset."""


def with_knee(params: ParameterSet, actuator: str) -> ParameterSet:
    """``params`` with the knee ``actuator`` of :data:`KNEE_ACTUATORS` (``--knee``): ``paper`` takes the rotary knee
    away (the damper walks), a rotary preset puts it in, unless ``params`` already has that preset (its
    ``[knee.rotary]`` overrides are kept).

    Raises
    ------
    ParameterError
        An unknown actuator.
    """
    actuator = validate.one_of("--knee", actuator, KNEE_ACTUATORS, error=ParameterError)
    if actuator == "paper":
        return dataclasses.replace(params, rotary_knee=None)
    current = params.rotary_knee
    if current is not None and current.name.split(" + ")[0] == actuator:
        return params
    return dataclasses.replace(params, rotary_knee=rotary_knee_preset(actuator))


def rotary_knee_preset(name: str = "rotary") -> RotaryKneeParams:
    """A named rotary knee from :data:`ROTARY_KNEE_PRESETS`."""
    name = validate.one_of("rotary knee preset", name, ROTARY_KNEE_PRESETS, error=ParameterError)
    return RotaryKneeParams(**ROTARY_KNEE_PRESETS[name], name=name)


def _rotary_knee_from(knee_data: dict[str, Any], source: str) -> RotaryKneeParams | None:
    """Pop ``actuator`` and the ``[knee.rotary]`` table from ``knee_data``: the rotary knee, or None for the paper's."""
    actuator = validate.one_of(
        "[knee] actuator", knee_data.pop("actuator", "paper"), KNEE_ACTUATORS, error=ParameterError
    )
    overrides = knee_data.pop("rotary", None)
    if actuator == "paper":
        if overrides is not None:
            raise ParameterError(
                f'{validate.quote(source)}: [knee.rotary] only applies with [knee] actuator = "rotary"'
            )
        return None
    if overrides is None:
        overrides = {}
    if not isinstance(overrides, Mapping):
        raise ParameterError(f"{validate.quote(source)}: [knee] rotary must be a table")
    allowed = set(_ROTARY_KNEE)
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        raise ParameterError(
            f"{validate.quote(source)}: unknown key(s) in [knee.rotary]: {', '.join(map(validate.quote, unknown))}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )
    base = ROTARY_KNEE_PRESETS[actuator]
    return RotaryKneeParams(**{**base, **overrides}, name=f"{actuator} + {source}" if overrides else actuator)


# --------------------------------------------------------------------------- the prosthesis as a measured device


@dataclass(frozen=True)
class ShankPart:
    """One part of a prosthetic shank: a uniform rod (a point when ``length`` is 0) centred on the shank's axis.

    Attributes
    ----------
    name : str
    mass : float [kg]
    com : float [m]
        Distance of the part's centre from the knee axis, along the shank.
    length : float [m]
        The rod's length: its own inertia about its centre is ``mass length^2 / 12`` (in the sagittal plane, the
        same whichever way the rod points).
    """

    name: str
    mass: float
    com: float
    length: float = 0.0


def shank_of_parts(parts: tuple[ShankPart, ...]) -> tuple[float, float, float]:
    """The shank's mass [kg], CoM distance from the knee axis [m] and inertia about its CoM [kg m^2].

    The parts' masses add; the CoM is their mass-weighted mean; the inertia is each part's own
    (``m L^2 / 12``) plus ``m d^2`` for its centre's distance ``d`` from the shank's CoM (parallel axes).

    >>> mass, com, inertia = shank_of_parts((ShankPart("a", 1.0, 0.1), ShankPart("b", 1.0, 0.3, 0.2)))
    >>> mass, round(com, 12), round(inertia, 12)
    (2.0, 0.2, 0.023333333333)
    """
    if not parts:
        raise ParameterError("a shank needs at least one part")
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * p.com for p in parts) / mass
    inertia = sum(p.mass * p.length**2 / 12.0 + p.mass * (p.com - com) ** 2 for p in parts)
    return mass, com, inertia


def _rod(name: str, mass: float, top: float, bottom: float) -> ShankPart:
    """A uniform rod from ``top`` to ``bottom`` [m] below the knee axis."""
    return ShankPart(name, mass, 0.5 * (top + bottom), bottom - top)


_TYPICAL_ANKLE = WINTER_SEGMENTS[1].length_fraction * PAPER_HEIGHT
_TYPICAL_FOOT_HEIGHT = -WALKING_FRACTIONS["sole_y"] * PAPER_HEIGHT
_TYPICAL_KNEE_UNIT = 0.20

TYPICAL_SHANK_PARTS: tuple[ShankPart, ...] = (
    _rod("MR knee unit (actuator, electronics, battery)", 1.40, 0.0, _TYPICAL_KNEE_UNIT),
    _rod("pylon with its two tube adapters", 0.25, _TYPICAL_KNEE_UNIT, _TYPICAL_ANKLE),
    ShankPart(
        "carbon foot, foot shell and shoe",
        0.90,
        _TYPICAL_ANKLE + 0.5 * _TYPICAL_FOOT_HEIGHT,
        WINTER_SEGMENTS[2].length_fraction * PAPER_HEIGHT,
    ),
)
"""The parts of the ``typical`` device's shank, built for the paper's subject (1.77 m): the knee axis where the
sound knee is, the ankle Winter's shank length below it (0.246 H = 0.435 m), the sole Winter's foot height below
the ankle (0.039 H).

- the MR knee unit: 1.40 kg, a rod from the knee axis to 0.20 m below it. Commercial microprocessor knees
  weigh about 1.2 to 1.6 kg; 1.40 kg and the 0.20 m are a typical figure, not from a datasheet;
- the pylon (a 30 mm tube) with its two tube adapters: 0.25 kg, a rod from the knee unit to the ankle (a
  typical figure, not from a datasheet);
- the carbon foot in its foot shell, with a shoe: 0.90 kg (a typical figure, not from a datasheet), its centre
  halfway down the foot's height, a rod as long as Winter's foot (0.152 H) for its own inertia; its forward
  offset from the shank's axis (a few cm) is left out, as the chain puts every segment's CoM on its axis.

The whole (:func:`shank_of_parts`) is 2.55 kg: heavier than the 1.33 kg of the unloaded prostheses Hale (1990)
measured, 39.1 % of the sound shank's mass (S. A. Hale, "Analysis of the swing phase dynamics and muscular effort
of the above-knee amputee for varying prosthetic shank loads", Prosthetics and Orthotics International 14(3),
125-135), as an MR knee with its battery outweighs the knees of 1990; about half of the sound shank and foot of
the paper's subject (Winter: 0.061 of 80 kg, 4.9 kg).
"""


_RESIDUAL_FRACTION = validate.Bound(0.0, 1.0, "-", low_open=True)
_TOLERANCE = validate.Bound(0.0, 1.0, "-", high_open=True)


DAMPER_TOLERANCE_GROUPS: tuple[tuple[str, ...], ...] = (
    ("c0a",),
    ("c0b",),
    ("c1a",),
    ("c1b",),
    ("alpha_a",),
    ("alpha_b",),
    ("k0",),
    ("k1",),
    ("gamma", "beta"),
    ("A",),
    ("eta",),
)
"""Groups of damper coefficients that a damper tolerance (:attr:`DeviceTolerance.damper`, a sweep's
``--damper-tolerance``) varies, one factor per group: ``gamma`` and ``beta`` share one (the model is dissipative
only for ``gamma >= |beta|``); the exponent ``n``, the accumulator offset ``x0`` and ``v_max`` are not
tolerance-bearing coefficients."""


@dataclass(frozen=True)
class DeviceTolerance:
    """Relative tolerance of each measured value of a :class:`DeviceParams`, in [0, 1) (0.02 = +-2 %).

    The defaults say how well a prosthetist's bench measures each part (typical figures, not from a standard):

    Attributes
    ----------
    shank_mass : float [-]
        0.02: a scale.
    shank_com : float [-]
        0.03: a balance (knife-edge) test of the shank.
    shank_inertia : float [-]
        0.05: a pendulum test of the shank swinging about the knee axis.
    knee_friction : float [-]
        0.10: the pendulum test's decay.
    socket_mass : float [-]
        0.02: a scale.
    residual_fraction : float [-]
        0.05: a tape from the greater trochanter to the residual limb's end, against the thigh's length.
    damper : float [-]
        0.10: each damper coefficient (the sweep's damper tolerance).
    """

    shank_mass: float = 0.02
    shank_com: float = 0.03
    shank_inertia: float = 0.05
    knee_friction: float = 0.10
    socket_mass: float = 0.02
    residual_fraction: float = 0.05
    damper: float = 0.10

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = validate.bounded(f"tolerance {f.name}", getattr(self, f.name), _TOLERANCE, error=ParameterError)
            object.__setattr__(self, f.name, value)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


DEVICE_MEASURED = (
    "shank_mass",
    "shank_com",
    "shank_inertia",
    "shank_length",
    "knee_friction",
    "socket_mass",
    "residual_fraction",
)
"""The keys of a ``[device]`` table's measured values (besides ``preset``, ``[device.damper]`` and
``[device.tolerance]``)."""


@dataclass(frozen=True)
class DeviceParams:
    """The prosthesis as a measured device: its shank (pylon, knee and foot together), knee friction, socket and
    damper, and the subject's residual limb, each measured value with its tolerance.

    Attributes
    ----------
    shank_mass : float [kg]
        The prosthetic shank's mass: knee unit, pylon and foot (with its shell and shoe).
    shank_com : float [m]
        Its CoM's distance from the knee axis (0 < shank_com <= shank_length).
    shank_inertia : float [kg m^2]
        Its moment of inertia about its CoM (sagittal plane).
    shank_length : float [m]
        The knee axis to the sole: the build height the CoM must lie within.
    knee_friction : float [N m s/rad]
        The knee's viscous friction, the leg's beta2.
    socket_mass : float [kg]
        The socket with its liner and adapter (>= 0), carried by the thigh (:func:`device_leg`).
    residual_fraction : float [-]
        The residual limb's length as a fraction of the thigh (hip to knee axis), in (0, 1].
    damper : DamperParams
        The device's MR damper (``[device.damper]``: a preset of :data:`DAMPER_PRESETS` with overrides).
    tolerance : DeviceTolerance
        The relative tolerance of each measured value.
    name : str
    """

    shank_mass: float
    shank_com: float
    shank_inertia: float
    shank_length: float
    knee_friction: float
    socket_mass: float
    residual_fraction: float
    damper: DamperParams = dataclasses.field(default_factory=damper_preset)
    tolerance: DeviceTolerance = DeviceTolerance()
    name: str = "custom"

    def __post_init__(self) -> None:
        checked = {
            "shank_mass": plausible("m", "shank_mass", self.shank_mass),
            "shank_com": plausible("r", "shank_com", self.shank_com),
            "shank_inertia": plausible("inertia", "shank_inertia", self.shank_inertia),
            "shank_length": plausible("l", "shank_length", self.shank_length),
            "knee_friction": plausible("beta", "knee_friction", self.knee_friction),
            "socket_mass": validate.in_range(
                "socket_mass", self.socket_mass, 0.0, PLAUSIBLE["m"].high, unit="kg", error=ParameterError
            ),
            "residual_fraction": validate.bounded(
                "residual_fraction", self.residual_fraction, _RESIDUAL_FRACTION, error=ParameterError
            ),
        }
        for key, value in checked.items():
            object.__setattr__(self, key, value)
        if self.shank_com > self.shank_length:
            raise ParameterError(
                f"shank_com = {self.shank_com:g} m lies outside the shank: it must satisfy shank_com <= "
                f"shank_length = {self.shank_length:g} m"
            )
        if not isinstance(self.damper, DamperParams):
            raise ParameterError(f"the device's damper must be a DamperParams, got {type(self.damper).__name__}")
        if not isinstance(self.tolerance, DeviceTolerance):
            raise ParameterError(
                f"the device's tolerance must be a DeviceTolerance, got {type(self.tolerance).__name__}"
            )

    def measured(self) -> dict[str, float]:
        """The measured values keyed as the ``[device]`` table (:data:`DEVICE_MEASURED`)."""
        return {key: getattr(self, key) for key in DEVICE_MEASURED}

    def as_dict(self) -> dict[str, Any]:
        """The device for a report: its name, measured values, damper name and tolerances."""
        return {
            "name": self.name,
            **self.measured(),
            "damper": self.damper.name,
            "tolerance": self.tolerance.as_dict(),
        }

    def describe(self) -> str:
        """One line for a report."""
        return (
            f"device {self.name}: shank {self.shank_mass:.3g} kg, CoM {self.shank_com:.3g} m below the knee, "
            f"I {self.shank_inertia:.3g} kg m^2, knee friction {self.knee_friction:g} N m s/rad; socket "
            f"{self.socket_mass:g} kg on a residual limb of {self.residual_fraction:g} of the thigh; damper "
            f"{self.damper.name}"
        )


def _typical_device() -> dict[str, Any]:
    mass, com, inertia = shank_of_parts(TYPICAL_SHANK_PARTS)
    return {
        "shank_mass": mass,
        "shank_com": com,
        "shank_inertia": inertia,
        "shank_length": _TYPICAL_ANKLE + _TYPICAL_FOOT_HEIGHT,
        "knee_friction": _PAPER_BETA[1],
        "socket_mass": 0.9,
        "residual_fraction": 0.6,
        "damper": "paper",
    }


DEVICE_PRESETS: dict[str, dict[str, Any]] = {"typical": _typical_device()}
"""Named devices, keyed by name: the values of a ``[device]`` table (a new preset is one entry here).

``typical``: the shank of :data:`TYPICAL_SHANK_PARTS` (its mass, CoM and inertia computed from the parts by
:func:`shank_of_parts`, 2.55 kg, 0.25 m, 0.087 kg m^2), as long as the paper's subject's shank and foot; the
paper's knee friction (0.175 N m s/rad) and damper; a socket of 0.9 kg on a residual limb of 0.6 of the thigh
(a mid-length transfemoral limb; both typical figures, not from a datasheet); the tolerances of
:class:`DeviceTolerance`.
"""


def device_preset(name: str = "typical") -> DeviceParams:
    """A named device from :data:`DEVICE_PRESETS`."""
    name = validate.one_of("device preset", name, DEVICE_PRESETS, error=ParameterError)
    values = dict(DEVICE_PRESETS[name])
    damper = damper_preset(values.pop("damper"))
    return DeviceParams(**values, damper=damper, name=name)


def device_leg(height: float, body_mass: float, device: DeviceParams) -> LegParams:
    """The two-segment leg of a subject wearing ``device``: the residual thigh with its socket, and the device's
    shank.

    The thigh is Winter's thigh row scaled to the subject, of length ``L = 0.245 height``, cut at the residual
    fraction ``f``: the residual limb, ``f L`` long, has ``f`` of Winter's thigh mass (mass in proportion to the
    length: a first approximation, which underestimates a short limb, the thigh being thicker near the hip), its
    CoM at Winter's fraction (0.433) of the residual length and its radius of gyration Winter's fraction (0.323) of
    it. The socket is a point mass at the residual limb's end (its distal cup and adapter are its heaviest
    parts). The thigh's mass, CoM and inertia about its CoM combine the two (parallel axes). The thigh's length
    l1 is the whole Winter thigh: the knee axis sits where the sound knee is. Its friction beta1 is the paper's.
    With ``f = 1`` and no socket, the thigh is :func:`scaled_leg`'s with its inertia (``with_inertia=True``).

    The shank is the device's: its mass, CoM, inertia and the knee's friction (beta2).

    Parameters
    ----------
    height : float [m]
        Body height.
    body_mass : float [kg]
        Body mass.
    device : DeviceParams

    Returns
    -------
    LegParams
        Two segments, named after the device and the subject.
    """
    height = plausible("height", "height", height)
    body_mass = plausible("body_mass", "body_mass", body_mass)
    thigh = WINTER_SEGMENTS[0]
    length = thigh.length_fraction * height
    residual = device.residual_fraction * length
    limb_mass = device.residual_fraction * thigh.mass_fraction * body_mass
    limb_com = thigh.com_fraction * residual
    limb_inertia = limb_mass * (thigh.gyration_fraction * residual) ** 2
    socket = device.socket_mass
    mass = limb_mass + socket
    com = (limb_mass * limb_com + socket * residual) / mass
    inertia = limb_inertia + limb_mass * (limb_com - com) ** 2 + socket * (residual - com) ** 2
    return LegParams(
        m=(mass, device.shank_mass),
        l=(length,),
        r=(com, device.shank_com),
        inertia=(inertia, device.shank_inertia),
        beta=(_PAPER_BETA[0], device.knee_friction),
        g=GRAVITY,
        name=f"device {device.name} on {height:g} m, {body_mass:g} kg",
    )


def _device_from(table: Mapping[str, Any], source: str) -> DeviceParams:
    """The :class:`DeviceParams` of a ``[device]`` table: a preset, its overrides, ``[device.damper]`` and
    ``[device.tolerance]``."""
    where = validate.quote(source)
    data = dict(table)
    preset = validate.one_of("[device] preset", data.pop("preset", "typical"), DEVICE_PRESETS, error=ParameterError)
    base = dict(DEVICE_PRESETS[preset])
    damper_table = data.pop("damper", None)
    tolerance_table = data.pop("tolerance", {})
    for key, sub in (("damper", damper_table), ("tolerance", tolerance_table)):
        if sub is not None and not isinstance(sub, Mapping):
            raise ParameterError(f"{where}: [device] {key} must be a table ([device.{key}])")
    unknown = sorted(set(data) - set(DEVICE_MEASURED))
    if unknown:
        raise ParameterError(
            f"{where}: unknown key(s) in [device]: {', '.join(map(validate.quote, unknown))}; "
            f"allowed: preset, {', '.join(DEVICE_MEASURED)}, and the tables [device.damper], [device.tolerance]"
        )
    unknown = sorted(set(tolerance_table) - {f.name for f in dataclasses.fields(DeviceTolerance)})
    if unknown:
        raise ParameterError(
            f"{where}: unknown key(s) in [device.tolerance]: {', '.join(map(validate.quote, unknown))}; "
            f"allowed: {', '.join(f.name for f in dataclasses.fields(DeviceTolerance))}"
        )
    if damper_table is None:
        damper = damper_preset(base["damper"])
    else:
        damper = _damper_from({"preset": base["damper"], **damper_table}, source, "[device.damper]")
    base.pop("damper")
    changed = bool(data) or bool(tolerance_table) or damper_table is not None
    try:
        return DeviceParams(
            **{**base, **data},
            damper=damper,
            tolerance=DeviceTolerance(**tolerance_table),
            name=f"{preset} + {source}" if changed else preset,
        )
    except ParameterError as exc:
        raise ParameterError(f"{where}: [device] {exc}") from None


_SHANK_KEYS = ("m2", "r2", "I2", "beta2")


def _device_leg_from(leg_data: dict[str, Any], device: DeviceParams, source: str) -> LegParams:
    """The ``[leg]`` table beside a ``[device]``: the subject (height, body_mass) and overrides of the thigh."""
    where = validate.quote(source)
    if "preset" in leg_data:
        raise ParameterError(f"{where}: [leg] preset does not apply with [device]: the leg is the device's")
    segments = _check_segments(leg_data.pop("segments", 2))
    if segments != 2:
        raise ParameterError(f"{where}: with [device] the leg has 2 segments (thigh, shank), got segments = {segments}")
    shank = [key for key in _SHANK_KEYS if key in leg_data]
    if shank:
        raise ParameterError(
            f"{where}: [leg] {', '.join(shank)}: with [device] the shank is the device's; set [device] shank_mass, "
            "shank_com, shank_inertia, knee_friction instead"
        )
    height = leg_data.pop("height", PAPER_HEIGHT)
    body_mass = leg_data.pop("body_mass", PAPER_BODY_MASS)
    base = device_leg(height, body_mass, device)
    allowed = set(LegParams.names(2)) - set(_SHANK_KEYS)
    unknown = sorted(set(leg_data) - allowed)
    if unknown:
        raise ParameterError(
            f"{where}: unknown key(s) in [leg]: {', '.join(map(validate.quote, unknown))}; with [device] allowed: "
            f"segments, height, body_mass, {', '.join(n for n in LegParams.names(2) if n in allowed)}"
        )
    if not leg_data:
        return base
    return LegParams.from_dict({**base.as_dict(), **leg_data}, 2, name=f"{base.name} + {source}")


def load_device_table(path: str | Path) -> tuple[dict[str, Any], str]:
    """The ``[device]`` table of a device file (``--device``; ``-``: standard input) and the file's source name.

    Raises
    ------
    ParameterError
        An unreadable file, invalid TOML, a table other than ``[device]``, or no ``[device]``.
    """
    data, source = validate.read_toml(path, error=ParameterError)
    other = sorted(set(data) - {"device"})
    if other:
        raise ParameterError(
            f"{validate.quote(source)}: a device file holds one [device] table, not {', '.join(map(validate.quote, other))}"
        )
    table = data.get("device")
    if not isinstance(table, Mapping):
        raise ParameterError(f"{validate.quote(source)}: a device file needs a [device] table")
    return dict(table), source
