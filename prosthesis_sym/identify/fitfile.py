"""An identified parameter file read back: its estimates, their covariance, the parameters it was fitted with.

``prosthesis-sym identify`` writes the file (:mod:`.output`); ``design --identified FILE`` and the end-to-end
sweep read it here. The file is a ``--params`` file with an ``[identified]`` table; this reader checks that
table as strictly as the loader checks the others, since a design's perturbed family is drawn from it:

* its keys are the ones :func:`.output.identified_table` writes, no other;
* the identified names are parameters of the knee model (:func:`~prosthesis_sym.model.layout.knee_parameters`),
  each with a finite estimate, a positive finite standard deviation and a 95 % interval around it;
* each estimate is the value the file's ``[leg]`` or ``[damper]`` table holds (a file edited by hand in one
  place and not the other is refused);
* the correlation matrix is square in the identified names, symmetric, with a unit diagonal, entries in
  [-1, 1], and positive semidefinite (to rounding): the covariance ``D C D`` (``D`` the standard deviations)
  must be one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, ParameterError
from ..model import layout
from ..parameters import ParameterSet, parameters_from_mapping

__all__ = ["IdentifiedFile", "read_identified", "identified_from_mapping", "with_identified"]

EXPERIMENTS = ("pendulum", "bench")
"""The experiments ``identify`` fits (the ``experiment`` key)."""

_KEYS = frozenset(
    {
        "experiment",
        "record",
        "samples",
        "residual_rms",
        "seconds",
        "parameters",
        "poorly_identifiable",
        "considered",
        "correlation",
        "estimates",
        "poor",
    }
)
_ESTIMATE_KEYS = frozenset({"value", "std", "low", "high", "interval", "unit"})
_INTERVALS = ("gauss-newton", "profile")
_SYMMETRY = 1e-9
"""Largest asymmetry of the correlation matrix, and most negative eigenvalue relative to the largest, taken as
rounding (the file holds each entry to 17 digits)."""
_AGREEMENT = 1e-12
"""Largest relative difference between an estimate and its value in ``[leg]`` / ``[damper]``."""


@dataclass(frozen=True)
class IdentifiedFile:
    """A fitted parameter file (see the module docstring).

    Attributes
    ----------
    source : str
        The file, for messages and reports.
    experiment : str
        ``"pendulum"`` or ``"bench"``.
    record : str
        The record the fit read.
    params : ParameterSet
        The file's parameters: the estimates where identified, the prior's values elsewhere.
    names : tuple of str
        The identified parameters (knee-model names, e.g. ``"r2"``, ``"I2"``, ``"c0a"``).
    values, std : tuple of float
        Their estimates and standard deviations, in each parameter's unit.
    correlation : tuple of tuple of float
        Their correlation matrix, rows in the order of ``names``.
    poorly_identifiable : tuple of str
        The candidates the fit kept at their prior values.
    intervals : tuple of str
        Per identified parameter, where its 95 % interval came from: ``"gauss-newton"`` or ``"profile"``
        (``identify --profile``); the covariance is the Gauss-Newton one either way.
    """

    source: str
    experiment: str
    record: str
    params: ParameterSet
    names: tuple[str, ...]
    values: tuple[float, ...]
    std: tuple[float, ...]
    correlation: tuple[tuple[float, ...], ...]
    poorly_identifiable: tuple[str, ...]
    intervals: tuple[str, ...]

    def interval(self, name: str) -> str:
        """Where the 95 % interval of ``name`` came from."""
        return self.intervals[self.names.index(name)]

    def covariance(self, names: tuple[str, ...] | None = None) -> np.ndarray:
        """The covariance ``D C D`` of ``names`` (default all identified ones), in their units squared."""
        names = self.names if names is None else names
        idx = [self.names.index(n) for n in names]
        sd = np.asarray(self.std, float)[idx]
        corr = np.asarray(self.correlation, float)[np.ix_(idx, idx)]
        return sd[:, None] * corr * sd[None, :]

    def value_of(self, name: str) -> float:
        """The estimate of ``name``."""
        return self.values[self.names.index(name)]

    def leg_names(self) -> tuple[str, ...]:
        """The identified parameters that are the leg's (``r2``, ``I2``, ``beta2``), in the file's order."""
        leg = set(self.params.leg.as_dict())
        return tuple(n for n in self.names if n in leg)

    def test(self) -> str:
        """``"pendulum test 'rec.csv' (fit.toml)"``: the experiment, its record and this file."""
        test = "damper bench test" if self.experiment == "bench" else "pendulum test"
        return f"{test} {validate.quote(self.record)} ({validate.quote(self.source)})"

    def describe(self) -> str:
        """``"pendulum test 'rec.csv' (fit.toml): r2, I2, c0a identified"``."""
        return f"{self.test()}: {', '.join(self.names) or 'nothing'} identified"

    def as_dict(self) -> dict[str, Any]:
        """The fit's identity for reports: file, experiment, record, the identified and the poorly identifiable."""
        return {
            "file": self.source,
            "experiment": self.experiment,
            "record": self.record,
            "parameters": list(self.names),
            "poorly_identifiable": list(self.poorly_identifiable),
        }


def read_identified(path: str | Path) -> IdentifiedFile:
    """Read and check the identified parameter file at ``path`` (:class:`IdentifiedFile`).

    Raises
    ------
    InputError
        A file that cannot be read or parsed, or whose ``[identified]`` table is missing or fails a check of the
        module docstring, with the reason in one line.
    """
    source = str(path)
    return identified_from_mapping(validate.read_toml_file(path, "identified file"), source)


def _bad(source: str, what: str) -> InputError:
    return InputError(f"{validate.quote(source)}: {what}")


def _finite(source: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _bad(source, f"[identified] {key} must be a finite number, got {value!r}")
    return float(value)


def identified_from_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> IdentifiedFile:
    """:func:`read_identified` of a parsed file."""
    table = data.get("identified")
    if not isinstance(table, Mapping):
        raise _bad(source, "no [identified] table: this is not a file prosthesis-sym identify wrote")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise _bad(source, f"unknown key(s) in [identified]: {', '.join(map(validate.quote, unknown))}")
    missing = sorted({"experiment", "record", "parameters", "correlation", "estimates"} - set(table))
    if missing:
        raise _bad(source, f"[identified] lacks {', '.join(missing)}")
    experiment = table["experiment"]
    if experiment not in EXPERIMENTS:
        raise _bad(source, f"[identified] experiment must be one of {', '.join(EXPERIMENTS)}, got {experiment!r}")
    try:
        params = parameters_from_mapping(data, source)
    except ParameterError as exc:
        raise InputError(str(exc)) from None
    known = layout.knee_parameters(params.leg.segments).names
    names = table["parameters"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or len(set(names)) != len(names):
        raise _bad(source, "[identified] parameters must be a list of distinct names")
    strange = [n for n in names if n not in known]
    if strange:
        raise _bad(source, f"[identified] parameters not of the knee model: {', '.join(map(validate.quote, strange))}")
    estimates = table["estimates"]
    if not isinstance(estimates, Mapping) or set(estimates) != set(names):
        raise _bad(source, "[identified.estimates] must have one table per identified parameter, no other")
    tables = {**params.leg.as_dict(), **params.damper.as_dict()}
    values, stds, intervals = [], [], []
    for name in names:
        entry = estimates[name]
        if not isinstance(entry, Mapping) or not set(entry) <= _ESTIMATE_KEYS or not {"value", "std"} <= set(entry):
            raise _bad(source, f"[identified.estimates.{name}] must hold value and std (and low, high, interval, unit)")
        value = _finite(source, f"estimates.{name}.value", entry["value"])
        std = _finite(source, f"estimates.{name}.std", entry["std"])
        if std <= 0:
            raise _bad(source, f"[identified.estimates.{name}] std must be positive, got {std:g}")
        for bound in ("low", "high"):
            if bound in entry:
                _finite(source, f"estimates.{name}.{bound}", entry[bound])
        interval = entry.get("interval", "gauss-newton")  # a file written before --profile has none
        if interval not in _INTERVALS:
            raise _bad(
                source,
                f"[identified.estimates.{name}] interval must be one of {', '.join(map(validate.quote, _INTERVALS))}",
            )
        if not entry.get("low", value) <= value <= entry.get("high", value):
            raise _bad(source, f"[identified.estimates.{name}] the interval does not contain the estimate")
        if name in tables and abs(tables[name] - value) > _AGREEMENT * max(abs(value), abs(tables[name])):
            raise _bad(
                source,
                f"the estimate of {name} ({value:.17g}) is not the value of the parameter tables "
                f"({tables[name]:.17g}): edit both or neither",
            )
        values.append(value)
        stds.append(std)
        intervals.append(interval)
    corr = _correlation(source, table["correlation"], len(names))
    poor = table.get("poorly_identifiable", [])
    if not isinstance(poor, list) or not all(isinstance(n, str) and n in known for n in poor):
        raise _bad(source, "[identified] poorly_identifiable must list knee-model parameter names")
    considered = table.get("considered", [])
    if not isinstance(considered, list) or not all(isinstance(n, str) and n in known for n in considered):
        raise _bad(source, "[identified] considered must list knee-model parameter names")
    record = table["record"]
    if not isinstance(record, str):
        raise _bad(source, "[identified] record must be a string")
    return IdentifiedFile(
        source,
        experiment,
        record,
        params,
        tuple(names),
        tuple(values),
        tuple(stds),
        tuple(tuple(float(c) for c in row) for row in corr),
        tuple(poor),
        tuple(intervals),
    )


def _correlation(source: str, rows: Any, n: int) -> np.ndarray:
    """The checked correlation matrix (module docstring)."""
    if not isinstance(rows, list) or len(rows) != n or not all(isinstance(r, list) and len(r) == n for r in rows):
        raise _bad(source, f"[identified] correlation must be a {n} x {n} matrix (one row per identified parameter)")
    corr = np.array([[_finite(source, "correlation", c) for c in row] for row in rows], float).reshape(n, n)
    if n == 0:
        return corr
    if np.max(np.abs(corr - corr.T)) > _SYMMETRY or np.max(np.abs(np.diag(corr) - 1.0)) > _SYMMETRY:
        raise _bad(source, "[identified] correlation must be symmetric with a unit diagonal")
    if np.max(np.abs(corr)) > 1.0 + _SYMMETRY:
        raise _bad(source, "[identified] correlations must lie in [-1, 1]")
    if np.min(np.linalg.eigvalsh((corr + corr.T) / 2)) < -_SYMMETRY * n:
        raise _bad(source, "[identified] correlation is not positive semidefinite: no covariance has it")
    return corr


def with_identified(params: ParameterSet, fit: IdentifiedFile) -> ParameterSet:
    """The subject's ``params`` with the tested prosthesis of ``fit``: its shank, damper and knee mount.

    A pendulum or bench test is of the fitted prosthesis, so the shank (``m``, ``r``, ``I``, ``beta`` of the
    last segment), the damper and its mount are the fit file's (the estimates where identified, the values the
    fit was made with elsewhere); the thigh, which no test measures, stays the subject's (``params``, from the
    height and mass or a device's residual limb). With a device, its weighed shank mass must agree with the
    fit's within its tolerance: a pendulum identifies ``m2 r2`` and ``I2 + m2 r2^2`` given ``m2``.

    Raises
    ------
    InputError
        The leg has another number of segments than the fit's, or the device's shank mass disagrees.
    """
    import dataclasses

    from ..parameters import LegParams

    leg, tested = params.leg, fit.params.leg
    if leg.segments != tested.segments:
        raise InputError(
            f"{validate.quote(fit.source)} was fitted on a {tested.segments}-segment leg, not {leg.segments}"
        )
    n = leg.segments
    device = params.device
    if device is not None and abs(device.shank_mass - tested.m[-1]) > device.tolerance.shank_mass * device.shank_mass:
        raise InputError(
            f"{validate.quote(fit.source)} was fitted with a shank of {tested.m[-1]:.4g} kg, the device's weighs "
            f"{device.shank_mass:.4g} kg: identify the record with the same device (--params)"
        )
    values = leg.as_dict()
    shank = {f"{prefix}{n}" for prefix in ("m", "r", "I", "beta")}
    values.update({k: v for k, v in tested.as_dict().items() if k in shank})
    try:
        new_leg = LegParams.from_dict(values, n, name=f"{leg.name}, shank of {fit.source}")
    except ParameterError as exc:
        raise InputError(f"{validate.quote(fit.source)}: {exc}") from None
    return dataclasses.replace(params, leg=new_leg, damper=fit.params.damper, knee=fit.params.knee)
