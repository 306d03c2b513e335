"""The design report: the paper check, each design with its verdict, JSON and figures.

The paper check (quantity | paper | toolkit | verdict) is shown only for the
paper's own subject and specifications (:func:`paper_subject_differences`):
for another leg or other specifications the paper's numbers answer a
different question, and the report says in one line why the table is left
out. Figures (:mod:`.plots`) are drawn in the house style of
:mod:`prosthesis_sym.figures` and every file is written atomically.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..files import write_atomic
from ..formatting import metric_or_na, rounded
from ..linear import LinearModel
from ..model import layout
from ..parameters import LegParams, leg_preset
from .loop import LoopMetrics, assess_linear
from .margins import loop_margins
from .metrics import StepMetrics
from .nonlinear import Stepper, assess_nonlinear
from .pi import ControllerDesign, PISearch, RootLocusPI, rootlocus_pi, rootlocus_pid, search_pi
from .rootlocus import (
    DesiredPole,
    DiscretePlant,
    closed_loop_poles,
    desired_pole,
    knee_plant,
    required_controller_angle_deg,
)
from .specs import DesignSpec

__all__ = ["DesignResult", "DesignReport", "build_report", "meets_sampled_specs", "paper_subject_differences"]

log = logging.getLogger(__name__)


def meets_sampled_specs(metrics: StepMetrics, spec: DesignSpec, stable: bool = True) -> bool:
    """OV < OV_spec and ts < ts_spec in ``spec.settling_band``, on a stable loop, as read from ``metrics``.

    The paper's verdict, read at the samples (the metrics of a sampled run): its name says so. The continuous
    verdict, ``meets_specs``, is :class:`~.patient_report.VerifiedDesign`'s (the exact read and the margins).
    """
    ts = metrics.settling_time(spec.settling_band)
    return bool(
        stable
        and math.isfinite(metrics.overshoot_pct)
        and math.isfinite(ts)
        and metrics.overshoot_pct < spec.overshoot_pct
        and ts < spec.settling_time_s
    )


def _circle_side(zero: float | None) -> str:
    """Whether a zero lies ``outside`` or ``inside`` the unit circle (``""`` for none: the K > 0 PI exists)."""
    if zero is None:
        return ""
    return "outside" if abs(zero) > 1 else "inside"


def _band(spec: DesignSpec) -> str:
    return f"{spec.settling_band * 100:g} % band"


def margin_text(value: float, unit: str, crossover: str) -> str:
    """A margin for a text report: ``"7.12 dB"``, or "infinite (no phase crossover)" (never "inf dB").

    ``unit`` is appended with its leading space (``" dB"``, ``" deg"``); ``crossover`` names the
    crossover whose absence makes the margin infinite (``"phase"`` for the gain margin).
    """
    if math.isinf(value) and value > 0:
        return f"infinite (no {crossover} crossover)"
    return metric_or_na(value, unit)


def _cplx(z: complex) -> str:
    return f"{z.real:.4f}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.4f}j"


def _metrics_line(m: StepMetrics, spec: DesignSpec) -> str:
    if not math.isfinite(m.final_value):
        return f"DIVERGED (peak torque {metric_or_na(m.peak_torque_Nm, ' N m')})"
    if not math.isfinite(m.settling_time_2pct_s) and not math.isfinite(m.settling_time_5pct_s):
        return (
            f"not settled within the {spec.horizon_s:g} s horizon (final value "
            f"{metric_or_na(m.final_value, ' rad')}, peak torque {metric_or_na(m.peak_torque_Nm, ' N m')})"
        )
    return (
        f"OV {metric_or_na(m.overshoot_pct, ' %')}, ts {metric_or_na(m.settling_time_2pct_s, ' s')} (2 % band) / "
        f"{metric_or_na(m.settling_time_5pct_s, ' s')} (5 % band)"
    )


@dataclass(frozen=True)
class DesignResult:
    """One design with its closed loop, its metrics and its verdict.

    Attributes
    ----------
    design : ControllerDesign
    poles : ndarray, complex
        Closed-loop poles of the linear discrete loop, largest modulus first.
    stable : bool
        All poles strictly inside the unit circle.
    linear : LoopMetrics
    nonlinear : LoopMetrics or None
        None when no nonlinear stepper was given.
    meets_sampled_specs : bool
        On the linear discrete loop, in ``spec.settling_band``.
    meets_sampled_specs_nonlinear : bool or None
    margins : dict
        Gain margin [-], phase margin [deg] and their frequencies [rad/s].
    verdict : str
    """

    design: ControllerDesign
    poles: np.ndarray
    stable: bool
    linear: LoopMetrics
    nonlinear: LoopMetrics | None
    meets_sampled_specs: bool
    meets_sampled_specs_nonlinear: bool | None
    margins: dict[str, float]
    verdict: str


def _verdict(
    res_design: ControllerDesign,
    stable: bool,
    poles: np.ndarray,
    lin: StepMetrics,
    nl: StepMetrics | None,
    ok: bool,
    ok_nl: bool | None,
    spec: DesignSpec,
) -> str:
    parts = [
        f"stable (largest |pole| {np.max(np.abs(poles)):.4f})"
        if stable
        else f"UNSTABLE (largest |pole| {np.max(np.abs(poles)):.4f})"
    ]
    if stable:
        parts.append(
            f"linear loop: {_metrics_line(lin, spec)}: "
            + (
                "meets the specifications at the samples"
                if ok
                else f"does NOT meet, at the samples, OV < {spec.overshoot_pct:g} % and ts < {spec.settling_time_s:g} s ({_band(spec)})"
            )
        )
    if nl is not None:
        parts.append(
            f"nonlinear leg: {_metrics_line(nl, spec)}: "
            + ("meets the specifications at the samples" if ok_nl else "does NOT meet them at the samples")
        )
    return "; ".join(parts)


def _assess(
    plant: DiscretePlant,
    design: ControllerDesign,
    spec: DesignSpec,
    nonlinear: Callable[[ControllerDesign], LoopMetrics] | None,
    prefix: str = "",
) -> DesignResult:
    poles = closed_loop_poles(plant, design.num, design.den)
    stable = bool(np.max(np.abs(poles)) < 1.0)
    lin = assess_linear(plant, design.num, design.den, spec)
    ok = meets_sampled_specs(lin.step_metrics, spec, stable)
    nl = nonlinear(design) if nonlinear is not None and stable else None
    ok_nl = meets_sampled_specs(nl.step_metrics, spec) if nl is not None else None
    verdict = _verdict(design, stable, poles, lin.step_metrics, nl.step_metrics if nl else None, ok, ok_nl, spec)
    return DesignResult(design, poles, stable, lin, nl, ok, ok_nl, loop_margins(plant, design), prefix + verdict)


PAPER_CLAIM_KEYS = (
    "xi",
    "wn",
    "wd",
    "z_abs",
    "z_angle_rad",
    "z_angle_deg",
    "z_re",
    "z_im",
    "controller_angle_deg",
    "overshoot_pct",
    "settling_time_s",
)
"""Keys of the paper's printed claims (``scripts/paper_claims.toml`` holds the values)."""


def _paper_check(
    spec: DesignSpec, pole: DesiredPole, plant: DiscretePlant, rl: DesignResult, claims: Mapping[str, float]
) -> list[dict]:
    """Rows quantity | paper | toolkit | verdict; the paper's values are only compared, never used."""
    missing = [k for k in PAPER_CLAIM_KEYS if k not in claims]
    if missing:
        raise InputError(f"paper claims lack {', '.join(missing)}")
    p: dict[str, Any] = dict(claims)  # the printed numbers, and z as a complex number
    p["z"] = complex(p["z_re"], p["z_im"])
    rows: list[dict[str, Any]] = []

    def close(a: float, b: float, tol: float) -> bool:
        return abs(a - b) <= tol

    for key, name, unit, value in (
        ("xi", "xi", "", pole.xi),
        ("wn", "wn", " rad/s", pole.wn),
        ("wd", "wd", " rad/s", pole.wd),
    ):
        same = close(value, p[key], 5e-5 * max(1.0, abs(p[key])))
        rows.append(
            {
                "quantity": name + (f" [{unit.strip()}]" if unit else ""),
                "paper": p[key],
                "toolkit": round(value, 6),
                "verdict": "reproduced (to the paper's 4 decimals)" if same else f"differs by {value - p[key]:+.4g}",
            }
        )
    # The paper's |z| and angle: which sampling period (or settling time) would they follow from?
    ts_from_radius = -math.log(p["z_abs"]) / (pole.xi * pole.wn)
    ts_from_angle = p["z_angle_rad"] / pole.wd
    consistent = abs(ts_from_radius - ts_from_angle) < 0.01 * spec.sample_time_s
    implied_ts = 4.0 * spec.sample_time_s / -math.log(p["z_abs"])
    why = (
        (
            f"the paper's |z| and angle both follow with Ts = {ts_from_radius:.4f} s / {ts_from_angle:.4f} s "
            f"instead of {spec.sample_time_s:g} s (equivalently ts = {implied_ts:.3f} s with the same xi), "
            f"not from its own formulas"
        )
        if consistent
        else (
            f"the paper's |z| implies Ts = {ts_from_radius:.4f} s and its angle Ts = {ts_from_angle:.4f} s: "
            f"no single consistent choice"
        )
    )
    rows.append(
        {
            "quantity": "|z_d|",
            "paper": p["z_abs"],
            "toolkit": round(pole.radius, 6),
            "verdict": f"differs: exp(-Ts xi wn) = exp({-spec.sample_time_s * pole.xi * pole.wn:.4g}) "
            f"= {pole.radius:.4f}; {why}",
        }
    )
    rows.append(
        {
            "quantity": "angle z_d [rad]",
            "paper": p["z_angle_rad"],
            "toolkit": round(pole.angle_rad, 6),
            "verdict": f"differs: Ts wd = {pole.angle_rad:.4f} rad "
            f"({math.degrees(pole.angle_rad):.4f} deg, paper {p['z_angle_deg']} deg); "
            f"same cause as |z_d|",
        }
    )
    zp = p["z"]
    self_consistent = abs(abs(zp) - p["z_abs"]) < 1e-3 and abs(np.angle(zp) - p["z_angle_rad"]) < 1e-3
    rows.append(
        {
            "quantity": "z_d",
            "paper": [zp.real, zp.imag],
            "toolkit": [round(pole.z.real, 6), round(pole.z.imag, 6)],
            "verdict": f"differs by {abs(pole.z - zp):.4f}: follows from |z_d| and angle above; the paper's "
            f"z {'is' if self_consistent else 'is NOT'} consistent with its own |z| and angle",
        }
    )
    phi = required_controller_angle_deg(plant, pole.z)
    g_angle = math.degrees(np.angle(plant(pole.z)))
    phi_at_paper_z = required_controller_angle_deg(plant, zp)
    implied_g = -180.0 - p["controller_angle_deg"]
    same = close(phi, p["controller_angle_deg"], 0.01)
    rows.append(
        {
            "quantity": "controller angle [deg]",
            "paper": p["controller_angle_deg"],
            "toolkit": round(phi, 4),
            "verdict": "reproduced"
            if same
            else f"differs: -180 - arg G(z_d) with arg G(z_d) = {g_angle:.4f} deg; the paper's value "
            f"implies arg G = {implied_g:+.4f} deg, and even at the paper's z this plant needs "
            f"{phi_at_paper_z:.4f} deg: the paper's plant angle is not reproduced",
        }
    )
    m = rl.linear.step_metrics
    name = rl.design.name
    ov = m.overshoot_pct
    rows.append(
        {
            "quantity": "overshoot [%]",
            "paper": p["overshoot_pct"],
            "toolkit": rounded(ov),
            "verdict": (
                f"{name}: "
                + (
                    "UNSTABLE loop"
                    if not rl.stable
                    else f"{ov:.3g} % {'<' if ov < spec.overshoot_pct else '>='} {spec.overshoot_pct:g} %: "
                    + ("meets" if ov < spec.overshoot_pct else "fails")
                    + " the overshoot spec"
                    + (
                        ""
                        if rl.meets_sampled_specs or ov >= spec.overshoot_pct
                        else " (but the design fails, see its verdict)"
                    )
                )
            ),
        }
    )
    y_min = float(np.min(rl.linear.step.y / spec.reference_rad))
    if rl.stable and y_min < 0.0:
        rows[-1]["verdict"] += f"; it first moves the wrong way, undershoot {-100.0 * y_min:.0f} %"
    ts = m.settling_time(spec.settling_band)
    slowest = float(np.max(np.abs(rl.poles)))
    slow_note = (
        f" (slowest pole |z| = {slowest:.4f}, time constant {-spec.sample_time_s / math.log(slowest):.3g} s)"
        if 0.0 < slowest < 1.0
        else ""
    )
    ts_ok = math.isfinite(ts) and ts < spec.settling_time_s
    rows.append(
        {
            "quantity": f"settling time [s] ({_band(spec)})",
            "paper": p["settling_time_s"],
            "toolkit": rounded(ts),
            "verdict": f"{name}: "
            + (
                "UNSTABLE loop"
                if not rl.stable
                else (
                    f"not settled within the {spec.horizon_s:g} s horizon{slow_note}"
                    if not math.isfinite(ts)
                    else f"{ts:.3g} s: {'meets' if ts_ok else 'fails'} ts < {spec.settling_time_s:g} s"
                )
            )
            + f" (the paper states no band; 5 % band: {metric_or_na(m.settling_time_5pct_s, ' s')})",
        }
    )
    return rows


def paper_subject_differences(leg: LegParams, spec: DesignSpec) -> tuple[str, ...]:
    """What makes a run other than the paper's: empty for the paper's subject and specifications.

    The paper's subject is recognized by its values, not by a name: the leg
    has the ``paper`` preset's segments and every parameter equal to it
    (:func:`~prosthesis_sym.parameters.leg_preset`), so a parameter file
    that restates the paper's values is the paper's subject, and one that
    changes any of them, a Winter-scaled leg or a leg with a foot is not.
    The paper's specifications are :class:`~.specs.DesignSpec`'s defaults
    (MODEL.md section 4) of the quantities the paper check compares: the
    overshoot, the settling time and the sampling period (the desired pole
    and the controller angle follow from them; the settling band is stated
    in the table, the step's size and the disturbance enter none of its rows).

    Returns
    -------
    tuple of str
        One phrase per difference (``"m2 = 3.9 kg (the paper's 3.72 kg)"``).
    """
    paper_leg, paper_spec = leg_preset("paper"), DesignSpec()
    out: list[str] = []
    if leg.segments != paper_leg.segments:
        out.append(f"a leg of {leg.segments} segments (the paper's has {paper_leg.segments})")
    else:
        for entry, value, paper in zip(layout.leg_parameters(leg.segments), leg.vector(), paper_leg.vector()):
            if value != paper:
                unit = "" if entry.unit == "-" else f" {entry.unit}"
                out.append(f"{entry.name} = {value:.6g}{unit} (the paper's {paper:.6g}{unit})")
    for name, unit, value, paper in (
        ("OV", "%", spec.overshoot_pct, paper_spec.overshoot_pct),
        ("ts", "s", spec.settling_time_s, paper_spec.settling_time_s),
        ("Ts", "s", spec.sample_time_s, paper_spec.sample_time_s),
    ):
        if value != paper:
            out.append(f"{name} = {value:g} {unit} (the paper's {paper:g} {unit})")
    return tuple(out)


@dataclass(frozen=True)
class DesignReport:
    """Everything ``scripts/design_pi.py`` prints, writes and draws."""

    spec: DesignSpec
    pole: DesiredPole
    plant: DiscretePlant
    rootlocus: RootLocusPI
    search: PISearch
    designs: list[DesignResult]
    paper_check: list[dict]
    model_source: str
    paper_note: str = ""
    """Why the paper check is empty although the paper's claims were given ("" otherwise)."""

    # ------------------------------------------------------------------ JSON
    def to_json_dict(self) -> dict[str, Any]:
        rl = self.rootlocus
        return {
            "specs": self.spec.as_dict(),
            "model": self.model_source,
            "plant": {
                "num": list(map(float, self.plant.num)),
                "den": list(map(float, self.plant.den)),
                "Ts": self.plant.Ts,
                "input": self.plant.input_name,
                "output": self.plant.output_name,
            },
            "desired_pole": {
                "xi": self.pole.xi,
                "wn": self.pole.wn,
                "wd": self.pole.wd,
                "abs": self.pole.radius,
                "angle_rad": self.pole.angle_rad,
                "angle_deg": math.degrees(self.pole.angle_rad),
                "z": _c(self.pole.z),
            },
            "root_locus": {
                "plant_angle_deg": rl.plant_angle_deg,
                "plant_magnitude": rl.plant_magnitude,
                "controller_angle_deg": rl.controller_angle_deg,
                "integrator_angle_deg": rl.integrator_angle_deg,
                "zero_angle_required_deg": rl.zero_angle_deg,
                "pi_exists": rl.exists,
                "zero": rl.zero,
                "complementary_zero": rl.complementary_zero,
                "gain": rl.gain,
            },
            "pi_search": {
                "found": self.search.found,
                "cost": self.search.cost,
                "evaluated": self.search.evaluated,
                "box_Kp_Ki": list(self.search.box),
                "settling_band": self.spec.settling_band,
            },
            "paper_check": [{k: _jsonable(v) for k, v in row.items()} for row in self.paper_check],
            "paper_check_omitted": self.paper_note or None,
            "designs": [self._design_json(r) for r in self.designs],
        }

    def _design_json(self, r: DesignResult) -> dict[str, Any]:
        d = r.design
        out = {
            **d.as_dict(),
            "zeros": [_c(q) for q in d.zeros],
            "closed_loop_poles": [_c(q) for q in r.poles],
            "stable": r.stable,
            "metrics": metrics_json(r.linear),
            "margins": {k: _jsonable(v) for k, v in r.margins.items()},
            "meets_sampled_specs": r.meets_sampled_specs,
            "verdict": r.verdict,
        }
        if r.nonlinear is not None:
            out["nonlinear"] = {
                "metrics": metrics_json(r.nonlinear),
                "meets_sampled_specs": r.meets_sampled_specs_nonlinear,
            }
        return out

    def write_json(self, path: str | Path) -> None:
        write_atomic(Path(path), json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n")

    # ------------------------------------------------------------------ text
    def format_text(self) -> str:
        s, p, rl = self.spec, self.pole, self.rootlocus
        lines = [
            f"Digital PI for the knee by root locus: OV < {s.overshoot_pct:g} %, "
            f"ts < {s.settling_time_s:g} s ({_band(s)}), Ts = {s.sample_time_s:g} s",
            f"plant {self.plant.input_name} -> {self.plant.output_name}, ZOH, model: {self.model_source}",
            f"  G(z) num {np.array2string(self.plant.num, precision=5)}",
            f"       den {np.array2string(self.plant.den, precision=5)}",
            "",
        ]
        if self.paper_check:
            rows = [("quantity", "paper", "toolkit", "verdict")]
            for row in self.paper_check:
                rows.append((row["quantity"], _show(row["paper"]), _show(row["toolkit"]), row["verdict"]))
            w = [max(len(cells[i]) for cells in rows) for i in range(3)]
            for i, cells in enumerate(rows):
                lines.append(f"{cells[0]:<{w[0]}} | {cells[1]:<{w[1]}} | {cells[2]:<{w[2]}} | {cells[3]}")
                if i == 0:
                    lines.append("-" * (w[0] + w[1] + w[2] + 9 + 7))
        elif self.paper_note:
            lines.append(self.paper_note)
        lines += [
            "",
            f"root locus at z_d = {_cplx(p.z)}: arg G(z_d) = {rl.plant_angle_deg:.4f} deg, "
            f"|G(z_d)| = {rl.plant_magnitude:.5f} rad/(N m), controller angle "
            f"{rl.controller_angle_deg:.4f} deg, arg(z_d - 1) = {rl.integrator_angle_deg:.4f} deg",
            "  root-locus PI C = K (z - a)/(z - 1), K > 0: "
            + (
                f"exists, zero a = {rl.zero:.5f}"
                if rl.exists
                else f"does NOT exist: the zero must give arg(z_d - a) = {rl.zero_angle_deg:.4f} deg, a real a "
                f"gives only (0, 180) deg"
            ),
            (
                ""
                if rl.exists
                else f"  complementary locus (K < 0): zero a = {rl.complementary_zero:.5f} "
                f"({_circle_side(rl.complementary_zero)} the unit circle), "
                f"K = {rl.gain:.5f}"
            ),
            f"  PI search ({_band(s)}): "
            + (
                "a PI meeting the specifications was found"
                if self.search.found
                else "NO PI in the search box meets the specifications; the best one is shown"
            ),
        ]
        for r in self.designs:
            d, m = r.design, r.linear.step_metrics
            dm = r.linear.disturbance
            lines += [
                "",
                f"== {d.name} ({d.kind}) ==",
                f"  placement: {d.placement}",
                f"  Kp = {d.Kp:.6g} N m/rad, Ki = {d.Ki:.6g} N m/(rad s)"
                + (f", Kd = {d.Kd:.6g} N m s/rad, filter pole {d.filter_pole:.4f}" if d.Kd is not None else ""),
                f"  C(z) num {_poly(d.num)}  den {_poly(d.den)}  Ts {d.Ts:g} s",
                "  closed-loop poles: " + ", ".join(_cplx(q) for q in r.poles),
                f"  margins: gain {margin_text(r.margins['gain_margin_dB'], ' dB', 'phase')}, "
                f"phase {margin_text(r.margins['phase_margin_deg'], ' deg', 'gain')}",
                f"  linear: OV {metric_or_na(m.overshoot_pct, ' %')}, ts2% {metric_or_na(m.settling_time_2pct_s, ' s')}, "
                f"ts5% {metric_or_na(m.settling_time_5pct_s, ' s')}, rise {metric_or_na(m.rise_time_s, ' s')}, "
                f"ess {metric_or_na(m.steady_state_error, ' rad')}, peak torque {metric_or_na(m.peak_torque_Nm, ' N m')}; "
                f"disturbance {dm.magnitude_Nm:g} N m at {dm.time_s:g} s: peak deviation "
                f"{metric_or_na(dm.peak_deviation_rad, ' rad')}, recovery {metric_or_na(dm.recovery_time_s, ' s')} "
                f"({dm.band * 100:g} % band)",
            ]
            if r.nonlinear is not None:
                m, dm = r.nonlinear.step_metrics, r.nonlinear.disturbance
                lines.append(
                    f"  nonlinear: OV {metric_or_na(m.overshoot_pct, ' %')}, ts2% {metric_or_na(m.settling_time_2pct_s, ' s')}, "
                    f"ts5% {metric_or_na(m.settling_time_5pct_s, ' s')}, rise {metric_or_na(m.rise_time_s, ' s')}, "
                    f"ess {metric_or_na(m.steady_state_error, ' rad')}, peak torque {metric_or_na(m.peak_torque_Nm, ' N m')}; "
                    f"disturbance: peak deviation {metric_or_na(dm.peak_deviation_rad, ' rad')}, recovery "
                    f"{metric_or_na(dm.recovery_time_s, ' s')} ({dm.band * 100:g} % band)"
                )
            lines.append(f"  verdict: {r.verdict}")
        return "\n".join(line for line in lines if line is not None)

    # ------------------------------------------------------------------ figures
    def write_figures(self, folder: str | Path, fmt: str = "png") -> list[Path]:
        """rootlocus, step, disturbance, bode and nyquist in ``folder``, in format ``fmt`` (png, svg, pdf)."""
        from . import plots

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        return plots.write_all(self, folder, fmt)


def _c(z: complex) -> list[float]:
    return [float(np.real(z)), float(np.imag(z))]


def _poly(c) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in c) + "]"


def _show(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, (list, tuple)) and len(v) == 2:
        return _cplx(complex(v[0], v[1]))
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _jsonable(v):
    if isinstance(v, complex):
        return _c(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def metrics_json(loop: LoopMetrics) -> dict[str, Any]:
    m, d = loop.step_metrics, loop.disturbance
    return {
        "overshoot_pct": rounded(m.overshoot_pct),
        "settling_time_2pct_s": rounded(m.settling_time_2pct_s),
        "settling_time_5pct_s": rounded(m.settling_time_5pct_s),
        "rise_time_s": rounded(m.rise_time_s),
        "steady_state_error": rounded(m.steady_state_error, 9),
        "peak_torque_Nm": rounded(m.peak_torque_Nm),
        "final_value": rounded(m.final_value, 9),
        "disturbance_Nm": d.magnitude_Nm,
        "disturbance_time_s": d.time_s,
        "disturbance_peak_deviation_rad": rounded(d.peak_deviation_rad),
        "disturbance_recovery_time_s": rounded(d.recovery_time_s),
        "disturbance_band": d.band,
    }


def build_report(
    model: LinearModel,
    spec: DesignSpec,
    stepper: Stepper | None = None,
    model_source: str = "linear model",
    paper_claims: Mapping[str, float] | None = None,
    leg: LegParams | None = None,
) -> DesignReport:
    """Design, verify and judge every controller.

    Parameters
    ----------
    model : LinearModel
        Continuous model with the knee torque tau2 among its inputs and theta2 among its outputs.
    spec : DesignSpec
    stepper : Stepper, optional
        Nonlinear leg integrator over Ts (``LegStepper(leg, spec.sample_time_s)``); without it the
        nonlinear verification is skipped.
    paper_claims : mapping, optional
        The paper's printed numbers (keys :data:`PAPER_CLAIM_KEYS`), shown beside the derived
        values in the paper check; without them the check is empty.
    leg : LegParams
        The leg ``model`` was linearized from; required with ``paper_claims``. When it or ``spec``
        is not the paper's (:func:`paper_subject_differences`), the paper check is left out (the
        paper's numbers are another subject's or other specifications') and ``paper_note`` says
        why in one line.
    """
    if paper_claims and leg is None:
        raise ValueError("build_report: paper_claims need the leg, to tell whether it is the paper's subject")
    pole = desired_pole(spec)
    plant = knee_plant(model, spec.sample_time_s)
    rl = rootlocus_pi(plant, pole)
    search = search_pi(plant, spec)
    pid = rootlocus_pid(plant, pole, spec)
    nonlinear: Callable[[ControllerDesign], LoopMetrics] | None = None
    if stepper is not None:
        segments = next(n for n in range(1, len(model.state) + 1) if layout.leg_state(n).names == tuple(model.state))
        torques = layout.leg_input(segments)
        out_i = model.state.index(plant.output_name)
        in_i = torques.index(plant.input_name)
        x_eq = model.x_eq if len(model.x_eq) else np.zeros(len(model.state))
        u_eq = model.u_eq if len(model.u_eq) else np.zeros(torques.size)

        def run_nonlinear(design: ControllerDesign) -> LoopMetrics:
            return assess_nonlinear(stepper, design.num, design.den, spec, x_eq, u_eq, out_i, in_i)

        nonlinear = run_nonlinear

    rl_prefix = (
        "root-locus PI (K > 0) exists; "
        if rl.exists
        else f"no K > 0 PI satisfies the angle condition; this is the K < 0 (0 deg) locus PI, zero "
        f"a = {rl.complementary_zero:.4f} "
        f"({_circle_side(rl.complementary_zero)} the unit circle), Kp < 0; "
    )
    search_prefix = (
        "searched PI meets OV and ts on the linear loop; "
        if search.found
        else f"no PI in the search box meets OV < {spec.overshoot_pct:g} % and ts < "
        f"{spec.settling_time_s:g} s ({_band(spec)}); best found; "
    )
    designs = [
        _assess(plant, rl.design, spec, nonlinear, rl_prefix),
        _assess(plant, search.design, spec, nonlinear, search_prefix),
        _assess(plant, pid, spec, nonlinear, "z_d placed exactly by the root-locus conditions; "),
    ]
    check, note = [], ""
    subject_differences = paper_subject_differences(leg, spec) if paper_claims and leg is not None else ()
    if paper_claims and subject_differences:
        note = (
            "paper comparison not shown: the paper's numbers are for its own subject and specifications, "
            "and this run differs: " + "; ".join(subject_differences)
        )
    elif paper_claims:
        check = _paper_check(spec, pole, plant, designs[0], paper_claims)
    return DesignReport(spec, pole, plant, rl, search, designs, check, model_source, note)
