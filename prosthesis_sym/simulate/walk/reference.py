"""Winter's normal-gait ensemble as the walking simulation's reference: both legs, and the body's path.

Data. ``prosthesis_sym/data/winter_normal_gait.csv`` (see the ``README.md``
beside it for its source and licence: the BioMAC-Sim-Toolbox's table of
"Data from DA Winter: Biomechanics and Motor Control of Human Gait", Apache
License 2.0): one cycle of the right leg (``_r``, heel strike at 0 %) and the
left leg (``_l``), 50 samples from 0 to 98 %, means and standard deviations of
the hip flexion, knee and ankle angles [rad] (knee negative in flexion) and the
ground reaction forces [body weights]. Cycle 1.1396 s at 1.325 m/s.

The prosthesis is the right leg; the left leg is the wearer's own. What the
simulation takes from the table, and how:

- the thigh's reference angle ``theta1`` is Winter's hip flexion (measured
  against the pelvis, which the model holds upright), a Fourier series of
  :data:`HARMONICS` harmonics (smooth rates and accelerations for the
  wearer's hip);
- the other leg's ground reaction, which acts on the body at the hip, is a
  periodic cubic spline through the 50 samples of ``GRF_*_l`` (a Fourier series
  of a force that is zero for 40 % of the cycle would ring);
- the body's path: its vertical and horizontal accelerations are ``g`` times
  the sum of both legs' ground reactions less one body weight
  (``y'' = g (Fy_r + Fy_l - 1)``, ``x'' = g (Fx_r + Fx_l)``), integrated twice
  (analytically, on their Fourier series) into a periodic path about a
  constant forward speed. Winter's two legs sum to 0.972 body weights on
  average (not 1) and to -0.007 forward: both legs' forces are scaled by
  ``1 / 0.972`` (:attr:`WalkingReference.force_scale`) and the forward mean is
  removed, so that the path is periodic; the scale is applied to the other
  leg's force too, so that the prosthesis is left the share of the weight
  Winter's right leg carried.
- the forward speed is not Winter's 1.325 m/s but the one at which the
  subject's own leg, moving through Winter's hip and knee angles, keeps its
  stance ankle still (:func:`walking_speed`): over single support (the other
  leg's vertical force under 2 % of body weight) the hip must travel as far as
  the ankle moves back relative to it. With Winter's angles on a leg scaled
  to 1.77 m this is about 1.0 m/s: Winter's hip flexion is measured against a
  pelvis that rotates, so his angles on a rigid, upright pelvis take a shorter
  stride.
- ``--cadence F`` walks the same cycle of angles and forces (over the phase) in
  ``T / F``: the speed scales with F and the path's excursions with ``1/F^2``
  (the same forces over a shorter time).

Nothing here is fitted to the simulation's results: the reference is the
table, scaled by the subject's own segment lengths and the cadence.

No SymPy, no CasADi.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from functools import cache, lru_cache
from importlib import resources

import numpy as np

from ... import validate
from ...errors import InputError
from ..fourier import fourier_fit, fourier_series

__all__ = [
    "HARMONICS",
    "PATH_HARMONICS",
    "DATA_FILE",
    "WinterEnsemble",
    "winter_ensemble",
    "WalkingReference",
    "walking_reference",
    "walking_speed",
    "PeriodicSpline",
    "CADENCE_RANGE",
    "SINGLE_SUPPORT_FORCE",
    "REFERENCES_KEPT",
]

HARMONICS = 6
"""Fourier harmonics of the thigh's reference angle (GAIT.md: "about 6")."""

PATH_HARMONICS = 12
"""Fourier harmonics of the body's path (its acceleration fitted, then integrated twice: the k-th harmonic
is divided by (k w)^2, so the twelfth is 144 times smaller than it was in the force)."""

DATA_FILE = "winter_normal_gait.csv"
"""The ensemble, in ``prosthesis_sym/data`` (with its source in the README.md there)."""

CADENCE_RANGE = (0.5, 1.5)
"""Cadences ``--cadence`` accepts, as fractions of Winter's [-]: the same pattern of angles does not describe
walking much outside this range (running, or a shuffle)."""

SINGLE_SUPPORT_FORCE = 0.02
"""The other leg's vertical force [body weights] under which it is taken to be off the ground (single support on
the prosthesis), for :func:`walking_speed`."""

REFERENCES_KEPT = 256
"""Winter's references :func:`walking_reference` keeps (by leg lengths and cadence): a sweep's worker walks one
wearer at a time, a few cadences each."""

GRAVITY = 9.81


@dataclass(frozen=True)
class WinterEnsemble:
    """The table of ``winter_normal_gait.csv``: every column by name, over ``percent`` (0 to 98).

    Attributes
    ----------
    percent : ndarray [%]
    columns : dict of str to ndarray
        ``hip_flexion_r``, ``knee_angle_r``, ... and their ``_sd`` [rad, body weights].
    stride_time : float [s]
        Winter's cycle, 1.1396 s.
    speed : float [m/s]
        Winter's walking speed, 1.325 m/s (reported; see :func:`walking_speed`).
    """

    percent: np.ndarray
    columns: dict
    stride_time: float = 1.1396
    speed: float = 1.325

    def column(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"{DATA_FILE} has no column {name!r}") from None

    def knee_flexion_deg(self, side: str = "r") -> tuple[np.ndarray, np.ndarray]:
        """Knee flexion (positive) mean and SD [deg] of one side."""
        return -np.degrees(self.column(f"knee_angle_{side}")), np.degrees(self.column(f"knee_angle_{side}_sd"))

    def vertical_grf(self, side: str = "r") -> tuple[np.ndarray, np.ndarray]:
        """Vertical ground reaction mean and SD [body weights] of one side."""
        return self.column(f"GRF_y_{side}"), self.column(f"GRF_y_{side}_sd")


@cache
def winter_ensemble() -> WinterEnsemble:
    """Read the ensemble shipped in the package (cached)."""
    text = resources.files("prosthesis_sym.data").joinpath(DATA_FILE).read_text(encoding="utf-8")
    rows = list(csv.DictReader(io.StringIO(text)))
    names = [n for n in rows[0] if n != "pct"]
    columns = {n: np.array([float(r[n]) for r in rows]) for n in names}
    percent = np.array([float(r["pct"]) for r in rows])
    return WinterEnsemble(percent=percent, columns=columns)


@dataclass(frozen=True)
class PeriodicSpline:
    """A periodic cubic spline over the phase [0, 1): ``knots`` equally spaced, coefficients per interval.

    ``f(phase) = c0 + c1 s + c2 s^2 + c3 s^3`` on interval ``i`` with ``s = phase - i / n`` (n = knots);
    the C driver of the walk evaluates the same polynomials.
    """

    coefficients: np.ndarray  # shape (n, 4): c0, c1, c2, c3 per interval

    @classmethod
    def through(cls, values: np.ndarray) -> PeriodicSpline:
        """The C2 periodic cubic spline through ``values`` at phases ``i / n``."""
        from scipy.interpolate import CubicSpline

        n = len(values)
        knots = np.arange(n + 1) / n
        spline = CubicSpline(knots, np.append(values, values[0]), bc_type="periodic")
        return cls(np.ascontiguousarray(spline.c[::-1].T))

    @property
    def knots(self) -> int:
        return self.coefficients.shape[0]

    def __call__(self, phase) -> np.ndarray:
        phase = np.mod(np.asarray(phase, float), 1.0)
        n = self.knots
        i = np.minimum((phase * n).astype(int), n - 1)
        s = phase - i / n
        c = self.coefficients[i]
        return c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))


@dataclass(frozen=True)
class WalkingReference:
    """The wearer's pattern at one cadence, for one subject's leg lengths.

    Attributes
    ----------
    stride_time : float [s]
    speed : float [m/s]
        Mean forward speed of the body.
    cadence : float [-]
        Fraction of Winter's cadence.
    thigh : ndarray
        Fourier coefficients of theta1 [rad] over time (:data:`HARMONICS`).
    knee : ndarray
        Fourier coefficients of Winter's knee flexion [rad] (for the initial state and the ideal actuator).
    ankle : ndarray
        Fourier coefficients of Winter's ankle angle [rad] (the initial state).
    path_x, path_y : ndarray
        Fourier coefficients of the body's periodic excursions [m] about ``speed * t`` and its mean height;
        their constant term is 0.
    other_leg_x, other_leg_y : PeriodicSpline
        The other leg's ground reaction on the body [body weights] over the phase.
    force_scale : float [-]
        ``1 / mean(Fy_r + Fy_l)`` applied to Winter's forces (see the module docstring).
    """

    stride_time: float
    speed: float
    cadence: float
    thigh: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    path_x: np.ndarray
    path_y: np.ndarray
    other_leg_x: PeriodicSpline
    other_leg_y: PeriodicSpline
    force_scale: float

    @property
    def omega(self) -> float:
        """Stride frequency [rad/s]."""
        return 2.0 * math.pi / self.stride_time

    def phase(self, t) -> np.ndarray:
        """Fraction of the cycle [-] at time t [s] from the first heel strike."""
        return np.mod(np.asarray(t, float) / self.stride_time, 1.0)

    def thigh_angle(self, t, derivative: int = 0):
        """theta1 [rad] (rate, acceleration) of the reference at t [s]."""
        return fourier_series(self.thigh, self.omega, np.asarray(t, float), derivative)

    def knee_flexion(self, t, derivative: int = 0):
        """Winter's knee flexion [rad] (rate, acceleration) at t [s]."""
        return fourier_series(self.knee, self.omega, np.asarray(t, float), derivative)

    def ankle_angle(self, t, derivative: int = 0):
        """Winter's ankle angle [rad] (dorsiflexion positive) at t [s]."""
        return fourier_series(self.ankle, self.omega, np.asarray(t, float), derivative)

    def body_path(self, t, derivative: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y)`` of the hip's path [m] relative to its start (derivatives [m/s], [m/s^2]) at t [s]."""
        t = np.asarray(t, float)
        px = fourier_series(self.path_x, self.omega, np.asarray(t, float), derivative) - (
            fourier_series(self.path_x, self.omega, np.asarray(0.0, float)) if derivative == 0 else 0.0
        )
        py = fourier_series(self.path_y, self.omega, np.asarray(t, float), derivative) - (
            fourier_series(self.path_y, self.omega, np.asarray(0.0, float)) if derivative == 0 else 0.0
        )
        drift = self.speed * t if derivative == 0 else (np.full(t.shape, self.speed) if derivative == 1 else 0.0 * t)
        return px + drift, py


def walking_speed(l1: float, l2: float, ensemble: WinterEnsemble | None = None) -> float:
    """Forward speed [m/s] at which a leg of thigh ``l1`` and shank ``l2`` [m], moved through Winter's hip and
    knee angles at Winter's cadence, keeps its stance ankle still over single support.

    The ankle's horizontal position relative to the hip is ``l1 sin(theta1) + l2 sin(theta1 - phi)``; while the
    foot is planted the hip must move forward by what that offset loses. Single support is where the other leg's
    vertical force is under :data:`SINGLE_SUPPORT_FORCE`; the speed is the offset's mean rate of change over it,
    from the series of the angles (so the result is smooth in the leg lengths).
    """
    ensemble = ensemble or winter_ensemble()
    phase = ensemble.percent / 100.0
    omega = 2.0 * math.pi / ensemble.stride_time
    thigh = fourier_fit(phase, ensemble.column("hip_flexion_r"), HARMONICS)
    knee = fourier_fit(phase, -ensemble.column("knee_angle_r"), HARMONICS)
    single = ensemble.column("GRF_y_l") < SINGLE_SUPPORT_FORCE
    idx = np.nonzero(single)[0]
    t0, t1 = phase[idx[0]] * ensemble.stride_time, phase[idx[-1]] * ensemble.stride_time
    t = np.linspace(t0, t1, 200)
    th1 = fourier_series(thigh, omega, np.asarray(t, float))
    offset = l1 * np.sin(th1) + l2 * np.sin(th1 - fourier_series(knee, omega, np.asarray(t, float)))
    return float((offset[0] - offset[-1]) / (t1 - t0))


def walking_reference(
    l1: float, l2: float, cadence: float = 1.0, ensemble: WinterEnsemble | None = None
) -> WalkingReference:
    """The reference of one subject (thigh ``l1``, shank ``l2`` [m]) at ``cadence`` (a fraction of Winter's).

    Raises
    ------
    InputError
        If the cadence is not a finite number in :data:`CADENCE_RANGE`.
    """
    cadence = validate.in_range("--cadence", cadence, *CADENCE_RANGE, error=InputError)
    if ensemble is None:
        return _winter_reference(float(l1), float(l2), cadence)
    return _reference(l1, l2, cadence, ensemble)


@lru_cache(maxsize=REFERENCES_KEPT)
def _winter_reference(l1: float, l2: float, cadence: float) -> WalkingReference:
    """Winter's reference, kept: a wearer's walks (the sweep's controllers and faults, a fitting session's settings)
    share it. Its arrays are read-only, so that no caller changes the kept one."""
    reference = _reference(l1, l2, cadence, winter_ensemble())
    for value in vars(reference).values():
        for array in (value, getattr(value, "coefficients", None)):
            if isinstance(array, np.ndarray):
                array.setflags(write=False)
    return reference


def _reference(l1: float, l2: float, cadence: float, ensemble: WinterEnsemble) -> WalkingReference:
    phase = ensemble.percent / 100.0
    stride = ensemble.stride_time / cadence
    omega = 2.0 * math.pi / stride
    scale = 1.0 / float(np.mean(ensemble.column("GRF_y_r") + ensemble.column("GRF_y_l")))
    accelerations = {}
    for axis in ("x", "y"):
        total = scale * (ensemble.column(f"GRF_{axis}_r") + ensemble.column(f"GRF_{axis}_l"))
        accelerations[axis] = GRAVITY * (total - np.mean(total))  # y: the mean is the body weight
    paths = {}
    for axis, acc in accelerations.items():
        coef = fourier_fit(phase, acc, PATH_HARMONICS)
        path = np.zeros_like(coef)
        for k in range(1, PATH_HARMONICS + 1):
            path[2 * k - 1 : 2 * k + 1] = -coef[2 * k - 1 : 2 * k + 1] / (k * omega) ** 2
        paths[axis] = path
    return WalkingReference(
        stride_time=stride,
        speed=cadence * walking_speed(l1, l2, ensemble),
        cadence=cadence,
        thigh=fourier_fit(phase, ensemble.column("hip_flexion_r"), HARMONICS),
        knee=fourier_fit(phase, -ensemble.column("knee_angle_r"), HARMONICS),
        ankle=fourier_fit(phase, ensemble.column("ankle_angle_r"), HARMONICS),
        path_x=paths["x"],
        path_y=paths["y"],
        other_leg_x=PeriodicSpline.through(scale * ensemble.column("GRF_x_l")),
        other_leg_y=PeriodicSpline.through(scale * ensemble.column("GRF_y_l")),
        force_scale=scale,
    )
