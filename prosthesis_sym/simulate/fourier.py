"""Fourier series over a stride: the one fit and the one evaluation that the swing phase and the walk share.

A periodic signal of the stride phase is ``c0 + sum_k a_k cos(k w t) + b_k sin(k w t)``, its coefficients
``(c0, a1, b1, ..., aH, bH)`` fitted by least squares to samples over the phase in [0, 1)
(:func:`fourier_fit`) and evaluated, or differentiated once or twice in time, by :func:`fourier_series` on
floats, NumPy arrays or CasADi expressions. The generated C steppers (``held_rk4.c``, ``walk_rk4.c``)
evaluate the same sums.

The fit gives the same bits on every machine: a least-squares solve through LAPACK does not (OpenBLAS picks its
kernels by the CPU, and a Zen and an AVX-512 core round the coefficients differently in the last bits), and every
walk and swing starts from these coefficients, so the emulated controller's instruction counts, which follow the
soft-float operands' bits, would depend on the machine that recorded them. :func:`fourier_fit` therefore forms
the normal equations with correctly rounded sums (:func:`math.fsum`) of a basis computed by :mod:`math`, and
solves them by a Cholesky factorization in plain float arithmetic; a fit is remembered by its samples' bytes
(every walk fits the same Winter series). The Fourier basis over a stride's samples is
close to orthogonal (its Gram matrix is about ``N/2`` times the identity for ``N`` evenly spread samples), so the
normal equations lose nothing that matters; a basis too ill-conditioned for them is refused.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["fourier_fit", "fourier_series", "GRAM_PIVOT_MIN"]


def fourier_fit(phase: np.ndarray, values: np.ndarray, harmonics: int) -> np.ndarray:
    """Least-squares ``(c0, a1, b1, ..., aH, bH)`` of a periodic series sampled at ``phase`` in [0, 1).

    Parameters
    ----------
    phase : ndarray [-]
        Stride phase of each sample, a fraction of the stride.
    values : ndarray
        The samples (any unit; the coefficients carry it).
    harmonics : int
        H, the number of harmonics.

    Returns
    -------
    ndarray, shape (2 H + 1,)

    Raises
    ------
    ValueError
        Too few samples for the harmonics, a sample that is not finite, or phases so bunched that the basis is not
        independent (the normal equations' smallest pivot under :data:`GRAM_PIVOT_MIN` of their largest).
    """
    phase = np.asarray(phase, dtype=float).ravel()
    values = np.asarray(values, dtype=float).ravel()
    if phase.size != values.size:
        raise ValueError(f"a Fourier fit needs a value per phase, got {phase.size} phases and {values.size} values")
    if phase.size < 2 * harmonics + 1:
        raise ValueError(
            f"a fit of {harmonics} harmonics needs at least {2 * harmonics + 1} samples of phase and value"
        )
    if not (np.all(np.isfinite(phase)) and np.all(np.isfinite(values))):
        raise ValueError("a Fourier fit needs finite phases and values")
    return np.array(_fit(phase.tobytes(), values.tobytes(), int(harmonics)))


@functools.lru_cache(maxsize=64)
def _fit(phase: bytes, values: bytes, harmonics: int) -> tuple[float, ...]:
    """:func:`fourier_fit` of the samples' bytes (every walk fits the same Winter series: they are fitted once)."""
    phases = np.frombuffer(phase, dtype=float)
    samples = np.frombuffer(values, dtype=float)
    basis = np.array([_basis(float(p), harmonics) for p in phases])  # (N, 2 H + 1)
    size = basis.shape[1]
    gram = [[0.0] * size for _ in range(size)]
    for i in range(size):
        for j in range(i, size):
            # an elementwise product is one rounding per element on every machine; fsum rounds the sum once
            gram[i][j] = gram[j][i] = math.fsum((basis[:, i] * basis[:, j]).tolist())
    right = [math.fsum((basis[:, i] * samples).tolist()) for i in range(size)]
    return tuple(_cholesky_solve(gram, right))


GRAM_PIVOT_MIN = 1e-10
"""Smallest accepted ratio of the normal equations' Cholesky pivots (squared) to their largest: below it the
basis is too ill-conditioned for the normal equations (see the module docstring)."""


def _basis(phase: float, harmonics: int) -> list[float]:
    """``(1, cos 2 pi p, sin 2 pi p, ..., cos 2 pi H p, sin 2 pi H p)`` at phase ``p``, by :mod:`math`."""
    out = [1.0]
    for k in range(1, harmonics + 1):
        angle = 2 * math.pi * k * phase
        out += [math.cos(angle), math.sin(angle)]
    return out


def _cholesky_solve(gram: list[list[float]], right: list[float]) -> list[float]:
    """``x`` of ``G x = r`` for a symmetric positive definite ``G``, by ``G = L L^T`` in plain float arithmetic
    (each inner product a correctly rounded :func:`math.fsum`)."""
    size = len(right)
    lower = [[0.0] * size for _ in range(size)]
    largest = max(gram[i][i] for i in range(size))
    for j in range(size):
        pivot = gram[j][j] - math.fsum(lower[j][k] ** 2 for k in range(j))
        if not pivot > GRAM_PIVOT_MIN * largest:
            raise ValueError("the samples' phases are too bunched for a Fourier fit of these harmonics")
        lower[j][j] = math.sqrt(pivot)
        for i in range(j + 1, size):
            lower[i][j] = (gram[i][j] - math.fsum(lower[i][k] * lower[j][k] for k in range(j))) / lower[j][j]
    y = [0.0] * size
    for i in range(size):
        y[i] = (right[i] - math.fsum(lower[i][k] * y[k] for k in range(i))) / lower[i][i]
    x = [0.0] * size
    for i in reversed(range(size)):
        x[i] = (y[i] - math.fsum(lower[k][i] * x[k] for k in range(i + 1, size))) / lower[i][i]
    return x


def fourier_series(coef, omega: float, t, derivative: int = 0, cos=np.cos, sin=np.sin):
    """``c0 + sum_k a_k cos(k w t) + b_k sin(k w t)`` (or its first or second time derivative).

    Parameters
    ----------
    coef : sequence of float
        ``(c0, a1, b1, ..., aH, bH)``.
    omega : float [rad/s]
        Fundamental frequency w.
    t : float, ndarray or CasADi expression [s]
    derivative : {0, 1, 2}
    cos, sin : callable
        Of the type of ``t`` (NumPy's, or ``casadi.cos`` / ``casadi.sin``).

    Returns
    -------
    float, ndarray or CasADi expression
        Of the type of ``t`` (an ndarray of ``t``'s shape for an ndarray).
    """
    out = coef[0] if derivative == 0 else 0.0
    for k in range(1, (len(coef) - 1) // 2 + 1):
        a, b = coef[2 * k - 1], coef[2 * k]
        kw = k * omega
        c, s = cos(kw * t), sin(kw * t)
        if derivative == 0:
            out = out + a * c + b * s
        elif derivative == 1:
            out = out + kw * (-a * s + b * c)
        else:
            out = out - kw**2 * (a * c + b * s)
    return out
