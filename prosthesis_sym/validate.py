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

import argparse
import math
import numbers
import os
import re
from pathlib import Path
from typing import Any, Iterable

from .errors import InputError, ResultError

__all__ = ["number", "positive", "nonnegative", "integer", "one_of", "in_range", "ascii_float", "ascii_real", "ascii_int",
           "output_dir", "output_file", "finite_result", "show_value"]

_SHOWN = 40
"""Longest repr of a rejected value a message shows (a 400-digit integer is cut, the line stays short)."""


def show_value(value: Any) -> str:
    """``repr(value)``, cut to a few dozen characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= _SHOWN else f"{text[:_SHOWN - 12]}...({len(text)} chars)"


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def number(name: str, value: Any, *, error: type[InputError] = InputError) -> float:
    """``value`` as a finite float, else ``error``."""
    if not _is_number(value):
        raise error(f"{name} must be a number, got {show_value(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise error(f"{name} must be finite, got {show_value(value)}") from None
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
        raise error(f"{name} must be an integer, got {show_value(value)}")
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
        raise error(f"unknown {name} {show_value(value)}; choose one of {', '.join(choices)}")
    return value


# ASCII numerals only: Python's float() and int() also accept other scripts' digits ("١" is 1), which a
# user almost never means and a reader of the command line cannot check.
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_INT = re.compile(r"[+-]?[0-9]{1,18}", re.ASCII)


def ascii_float(text: str) -> float:
    """An argparse ``type``: ``text`` as a finite float written with ASCII numerals.

    Raises
    ------
    argparse.ArgumentTypeError
        For anything else (``nan``, ``inf``, ``1e999``, ``١``, ``0x10``, ``1_0``), which argparse
        reports as one usage line, exit status 2.

    >>> ascii_float("2.5e-3")
    0.0025
    """
    text = text.strip()
    if not _FLOAT.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected a number in ASCII digits, got {show_value(text)}")
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {show_value(text)}")
    return value


_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.ASCII | re.IGNORECASE)


def ascii_real(text: str) -> float:
    """An argparse ``type`` like :func:`ascii_float` that also lets ``nan`` and ``inf`` through.

    For options whose value is range-checked after parsing (then a
    non-finite value is refused by the check, naming the option, with exit
    status 2 returned rather than argparse's exit).
    """
    stripped = text.strip()
    if _NON_FINITE.fullmatch(stripped):
        return float(stripped)
    if not _FLOAT.fullmatch(stripped):
        raise argparse.ArgumentTypeError(f"expected a number in ASCII digits, got {show_value(text)}")
    return float(stripped)  # "1e999" -> inf, refused by the range check


def ascii_int(text: str) -> int:
    """An argparse ``type``: ``text`` as an int of at most 18 ASCII digits (see :func:`ascii_float`).

    >>> ascii_int("12")
    12
    """
    text = text.strip()
    if not _INT.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected an integer in ASCII digits (at most 18), got {show_value(text)}")
    return int(text)


def _existing_ancestor(path: Path) -> Path:
    """The nearest of ``path`` and its parents that exists (``.`` at worst)."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _check_writable_folder(option: str, folder: Path, *, error: type[InputError]) -> None:
    """Raise unless a file can be created in ``folder``: tried for real (a temporary file, removed at once),
    since permission bits do not tell about read-only file systems, ``/proc`` or a superuser."""
    import tempfile

    if not folder.is_dir():
        raise error(f"{option}: {folder} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe.", dir=folder)
    except OSError as exc:
        raise error(f"{option}: cannot write into {folder} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(probe)


def output_dir(option: str, path: Any, *, error: type[InputError] = InputError) -> Path:
    """``path`` as a folder a command can create or write files into, checked before any work.

    A folder that exists must be writable; one that does not must lie under
    a writable folder (not under a file). Nothing is created here.

    Raises
    ------
    error
        For an empty path, a file where a folder is expected, a path under a
        file, or a read-only folder; the message names ``option``.
    """
    text = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    if not text or not text.strip():
        raise error(f"{option}: the folder name is empty")
    folder = Path(text)
    anchor = _existing_ancestor(folder)
    if anchor == folder and not folder.is_dir():
        raise error(f"{option}: {folder} exists and is not a folder")
    if anchor != folder and not anchor.is_dir():
        raise error(f"{option}: {folder} lies under {anchor}, which is a file")
    _check_writable_folder(option, anchor, error=error)
    return folder


def output_file(option: str, path: Any, *, error: type[InputError] = InputError) -> Path:
    """``path`` as a file a command can write (replace) atomically, checked before any work.

    Raises
    ------
    error
        For an empty path, a folder where a file is expected, a path under a
        file, or a read-only folder; the message names ``option``.
    """
    text = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    if not text or not text.strip():
        raise error(f"{option}: the file name is empty")
    target = Path(text)
    if target.is_dir() or text.endswith(os.sep):
        raise error(f"{option}: {target} is a folder, not a file")
    parent = target.parent
    anchor = _existing_ancestor(parent)
    if anchor != parent and not anchor.is_dir():
        raise error(f"{option}: {target} lies under {anchor}, which is a file")
    if anchor == parent and not parent.is_dir():
        raise error(f"{option}: {target} lies under {parent}, which is a file")
    # write_atomic writes a sibling temporary and renames it: the folder must be writable.
    _check_writable_folder(option, anchor, error=error)
    return target


def finite_result(name: str, values: Any, *, error: type[ResultError] = ResultError) -> Any:
    """``values`` (a number or an array-like) if every entry is finite, else ``error`` (exit status 1).

    For results, not inputs: a computation that overflowed must not be printed as a number.
    """
    import numpy as np

    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
        raise error(f"{name} is not finite ({bad} of {np.size(array)} values NaN or infinite): "
                    "the model overflowed for these inputs")
    return values
