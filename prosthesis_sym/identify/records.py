"""Recorded experiments as CSV: the pendulum test and the damper bench test, written, read and checked.

Both files are comma-separated with one header line naming the columns (any order; other columns are
ignored), one row per sample, SI units in the column names:

pendulum test (:data:`PENDULUM_COLUMNS`)
    ``run`` (integer, one per release of the shank), ``time_s`` [s] from the release,
    ``knee_angle_rad`` [rad] (flexion theta1 - theta2, as a goniometer across the knee reads it),
    ``voltage_V`` [V] (the coil's voltage, constant within a run), ``thigh_angle_rad`` [rad] (where the
    socket is held, from the downward vertical, constant within a run).
damper bench test (:data:`BENCH_COLUMNS`)
    ``run`` (integer, one per voltage), ``time_s`` [s], ``displacement_m`` [m] (the piston, the bench's
    drive), ``voltage_V`` [V] (constant within a run), ``force_N`` [N] (the load cell).

A file is refused (:class:`~prosthesis_sym.errors.InputError`, one line) for a missing column, a value
that is not a finite number, time not strictly increasing within a run, fewer than :data:`MIN_SAMPLES`
samples in a run, a voltage or thigh angle that changes within a run, and values outside the plausible
ranges of :data:`PLAUSIBLE_RECORD` (which catch the usual wrong units: degrees for radians, milliseconds
for seconds, millimetres for metres, millivolts for volts).

Synthetic records (:func:`with_noise`) add Gaussian noise of a standard deviation that is a fraction of
the signal's range over the whole file, from a seeded generator.
"""

from __future__ import annotations

import csv
import io
import math
from array import array
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import validate
from ..errors import InputError

__all__ = [
    "PENDULUM_COLUMNS",
    "BENCH_COLUMNS",
    "MIN_SAMPLES",
    "MAX_BYTES",
    "PLAUSIBLE_RECORD",
    "Run",
    "Record",
    "read_record",
    "record_csv",
    "with_noise",
    "pendulum_record",
    "bench_record",
]

PENDULUM_COLUMNS = ("run", "time_s", "knee_angle_rad", "voltage_V", "thigh_angle_rad")
"""Columns of a pendulum-test record, in the order :func:`record_csv` writes them."""
BENCH_COLUMNS = ("run", "time_s", "displacement_m", "voltage_V", "force_N")
"""Columns of a damper bench-test record, in the order :func:`record_csv` writes them."""
MIN_SAMPLES = 20
"""Fewest samples of one run: a fit needs more samples than the parameters it estimates."""
MAX_BYTES = 64 * 2**20
"""Largest record read [bytes] (a 10 kHz record of several minutes)."""

PLAUSIBLE_RECORD: dict[str, tuple[float, float]] = {
    "time_s": (0.0, 600.0),
    "knee_angle_rad": (-math.pi / 2, math.pi),
    "thigh_angle_rad": (-math.pi, math.pi),
    "voltage_V": (0.0, 50.0),
    "displacement_m": (-0.2, 0.2),
    "force_N": (-1e5, 1e5),
    "sample_time_s": (1e-5, 0.1),
}
"""Plausible range of each column [its unit], and of the sample period: a knee flexes less than pi rad
(a record in degrees exceeds it), a run lasts at most 10 min and is sampled at 10 Hz or faster (one in
milliseconds does not), a piston moves at most 0.2 m (one in millimetres exceeds it), a coil takes at
most 50 V (the damper's ``v_max`` range of ``parameters.PLAUSIBLE``; one in millivolts exceeds it)."""


@dataclass(frozen=True)
class Run:
    """One run of a record: its samples, its constant voltage [V] (and, for the pendulum, thigh angle [rad]).

    Attributes
    ----------
    number : int
        The ``run`` column's value.
    voltage : float [V]
    time : ndarray [s]
    signals : dict of str to ndarray
        The other columns, keyed by their names (``knee_angle_rad``; ``displacement_m``, ``force_N``).
    thigh_angle : float [rad] or None
        The pendulum's held thigh; None for the bench.
    """

    number: int
    voltage: float
    time: np.ndarray
    signals: Mapping[str, np.ndarray]
    thigh_angle: float | None = None


@dataclass(frozen=True)
class Record:
    """A recorded experiment: ``kind`` is ``"pendulum"`` or ``"bench"``; its runs in file order."""

    kind: str
    runs: tuple[Run, ...]
    source: str = "<record>"

    @property
    def samples(self) -> int:
        """Samples over all runs."""
        return sum(run.time.size for run in self.runs)


def _columns(kind: str) -> tuple[str, ...]:
    return PENDULUM_COLUMNS if kind == "pendulum" else BENCH_COLUMNS


def record_csv(record: Record) -> str:
    """The CSV text of ``record`` (``%.9g``, enough for the noise-free signals to round-trip to 1e-9)."""
    columns = _columns(record.kind)
    out = io.StringIO()
    out.write(",".join(columns) + "\n")
    for run in record.runs:
        for k in range(run.time.size):
            row = []
            for name in columns:
                if name == "run":
                    row.append(str(run.number))
                elif name == "time_s":
                    row.append(f"{run.time[k]:.9g}")
                elif name == "voltage_V":
                    row.append(f"{run.voltage:.9g}")
                elif name == "thigh_angle_rad":
                    row.append(f"{run.thigh_angle:.9g}")
                else:
                    row.append(f"{run.signals[name][k]:.9g}")
            out.write(",".join(row) + "\n")
    return out.getvalue()


def pendulum_record(runs, source: str = "<record>") -> Record:
    """The record of simulated pendulum releases (:func:`~prosthesis_sym.simulate.pendulum.pendulum_runs`: each
    with ``voltage``, ``time``, ``knee_angle`` and ``thigh_angle``), one run each, noise free."""
    return Record(
        "pendulum",
        tuple(Run(i, r.voltage, r.time, {"knee_angle_rad": r.knee_angle}, r.thigh_angle) for i, r in enumerate(runs)),
        source,
    )


def bench_record(cycles, source: str = "<record>") -> Record:
    """The record of simulated bench cycles (:func:`~prosthesis_sym.simulate.damper.hysteresis_loops`: each with
    ``voltage``, ``time``, ``x`` and ``force``), one run each, noise free."""
    return Record(
        "bench",
        tuple(Run(i, c.voltage, c.time, {"displacement_m": c.x, "force_N": c.force}) for i, c in enumerate(cycles)),
        source,
    )


def with_noise(record: Record, fraction: float, seed: int, signals: Sequence[str]) -> Record:
    """``record`` with Gaussian noise of standard deviation ``fraction`` times each signal's range added.

    Parameters
    ----------
    fraction : float [-]
        Noise level, a fraction of the signal's range (max - min over the whole file), in [0, 1].
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    signals : sequence of str
        The columns measured with noise (``knee_angle_rad``; ``force_N``).
    """
    fraction = validate.in_range("noise", fraction, 0.0, 1.0)
    rng = np.random.default_rng(seed)
    sigma = {}
    for name in signals:
        values = np.concatenate([run.signals[name] for run in record.runs])
        sigma[name] = fraction * float(values.max() - values.min())
    runs = []
    for run in record.runs:
        noisy = dict(run.signals)
        for name in signals:
            noisy[name] = run.signals[name] + sigma[name] * rng.standard_normal(run.time.size)
        runs.append(Run(run.number, run.voltage, run.time, noisy, run.thigh_angle))
    return Record(record.kind, tuple(runs), record.source)


def _parse(text: str, source: str, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The ``columns`` of a CSV ``text`` as arrays, read row by row into typed buffers (8 bytes a value: a record of
    :data:`MAX_BYTES` never holds its cells as Python objects at once)."""
    if "\0" in text:
        line = text.count("\n", 0, text.index("\0")) + 1
        raise InputError(f"{validate.quote(source)} line {line}: a NUL byte; a record is CSV text")
    reader = csv.reader(io.StringIO(text))
    try:
        header = [cell.strip() for cell in next(reader, [])]
        if not header:
            raise InputError(f"{validate.quote(source)}: the file is empty")
        missing = [name for name in columns if name not in header]
        if missing:
            raise InputError(
                f"{validate.quote(source)}: missing column(s) {', '.join(missing)}; a record needs {', '.join(columns)}"
            )
        index = {name: header.index(name) for name in columns}
        buffers = {name: array("d") for name in columns}
        for line, row in enumerate(reader, start=2):
            if len(row) != len(header):
                raise InputError(
                    f"{validate.quote(source)} line {line}: {len(row)} fields, the header has {len(header)}"
                )
            for name, i in index.items():
                try:
                    value = float(row[i])
                except ValueError:
                    raise InputError(
                        f"{validate.quote(source)} line {line}: {name} = {validate.quote(row[i])} is not a number"
                    ) from None
                if not math.isfinite(value):
                    raise InputError(
                        f"{validate.quote(source)} line {line}: {name} is {row[i].strip()}, not a finite number"
                    )
                buffers[name].append(value)
    except csv.Error as exc:  # a field past csv's size limit, an unterminated quote
        raise InputError(f"{validate.quote(source)} line {reader.line_num}: not a CSV record ({exc})") from None
    return {name: np.frombuffer(buffer, dtype=float) for name, buffer in buffers.items()}


def _check_range(source: str, name: str, values: np.ndarray) -> None:
    low, high = PLAUSIBLE_RECORD[name]
    bad = np.nonzero((values < low) | (values > high))[0]
    if bad.size:
        raise InputError(
            f"{validate.quote(source)}: {name} = {values[bad[0]]:g} lies outside its plausible range "
            f"[{low:g}, {high:g}] (wrong units?)"
        )


def read_record(path: str | Path, kind: str) -> Record:
    """Read and check a record of ``kind`` (``"pendulum"`` or ``"bench"``); see the module docstring.

    Raises
    ------
    InputError
        Unreadable file, or any of the faults of the module docstring; the message names the file and the
        first offending line or column.
    """
    kind = validate.one_of("record kind", kind, ("pendulum", "bench"))
    columns = _columns(kind)
    source = str(path)
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read {validate.quote(source)} ({exc.strerror})") from None
    validate.declare_input("the record", path)
    if len(data) > MAX_BYTES:
        raise InputError(f"{validate.quote(source)} is larger than {MAX_BYTES // 2**20} MiB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{validate.quote(source)} is not UTF-8 text") from None
    values = _parse(text, source, columns)
    if values["time_s"].size == 0:
        raise InputError(f"{validate.quote(source)}: no samples, only the header")
    for name in columns:
        if name != "run":
            _check_range(source, name, values[name])
    numbers = values["run"]
    if np.any(numbers != np.round(numbers)):
        raise InputError(f"{validate.quote(source)}: run must be an integer")
    runs = []
    order = list(dict.fromkeys(numbers.tolist()))
    for number in order:
        rows = numbers == number
        first = int(np.argmax(rows))
        if not np.all(rows[first : first + int(rows.sum())]):
            raise InputError(f"{validate.quote(source)}: the rows of run {int(number)} are not contiguous")
        time = values["time_s"][rows]
        label = f"{validate.quote(source)} run {int(number)}"
        if time.size < MIN_SAMPLES:
            raise InputError(f"{label}: {time.size} samples, fewer than {MIN_SAMPLES}")
        steps = np.diff(time)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise InputError(f"{label}: time_s is not strictly increasing ({time[k]:g} s, then {time[k + 1]:g} s)")
        low, high = PLAUSIBLE_RECORD["sample_time_s"]
        if not low <= float(steps.max()) <= high:
            raise InputError(
                f"{label}: a sample period of {steps.max():g} s lies outside [{low:g}, {high:g}] s (wrong units?)"
            )
        constant = ("voltage_V", "thigh_angle_rad") if kind == "pendulum" else ("voltage_V",)
        for name in constant:
            column = values[name][rows]
            if np.ptp(column) > 1e-9 * max(1.0, abs(column[0])):
                raise InputError(f"{label}: {name} changes within the run; a run holds it constant")
        signals = {name: values[name][rows] for name in columns if name not in ("run", "time_s", *constant)}
        thigh = float(values["thigh_angle_rad"][rows][0]) if kind == "pendulum" else None
        runs.append(Run(int(number), float(values["voltage_V"][rows][0]), time, signals, thigh))
    return Record(kind, tuple(runs), source)
