"""Names, units and order of every model vector, defined once.

Each vector the toolkit passes between layers (a model's parameters, states,
inputs and outputs) is a :class:`Layout`: an ordered tuple of
:class:`Entry`, each with its name (the symbol of MODEL.md and the
parameter-file key), unit, sign (what values are physical, and the SymPy
assumption of its symbol) and, for parameters, the attribute of the
parameter dataclass that holds it. Everything else is derived from here:

- :class:`~prosthesis_sym.parameters.LegParams`, ``DamperParams`` and
  ``KneeMount``: their ``names()``, ``vector()``, ``from_dict`` and validation;
- the SymPy symbols of :mod:`prosthesis_sym.symbolic` (names and assumptions);
- the generated functions' argument descriptions (``generated/manifest.json``
  and the C header's layout comment) and the manifest's ``parameter_order``;
- the runtime's indices (``knee_state(2).index("theta2")``) and sizes.

No literal index or size of a model vector belongs anywhere else. This module
imports nothing of the package.

>>> leg_parameters(2).names
('m1', 'm2', 'l1', 'r1', 'r2', 'I1', 'I2', 'beta1', 'beta2', 'g')
>>> knee_state(2).index("theta2"), knee_state(2).size
(2, 7)
>>> KNEE_OUTPUTS.labels[5]
'tau_d [N m]'
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Entry",
    "Layout",
    "SIGNS",
    "leg_parameters",
    "leg_state",
    "leg_input",
    "leg_acceleration",
    "DAMPER_PARAMETERS",
    "DAMPER_STATE",
    "DAMPER_DRIVE",
    "DAMPER_VOLTAGE",
    "DAMPER_FORCE",
    "KNEE_MOUNT",
    "knee_parameters",
    "knee_state",
    "knee_torque_input",
    "KNEE_HIP",
    "KNEE_OUTPUTS",
    "WALK_COORDINATES",
    "WALK_LEG_SEGMENTS",
    "WALK_BODY",
    "WALK_INPUT",
    "WALK_KNEE_TORQUE",
    "WALK_OUTPUTS",
    "ROTARY_KNEE_PARAMETERS",
    "ROTARY_KNEE_RATE",
    "ROTARY_KNEE_CURRENT",
    "ROTARY_KNEE_VOLTAGE",
    "ROTARY_KNEE_TORQUE",
    "ROTARY_KNEE_POWER",
    "ROTARY_KNEE_MASS",
    "walk_state",
    "walk_torque_state",
    "walk_parameters",
    "WALK_COIL",
    "walk_rotary_state",
    "walk_rotary_parameters",
    "WALK_STATES",
    "walk_actuator_state",
    "walk_actuator_parameters",
    "values_of",
    "fields_from",
]

SIGNS = ("positive", "nonnegative", "real")
"""What values of an entry are physical: > 0, >= 0, or any finite number."""


@dataclass(frozen=True)
class Entry:
    """One entry of a model vector.

    Attributes
    ----------
    name : str
        Symbol name (MODEL.md), parameter-file key, and SymPy symbol name.
    unit : str
        SI unit, ``-`` for dimensionless.
    description : str
        What it is, in a few words.
    sign : {"positive", "nonnegative", "real"}
        Physical values, and the SymPy assumption of the symbol.
    field : str or None
        Attribute of the parameter dataclass that holds the value.
    index : int or None
        Position within that attribute when it is a tuple (``m[0]`` is m1).
    """

    name: str
    unit: str
    description: str
    sign: str = "real"
    field: str | None = None
    index: int | None = None

    def __post_init__(self) -> None:
        if self.sign not in SIGNS:
            raise ValueError(f"{self.name}: sign must be one of {SIGNS}, got {self.sign!r}")

    @property
    def label(self) -> str:
        """``name [unit]``, as the manifest and the C header print it."""
        return f"{self.name} [{self.unit}]"


@dataclass(frozen=True)
class Layout:
    """An ordered model vector: its entries and how to look them up."""

    name: str
    entries: tuple[Entry, ...]

    def __post_init__(self) -> None:
        names = [e.name for e in self.entries]
        if len(set(names)) != len(names):
            raise ValueError(f"layout {self.name} repeats a name: {names}")

    def __iter__(self) -> Iterator[Entry]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def __add__(self, other: Layout) -> Layout:
        return Layout(f"{self.name} + {other.name}", self.entries + other.entries)

    @property
    def size(self) -> int:
        return len(self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries)

    @property
    def labels(self) -> tuple[str, ...]:
        """``name [unit]`` of every entry."""
        return tuple(e.label for e in self.entries)

    def index(self, name: str) -> int:
        """Position of entry ``name``; KeyError naming the layout if absent."""
        for i, entry in enumerate(self.entries):
            if entry.name == name:
                return i
        raise KeyError(f"{name!r} is not an entry of {self.name} ({', '.join(self.names)})")

    def entry(self, name: str) -> Entry:
        return self.entries[self.index(name)]

    def select(self, field: str) -> tuple[Entry, ...]:
        """Entries held by dataclass attribute ``field``, in order."""
        return tuple(e for e in self.entries if e.field == field)


def values_of(layout: Layout, obj: Any) -> tuple[float, ...]:
    """The values of ``obj``'s attributes in the order of ``layout`` (the public parameter vector)."""
    out = []
    for e in layout:
        value = getattr(obj, e.field or e.name)
        out.append(float(value if e.index is None else value[e.index]))
    return tuple(out)


def fields_from(layout: Layout, values: Mapping[str, Any]) -> dict[str, Any]:
    """Dataclass keyword arguments from a mapping keyed by entry name (tuples for indexed fields)."""
    grouped: dict[str, Any] = {}
    for e in layout:
        field = e.field or e.name
        if e.index is None:
            grouped[field] = values[e.name]
        else:
            grouped.setdefault(field, []).append(values[e.name])
    return {k: tuple(v) if isinstance(v, list) else v for k, v in grouped.items()}


# --------------------------------------------------------------------------- leg


def _indexed(prefix: str, count: int, unit: str, description: str, sign: str, field: str) -> tuple[Entry, ...]:
    return tuple(Entry(f"{prefix}{i + 1}", unit, f"{description} {i + 1}", sign, field, i) for i in range(count))


def leg_parameters(segments: int) -> Layout:
    """``p`` of the leg functions: ``(m1..mN, l1..l(N-1), r1..rN, I1..IN, beta1..betaN, g)``."""
    n = segments
    return Layout(
        "leg parameters",
        (
            *_indexed("m", n, "kg", "mass of segment", "positive", "m"),
            *_indexed("l", n - 1, "m", "length (joint to joint) of segment", "positive", "l"),
            *_indexed("r", n, "m", "distance from the proximal joint to the CoM of segment", "positive", "r"),
            *_indexed("I", n, "kg m^2", "moment of inertia about the CoM of segment", "nonnegative", "inertia"),
            *_indexed(
                "beta", n, "N m s/rad", "viscous friction on the absolute rate of segment", "nonnegative", "beta"
            ),
            Entry("g", "m/s^2", "gravity", "positive", "g"),
        ),
    )


def leg_state(segments: int) -> Layout:
    """``x`` of the leg: ``(theta1, omega1, theta2, omega2, ...)``, absolute angles from the downward vertical."""
    entries = []
    for i in range(1, segments + 1):
        entries += [
            Entry(f"theta{i}", "rad", f"absolute angle of segment {i}"),
            Entry(f"omega{i}", "rad/s", f"absolute angular rate of segment {i}"),
        ]
    return Layout("leg state", tuple(entries))


def leg_input(segments: int) -> Layout:
    """``u`` of the leg: generalized forces on the absolute angles (tau2 is the knee torque on the shank)."""
    return Layout(
        "leg input", tuple(Entry(f"tau{i}", "N m", f"generalized force on theta{i}") for i in range(1, segments + 1))
    )


def leg_acceleration(segments: int) -> Layout:
    """The accelerations ``qdd``: ``alpha_i = d omega_i / dt``."""
    return Layout(
        "leg acceleration",
        tuple(Entry(f"alpha{i}", "rad/s^2", f"angular acceleration of segment {i}") for i in range(1, segments + 1)),
    )


# --------------------------------------------------------------------------- damper

DAMPER_PARAMETERS = Layout(
    "damper parameters",
    (
        Entry("c0a", "N s/m", "viscous damping at large velocity, at 0 V", "positive"),
        Entry("c0b", "N s/(m V)", "growth of c0 with the filtered voltage u", "nonnegative"),
        Entry("c1a", "N s/m", "viscous damping at low velocity, at 0 V", "positive"),
        Entry("c1b", "N s/(m V)", "growth of c1 with u", "nonnegative"),
        Entry("alpha_a", "N/m", "hysteretic stiffness at 0 V", "nonnegative"),
        Entry("alpha_b", "N/(m V)", "growth of alpha with u", "nonnegative"),
        Entry("k0", "N/m", "stiffness at large velocity", "positive"),
        Entry("k1", "N/m", "accumulator stiffness", "nonnegative"),
        Entry("x0", "m", "accumulator spring's initial displacement", "real"),
        Entry("gamma", "1/m^2", "hysteresis shape", "nonnegative"),
        Entry("beta", "1/m^2", "hysteresis shape (mu in the paper)", "real"),
        Entry("A", "-", "hysteresis scale", "positive"),
        Entry("n", "-", "hysteresis exponent (>= 1)", "positive"),
        Entry("eta", "1/s", "rate of the first-order coil filter", "positive"),
    ),
)
"""``p`` of the damper functions (the limit ``v_max`` is not a model parameter)."""

DAMPER_STATE = Layout(
    "damper state",
    (
        Entry("y", "m", "internal displacement"),
        Entry("z", "m", "evolutionary hysteretic variable"),
        Entry("u", "V", "filtered coil voltage"),
    ),
)

DAMPER_DRIVE = Layout(
    "damper drive",
    (
        Entry("x", "m", "piston displacement"),
        Entry("xdot", "m/s", "piston rate"),
    ),
)

DAMPER_VOLTAGE = Layout("damper voltage", (Entry("v", "V", "commanded coil voltage"),))

DAMPER_FORCE = Layout("damper force", (Entry("F", "N", "damper force on the piston, c1 ydot + k1 (x - x0)"),))


# --------------------------------------------------------------------------- knee (leg + damper)

KNEE_MOUNT = Layout(
    "knee mount",
    (
        Entry("moment_arm", "m", "lever arm a of the piston about the knee", "positive"),
        Entry("x_mid", "m", "piston displacement with the knee straight", "real"),
        Entry("stop_angle", "rad", "knee flexion at which the extension stop engages", "real"),
        Entry("stop_stiffness", "N m/rad", "stiffness of the extension stop (0: no stop)", "nonnegative"),
        Entry("stop_damping", "N m s/rad", "damping of the extension stop while engaged", "nonnegative"),
        Entry("stop_smoothing", "rad", "width of the stop's smooth engagement", "positive"),
    ),
)
"""The knee: how the damper is mounted across it and its extension stop; follows the leg and damper parameters
in the knee's ``p``."""


def knee_parameters(segments: int) -> Layout:
    """``p`` of the knee functions: leg, damper, then mount parameters."""
    return Layout("knee parameters", (leg_parameters(segments) + DAMPER_PARAMETERS + KNEE_MOUNT).entries)


def knee_state(segments: int) -> Layout:
    """``x`` of ``knee_mr_ode``: the leg state, then the damper state."""
    return Layout("knee state", (leg_state(segments) + DAMPER_STATE).entries)


def knee_torque_input(segments: int) -> Layout:
    """``tau`` of ``knee_torque_ode``: ideal actuator torques on the distal angles (tau2 first)."""
    return Layout("knee torque input", leg_input(segments).entries[1:])


KNEE_HIP = Layout("hip", (Entry("alpha1", "rad/s^2", "prescribed thigh angular acceleration"),))

KNEE_OUTPUTS = Layout(
    "knee outputs",
    (
        Entry("phi", "rad", "knee flexion theta1 - theta2"),
        Entry("phidot", "rad/s", "knee flexion rate"),
        Entry("x", "m", "piston displacement"),
        Entry("xdot", "m/s", "piston rate"),
        Entry("F", "N", "damper force on the piston"),
        Entry("tau_d", "N m", "damper torque on the shank, Q2 = -a F"),
        Entry("S", "J", "energy stored in the damper's springs and hysteresis"),
        Entry("P", "W", "power into the damper, F xdot"),
        Entry("P_alpha", "W", "(d alpha/dt) z^2 / (2A), MODEL.md section 5"),
        Entry("tau_stop", "N m", "extension stop's torque on the shank"),
    ),
)
"""``y`` of ``knee_mr_outputs``."""


# --------------------------------------------------------------------------- the loaded leg (walking)

WALK_LEG_SEGMENTS = 3
"""The walking leg's segments: thigh (residual limb and socket), shank (pylon) and foot."""

WALK_COORDINATES = Layout(
    "walk coordinates",
    (
        Entry("hip_x", "m", "hip position, forward (the body's point mass)"),
        Entry("hip_y", "m", "hip height above the ground"),
        Entry("theta1", "rad", "thigh angle from the downward vertical, forward positive"),
        Entry("theta2", "rad", "shank angle from the downward vertical, forward positive"),
        Entry("theta3", "rad", "foot (sole) angle from the horizontal, toes up positive"),
    ),
)
"""Generalized coordinates q of the loaded leg (:mod:`prosthesis_sym.symbolic.walk`)."""

_WALK_RATES = {
    "hip_x": ("hip_vx", "m/s", "hip velocity, forward"),
    "hip_y": ("hip_vy", "m/s", "hip velocity, upward"),
    "theta1": ("omega1", "rad/s", "thigh angular rate"),
    "theta2": ("omega2", "rad/s", "shank angular rate"),
    "theta3": ("omega3", "rad/s", "foot angular rate"),
}


def walk_torque_state() -> Layout:
    """The rigid loaded leg's state: each coordinate followed by its rate (``hip_x, hip_vx, hip_y, ...``)."""
    entries = []
    for e in WALK_COORDINATES:
        name, unit, description = _WALK_RATES[e.name]
        entries += [e, Entry(name, unit, description)]
    return Layout("walk state", tuple(entries))


def walk_state() -> Layout:
    """``x`` of ``walk_mr_ode``: the rigid state (:func:`walk_torque_state`), then the damper state."""
    return Layout("walk MR state", (walk_torque_state() + DAMPER_STATE).entries)


WALK_COIL = Layout("walk coil", (Entry("coil_current", "A", "the rotary knee's coil current"),))
"""The rotary knee's state in the loaded leg: its coil current (``L(i) di/dt = v - R i``)."""


def walk_rotary_state() -> Layout:
    """``x`` of ``walk_rotary_ode``: the rigid state (:func:`walk_torque_state`), then the coil current."""
    return Layout("walk rotary state", (walk_torque_state() + WALK_COIL).entries)


WALK_INPUT = Layout(
    "walk input",
    (
        Entry("tau_hip", "N m", "the wearer's hip torque on the thigh (from the pelvis, held upright)"),
        Entry("force_x", "N", "external force on the body at the hip, forward (the other leg, the support)"),
        Entry("force_y", "N", "external force on the body at the hip, upward"),
    ),
)
"""``u`` of the walking functions: what the wearer and the world apply besides the prosthesis and the ground."""

WALK_KNEE_TORQUE = Layout(
    "walk knee torque",
    (Entry("tau_knee", "N m", "ideal actuator torque extending the knee (on the shank, its reaction on the thigh)"),),
)

WALK_BODY = Layout(
    "walk body",
    (
        Entry("body_mass", "kg", "body mass of the wearer, this leg included", "positive"),
        Entry("foot_com_x", "m", "foot CoM ahead of the ankle, in the foot's frame"),
        Entry("foot_com_y", "m", "foot CoM above the ankle, in the foot's frame (negative: below)"),
        Entry("heel_x", "m", "the sole's heel end ahead of the ankle (negative: behind)"),
        Entry("ball_x", "m", "the sole's ball-of-foot end ahead of the ankle"),
        Entry("sole_y", "m", "the sole's lowest point above the ankle, the sole level (negative: below)"),
        Entry("rollover_x", "m", "the sole's lowest point ahead of the ankle, the sole level"),
        Entry("rollover_radius", "m", "radius of the sole's roll-over arc", "positive"),
        Entry("knee_friction", "N m s/rad", "viscous friction of the knee joint on its flexion rate", "nonnegative"),
        Entry("ankle_stiffness", "N m/rad", "rotational stiffness of the prosthetic foot's ankle", "nonnegative"),
        Entry("ankle_damping", "N m s/rad", "rotational damping of the prosthetic foot's ankle", "nonnegative"),
        Entry("ankle_neutral", "rad", "ankle angle theta3 - theta2 at which the foot's spring is relaxed"),
        Entry("contact_stiffness", "N/m^3", "cubic ground stiffness of the sole's contact", "positive"),
        Entry(
            "contact_damping",
            "s/m",
            "ground damping of the sole's contact (multiplies the elastic force)",
            "nonnegative",
        ),
        Entry("friction_coefficient", "-", "ground friction coefficient", "nonnegative"),
        Entry("friction_speed", "m/s", "sliding speed over which friction develops (tanh)", "positive"),
        Entry("contact_smoothing", "m", "width of the smooth onset of the penetration depth", "positive"),
    ),
)
"""The loaded leg's parameters beyond the leg, damper and knee: the body, the foot, the ankle and the ground."""


def walk_parameters() -> Layout:
    """``p`` of the walking functions: the 3-segment leg, the body and ground, the damper, the knee mount.

    Of the leg's entries, ``r3`` and ``beta1..beta3`` do not enter the walking model: the foot's CoM is
    given in its own frame (``foot_com_x``, ``foot_com_y``) and the only joint friction is the knee's
    (``knee_friction``; the hip's belongs to the wearer).
    """
    return Layout(
        "walk parameters", (leg_parameters(WALK_LEG_SEGMENTS) + WALK_BODY + DAMPER_PARAMETERS + KNEE_MOUNT).entries
    )


def walk_rotary_parameters() -> Layout:
    """``p`` of the rotary knee's walking functions: :func:`walk_parameters` (all of them, the damper's unused, so
    that one subject's vector serves every knee), then :data:`ROTARY_KNEE_PARAMETERS`."""
    return Layout("walk rotary parameters", (walk_parameters() + ROTARY_KNEE_PARAMETERS).entries)


WALK_STATES = {"damper": walk_state, "torque": walk_torque_state, "rotary": walk_rotary_state}
"""The loaded leg's state by knee actuator (:data:`~prosthesis_sym.symbolic.walk.ACTUATORS`)."""


def walk_actuator_state(actuator: str) -> Layout:
    """``x`` of the loaded leg with ``actuator`` (``"damper"``, ``"torque"`` or ``"rotary"``)."""
    return WALK_STATES[actuator]()


def walk_actuator_parameters(actuator: str) -> Layout:
    """``p`` of the loaded leg with ``actuator``: :func:`walk_rotary_parameters` for the rotary knee, else
    :func:`walk_parameters`."""
    return walk_rotary_parameters() if actuator == "rotary" else walk_parameters()


WALK_OUTPUTS = Layout(
    "walk outputs",
    (
        Entry("phi", "rad", "knee flexion theta1 - theta2"),
        Entry("phidot", "rad/s", "knee flexion rate"),
        Entry("axial_load", "N", "pylon's axial load at the ankle, compression positive (the load cell)"),
        Entry("grf_x", "N", "ground reaction on the prosthetic foot, forward"),
        Entry("grf_y", "N", "ground reaction on the prosthetic foot, upward"),
        Entry("heel_y", "m", "height of the sole's heel end"),
        Entry("ball_y", "m", "height of the sole's ball end"),
        Entry("contact_x", "m", "the sole's contact point (the centre of pressure) ahead of the ankle, foot frame"),
        Entry("contact_vx", "m/s", "forward speed of the foot's material point at the contact (its slip)"),
        Entry("ankle_angle", "rad", "theta3 - theta2, dorsiflexion positive"),
        Entry("tau_knee_total", "N m", "knee torque on the shank from the damper or actuator, the stop and friction"),
        Entry("tau_d", "N m", "damper (-a F) or rotary brake torque on the shank (0 for the torque actuator)"),
        Entry("F", "N", "damper force on the piston (0 for the torque actuator and the rotary knee)"),
        Entry("S", "J", "energy stored in the damper's springs and hysteresis (0 for the others)"),
        Entry("P", "W", "power into the damper, F xdot, or into the rotary brake, tau phidot (0 for the torque)"),
        Entry("P_alpha", "W", "(d alpha/dt) z^2 / (2A), MODEL.md section 5 (0 but for the damper)"),
        Entry("tau_stop", "N m", "extension stop's torque on the shank"),
        Entry("T", "J", "kinetic energy"),
        Entry("V", "J", "potential energy: gravity, the foot's spring and the stop"),
    ),
)
"""``y`` of ``walk_mr_outputs``, ``walk_torque_outputs`` and ``walk_rotary_outputs``."""


# --------------------------------------------------------------------------- the rotary MR knee (multi-plate brake)

ROTARY_KNEE_PARAMETERS = Layout(
    "rotary knee parameters",
    (
        Entry("surfaces", "-", "number of fluid-filled shear surfaces between rotor and stator plates", "positive"),
        Entry("r_inner", "m", "inner radius of the sheared annulus", "positive"),
        Entry("r_outer", "m", "outer radius of the sheared annulus", "positive"),
        Entry("gap", "m", "fluid gap between a rotor and a stator plate", "positive"),
        Entry("plate_thickness", "m", "thickness of each steel plate", "positive"),
        Entry("r_coil", "m", "mean radius of the coil winding (outside the plates)", "positive"),
        Entry("r_housing", "m", "mean radius of the steel housing wall (the flux return)", "positive"),
        Entry("housing_wall", "m", "thickness of the housing wall and of its two end caps", "positive"),
        Entry("yield_saturation", "Pa", "MR fluid's yield stress at magnetic saturation (fit)", "positive"),
        Entry("yield_field", "A/m", "field scale of the fluid's yield stress fit", "positive"),
        Entry("viscosity", "Pa s", "MR fluid's off-state (Newtonian) viscosity", "positive"),
        Entry("fluid_permeability", "-", "MR fluid's relative permeability (linear range)", "positive"),
        Entry("fluid_density", "kg/m^3", "MR fluid's density", "positive"),
        Entry("yield_rate", "rad/s", "knee rate over which the yield stress develops (tanh)", "positive"),
        Entry("seal_torque", "N m", "friction torque of the shaft seals and bearings", "nonnegative"),
        Entry("turns", "-", "coil turns", "positive"),
        Entry("steel_permeability", "-", "relative permeability of the steel flux path", "positive"),
        Entry("steel_saturation", "T", "flux density at which the housing wall's steel saturates", "positive"),
        Entry("steel_density", "kg/m^3", "density of the plates, hub and housing steel", "positive"),
        Entry("wire_diameter", "m", "diameter of the coil's copper wire", "positive"),
        Entry("wire_resistivity", "ohm m", "resistivity of the coil's copper", "positive"),
        Entry("copper_density", "kg/m^3", "density of the coil's copper", "positive"),
    ),
)
"""``p`` of the rotary knee functions (:mod:`prosthesis_sym.symbolic.rotary_knee`); the driver's limits
``i_max`` and ``v_max`` are not model parameters."""

ROTARY_KNEE_RATE = Layout("rotary knee rate", (Entry("phidot", "rad/s", "knee flexion rate theta1 - theta2"),))
ROTARY_KNEE_CURRENT = Layout("rotary knee current", (Entry("i", "A", "coil current"),))
ROTARY_KNEE_VOLTAGE = Layout("rotary knee voltage", (Entry("v", "V", "voltage across the coil"),))
ROTARY_KNEE_TORQUE = Layout(
    "rotary knee torque",
    (Entry("tau_knee", "N m", "brake torque extending the knee (on the shank; opposes the flexion rate)"),),
)
ROTARY_KNEE_POWER = Layout("rotary knee power", (Entry("P_coil", "W", "power dissipated in the coil, R i^2"),))
ROTARY_KNEE_MASS = Layout("rotary knee mass", (Entry("mass", "kg", "estimated mass of the brake"),))
