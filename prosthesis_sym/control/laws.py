"""Discrete feedback laws on the knee error: the interface a controller implements, and PI, PID, lead-lag.

A law maps the sampled error ``e[k]`` (and a feedforward) to an unsaturated
command once per sampling period Ts, with its own memory. It is written once,
as expressions of :mod:`.program`: its Python step and the generated C are
printed from them. The caller (the
knee controller step of :mod:`.knee`) saturates the command and decides, by
conditional integration, whether the law's memory advances normally or
holds its integrator (anti-windup). Every law also states its transfer
function ``C(z) = num/den`` (descending powers of z), which the design layer
uses for root loci, margins and linear verification; a test checks that the
step and the transfer function agree.

Forms (sampling period Ts [s]):

    PI        C(z) = Kp + Ki Ts z/(z - 1)
    PID       C(z) = Kp + Ki Ts z/(z - 1) + Kd (1 - p)/Ts (z - 1)/(z - p)
    lead-lag  C(z) = K (z - zc)/(z - pc)

The PI integrator is the backward-Euler (rectangular, current error
included) sum; the PID derivative is the ZOH equivalent of
``Kd s / (Tf s + 1)`` with ``p = exp(-Ts/Tf)``.

No SymPy, no CasADi: numbers only.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar, Protocol, cast, runtime_checkable

import numpy as np

from .. import validate
from ..errors import SpecificationError
from .program import Const, Expr, Let, Program, Ref, Result, compile_python

__all__ = ["FeedbackLaw", "LawStep", "LawExpressions", "PI", "PID", "LeadLag", "DifferenceEquation"]


@dataclass(frozen=True)
class LawStep:
    """One sample of a law.

    Attributes
    ----------
    command : float
        Unsaturated command: feedforward plus the law's output [N m].
    advance : tuple of float
        The law's next memory when the actuator did not saturate.
    hold : tuple of float
        Its next memory when it did (the integrator kept, the rest advanced).
    """

    command: float
    advance: tuple[float, ...]
    hold: tuple[float, ...]


@dataclass(frozen=True)
class LawExpressions:
    """A law's sample as expressions of :mod:`.program` (what the Python step and the C are printed from).

    Attributes
    ----------
    lets : tuple of Let
        Intermediate values, in order (names prefixed ``law_``).
    command : Expr
        Feedforward plus the law's output [N m].
    advance, hold : tuple of Expr
        The next memory without / with anti-windup (the integrator kept).
    integrating : Expr
        The integrator's increment [N m] (its sign says which way integration pushes the
        command; zero for a law without an integrator).
    """

    lets: tuple[Let, ...]
    command: Expr
    advance: tuple[Expr, ...]
    hold: tuple[Expr, ...]
    integrating: Expr


@runtime_checkable
class FeedbackLaw(Protocol):
    """What a knee feedback law implements (PI, PID, lead-lag, ...).

    A law states its gains as configuration fields and its sample as
    expressions of :mod:`.program` over them; its Python :meth:`step`, the
    knee controller's step and the generated C are all printed from those
    expressions.

    Attributes
    ----------
    kind : str
        Short name, e.g. ``"PI"``.
    Ts : float [s]
        Sampling period.
    fields : tuple of (str, str, str)
        ``(name, unit, description)`` of each gain, the configuration fields of the law.
    memory_size : int
        Entries of the law's memory.
    """

    # Read-only properties, not plain attributes: the laws are frozen dataclasses, and a protocol's plain
    # attribute asks for a settable one.
    @property
    def kind(self) -> str: ...

    @property
    def Ts(self) -> float: ...

    @property
    def fields(self) -> tuple[tuple[str, str, str], ...]: ...

    @property
    def memory_size(self) -> int: ...

    def expressions(self, error: Expr, feedforward: Expr) -> LawExpressions:
        """The sample on the error ``e[k]`` [rad] with the feedforward [N m]."""

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(num, den)`` of C(z), descending powers of z."""

    # What every law inherits from _Law, and its example instance (the compiled steps are built on it).
    @classmethod
    def example(cls) -> FeedbackLaw:
        """An instance with valid gains (which ones does not matter: the step's expressions are on the fields)."""

    def values(self) -> dict[str, float]:
        """``{field: value}`` of the gains, in the order of :attr:`fields`."""

    def initial_memory(self) -> tuple[float, ...]:
        """The memory at rest."""

    def step(self, memory: tuple[float, ...], error: float, feedforward: float) -> LawStep:
        """One sample on the error ``e[k]`` [rad], in double precision."""


def _cfg(name: str) -> Ref:
    return Ref("cfg", name)


def _mem(i: int) -> Ref:
    return Ref("mem", f"m{i}")


@functools.cache
def _law_step(law_type: type[FeedbackLaw], single: bool):
    """The compiled Python step of a law type (the same expressions for every instance of it)."""
    law = law_type.example()
    ex = law.expressions(Ref("in", "error"), Ref("in", "feedforward"))
    program = Program(
        f"{law.kind} law",
        ("error", "feedforward"),
        (*ex.lets, Result({"command": ex.command}, (*ex.advance, *ex.hold))),
    )
    return compile_python(program, single)


class _Law:
    """The parts every law shares: its configuration values and its step, printed from :meth:`expressions`."""

    # Each law states these as class attributes (not dataclass fields).
    fields: ClassVar[tuple[tuple[str, str, str], ...]]
    memory_size: ClassVar[int]

    def values(self) -> dict[str, float]:
        """``{field: value}`` of the gains, in the order of :attr:`fields`."""
        return {name: float(getattr(self, name)) for name, _, _ in self.fields}

    def initial_memory(self) -> tuple[float, ...]:
        """The memory at rest (integrator empty)."""
        return (0.0,) * self.memory_size

    def step(self, memory: tuple[float, ...], error: float, feedforward: float) -> LawStep:
        """One sample on the error ``e[k]`` [rad], in double precision."""
        # _Law is only the shared base of the concrete laws, each of which implements FeedbackLaw.
        law_type = cast("type[FeedbackLaw]", type(self))
        _, out, mem = _law_step(law_type, False)(self.values(), tuple(memory), float(error), float(feedforward))
        n = self.memory_size
        return LawStep(out["command"], mem[:n], mem[n:])


def _sample_time(Ts: float) -> float:
    return validate.positive("Ts", Ts, error=SpecificationError)


@dataclass(frozen=True)
class PI(_Law):
    """``C(z) = Kp + Ki Ts z/(z - 1)``; memory ``(I,)``, the integrator [N m].

    Attributes
    ----------
    Kp : float [N m/rad]
    Ki : float [N m/(rad s)]
    Ts : float [s]
    """

    Kp: float
    Ki: float
    Ts: float
    kind: str = "PI"

    fields = (
        ("Kp", "N m/rad", "proportional gain"),
        ("Ki", "N m/(rad s)", "integral gain"),
        ("Ts", "s", "sample time"),
    )
    memory_size = 1

    def __post_init__(self) -> None:
        validate.number("Kp", self.Kp, error=SpecificationError)
        validate.number("Ki", self.Ki, error=SpecificationError)
        _sample_time(self.Ts)

    @classmethod
    def example(cls) -> PI:
        return cls(1.0, 1.0, 1.0)

    def expressions(self, error: Expr, feedforward: Expr) -> LawExpressions:
        integral = _mem(0)
        increment = _cfg("Ki") * _cfg("Ts") * error
        lets = (Let("law_increment", increment), Let("law_candidate", integral + Ref("local", "law_increment")))
        candidate = Ref("local", "law_candidate")
        command = feedforward + _cfg("Kp") * error + candidate
        return LawExpressions(lets, command, (candidate,), (integral,), Ref("local", "law_increment"))

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (float(self.Kp + self.Ki * self.Ts), float(-self.Kp)), (1.0, -1.0)


@dataclass(frozen=True)
class PID(_Law):
    """The filtered PID of the module docstring; memory ``(I, D, e_prev)`` [N m, N m, rad].

    Attributes
    ----------
    Kp : float [N m/rad]
    Ki : float [N m/(rad s)]
    Kd : float [N m s/rad]
    filter_pole : float [-]
        p = exp(-Ts/Tf), in [0, 1).
    Ts : float [s]
    """

    Kp: float
    Ki: float
    Kd: float
    filter_pole: float
    Ts: float
    kind: str = "PID"

    fields = (
        ("Kp", "N m/rad", "proportional gain"),
        ("Ki", "N m/(rad s)", "integral gain"),
        ("Kd", "N m s/rad", "derivative gain"),
        ("filter_pole", "-", "pole p = exp(-Ts/Tf) of the derivative filter"),
        ("Ts", "s", "sample time"),
    )
    memory_size = 3

    def __post_init__(self) -> None:
        for name in ("Kp", "Ki", "Kd"):
            validate.number(name, getattr(self, name), error=SpecificationError)
        pole = validate.number("filter_pole", self.filter_pole, error=SpecificationError)
        if not 0.0 <= pole < 1.0:
            raise SpecificationError(f"filter_pole must be in [0, 1), got {pole}")
        _sample_time(self.Ts)

    @classmethod
    def example(cls) -> PID:
        return cls(1.0, 1.0, 1.0, 0.5, 1.0)

    @property
    def derivative_gain(self) -> float:
        """``Kd (1 - p)/Ts`` [N m/rad], the gain of the filtered difference."""
        return self.Kd * (1.0 - self.filter_pole) / self.Ts

    def expressions(self, error: Expr, feedforward: Expr) -> LawExpressions:
        integral, derivative, previous = _mem(0), _mem(1), _mem(2)
        gain = _cfg("Kd") * (1.0 - _cfg("filter_pole")) / _cfg("Ts")
        lets = (
            Let("law_increment", _cfg("Ki") * _cfg("Ts") * error),
            Let("law_candidate", integral + Ref("local", "law_increment")),
            Let("law_derivative", _cfg("filter_pole") * derivative + gain * (error - previous)),
        )
        candidate, d = Ref("local", "law_candidate"), Ref("local", "law_derivative")
        command = feedforward + _cfg("Kp") * error + candidate + d
        return LawExpressions(lets, command, (candidate, d, error), (integral, d, error), Ref("local", "law_increment"))

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        p = float(self.filter_pole)
        num = (
            self.Kp * np.polymul([1.0, -1.0], [1.0, -p])
            + self.Ki * self.Ts * np.array([1.0, -p, 0.0])
            + self.derivative_gain * np.array([1.0, -2.0, 1.0])
        )
        den = np.polymul([1.0, -1.0], [1.0, -p])
        return tuple(map(float, num)), tuple(map(float, den))


@dataclass(frozen=True)
class LeadLag(_Law):
    """``C(z) = K (z - zc)/(z - pc)``; memory ``(u_prev, e_prev)`` [N m, rad]; no integrator to hold.

    Attributes
    ----------
    gain : float [N m/rad]
    zero, pole : float [-]
        zc and pc, inside the unit circle.
    Ts : float [s]
    """

    gain: float
    zero: float
    pole: float
    Ts: float
    kind: str = "lead-lag"

    fields = (
        ("gain", "N m/rad", "gain K"),
        ("zero", "-", "zero zc"),
        ("pole", "-", "pole pc"),
        ("Ts", "s", "sample time"),
    )
    memory_size = 2

    def __post_init__(self) -> None:
        validate.number("gain", self.gain, error=SpecificationError)
        for name in ("zero", "pole"):
            value = validate.number(name, getattr(self, name), error=SpecificationError)
            if not -1.0 < value < 1.0:
                raise SpecificationError(f"{name} must lie inside the unit circle (-1, 1), got {value}")
        _sample_time(self.Ts)

    @classmethod
    def example(cls) -> LeadLag:
        return cls(1.0, 0.5, 0.5, 1.0)

    def expressions(self, error: Expr, feedforward: Expr) -> LawExpressions:
        previous_u, previous_e = _mem(0), _mem(1)
        lets = (Let("law_output", _cfg("pole") * previous_u + _cfg("gain") * (error - _cfg("zero") * previous_e)),)
        u = Ref("local", "law_output")
        return LawExpressions(lets, feedforward + u, (u, error), (u, error), Const(0.0))

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (float(self.gain), float(-self.gain * self.zero)), (1.0, float(-self.pole))


class DifferenceEquation:
    """``u[k] = (sum_i b_i e[k-i] - sum_{i>=1} a_i u[k-i]) / a_0`` for ``C(z) = num/den``.

    The direct form of any proper C(z), for linear verification where no
    saturation applies.
    """

    def __init__(self, num, den):
        num = np.asarray(num, float)
        den = np.asarray(den, float)
        if len(num) > len(den):
            raise ValueError("controller must be proper")
        if not (
            math.isfinite(float(np.sum(np.abs(num)))) and math.isfinite(float(np.sum(np.abs(den)))) and den[0] != 0.0
        ):
            raise ValueError("controller coefficients must be finite, with den[0] != 0")
        self.b = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
        self.a = den / den[0]
        self.e = np.zeros(len(self.a))
        self.u = np.zeros(len(self.a))

    def update(self, error: float) -> float:
        self.e = np.roll(self.e, 1)
        self.e[0] = error
        self.u = np.roll(self.u, 1)
        self.u[0] = float(self.b @ self.e - self.a[1:] @ self.u[1:])
        return self.u[0]
