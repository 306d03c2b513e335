"""The end to end's summary (``sweep --redesign --identify``, :mod:`.identified`): the three fractions and the fits.

:func:`identified_summary` is the ``identify`` entry of ``summary.json``; :func:`identified_lines` its text in the
printed summary. A subject's true leg *meets* with a design when its linear loop and its nonlinear leg both meet
the full specification (``K_lin_meets_specs`` and ``K_nl_meets_specs``); an error, an undone design and a fit that
failed count as not met. The target (:data:`TARGET`): designing on the identified leg meets the full specification
on at least 95 % of the true legs for which designing on the true leg itself does.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from ..formatting import percent_text
from .evaluate import IDENTIFY_CONTROLLERS

__all__ = ["TARGET", "meets_on_true_leg", "identified_summary", "identified_lines"]

TARGET = 0.95
"""Fraction of the subjects whose true-leg design meets on the true leg that the identified design must meet on."""


def _trues(df: pd.DataFrame, col: str) -> np.ndarray:
    """``df[col] == True`` (missing values and a missing column are False)."""
    if col not in df.columns:
        return np.zeros(len(df), dtype=bool)
    return df[col].astype("boolean").fillna(False).to_numpy(dtype=bool)


def meets_on_true_leg(df: pd.DataFrame, key: str) -> np.ndarray:
    """Per subject: design ``key`` meets the full specification on the true leg, linear and nonlinear."""
    return _trues(df, f"{key}_lin_meets_specs") & _trues(df, f"{key}_nl_meets_specs")


def _count(mask: np.ndarray) -> int:
    return int(np.sum(mask))


def identified_summary(df: pd.DataFrame) -> dict[str, Any]:
    """The fractions, the conditional fractions against the true-leg design, the fits' convergence, coverage and
    CPU time (see the module docstring)."""
    n = len(df)
    meets = {key: meets_on_true_leg(df, key) for key in IDENTIFY_CONTROLLERS}
    reference = meets["true_leg"]
    # A box with no design is a subject for which the global search said so (False), not one it never ran on.
    box = df.get("true_leg_box_has_design", pd.Series(pd.NA, index=df.index)).astype("boolean")
    no_design = (~box).fillna(False).to_numpy(dtype=bool)
    converged = _trues(df, "fit_converged")
    convergence = df.get("fit_convergence", pd.Series(dtype=object)).dropna().astype(str)
    restarted = int(convergence.str.startswith("converged from a restart").sum())
    at_minimum = int(convergence.str.startswith("stopped at").sum())  # a full solve stalled at the kink
    scout_end = int(convergence.str.startswith("a scout stopped at").sum())  # a fit ended at a scout's minimum
    coverage = {}
    for col in sorted(c for c in df.columns if c.startswith("fit_") and c.endswith("_covered")):
        name = col[len("fit_") : -len("_covered")]
        ran = df[col].notna().to_numpy(dtype=bool)
        errors = pd.to_numeric(df.get(f"fit_{name}_error"), errors="coerce").to_numpy(dtype=float)[ran]
        coverage[name] = {
            "identified": _count(ran),
            "covered": _count(_trues(df, col)),
            "median_abs_error": float(np.median(np.abs(errors))) if errors.size else None,
        }
    cpu = pd.to_numeric(df.get("fit_cpu_s", pd.Series(dtype=float)), errors="coerce").dropna().to_numpy(dtype=float)
    conditional = {
        key: (_count(meets[key] & reference) / _count(reference) if _count(reference) else None)
        for key in ("identified", "table_rule")
    }
    return {
        "subjects": n,
        "meets": {key: {"subjects": _count(m), "fraction": _count(m) / n if n else None} for key, m in meets.items()},
        "true_leg_no_design_in_box": _count(no_design),
        "of_true_leg_meeting": conditional,
        "target": TARGET,
        "target_met": conditional["identified"] is not None and conditional["identified"] >= TARGET,
        "fits": {
            "converged": _count(converged),
            "restarted": restarted,
            "stalled_at_minimum": at_minimum,
            "scout_at_minimum": scout_end,
            "coverage": coverage,
            "cpu_s": {"median": float(np.median(cpu)), "max": float(np.max(cpu))} if cpu.size else None,
        },
    }


def identified_lines(summary: dict[str, Any], names: dict[str, str]) -> list[str]:
    """The end to end's lines of the printed summary."""
    n = summary["subjects"]
    meets = summary["meets"]
    reference = meets["true_leg"]["subjects"]
    fits = summary["fits"]
    lines = [
        "",
        "end to end: each subject's hidden true leg, its pendulum test (0, 1, 2 V), the fit, three designs, each "
        "verified on the true leg (linear exact read and nonlinear leg, full specification):",
        f"  pendulum fits converged: {fits['converged']} of {n}"
        + (
            f" ({fits['restarted']} after a restart, {fits['stalled_at_minimum']} stopped at the iteration limit at "
            f"a minimum, {fits.get('scout_at_minimum', 0)} ended at a scout at a minimum)"
            if fits.get("restarted") or fits.get("stalled_at_minimum") or fits.get("scout_at_minimum")
            else ""
        )
        + (
            f" (CPU per fit: median {fits['cpu_s']['median']:.1f} s, slowest {fits['cpu_s']['max']:.1f} s)"
            if fits["cpu_s"]
            else ""
        ),
    ]
    for name, c in fits["coverage"].items():
        error = "" if c["median_abs_error"] is None else f", median |error| {100 * c['median_abs_error']:.1f} %"
        lines.append(
            f"    {name}: identified in {c['identified']}, the truth inside its 95 % interval in {c['covered']}{error}"
        )
    lines.append("  true legs meeting the full specification, by the leg the design was made on:")
    for key, m in meets.items():
        extra = ""
        if key == "true_leg" and summary["true_leg_no_design_in_box"]:
            extra = f"; for {summary['true_leg_no_design_in_box']} no design in the box meets it"
        lines.append(
            f"    {names.get(key, key)} ({key}): {percent_text(m['fraction'])} ({m['subjects']} of {n}{extra})"
        )
    conditional = summary["of_true_leg_meeting"]
    if reference:
        verdict = "met" if summary["target_met"] else "missed"
        lines.append(
            f"  of the {reference} whose true-leg design meets it: identified {percent_text(conditional['identified'])}"
            f" (target at least {percent_text(summary['target'])}: {verdict}), Winter-scaled "
            f"{percent_text(conditional['table_rule'])}"
        )
    else:
        lines.append("  no true-leg design meets it: the identified design has nothing to be judged against")
    return lines
