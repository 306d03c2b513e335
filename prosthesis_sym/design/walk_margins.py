"""How far walks meet the walking targets: a margin per target, in the target's units.

The walking targets are the ranges of :data:`~prosthesis_sym.simulate.walk.simulation.WALK_TARGET_BOUNDS` (one
walk's metrics) and the comparisons of :func:`~prosthesis_sym.simulate.walk.walking_targets` (0 V against the
semi-active knee, the weak hip at 0 V and semi-active, the swing peak at other cadences). A target's margin is
its distance inside its range, the nearer end (``min(value - low, high - value)``; for a pair of values, the
worse one): positive when met, negative when missed, in the target's units. :func:`normalized` divides it by the
target's :data:`TARGET_SCALES` (the scales ``scripts/tune_walk_controller.py`` scores a miss by too), so that
targets of different units can be compared, and :func:`worst` takes the smallest.

No SymPy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..simulate.walk.simulation import (
    BUCKLE_DEG,
    HOLD_MARGIN_DEG,
    PASSIVITY_TOLERANCE,
    SAFE_STANCE_KNEE,
    WALK_TARGET_BOUNDS,
    WalkMetrics,
    WalkRun,
)

__all__ = [
    "TargetMargin",
    "TARGET_SCALES",
    "UNDEFINED_MARGIN",
    "PASSIVITY_TOLERANCE",
    "range_margin",
    "walk_margins",
    "comparison_margins",
    "swing_margin",
    "swing_target_name",
    "falls_margin",
    "worst_over",
    "normalized",
    "worst",
    "UNMARGINED",
    "missed",
]

TARGET_SCALES: dict[str, float] = {
    "stance_peak_deg": 5.0,
    "stance_peak_pct": 4.0,
    "swing_peak_deg": 5.0,
    "swing_peak_pct": 4.0,
    "heel_strike_knee_deg": 2.0,
    "knee_rms_deg": 1.0,
    "loading_pct": 1.0,
    "vgrf_peaks_bw": 0.05,
    "vgrf_rms_bw": 0.02,
    "stride_change_deg": 0.5,
    "support_rms_bw": 0.02,
    "passivity_j": 0.01,
    "hold_deg": 2.0,
    "weak_hip_0v_buckles_deg": 5.0,
    "weak_hip_held_deg": 2.0,
    "falls": 0.1,
}
"""What one unit of a normalized margin is, per target, in the target's units: the metrics' scales of
``scripts/tune_walk_controller.py`` (5 deg for the peaks, 0.05 BW for the vGRF peaks, ...), 2 deg for the hold
comparisons, 5 deg for the weak hip's buckling at 0 V, 0.01 J of passivity; a fall is -10 (0.1 walk)."""

UNDEFINED_MARGIN = -10.0
"""The normalized margin of a target whose metric is undefined (NaN: a walk with too few strides): missed, by
the score a NaN gets in ``scripts/tune_walk_controller.py``."""


@dataclass(frozen=True)
class TargetMargin:
    """One target's margin.

    Attributes
    ----------
    name : str
        The target's key (of :data:`TARGET_SCALES`; a swing peak at another cadence is
        ``"swing_peak_deg at 85 %"``).
    unit : str
    margin : float
        Distance inside the range [unit]: >= 0 met, < 0 missed, NaN undefined (missed).
    scale : float
        One unit of :func:`normalized` [unit].
    """

    name: str
    unit: str
    margin: float
    scale: float

    @property
    def met(self) -> bool:
        return math.isfinite(self.margin) and self.margin >= 0.0

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "unit": self.unit,
            "margin": self.margin if math.isfinite(self.margin) else None,
            "normalized": normalized(self),
            "met": self.met,
        }


_UNITS = {
    "stance_peak_deg": "deg",
    "stance_peak_pct": "%",
    "swing_peak_deg": "deg",
    "swing_peak_pct": "%",
    "heel_strike_knee_deg": "deg",
    "knee_rms_deg": "deg",
    "loading_pct": "%",
    "vgrf_peaks_bw": "BW",
    "vgrf_rms_bw": "BW",
    "stride_change_deg": "deg",
    "support_rms_bw": "BW",
}


def range_margin(value: float | tuple[float, ...], low: float, high: float) -> float:
    """The margin of ``value`` (or the worst of a tuple) inside [low, high]; NaN when any value is undefined."""
    values = value if isinstance(value, tuple) else (value,)
    if not all(math.isfinite(v) for v in values):
        return math.nan
    return float(min(min(v - low, high - v) for v in values))


def walk_margins(m: WalkMetrics, run: WalkRun) -> list[TargetMargin]:
    """The margins of one walk's metrics on :data:`WALK_TARGET_BOUNDS`, then its passivity [J] (the least energy
    dissipated in the knee over the walk, less :data:`PASSIVITY_TOLERANCE`)."""
    out = [
        TargetMargin(name, _UNITS[name], range_margin(getattr(m, name), low, high), TARGET_SCALES[name])
        for name, (low, high) in WALK_TARGET_BOUNDS.items()
    ]
    if run.actuator != "torque":
        passivity = float(np.min(run.passivity_margin)) + PASSIVITY_TOLERANCE
        out.append(TargetMargin("passivity_j", "J", passivity, TARGET_SCALES["passivity_j"]))
    return out


def comparison_margins(semi: WalkMetrics, zero: WalkMetrics, weak_semi: WalkMetrics, weak_zero: WalkMetrics):
    """The margins of the comparisons [deg]: 0 V flexes at least ``HOLD_MARGIN_DEG`` more in stance than the
    semi-active knee; with the weak hip, 0 V buckles (past ``BUCKLE_DEG``; a fall is a buckle, met at the margin
    it flexed past the bound, or 0) and the semi-active knee stays at or below ``SAFE_STANCE_KNEE`` (a fall misses:
    it is counted by :func:`falls_margin`)."""
    hold = zero.max_stance_knee_deg - semi.max_stance_knee_deg - HOLD_MARGIN_DEG
    buckle = weak_zero.max_stance_knee_deg - BUCKLE_DEG
    if weak_zero.fell:
        buckle = max(buckle, 0.0) if math.isfinite(buckle) else 0.0
    held = SAFE_STANCE_KNEE - weak_semi.max_stance_knee_deg
    return [
        TargetMargin("hold_deg", "deg", float(hold), TARGET_SCALES["hold_deg"]),
        TargetMargin("weak_hip_0v_buckles_deg", "deg", float(buckle), TARGET_SCALES["weak_hip_0v_buckles_deg"]),
        TargetMargin("weak_hip_held_deg", "deg", float(held), TARGET_SCALES["weak_hip_held_deg"]),
    ]


def swing_target_name(cadence: float) -> str:
    """The name of the swing peak's target at ``cadence`` (a fraction of Winter's): ``"swing_peak_deg at 85 %"``."""
    return f"swing_peak_deg at {100 * cadence:.0f} %"


def swing_margin(m: WalkMetrics, cadence: float) -> TargetMargin:
    """The swing peak's margin [deg] at ``cadence`` (a fraction of Winter's), the target of the other cadences."""
    low, high = WALK_TARGET_BOUNDS["swing_peak_deg"]
    margin = range_margin(m.swing_peak_deg, low, high) if not m.fell else math.nan
    return TargetMargin(swing_target_name(cadence), "deg", margin, TARGET_SCALES["swing_peak_deg"])


def falls_margin(metrics: Iterable[WalkMetrics]) -> TargetMargin:
    """``-(walks that fell)`` [walks]: 0 when none did."""
    return TargetMargin("falls", "walks", 0.0 - sum(bool(m.fell) for m in metrics), TARGET_SCALES["falls"])


def worst_over(groups: Iterable[Iterable[TargetMargin]]) -> list[TargetMargin]:
    """Per target name, the worst margin over ``groups`` (subjects, cadences): an undefined one is the worst;
    in the order the names first appear."""
    by: dict[str, TargetMargin] = {}
    for group in groups:
        for t in group:
            seen = by.get(t.name)
            if seen is None or _worse(t, seen):
                by[t.name] = t
    return list(by.values())


def _worse(a: TargetMargin, b: TargetMargin) -> bool:
    if not math.isfinite(a.margin):
        return math.isfinite(b.margin)
    return math.isfinite(b.margin) and a.margin < b.margin


def normalized(t: TargetMargin) -> float:
    """``margin / scale`` [-], :data:`UNDEFINED_MARGIN` for an undefined margin."""
    return t.margin / t.scale if math.isfinite(t.margin) else UNDEFINED_MARGIN


def worst(margins: Iterable[TargetMargin] | Mapping[str, TargetMargin]) -> tuple[float, str]:
    """``(smallest normalized margin, its target's name)``."""
    values = list(margins.values()) if isinstance(margins, Mapping) else list(margins)
    t = min(values, key=normalized)
    return normalized(t), t.name


UNMARGINED = ("loading_pct", "passivity_j")
"""Targets :func:`missed` does not ask more of with a margin: the loading is counted in whole percent of the cycle
from 0 to 3 % (its margin is at most 1.5 and 0 at either end), and passivity is the brake's physics (its margin the
round-off tolerance)."""


def missed(margins: Iterable[TargetMargin], ignore: Iterable[str] = (), margin: float = 0.0) -> float:
    """The summed misses of ``margins``, each in units of its target's scale (:data:`TARGET_SCALES`; an undefined
    one :data:`UNDEFINED_MARGIN`), but for the targets named in ``ignore``: 0 when every target is met.

    With ``margin`` > 0 a target met by less than ``margin`` of its scales costs half of what it lacks, and a missed
    one its miss and half the margin: a search on this score moves the settings inside the ranges where it can, at a
    price below a miss's (``scripts/tune_walk_controller.py --margin``, the fitting session of
    :mod:`.walk_fitting`). The targets of :data:`UNMARGINED` are asked only to be met."""
    skip = frozenset(ignore)
    total = 0.0
    for t in margins:
        if t.name in skip:
            continue
        n = normalized(t)
        total += max(0.0, -n)
        if t.name not in UNMARGINED:
            total += 0.5 * min(margin, max(0.0, margin - n))
    return total
