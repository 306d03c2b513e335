"""The stride's Fourier fit: the least-squares solution, the same bits on every machine, bad samples refused."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from prosthesis_sym.simulate.fourier import fourier_fit, fourier_series


def _design_matrix(phase: np.ndarray, harmonics: int) -> np.ndarray:
    cols = [np.ones_like(phase)]
    for k in range(1, harmonics + 1):
        cols += [np.cos(2 * math.pi * k * phase), np.sin(2 * math.pi * k * phase)]
    return np.column_stack(cols)


@pytest.mark.parametrize(("samples", "harmonics"), [(51, 6), (101, 8), (37, 3), (30, 11)])
def test_fit_is_the_least_squares_solution(samples, harmonics):
    rng = np.random.default_rng(samples)
    phase = np.linspace(0.0, 1.0, samples)  # 0 % and 100 % both present, as in Winter's table
    values = rng.normal(size=samples)
    a = _design_matrix(phase, harmonics)
    reference = np.linalg.lstsq(a, values, rcond=None)[0]
    # The normal equations square the basis's condition number; the bound is a few ulps of that.
    tolerance = 64 * np.finfo(float).eps * np.linalg.cond(a) ** 2 * max(1.0, np.max(np.abs(reference)))
    assert np.max(np.abs(fourier_fit(phase, values, harmonics) - reference)) <= tolerance


def test_fit_recovers_a_series_sampled_exactly():
    coef = np.array([0.3, 0.5, -0.2, 0.1, 0.05])
    phase = np.arange(40) / 40.0
    values = fourier_series(coef, 2 * math.pi, phase)  # omega 2 pi: t is the phase
    fitted = fourier_fit(phase, values, 2)
    assert fitted.shape == (5,)
    np.testing.assert_allclose(fitted, coef, rtol=0, atol=1e-15)


_PRINT_WINTER_FITS = """
import numpy as np
from prosthesis_sym.simulate.walk.reference import walking_reference
from prosthesis_sym.simulate.swing import load_reference
ref = walking_reference(0.43, 0.43)
gait = load_reference()
coef = np.concatenate([ref.thigh, ref.knee, ref.ankle, ref.path_x, ref.path_y, gait.thigh, gait.flexion])
print(coef.tobytes().hex())
"""


def _blas_kernels() -> list[str]:
    """OpenBLAS kernels this CPU can run: the x86-64 baseline's, AVX2's and AVX-512's where the CPU has them."""
    try:
        flags = set(Path("/proc/cpuinfo").read_text().split())
    except OSError:
        flags = set()
    if "sse2" not in flags:
        pytest.skip("not an x86-64 Linux machine: the OpenBLAS kernel names below are x86's")
    cores = ["Prescott"]
    if {"avx2", "fma"} <= flags:
        cores.append("Haswell")
    if "avx512f" in flags:
        cores.append("SkylakeX")
    return cores


def test_winter_fits_are_the_same_bits_whatever_blas_kernel_runs():
    """OpenBLAS picks its kernels by the CPU (a Zen core and an AVX-512 core rounded LAPACK's least squares
    differently in the last bits, and the emulated controller's instruction counts followed): the fits must not
    depend on which kernel runs."""
    printed = set()
    for core in _blas_kernels():
        env = {**os.environ, "OPENBLAS_CORETYPE": core}
        done = subprocess.run(
            [sys.executable, "-c", _PRINT_WINTER_FITS], env=env, capture_output=True, text=True, check=True
        )
        printed.add(done.stdout.strip())
    assert len(printed) == 1


@pytest.mark.parametrize(
    ("phase", "values", "message"),
    [
        (np.linspace(0, 1, 4), np.zeros(4), "at least 5 samples"),
        (np.linspace(0, 1, 6), np.zeros(5), "a value per phase"),
        (np.array([0.0, 0.1, np.nan, 0.3, 0.4, 0.5]), np.zeros(6), "finite"),
        (np.linspace(0, 1, 6), np.array([0.0, 1.0, np.inf, 0.0, 1.0, 0.0]), "finite"),
        (np.full(8, 0.25), np.zeros(8), "too bunched"),
    ],
)
def test_fit_refuses_samples_it_cannot_fit(phase, values, message):
    with pytest.raises(ValueError, match=message):
        fourier_fit(phase, values, 2)
