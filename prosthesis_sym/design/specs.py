"""Design specifications of the digital knee controller and their validation.

One place for the defaults of the design (MODEL.md section 4): overshoot
OV = 10 %, settling time ts = 2 s, sampling period Ts = 0.1 s; and for the
ranges of every specification value (:data:`SPEC_BOUNDS`), which
:class:`DesignSpec` enforces for every caller and the command-line options
(``--overshoot``, ``--settling-time``, ``--ts``, ...) check under their own
names:

=====================  ==================  =========================================================
value (option)         range               why
=====================  ==================  =========================================================
OV (--overshoot)       [0.01, 95] %        below, the damping ratio is 1 to 5 digits; above, no loop
ts (--settling-time)   [0.05, 20] s        ten times the paper's 2 s at most (the horizon is 10 ts)
Ts (--ts)              [0.001, 1] s        1 kHz, the fastest knee controller worth a root locus
reference              [-pi/2, pi/2] rad   90 degrees of flexion; never 0
disturbance            [-100, 100] N m     several times the swing's peak knee torque
disturbance time       [0, 100] s
horizon                (0, 2000] s         200 s (10 ts at ts = 20 s) with room
gain margin            [0, 60] dB
phase margin           [0, 180) deg
=====================  ==================  =========================================================

Each simulation runs ``horizon / Ts`` samples, so their number is bounded
too (:data:`MAX_SAMPLES`, and tighter per command: :func:`check_samples`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import validate
from ..errors import SpecificationError

__all__ = ["DesignSpec", "MIN_SAMPLES_PER_SETTLING", "SETTLING_BANDS", "SPEC_BOUNDS", "MAX_SAMPLES", "check_samples"]

MIN_SAMPLES_PER_SETTLING = 10
"""Rule for "Ts small against ts": at least this many samples within ts.

The desired pole z_d = exp(-Ts xi wn) turns by Ts wd per sample; with fewer
than ten samples per settling time the sampled loop no longer resembles the
continuous second-order model the formulas of MODEL.md section 4 assume
(the usual rule of thumb is 10 to 20 samples per rise or settling time).
"""

SETTLING_BANDS = (0.02, 0.05)
"""Settling bands reported for every response [-, fraction of the final value]."""

SPEC_BOUNDS: dict[str, validate.Bound] = {
    "overshoot_pct": validate.Bound(0.01, 95.0, "%"),
    "settling_time_s": validate.Bound(0.05, 20.0, "s"),
    "sample_time_s": validate.Bound(1e-3, 1.0, "s"),
    "reference_rad": validate.Bound(-math.pi / 2, math.pi / 2, "rad"),
    "disturbance_Nm": validate.Bound(-100.0, 100.0, "N m"),
    "disturbance_time_s": validate.Bound(0.0, 100.0, "s"),
    "horizon_s": validate.Bound(0.0, 2000.0, "s", low_open=True),
    "gain_margin_dB": validate.Bound(0.0, 60.0, "dB"),
    "phase_margin_deg": validate.Bound(0.0, 180.0, "deg", high_open=True),
}
"""The range of every specification value (the table of the module docstring), keyed by :class:`DesignSpec` field."""

MIN_HORIZON_S = 20.0
"""Shortest default horizon [s] (ten settling times, or the disturbance's time plus five, when longer)."""
MAX_SAMPLES = 20_000
"""Most samples per simulation (horizon / Ts) of any specification: ~25 s for ``scripts/design_pi.py``'s run."""


def check_samples(
    spec: DesignSpec,
    most: int = MAX_SAMPLES,
    options: tuple[str, str] = ("--settling-time", "--ts"),
    error: type[validate.InputError] = SpecificationError,
) -> None:
    """Refuse ``spec`` if its simulations run more than ``most`` samples (a command's own work bound).

    Raises
    ------
    SpecificationError
        Naming the two options whose ratio is too large, the horizon and the bound.
    """
    if spec.samples > most:
        assert spec.horizon_s is not None, "__post_init__ fills the horizon"
        floor = spec.horizon_s == MIN_HORIZON_S  # the default's floor: a shorter settling time does not shorten it
        advice = (
            f"the horizon is never below {MIN_HORIZON_S:g} s, so {options[1]} must be at least "
            f"{MIN_HORIZON_S / most:g} s here"
            if floor
            else f"raise {options[1]} or shorten {options[0]}"
        )
        raise error(
            f"{options[0]} {spec.settling_time_s:g} s with {options[1]} {spec.sample_time_s:g} s gives a "
            f"{spec.horizon_s:g} s horizon of {spec.samples} samples, more than {most}: {advice}"
        )


@dataclass(frozen=True)
class DesignSpec:
    """What the closed knee loop must do, and how it is exercised.

    Attributes
    ----------
    overshoot_pct : float [%]
        Largest allowed step overshoot OV. Every value has its range in :data:`SPEC_BOUNDS`.
    settling_time_s : float [s]
        Largest allowed settling time ts, judged in the ``settling_band``.
    sample_time_s : float [s]
        Sampling period Ts of the digital controller; ts / Ts must be at least
        :data:`MIN_SAMPLES_PER_SETTLING`.
    settling_band : float [-]
        Band (fraction of the final value) in which ts is judged; 0.02 (2 %),
        the band that matches ts = 4 / (xi wn).
    reference_rad : float [rad]
        Amplitude of the knee-angle step (Figure 7). 0.1 rad (5.7 deg) by
        default: small enough for the nonlinear leg to stay near the hanging
        equilibrium the linear model describes. The linear metrics other than
        the peak torque and the disturbance deviation do not depend on it;
        1 rad gives the paper's unit step, where the nonlinear leg is far
        from its linearization.
    disturbance_Nm : float [N m]
        Step disturbance added to the knee torque tau2 at the plant input
        (Figure 8); 1 N m by default, a strong push: larger than the steady
        knee torque that holds the default 0.1 rad step.
    disturbance_time_s : float [s]
        When the disturbance starts; 2.5 s as in Figure 8.
    horizon_s : float or None [s]
        Length of every simulation; must exceed ts and the disturbance time.
        None (default): ``max(20 s, 10 ts, t_d + 5 ts)``.
    gain_margin_dB : float [dB]
        Smallest allowed gain margin of the discrete loop ``C(z) G(z)``, 6 dB by
        default (the loop tolerates twice its gain). Judged by
        :func:`prosthesis_sym.design.patient.requirements`; the paper's check of OV
        and ts alone (:func:`~prosthesis_sym.design.report.meets_specs`) ignores it.
    phase_margin_deg : float [deg]
        Smallest allowed phase margin, in [0, 180); 30 deg by default.
    """

    overshoot_pct: float = 10.0
    settling_time_s: float = 2.0
    sample_time_s: float = 0.1
    settling_band: float = 0.02
    reference_rad: float = 0.1
    disturbance_Nm: float = 1.0
    disturbance_time_s: float = 2.5
    horizon_s: float | None = None
    gain_margin_dB: float = 6.0
    phase_margin_deg: float = 30.0

    def __post_init__(self) -> None:
        error = SpecificationError
        validate.bounded("overshoot", self.overshoot_pct, SPEC_BOUNDS["overshoot_pct"], error=error)
        ts = validate.bounded("settling time", self.settling_time_s, SPEC_BOUNDS["settling_time_s"], error=error)
        dt = validate.bounded("sampling period Ts", self.sample_time_s, SPEC_BOUNDS["sample_time_s"], error=error)
        if ts / dt < MIN_SAMPLES_PER_SETTLING:
            raise SpecificationError(
                f"sampling period Ts = {dt:g} s is not small against the settling time ts = {ts:g} s: "
                f"need ts/Ts >= {MIN_SAMPLES_PER_SETTLING}, got {ts / dt:.3g}"
            )
        band = validate.number("settling band", self.settling_band, error=error)
        if band not in SETTLING_BANDS:
            raise SpecificationError(f"settling band must be one of {SETTLING_BANDS}, got {band:g}")
        ref = validate.bounded("reference", self.reference_rad, SPEC_BOUNDS["reference_rad"], error=error)
        if ref == 0.0:
            raise SpecificationError("reference step must be nonzero")
        validate.bounded("disturbance", self.disturbance_Nm, SPEC_BOUNDS["disturbance_Nm"], error=error)
        td = validate.bounded(
            "disturbance time", self.disturbance_time_s, SPEC_BOUNDS["disturbance_time_s"], error=error
        )
        validate.bounded("gain margin", self.gain_margin_dB, SPEC_BOUNDS["gain_margin_dB"], error=error)
        validate.bounded("phase margin", self.phase_margin_deg, SPEC_BOUNDS["phase_margin_deg"], error=error)
        if self.horizon_s is None:
            object.__setattr__(self, "horizon_s", max(MIN_HORIZON_S, 10.0 * ts, td + 5.0 * ts))
        horizon = validate.bounded("horizon", self.horizon_s, SPEC_BOUNDS["horizon_s"], error=error)
        if horizon <= max(ts, td) + dt:
            raise SpecificationError(f"horizon {horizon:g} s must exceed the settling time and the disturbance time")
        check_samples(self, MAX_SAMPLES, ("settling time", "Ts"))

    @property
    def samples(self) -> int:
        """Number of sampling periods in the horizon."""
        assert self.horizon_s is not None, "__post_init__ fills the horizon"
        return int(round(self.horizon_s / self.sample_time_s))

    @property
    def disturbance_sample(self) -> int:
        """Index k of the first sample t = k Ts at which the disturbance acts."""
        return int(math.ceil(self.disturbance_time_s / self.sample_time_s - 1e-9))

    def as_dict(self) -> dict[str, float]:
        assert self.horizon_s is not None, "__post_init__ fills the horizon"
        return {
            "overshoot_pct": self.overshoot_pct,
            "settling_time_s": self.settling_time_s,
            "settling_band": self.settling_band,
            "sample_time_s": self.sample_time_s,
            "reference_rad": self.reference_rad,
            "disturbance_Nm": self.disturbance_Nm,
            "disturbance_time_s": self.disturbance_time_s,
            "horizon_s": self.horizon_s,
            "gain_margin_dB": self.gain_margin_dB,
            "phase_margin_deg": self.phase_margin_deg,
        }
