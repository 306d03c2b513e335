"""Discrete feedback laws on the knee error: the interface a controller implements, and PI, PID, lead-lag.

A law maps the sampled error ``e[k]`` (and a feedforward) to an unsaturated
command once per sampling period Ts, with its own memory. The caller (the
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

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .. import validate
from ..errors import SpecificationError

__all__ = ["FeedbackLaw", "LawStep", "PI", "PID", "LeadLag", "DifferenceEquation"]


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


@runtime_checkable
class FeedbackLaw(Protocol):
    """What a knee feedback law implements (PI, PID, lead-lag, ...).

    Attributes
    ----------
    kind : str
        Short name, e.g. ``"PI"``.
    Ts : float [s]
        Sampling period.
    """

    kind: str
    Ts: float

    def initial_memory(self) -> tuple[float, ...]:
        """The memory at rest (integrator empty)."""

    def step(self, memory: tuple[float, ...], error: float, feedforward: float) -> LawStep:
        """One sample on the error ``e[k]`` [rad]."""

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(num, den)`` of C(z), descending powers of z."""


def _sample_time(Ts: float) -> float:
    return validate.positive("Ts", Ts, error=SpecificationError)


@dataclass(frozen=True)
class PI:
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

    def __post_init__(self) -> None:
        validate.number("Kp", self.Kp, error=SpecificationError)
        validate.number("Ki", self.Ki, error=SpecificationError)
        _sample_time(self.Ts)

    def initial_memory(self) -> tuple[float, ...]:
        return (0.0,)

    def step(self, memory: tuple[float, ...], error: float, feedforward: float) -> LawStep:
        (integral,) = memory
        candidate = integral + self.Ki * self.Ts * error
        command = feedforward + self.Kp * error + candidate
        return LawStep(command, (candidate,), (integral,))

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (float(self.Kp + self.Ki * self.Ts), float(-self.Kp)), (1.0, -1.0)


@dataclass(frozen=True)
class PID:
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

    def __post_init__(self) -> None:
        for name in ("Kp", "Ki", "Kd"):
            validate.number(name, getattr(self, name), error=SpecificationError)
        pole = validate.number("filter_pole", self.filter_pole, error=SpecificationError)
        if not 0.0 <= pole < 1.0:
            raise SpecificationError(f"filter_pole must be in [0, 1), got {pole}")
        _sample_time(self.Ts)

    @property
    def derivative_gain(self) -> float:
        """``Kd (1 - p)/Ts`` [N m/rad], the gain of the filtered difference."""
        return self.Kd * (1.0 - self.filter_pole) / self.Ts

    def initial_memory(self) -> tuple[float, ...]:
        return (0.0, 0.0, 0.0)

    def step(self, memory: tuple[float, ...], error: float, feedforward: float) -> LawStep:
        integral, derivative, previous = memory
        candidate = integral + self.Ki * self.Ts * error
        derivative = self.filter_pole * derivative + self.derivative_gain * (error - previous)
        command = feedforward + self.Kp * error + candidate + derivative
        return LawStep(command, (candidate, derivative, error), (integral, derivative, error))

    def transfer_function(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        p = float(self.filter_pole)
        num = (self.Kp * np.polymul([1.0, -1.0], [1.0, -p]) + self.Ki * self.Ts * np.array([1.0, -p, 0.0])
               + self.derivative_gain * np.array([1.0, -2.0, 1.0]))
        den = np.polymul([1.0, -1.0], [1.0, -p])
        return tuple(map(float, num)), tuple(map(float, den))


@dataclass(frozen=True)
class LeadLag:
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

    def __post_init__(self) -> None:
        validate.number("gain", self.gain, error=SpecificationError)
        for name in ("zero", "pole"):
            value = validate.number(name, getattr(self, name), error=SpecificationError)
            if not -1.0 < value < 1.0:
                raise SpecificationError(f"{name} must lie inside the unit circle (-1, 1), got {value}")
        _sample_time(self.Ts)

    def initial_memory(self) -> tuple[float, ...]:
        return (0.0, 0.0)

    def step(self, memory: tuple[float, ...], error: float, feedforward: float) -> LawStep:
        previous_u, previous_e = memory
        u = self.pole * previous_u + self.gain * (error - self.zero * previous_e)
        return LawStep(feedforward + u, (u, error), (u, error))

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
        if not (math.isfinite(float(np.sum(np.abs(num)))) and math.isfinite(float(np.sum(np.abs(den))))
                and den[0] != 0.0):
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
