"""The identified parameter file and the JSON of ``prosthesis-sym identify``.

The parameter file is a ``--params`` file (:func:`prosthesis_sym.parameters.load_parameters`): the
``[leg]``, ``[damper]`` and ``[knee]`` tables with every value written out (the estimates where the fit
identified them, the prior's elsewhere), and an ``[identified]`` table that the loader accepts and the
commands that only need the parameters ignore:

``[identified]``
    ``experiment`` (``"pendulum"`` or ``"bench"``), ``record`` (the file fitted), ``samples``, ``residual_rms``
    [rad], ``seconds`` (wall time of the fit), ``parameters`` (the identified names, in order),
    ``poorly_identifiable`` (the candidates fixed at their prior values), ``considered`` (the fixed parameters
    whose uncertainty, a device file's tolerances, the intervals carry: a consider covariance,
    :func:`~.statistics.with_consider`; empty for intervals given the fixed values), ``correlation`` (the
    identified parameters' correlation matrix, rows in the order of ``parameters``);
``[identified.estimates.NAME]``
    ``value``, ``std``, ``low``, ``high`` (the 95 % interval), ``interval`` (``"gauss-newton"``, or
    ``"profile"`` where ``identify --profile`` found the model not quadratic, :mod:`.profile`) and ``unit`` of
    each identified parameter;
``[identified.poor.NAME]``
    ``prior`` (the value kept), ``fitted`` (what the fit that flagged it estimated), ``unit`` and
    ``reason`` (the interval or the correlation that made it poorly identifiable).
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

from ..model import layout

if TYPE_CHECKING:
    from .bench import BenchFit
    from .pendulum import PendulumFit

__all__ = ["identified_table", "parameter_toml", "fit_json"]

_PARAMS = layout.knee_parameters(2)


def identified_table(fit: PendulumFit | BenchFit, record: str) -> dict[str, Any]:
    """The ``[identified]`` table of the parameter file as plain Python (also the JSON's ``identified``)."""
    stats = fit.statistics
    return {
        "experiment": getattr(fit, "experiment", "pendulum"),
        "record": record,
        "samples": stats.samples,
        "residual_rms": stats.residual_rms,
        "seconds": fit.seconds,
        "parameters": [e.name for e in stats.estimates],
        "poorly_identifiable": [e.name for e in fit.poorly_identifiable],
        "considered": list(getattr(fit, "considered", ())),
        "correlation": [[float(c) for c in row] for row in stats.correlation],
        "estimates": {
            e.name: {
                "value": e.value,
                "std": e.std,
                "low": e.low,
                "high": e.high,
                "interval": e.interval,
                "unit": _PARAMS.entry(e.name).unit,
            }
            for e in stats.estimates
        },
        "poor": {
            e.name: {
                "prior": fit.prior[e.name],
                "fitted": e.value,
                "unit": _PARAMS.entry(e.name).unit,
                "reason": e.reason,
            }
            for e in fit.poorly_identifiable
        },
    }


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"a parameter file holds finite numbers, got {value}")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string is a JSON string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def _table(lines: list[str], name: str, values: dict[str, Any]) -> None:
    lines.append(f"[{name}]")
    subtables = {}
    for key, value in values.items():
        if isinstance(value, dict):
            subtables[key] = value
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    lines.append("")
    for key, value in subtables.items():
        _table(lines, f"{name}.{key}", value)


def parameter_toml(fit: PendulumFit | BenchFit, record: str) -> str:
    """The identified parameter file's text (see the module docstring)."""
    params = fit.params
    test = "damper bench test" if getattr(fit, "experiment", "pendulum") == "bench" else "pendulum test"
    lines = [
        f"# prosthesis-sym identify: the {test} {json.dumps(record)} fitted.",
        "# [leg], [damper], [knee]: every value; the identified ones are the estimates of [identified.estimates].",
        "",
    ]
    leg = {"preset": "paper", "segments": params.leg.segments, **params.leg.as_dict()}
    _table(lines, "leg", leg)
    _table(lines, "damper", {"preset": "paper", **params.damper.as_dict()})
    _table(lines, "knee", dict(zip(layout.KNEE_MOUNT.names, params.knee.vector())))
    _table(lines, "identified", identified_table(fit, record))
    return "\n".join(lines).rstrip() + "\n"


def fit_json(fit: PendulumFit | BenchFit, record: str) -> dict[str, Any]:
    """The JSON of ``identify --json``: the ``[identified]`` table, the parameters, the fitted time series."""
    return {
        "identified": identified_table(fit, record),
        "iterations": fit.iterations,
        "parameters": {
            "leg": fit.params.leg.as_dict(),
            "damper": fit.params.damper.as_dict(),
            "knee": dict(zip(layout.KNEE_MOUNT.names, fit.params.knee.vector())),
        },
        "runs": [
            {"voltage": v, "time": t.tolist(), "measured": m.tolist(), "fitted": p.tolist()}
            for v, t, m, p in zip(fit.voltages, fit.time, fit.measured, fit.predicted)
        ],
    }
