"""The statistics of a least-squares fit: covariance from the Gauss-Newton Hessian, intervals, identifiability.

For residuals ``r(theta)`` of N samples and P parameters at the optimum, the covariance of the estimate is
``s^2 (J^T J)^-1`` with ``J = dr/dtheta`` and the residual variance ``s^2 = |r|^2 / (N - P)``; a 95 %
interval is the estimate plus or minus :data:`Z95` standard deviations (the normal quantile: N is in the
hundreds). A parameter is *poorly identifiable* when its interval's half width exceeds
:data:`MAX_RELATIVE_HALF_WIDTH` of its scale, or when its correlation with another parameter exceeds
:data:`MAX_CORRELATION` in magnitude: the data determine a combination of them, not each.

The scale is the value the fit is scaled by, the prior's (:attr:`Estimate.scale`), not the estimate: the half
width hardly moves with the noise's draw while the estimate does, so a width judged against the estimate keeps
a parameter only when its estimate happens to be high. Judged so, the pendulum fit dropped ``beta2`` exactly when
its estimate fell below 0.85 of the truth (24 % of records), and the ``beta2`` it kept, and ``r2`` at a
correlation of 0.95, held the truth in every one of 34 and 50 records instead of 95 % of them
(docs/identify.md). An unknown without a prior (a run's release angle or initial state) is judged against its
estimate.

No SymPy, no CasADi: plain NumPy on the Jacobian the fit returns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Z95",
    "MAX_RELATIVE_HALF_WIDTH",
    "MAX_CORRELATION",
    "Estimate",
    "FitStatistics",
    "fit_statistics",
    "with_consider",
]

Z95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: a 95 % two-sided interval is the estimate +- Z95 sigma."""
MAX_RELATIVE_HALF_WIDTH = 0.5
"""An interval wider than +-50 % of its scale (the prior's value) says the data do not determine the parameter."""
MAX_CORRELATION = 0.99
"""Above this |correlation| two parameters are determined only as a combination."""


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter.

    Attributes
    ----------
    name : str
    value : float
        The estimate, in the parameter's unit.
    std : float
        Its standard deviation (same unit).
    low, high : float
        The 95 % interval.
    identifiable : bool
    reason : str
        Why not (empty when identifiable).
    interval : {"gauss-newton", "profile"}
        Where ``low`` and ``high`` come from: ``value +- Z95 std``, or the profile likelihood
        (:mod:`.profile`, where the model is not quadratic about the estimate).
    scale : float
        What the interval's width is judged against (same unit): the prior's value the fit scaled the parameter
        by; NaN for an unknown without one, judged against ``|value|``.
    """

    name: str
    value: float
    std: float
    low: float
    high: float
    identifiable: bool
    reason: str = ""
    interval: str = "gauss-newton"
    scale: float = math.nan

    @property
    def reference(self) -> float:
        """The magnitude the interval is judged against: :attr:`scale`, or ``|value|`` without one."""
        return _reference(self.value, self.scale)

    @property
    def relative_half_width(self) -> float:
        """Half the interval over :attr:`reference` (inf for a zero reference)."""
        reference = self.reference
        return (self.high - self.low) / 2 / reference if reference != 0 else math.inf


@dataclass(frozen=True)
class FitStatistics:
    """The statistics of a fit: its estimates, their correlation matrix, the residuals' RMS and count."""

    estimates: tuple[Estimate, ...]
    correlation: np.ndarray
    residual_rms: float
    samples: int

    @property
    def covariance(self) -> np.ndarray:
        """The estimates' covariance ``D C D`` (``D`` their standard deviations, ``C`` :attr:`correlation`)."""
        std = np.array([e.std for e in self.estimates])
        return self.correlation * np.outer(std, std)

    def estimate(self, name: str) -> Estimate:
        """The estimate named ``name``."""
        return next(e for e in self.estimates if e.name == name)

    def restricted_to(self, names: Sequence[str]) -> FitStatistics:
        """These statistics of the estimates named in ``names`` only (a fit's parameters without its nuisance
        unknowns, such as each run's initial state), their correlations with each other."""
        keep = [i for i, e in enumerate(self.estimates) if e.name in names]
        return FitStatistics(
            tuple(self.estimates[i] for i in keep),
            self.correlation[np.ix_(keep, keep)],
            self.residual_rms,
            self.samples,
        )

    def worst_unidentifiable(self, names: Sequence[str]) -> Estimate | None:
        """Of the estimates named in ``names``, the poorly identifiable one with the widest relative interval
        (the one a subset selection fixes first), or None when all are identifiable."""
        bad = [e for e in self.estimates if e.name in names and not e.identifiable]
        return max(bad, key=lambda e: e.relative_half_width) if bad else None


def _reference(value: float, scale: float) -> float:
    """``|scale|``, or ``|value|`` for a NaN scale (:attr:`Estimate.reference`)."""
    return abs(scale) if math.isfinite(scale) else abs(value)


def fit_statistics(
    names: Sequence[str],
    values: np.ndarray,
    jacobian: np.ndarray,
    residuals: np.ndarray,
    scales: Sequence[float] | np.ndarray | None = None,
) -> FitStatistics:
    """Covariance ``s^2 (J^T J)^-1`` of the estimate and its verdicts (see the module docstring).

    Parameters
    ----------
    names : sequence of str
        The P parameters, in the order of ``values`` and of ``jacobian``'s columns.
    values : ndarray, shape (P,)
        The estimates, in their units.
    jacobian : ndarray, shape (N, P)
        d residual / d parameter at the estimate, in residual units per parameter unit.
    residuals : ndarray, shape (N,)
    scales : sequence of float, shape (P,), optional
        Each parameter's scale (:attr:`Estimate.scale`; NaN where it has none); default none.
    """
    values = np.asarray(values, float)
    jacobian = np.asarray(jacobian, float)
    residuals = np.asarray(residuals, float)
    n, p = jacobian.shape
    dof = max(n - p, 1)
    variance = float(residuals @ residuals) / dof
    covariance = variance * _normal_inverse(jacobian)
    scales = np.full(p, math.nan) if scales is None else np.asarray(scales, float)
    return _judged(names, values, covariance, float(np.sqrt(residuals @ residuals / n)), n, scales)


def _normal_inverse(jacobian: np.ndarray) -> np.ndarray:
    """``(J^T J)^+`` in the parameters' units, its columns scaled to unit norm first (``J^T J`` of raw units spans
    many decades)."""
    norms = np.linalg.norm(jacobian, axis=0)
    norms[norms == 0] = 1.0
    scaled = jacobian / norms
    return np.linalg.pinv(scaled.T @ scaled, rcond=1e-14) / np.outer(norms, norms)


def _judged(
    names: Sequence[str],
    values: np.ndarray,
    covariance: np.ndarray,
    residual_rms: float,
    samples: int,
    scales: np.ndarray,
) -> FitStatistics:
    """The estimates of ``values`` with ``covariance``: intervals, correlations and the verdicts."""
    p = len(names)
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / np.outer(std, std)
    correlation = np.nan_to_num(correlation, nan=1.0)
    np.fill_diagonal(correlation, 1.0)
    estimates = []
    for i, name in enumerate(names):
        low, high = values[i] - Z95 * std[i], values[i] + Z95 * std[i]
        reference = _reference(values[i], scales[i])
        reasons = []
        if reference == 0 or Z95 * std[i] > MAX_RELATIVE_HALF_WIDTH * reference:
            reasons.append(f"95 % interval +-{100 * Z95 * std[i] / reference if reference else np.inf:.3g} %")
        partners = [
            f"{names[j]} ({correlation[i, j]:+.4f})"
            for j in range(p)
            if j != i and abs(correlation[i, j]) > MAX_CORRELATION
        ]
        if partners:
            reasons.append("correlated with " + ", ".join(partners))
        estimates.append(
            Estimate(
                name,
                float(values[i]),
                float(std[i]),
                float(low),
                float(high),
                not reasons,
                "; ".join(reasons),
                scale=float(scales[i]),
            )
        )
    return FitStatistics(tuple(estimates), correlation, residual_rms, samples)


def with_consider(
    statistics: FitStatistics, jacobian: np.ndarray, consider_jacobian: np.ndarray, consider_covariance: np.ndarray
) -> FitStatistics:
    """The statistics with the uncertainty of parameters held fixed added to the noise's (a consider covariance).

    A fit that holds ``c`` at its prior value, when ``c`` is known only to a covariance ``S_c``, moves its estimate
    by ``A dc`` for an error ``dc`` of ``c``, ``A = (J^T J)^-1 J^T J_c`` (the least-squares sensitivity). The
    estimate's covariance is then ``S + A S_c A^T`` (Schmidt's consider covariance), ``S`` the noise's
    (:func:`fit_statistics`). The intervals, the correlations and the verdicts are those of the sum: a parameter
    the fixed ones' errors move by more than half its value is not determined by the test, whatever the noise.

    Parameters
    ----------
    statistics : FitStatistics
        Of the fit, its estimates in the order of ``jacobian``'s columns.
    jacobian : ndarray, shape (N, P)
        d residual / d estimate, as given to :func:`fit_statistics`.
    consider_jacobian : ndarray, shape (N, Q)
        d residual / d fixed parameter, in residual units per parameter unit.
    consider_covariance : ndarray, shape (Q, Q)
        The fixed parameters' covariance, in their units squared.
    """
    jacobian = np.asarray(jacobian, float)
    consider_jacobian = np.asarray(consider_jacobian, float)
    consider_covariance = np.asarray(consider_covariance, float)
    sensitivity = _normal_inverse(jacobian) @ jacobian.T @ consider_jacobian
    total = statistics.covariance + sensitivity @ consider_covariance @ sensitivity.T
    values = np.array([e.value for e in statistics.estimates])
    names = [e.name for e in statistics.estimates]
    scales = np.array([e.scale for e in statistics.estimates])
    return _judged(names, values, total, statistics.residual_rms, statistics.samples, scales)
