"""Shared input validation: one helper per kind of value, each raising the caller's error class.

Every check returns the value in its canonical type (``float`` or ``int``) and
raises an :class:`~prosthesis_sym.errors.InputError` subclass (the caller picks
which with ``error=``) whose message names the value, says what was expected
and shows what was given, so the command line can print it as one line.

``bool`` is never a number here (``True`` would otherwise pass as 1); numpy
scalars are numbers.

>>> positive("m1", 8)
8.0
>>> integer("cycles", 3, minimum=1)
3
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Iterable

from .errors import InputError

__all__ = ["number", "positive", "nonnegative", "integer", "one_of", "in_range"]


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def number(name: str, value: Any, *, error: type[InputError] = InputError) -> float:
    """``value`` as a finite float, else ``error``."""
    if not _is_number(value):
        raise error(f"{name} must be a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise error(f"{name} must be finite, got {value!r}") from None
    if not math.isfinite(value):
        raise error(f"{name} must be finite, got {value}")
    return value


def positive(name: str, value: Any, *, error: type[InputError] = InputError) -> float:
    """``value`` as a finite float > 0, else ``error``."""
    value = number(name, value, error=error)
    if value <= 0.0:
        raise error(f"{name} must be positive, got {value}")
    return value


def nonnegative(name: str, value: Any, *, error: type[InputError] = InputError) -> float:
    """``value`` as a finite float >= 0, else ``error``."""
    value = number(name, value, error=error)
    if value < 0.0:
        raise error(f"{name} must be non-negative, got {value}")
    return value


def in_range(name: str, value: Any, low: float, high: float, *, unit: str = "",
             error: type[InputError] = InputError) -> float:
    """``value`` as a finite float in the closed interval [low, high], else ``error``."""
    value = number(name, value, error=error)
    if not low <= value <= high:
        suffix = f" {unit}" if unit else ""
        raise error(f"{name} must be in [{low:g}, {high:g}]{suffix}, got {value:g}{suffix}")
    return value


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None,
            error: type[InputError] = InputError) -> int:
    """``value`` as an int within ``[minimum, maximum]`` (either bound optional), else ``error``."""
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise error(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise error(f"{name} must be at least {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise error(f"{name} must be at most {maximum}, got {value}")
    return value


def one_of(name: str, value: Any, choices: Iterable[str], *, error: type[InputError] = InputError) -> str:
    """``value`` if it is one of ``choices``, else ``error`` listing them."""
    choices = tuple(choices)
    if value not in choices:
        raise error(f"unknown {name} {value!r}; choose one of {', '.join(choices)}")
    return value
