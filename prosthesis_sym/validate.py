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
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError, ResultError

__all__ = [
    "number",
    "positive",
    "nonnegative",
    "integer",
    "one_of",
    "in_range",
    "ascii_float",
    "ascii_real",
    "ascii_int",
    "output_dir",
    "output_file",
    "claim_path",
    "claim_files",
    "declare_input",
    "finite_result",
    "show_value",
    "quote",
    "escape_unprintable",
    "Bound",
    "bounded",
    "toml_document",
    "read_toml",
    "read_toml_file",
    "MAX_TOML_BYTES",
    "MAX_TOML_DEPTH",
]

_SHOWN = 40
"""Longest repr of a rejected value a message shows (a 400-digit integer is cut, the line stays short)."""
_MAX_DIGITS = 1000
"""Most digits of one number literal, in an option or a TOML file: refused before it is converted
(Python refuses to convert more than 4300, and the time to convert grows with the square of the length)."""


_NAMED_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape(ch: str) -> str:
    """The backslash escape of one character (``\\n``, ``\\x0c``, ``\\u2028``), as Python's repr writes it."""
    code = ord(ch)
    if ch in _NAMED_ESCAPES:
        return _NAMED_ESCAPES[ch]
    if code < 0x100:
        return f"\\x{code:02x}"
    if code < 0x10000:
        return f"\\u{code:04x}"
    return f"\\U{code:08x}"


def escape_unprintable(text: str) -> str:
    """``text`` with every character that is not printable shown as its backslash escape (backslashes kept).

    Not printable is what :meth:`str.isprintable` says: the C0 and C1 control
    characters, DEL, U+2028 and U+2029 (line breaks to ``str.splitlines`` and
    log collectors), the terminal's escape sequences' ESC, format characters
    (bidirectional overrides), unassigned code points and the surrogates of
    undecodable bytes. The last guard of every error line (:func:`prosthesis_sym.cli.one_line`);
    the text a user typed is quoted with :func:`quote`, which is unambiguous.

    >>> escape_unprintable("a\\x1b[31mb")
    'a\\\\x1b[31mb'
    """
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else _escape(ch) for ch in text)


def quote(value: Any) -> str:
    """What a user typed (a path, an option's value or name, a TOML key or value, a CSV header), for a message.

    Printable text is shown as it is; text holding a character that is not
    printable (:func:`escape_unprintable`: a line break, ESC, a form feed,
    U+2028, ...) is shown as the shell's ``$'...'`` with that character
    escaped, as GNU coreutils quote their diagnostics (``ls: cannot access
    $'a\\nb'``): the message stays one line, the terminal gets no escape
    sequence, and the user still sees what was typed.

    >>> quote("out/plots")
    'out/plots'
    >>> print(quote("a\\nb"))
    $'a\\nb'
    """
    text = os.fspath(value) if isinstance(value, os.PathLike) else value
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    text = str(text)
    if text.isprintable():
        return text
    body = "".join(
        "\\\\" if ch == "\\" else "\\'" if ch == "'" else ch if ch.isprintable() else _escape(ch) for ch in text
    )
    return f"$'{body}'"


def show_value(value: Any) -> str:
    """``repr(value)``, cut to a few dozen characters (a message stays one short line).

    An integer too long for Python to print (over 4300 digits) is shown by its size.

    >>> show_value("x" * 1000)
    "'xxxxxxxxxxxxxxxxxxxxxxxxxxx...(1002 chars)"
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 3 * _MAX_DIGITS:
        return f"an integer of about {int(value.bit_length() * 0.30103)} digits"
    text = repr(value)
    return text if len(text) <= _SHOWN else f"{text[: _SHOWN - 12]}...({len(text)} chars)"


@dataclass(frozen=True)
class Bound:
    """A documented range of one value: ``[low, high]`` in ``unit``, either end open if asked.

    The one type of every range the toolkit checks: the physical parameters'
    (:data:`prosthesis_sym.parameters.PLAUSIBLE`), the design specification's
    (:data:`prosthesis_sym.design.specs.SPEC_BOUNDS`) and the options' work bounds.
    """

    low: float
    high: float
    unit: str = ""
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def text(self) -> str:
        """``"[0.001, 1] s"``, ``"(0, 100) %"``."""
        unit = "" if self.unit in ("", "-") else f" {self.unit}"
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}{unit}"


def bounded(name: str, value: Any, bound: Bound, *, error: type[InputError] = InputError) -> float:
    """``value`` as a finite float inside ``bound``, else ``error`` naming ``name``, the range and the value.

    >>> bounded("--ts", 0.1, Bound(1e-3, 1.0, "s"))
    0.1
    """
    value = number(name, value, error=error)
    if not bound.contains(value):
        unit = "" if bound.unit in ("", "-") else f" {bound.unit}"
        raise error(f"{name} must be in {bound.text()}, got {value:g}{unit}")
    return value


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
    return value + 0.0  # -0.0 becomes 0.0: a tolerance of -0 is no tolerance, not a negative one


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


def in_range(
    name: str, value: Any, low: float, high: float, *, unit: str = "", error: type[InputError] = InputError
) -> float:
    """``value`` as a finite float in the closed interval [low, high], else ``error``."""
    value = number(name, value, error=error)
    if not low <= value <= high:
        suffix = f" {unit}" if unit else ""
        raise error(f"{name} must be in [{low:g}, {high:g}]{suffix}, got {value:g}{suffix}")
    return value


def integer(
    name: str,
    value: Any,
    *,
    minimum: int | None = None,
    maximum: int | None = None,
    error: type[InputError] = InputError,
) -> int:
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
    if not isinstance(value, str) or value not in choices:
        raise error(f"unknown {name} {show_value(value)}; choose one of {', '.join(choices)}")
    return value


# ASCII numerals only: Python's float() and int() also accept other scripts' digits ("١" is 1), which a
# user almost never means and a reader of the command line cannot check.
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_INT = re.compile(r"[+-]?[0-9]{1,18}", re.ASCII)


def _numeral(text: str) -> str:
    """``text`` without the spaces and tabs around it, refused (argparse's one line) if longer than a number
    can usefully be. Only those: ``str.strip`` would also take a form feed, U+2028 or NEL off the end, and
    ``1`` followed by a control character is not a number a reader of the command line sees."""
    text = text.strip(" \t")
    if len(text) > _MAX_DIGITS:
        raise argparse.ArgumentTypeError(f"expected a number, got {len(text)} characters")
    return text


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
    text = _numeral(text)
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
    stripped = _numeral(text)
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
    text = _numeral(text)
    if not _INT.fullmatch(text):
        raise argparse.ArgumentTypeError(f"expected an integer in ASCII digits (at most 18), got {show_value(text)}")
    return int(text)


MAX_TOML_BYTES = 2**20
"""Largest TOML document read [bytes] (a parameter file is about a kilobyte)."""
MAX_TOML_DEPTH = 16
"""Deepest nesting of arrays and inline tables in a TOML document (a parameter file needs 2)."""

_LONG_NUMBER = re.compile(r"[0-9][0-9_]{%d,}" % _MAX_DIGITS, re.ASCII)


def _nesting_depth(text: str) -> int:
    """Deepest nesting of ``[`` and ``{`` outside strings and comments (a bound checked before parsing)."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            i = text.find("\n", i)
            i = n if i < 0 else i
        elif c in "\"'":
            if text.startswith(c * 3, i):
                end = text.find(c * 3, i + 3)
                i = n if end < 0 else end + 2
            else:
                i += 1
                while i < n and text[i] not in (c, "\n"):
                    i += 2 if c == '"' and text[i] == "\\" else 1
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(0, depth - 1)
        i += 1
    return deepest


def toml_document(data: bytes, source: str, *, error: type[InputError] = InputError) -> dict:
    """``data`` parsed as a TOML document, every bound checked before the parser sees it.

    The one TOML reader of the toolkit (parameter files, standard input, the
    scripts' own tables). Refused, with ``error`` naming ``source``: more than
    :data:`MAX_TOML_BYTES`; not UTF-8; a carriage return that does not end a
    line with a line feed (TOML's line ends are LF and CR LF, and a file is
    read without Python's newline translation, which would turn lone CRs into
    line ends); a number literal of more than 1000 digits (before Python
    converts it); arrays or inline tables nested deeper than
    :data:`MAX_TOML_DEPTH`; anything ``tomllib`` refuses.
    """
    if len(data) > MAX_TOML_BYTES:
        raise error(f"{quote(source)}: larger than {MAX_TOML_BYTES // 2**20} MiB, not a parameter file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{quote(source)}: not UTF-8 text (byte {exc.start}); TOML is UTF-8") from None
    lone = re.search(r"\r(?!\n)", text)
    if lone:
        line = text.count("\n", 0, lone.start()) + 1
        raise error(
            f"{quote(source)}: a carriage return without a line feed on line {line}; TOML line ends are LF or CR LF"
        )
    long = _LONG_NUMBER.search(text)
    if long:
        line = text.count("\n", 0, long.start()) + 1
        raise error(f"{quote(source)}: a number of more than {_MAX_DIGITS} digits on line {line}")
    if _nesting_depth(text) > MAX_TOML_DEPTH:
        raise error(f"{quote(source)}: arrays or tables nested deeper than {MAX_TOML_DEPTH}")
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{quote(source)}: invalid TOML: {exc}") from None
    except (RecursionError, ValueError) as exc:  # what the bounds above should have caught first
        raise error(f"{quote(source)}: invalid TOML ({type(exc).__name__})") from None


def read_toml(path: str | os.PathLike, *, error: type[InputError] = InputError) -> tuple[dict, str]:
    """The TOML document at ``path`` (``"-"``: standard input) and its source name (``"<stdin>"`` or the path).

    Reads at most :data:`MAX_TOML_BYTES` + 1 bytes, then :func:`toml_document`.

    Raises
    ------
    error
        For a missing, unreadable or empty-on-stdin source and every refusal of :func:`toml_document`.
    """
    import sys

    text = os.fspath(path)
    if text == "-":
        try:
            data = sys.stdin.buffer.read(MAX_TOML_BYTES + 1)
        except (OSError, ValueError, AttributeError) as exc:  # closed or absent stdin
            raise error(f"cannot read the parameters from standard input: {exc}") from None
        if not data.strip():
            # Nothing piped in is a mistake far more often than a request for the defaults.
            raise error(
                "standard input is empty: pipe a TOML parameter file into --params -, "
                "or leave --params out for the defaults"
            )
        return toml_document(data, "standard input", error=error), "<stdin>"
    return read_toml_file(text, error=error), text


def read_toml_file(
    path: str | os.PathLike, what: str = "parameter file", *, error: type[InputError] = InputError
) -> dict:
    """The TOML document in the file at ``path`` (``what`` names it in messages): at most :data:`MAX_TOML_BYTES` +
    1 bytes read, then :func:`toml_document`; the file is an input of the command (:func:`declare_input`).

    Raises
    ------
    error
        For an empty name, a missing or unreadable file and every refusal of :func:`toml_document`.
    """
    text = os.fspath(path)
    if not text.strip():
        raise error(f"the {what} name is empty")
    try:
        with open(text, "rb") as handle:
            data = handle.read(MAX_TOML_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{what} not found: {quote(text)}") from None
    except OSError as exc:
        raise error(f"cannot read {what} {quote(text)}: {exc.strerror or exc}") from None
    declare_input(f"the {what}", text, error=error)
    return toml_document(data, text, error=error)


def declare_input(what: str, path: str | os.PathLike, *, error: type[InputError] = InputError) -> None:
    """Note that the command reads the regular file ``path`` (``what``: how a message names it): an output of the
    command may not be it (:func:`claim_path`). Devices, FIFOs and standard input are not files an output could
    replace, and are not declared."""
    if os.path.isfile(path):
        claim_path(what, path, "input", error=error)


def claim_path(option: str, path: str | os.PathLike, role: str, *, error: type[InputError] = InputError) -> None:
    """Declare ``path`` to the command's output set as ``role`` (:func:`prosthesis_sym.files.declare_path`) and
    refuse, before any work, a path two of its options would share: ``identify rec.csv --out rec.csv`` would
    replace the record with its fit, ``--json X --plot X`` would find X taken by the other only at the end.

    Raises
    ------
    error
        Naming both options (or the input), with what to do.
    """
    from .files import PATH_ROLES, declare_path

    earlier = declare_path(option, path, role)
    if earlier is None:
        return
    other, other_role = earlier
    shown = quote(os.fspath(path))
    if other_role == "input":
        raise error(f"{option}: {shown} is {other}, which this command reads; write the output elsewhere")
    if role == "input":
        raise error(f"{other}: {shown} is {option}, which this command reads; write the output elsewhere")
    raise error(f"{option}: {shown} is also {other}'s {PATH_ROLES[other_role]}; give each output its own path")


def claim_files(option: str, folder: str | os.PathLike, names, *, error: type[InputError] = InputError) -> None:
    """:func:`claim_path` for each file ``names`` that the folder option ``option`` will write into ``folder``: no
    other output of the command may name one (``sweep --out s --json s/summary.json`` would lose one of the two
    at the end, after the work), refused before any work."""
    for name in names:
        claim_path(option, Path(folder) / name, "file", error=error)


_NAME_MAX = 255
"""Longest file or folder name most file systems take [bytes] (Linux's NAME_MAX)."""
_PATH_MAX = 4095
"""Longest path the system calls take [bytes] (Linux's PATH_MAX less the NUL)."""


def _check_name_lengths(option: str, text: str, *, error: type[InputError]) -> None:
    """Refuse a path the file system would refuse only at the write, after the work: too long, or with NUL."""
    raw = os.fsencode(text)
    if b"\0" in raw:
        raise error(f"{option}: the path holds a NUL character")
    if len(raw) > _PATH_MAX:
        raise error(f"{option}: the path is {len(raw)} bytes long, more than {_PATH_MAX}")
    longest = max(raw.split(b"/"), key=len)
    if len(longest) > _NAME_MAX:
        raise error(f"{option}: a name in the path is {len(longest)} bytes long, more than {_NAME_MAX}")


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
        raise error(f"{option}: {quote(folder)} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe.", dir=folder)
    except OSError as exc:
        raise error(f"{option}: cannot write into {quote(folder)} ({exc.strerror})") from None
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
    _check_name_lengths(option, text, error=error)
    folder = Path(text)
    anchor = _existing_ancestor(folder)
    if anchor == folder and not folder.is_dir():
        raise error(f"{option}: {quote(folder)} exists and is not a folder")
    if anchor != folder and not anchor.is_dir():
        raise error(f"{option}: {quote(folder)} lies under {quote(anchor)}, which is a file")
    _check_writable_folder(option, anchor, error=error)
    from .files import will_create

    claim_path(option, folder, "folder", error=error)  # no output file of the command may be this folder
    will_create(folder)  # a command that fails after it made the folder removes it
    return folder


def output_file(option: str, path: Any, *, error: type[InputError] = InputError) -> Path:
    """``path`` as a file a command can write, checked before any work (see :mod:`prosthesis_sym.files`).

    A regular file or a new path must lie in a writable folder (it is replaced
    atomically through a sibling temporary file); a character device or a FIFO
    must be writable (it is written in place); a symbolic link is judged by
    what it points to.

    Raises
    ------
    error
        For an empty path, a folder, a block device or a socket where a file is
        expected, a path under a file, a device without write permission, or a
        read-only folder; the message names ``option``.
    """
    from .files import REFUSED, WRITTEN_IN_PLACE, resolved_target, target_kind

    text = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    if not text or not text.strip():
        raise error(f"{option}: the file name is empty")
    _check_name_lengths(option, text, error=error)
    given = Path(text)
    kind = target_kind(given)
    if kind == "unreachable":
        try:
            os.stat(given)
        except OSError as exc:
            raise error(f"{option}: cannot reach {quote(given)} ({exc.strerror})") from None
    if kind == "folder" or (kind == "new" and text.endswith(os.sep)):
        raise error(f"{option}: {quote(given)} is a folder, not a file")
    if kind in REFUSED:
        raise error(f"{option}: {quote(given)} is a {kind}, not a file (refused: never written over)")
    target = resolved_target(given)
    if kind in WRITTEN_IN_PLACE:
        if not os.access(target, os.W_OK):
            raise error(f"{option}: cannot write to {quote(given)} (a {kind} without write permission)")
        return given
    parent = target.parent
    anchor = _existing_ancestor(parent)
    if anchor != parent and not anchor.is_dir():
        raise error(f"{option}: {quote(given)} lies under {quote(anchor)}, which is a file")
    if anchor == parent and not parent.is_dir():
        raise error(f"{option}: {quote(given)} lies under {quote(parent)}, which is a file")
    # write_atomic writes a sibling temporary and renames it: the folder must be writable.
    _check_writable_folder(option, anchor, error=error)
    claim_path(option, given, "file", error=error)  # not another output or an input of the command
    return given


def finite_result(name: str, values: Any, *, error: type[ResultError] = ResultError) -> Any:
    """``values`` (a number or an array-like) if every entry is finite, else ``error`` (exit status 1).

    For results, not inputs: a computation that overflowed must not be printed as a number.
    """
    import numpy as np

    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
        raise error(
            f"{name} is not finite ({bad} of {np.size(array)} values NaN or infinite): "
            "the model overflowed for these inputs"
        )
    return values
