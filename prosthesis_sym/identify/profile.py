"""Profile likelihood where the covariance is not quadratic: a 95 % interval from refits, not from ``J^T J``.

A Gauss-Newton interval ``theta_i +- Z95 sigma_i`` (:mod:`.statistics`) is exact when the residuals are linear
in the parameters. The likelihood-ratio interval is exact to first order whatever the curvature: the values
``v`` of parameter ``i`` whose *profile*, the least residual sum of squares with ``theta_i = v`` held and every
other unknown refitted, ``S_i(v)``, stays within

    (S_i(v) - S) / s^2 <= Z95^2      (the chi-square(1) 95 % quantile, 3.84)

of the optimum's ``S``, ``s^2`` the residual variance ``S / (N - P)``. The two agree when the model is quadratic
about the estimate. Each end of each interval is judged by the profile itself (:func:`profile_end`):

1. a refit at the Gauss-Newton end: where its statistic lies within :data:`QUADRATIC_TOLERANCE` (relative) of
   ``Z95^2`` the model is quadratic there and the Gauss-Newton end stays;
2. else the end is the root of the signed root statistic ``r(v) = sign(v - theta_i) sqrt((S_i(v) - S) / s^2)``,
   which is linear in ``v`` for a quadratic model (its secant steps converge in two or three refits), to
   :data:`ROOT_TOLERANCE` of ``Z95``, in at most :data:`MAX_REFITS` refits. An end the profile cannot reach
   within the parameter's bound is the bound; a profile that does not rise (``r`` not growing with ``v``), or
   whose end the secant does not find in :data:`MAX_REFITS` refits, leaves the end unbounded: the parameter is
   poorly identifiable.

A refit costs about a fit, so the profile is asked for (``identify --profile``), not run by default. Judging the
quadratic model more cheaply was tried and rejected: the residuals on the quadratic model's straight path to an
end (one simulation, no refit) put the statistic at 5 to 24 where the profile's is 3.3 to 4.5 on the bench
test's records, since the profile's valley curves. The profile's interval replaces the Gauss-Newton one of that
parameter (:attr:`~.statistics.Estimate.interval` says which); the covariance, the correlations and the
identified family's ellipsoid stay the Gauss-Newton ones.

No CasADi: the fit supplies the refit as a function.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from .statistics import Z95, Estimate

__all__ = [
    "LEVEL",
    "QUADRATIC_TOLERANCE",
    "ROOT_TOLERANCE",
    "MAX_REFITS",
    "ProfileEnd",
    "profile_end",
    "with_profile",
]

LEVEL = Z95**2
"""The chi-square(1) 95 % quantile, 3.84: the likelihood-ratio statistic at a 95 % interval's ends."""
QUADRATIC_TOLERANCE = 0.1
"""Relative departure of the profile's statistic at a Gauss-Newton end from :data:`LEVEL` above which the end is
searched (within it the model is quadratic there and the Gauss-Newton end stays)."""
ROOT_TOLERANCE = 0.01
"""Relative tolerance on the signed root statistic at a profiled end (``|r - Z95| <= 0.01 Z95``)."""
MAX_REFITS = 6
"""Refits per end, the first at the Gauss-Newton end."""


@dataclass(frozen=True)
class ProfileEnd:
    """One end of a parameter's profile-likelihood interval.

    Attributes
    ----------
    value : float
        The end, in the parameter's unit (inf or -inf when the profile does not rise to :data:`LEVEL`).
    statistic : float
        ``(S_i(value) - S) / s^2`` at the end (the last refit's).
    refits : int
    at_bound : bool
        The profile stays under :data:`LEVEL` up to the parameter's bound, which is the end.
    quadratic : bool
        The profile's statistic at the Gauss-Newton end is within :data:`QUADRATIC_TOLERANCE` of :data:`LEVEL`:
        the Gauss-Newton end stands (``value`` is it).
    """

    value: float
    statistic: float
    refits: int
    at_bound: bool = False
    quadratic: bool = False


def profile_end(
    profile: Callable[[float], float],
    estimate: float,
    start: float,
    bound: float,
    best: float,
    variance: float,
) -> ProfileEnd | None:
    """One end of the profile-likelihood interval (module docstring, step 2), searched on the side of ``start``.

    Parameters
    ----------
    profile : callable
        ``S_i(v)``: the least residual sum of squares with the parameter held at ``v`` (a refit); may raise
        :class:`ArithmeticError` or return a non-finite value where the refit fails, and then the end is not
        profiled (None: the Gauss-Newton end stays; also when a secant step lands back past the estimate).
    estimate : float
        The parameter's estimate.
    start : float
        The first value to refit at (the Gauss-Newton end on this side).
    bound : float
        The parameter's bound on this side (``-inf`` / ``inf`` for none).
    best, variance : float
        ``S`` and ``s^2``.
    """
    side = 1.0 if start > estimate else -1.0

    def clip(v: float) -> float:
        return min(v, bound) if side > 0 else max(v, bound)

    def signed_root(v: float) -> float:
        try:
            total = float(profile(v))
        except ArithmeticError:
            return math.nan
        if not math.isfinite(total):
            return math.nan
        return math.copysign(math.sqrt(max(total - best, 0.0) / variance), v - estimate)

    target = side * Z95
    points: list[tuple[float, float]] = [(estimate, 0.0)]
    v = clip(start)
    for refits in range(1, MAX_REFITS + 1):
        if not side * (v - estimate) > 0:  # a step back past the estimate: the profile is not monotone here
            return None
        r = signed_root(v)
        if not math.isfinite(r):
            return None
        if refits == 1 and v == start and abs(r * r / LEVEL - 1) <= QUADRATIC_TOLERANCE:
            return ProfileEnd(v, r * r, refits, quadratic=True)
        if abs(r - target) <= ROOT_TOLERANCE * Z95:
            return ProfileEnd(v, r * r, refits)
        if v == bound and side * (r - target) < 0:
            return ProfileEnd(v, r * r, refits, at_bound=True)
        points.append((v, r))
        (v0, r0), (v1, r1) = points[-2], points[-1]
        if (r1 - r0) * (v1 - v0) <= 0:  # r does not grow with v: the profile does not rise, no end on this side
            return ProfileEnd(side * math.inf, r1 * r1, refits)
        v = clip(v1 + (target - r1) * (v1 - v0) / (r1 - r0))
    # No end within MAX_REFITS secant steps of a rising profile: one that rises that slowly does not close
    return ProfileEnd(side * math.inf, points[-1][1] ** 2, MAX_REFITS)


def with_profile(estimate: Estimate, low: ProfileEnd | None, high: ProfileEnd | None) -> Estimate:
    """``estimate`` with the profiled ends replacing its Gauss-Newton ones (None, or a quadratic end: that end
    kept); an end that is unbounded makes it poorly identifiable."""
    low = None if low is None or low.quadratic else low
    high = None if high is None or high.quadratic else high
    if low is None and high is None:
        return estimate
    new_low = estimate.low if low is None else low.value
    new_high = estimate.high if high is None else high.value
    reasons = [estimate.reason] if estimate.reason else []
    identifiable = estimate.identifiable
    if not (math.isfinite(new_low) and math.isfinite(new_high)):
        identifiable = False
        reasons.append("its profile likelihood does not close a 95 % interval")
    return dataclasses.replace(
        estimate, low=new_low, high=new_high, identifiable=identifiable, reason="; ".join(reasons), interval="profile"
    )
