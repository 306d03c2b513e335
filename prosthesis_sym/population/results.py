"""Results of a sweep: the table (Parquet, CSV), the summary (JSON, text) and the figures (PNG).

Files written by :func:`write_results` into the output folder, each atomically:

- ``results.parquet``, ``results.csv``: one row per subject, the sample
  columns first (subject, height, body mass, BMI, the Winter-scaled leg, the
  damper values and their tolerance factors), then per controller ``K``:
  ``K_stable``, ``K_max_pole``, margins, ``K_lin_*`` (linear discrete loop)
  and ``K_nl_*`` (nonlinear leg) metrics with ``K_*_meets_specs``, then the
  optional ``swing_*`` columns and ``error`` (empty when the subject ran);
- ``sample.csv``: the sample columns alone, written before the sweep starts;
- ``summary.json``, ``summary.txt``: fraction meeting the specifications per
  controller and loop, percentiles of every metric, the ten worst subjects;
- ``overshoot_hist.png``, ``settling_time_hist.png``, ``overshoot_vs_body_mass.png``,
  ``overshoot_vs_height.png``: the nonlinear leg's step response.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..files import write_atomic
from .evaluate import SweepContext
from .sampling import PopulationSpec, Subject

__all__ = ["results_frame", "sample_frame", "summarize", "format_summary", "write_results", "write_sample",
           "write_figures", "PERCENTILES", "WORST", "spec_score"]

PERCENTILES = (0, 5, 25, 50, 75, 95, 100)
WORST = 10
SAMPLE_PREFIXES = ("subject", "height_m", "body_mass_kg", "bmi", "leg_", "damper_")


def _is_sample(col: str) -> bool:
    return col.startswith(SAMPLE_PREFIXES)


def sample_frame(subjects: Sequence[Subject]) -> pd.DataFrame:
    """The sample alone, one row per subject."""
    return pd.DataFrame([s.as_row() for s in subjects])


def results_frame(rows: Sequence[dict]) -> pd.DataFrame:
    """The table: sample columns, metrics in evaluation order, ``error`` last.

    Boolean columns use pandas' nullable ``boolean`` (missing where an error
    stopped the evaluation), ``error`` the nullable ``string`` dtype.
    """
    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    columns.pop("error", None)
    order = [c for c in columns if _is_sample(c)] + [c for c in columns if not _is_sample(c)] + ["error"]
    df = pd.DataFrame.from_records(list(rows), columns=order)
    for col in order:
        values = [row.get(col) for row in rows]
        present = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if col == "error":
            df[col] = pd.array([v if v else None for v in values], dtype="string")
        elif present and all(isinstance(v, (bool, np.bool_)) for v in present):
            df[col] = pd.array([None if v is None or (isinstance(v, float) and math.isnan(v)) else bool(v)
                                for v in values], dtype="boolean")
        elif col == "subject":
            df[col] = df[col].astype("int64")
        else:
            df[col] = pd.to_numeric(df[col], errors="coerce").astype("float64")
    return df.reset_index(drop=True)


def spec_score(df: pd.DataFrame, key: str, ctx: SweepContext, where: str = "nl") -> pd.Series:
    """``max(OV / OV_spec, ts / ts_spec)`` of controller ``key``; > 1 misses the specs, inf if undefined."""
    spec = ctx.spec
    band = "2pct" if spec.settling_band == 0.02 else "5pct"
    ov = df.get(f"{key}_{where}_overshoot_pct", pd.Series(np.nan, index=df.index)) / spec.overshoot_pct
    ts = df.get(f"{key}_{where}_settling_time_{band}_s", pd.Series(np.nan, index=df.index)) / spec.settling_time_s
    score = np.maximum(ov, ts)
    return score.where(np.isfinite(ov) & np.isfinite(ts), np.inf)


def _fraction(series: pd.Series | None) -> float | None:
    if series is None or len(series) == 0:
        return None
    return float((series == True).sum() / len(series))  # noqa: E712 - NA counts as not met


def _finite(v) -> Any:
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if v is pd.NA:
        return None
    return v


def _design_json(design) -> dict:
    return {"name": design.name, "kind": design.kind, "Kp": design.Kp, "Ki": design.Ki, "Kd": design.Kd,
            "filter_pole": design.filter_pole, "Ts": design.Ts, "num": list(design.num),
            "den": list(design.den)}


def summarize(df: pd.DataFrame, ctx: SweepContext, population: PopulationSpec,
              run: dict | None = None) -> dict:
    """Fractions meeting the specifications, percentiles of every metric, the worst subjects.

    The worst subjects are ranked by :func:`spec_score` of the first nominal
    controller on the nonlinear leg (the recommended design), errors and
    unsettled runs first, ties by subject index.
    """
    keys = ctx.controller_keys
    meets = {}
    for key in keys:
        meets[key] = {"linear": _fraction(df.get(f"{key}_lin_meets_specs")),
                      "nonlinear": _fraction(df.get(f"{key}_nl_meets_specs")),
                      "stable": _fraction(df.get(f"{key}_stable")),
                      "linear_full": _fraction(df.get(f"{key}_lin_meets_full_spec")),
                      "nonlinear_full": _fraction(df.get(f"{key}_nl_meets_full_spec"))}
    metric_cols = [c for c in df.columns if not _is_sample(c) and c != "error"
                   and pd.api.types.is_float_dtype(df[c])]
    percentiles = {}
    for col in metric_cols:
        values = df[col].to_numpy(float)
        finite = values[np.isfinite(values)]
        entry = {f"p{q}": (float(np.percentile(finite, q)) if finite.size else None) for q in PERCENTILES}
        entry["undefined"] = int(values.size - finite.size)
        percentiles[col] = entry
    primary = keys[0]
    score = spec_score(df, primary, ctx)
    order = sorted(range(len(df)), key=lambda i: (-score.iloc[i], int(df["subject"].iloc[i])))[:WORST]
    band = "2pct" if ctx.spec.settling_band == 0.02 else "5pct"
    worst_cols = ["subject", "height_m", "body_mass_kg", "bmi", "leg_m1", "leg_m2", "leg_l1", "leg_r1", "leg_r2",
                  f"{primary}_nl_overshoot_pct", f"{primary}_nl_settling_time_{band}_s",
                  f"{primary}_nl_dist_peak_deviation_rad", f"{primary}_max_pole", "error"]
    worst = []
    for i in order:
        entry = {c: _finite(df[c].iloc[i]) for c in worst_cols if c in df.columns}
        entry["score"] = _finite(float(score.iloc[i]))
        worst.append(entry)
    swing = None
    if "swing_passive" in df.columns:
        swing = {"controller": "semi-active", "passive": _fraction(df["swing_passive"])}
    errors = df["error"].notna()
    return {
        "population": population.as_dict(),
        "specs": ctx.spec.as_dict(),
        "nominal_controllers": {k: _design_json(d) for k, d in ctx.controllers},
        "nominal_source": ctx.nominal_source,
        "redesign": ctx.redesign,
        "nonlinear_integrator": (f"RK4 at Ts/{ctx.substeps}, one CasADi call per run" if ctx.nonlinear == "rk4"
                                 else "CVODES over each sampling period (LegStepper)"),
        "swing": swing if ctx.swing else "not run (--swing)",
        "subjects": int(len(df)),
        "errors": int(errors.sum()),
        "error_examples": [str(e) for e in df.loc[errors, "error"].head(3)],
        "meets_specs": meets,
        "primary_controller": primary,
        "percentiles": percentiles,
        "worst": worst,
        "run": run or {},
    }


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _num(v, unit: str = "", digits: int = 4) -> str:
    return "n/a" if v is None else f"{v:.{digits}g}{unit}"


def format_summary(summary: dict) -> str:
    """The summary as text (what ``prosthesis-sym sweep`` prints)."""
    pop = summary["population"]
    s = summary["specs"]
    lines = [f"population sweep: {summary['subjects']} subjects, seed {pop['seed']}, height "
             f"{pop['height_range_m'][0]:g}-{pop['height_range_m'][1]:g} m, BMI "
             f"{pop['bmi_range_kg_m2'][0]:g}-{pop['bmi_range_kg_m2'][1]:g} kg/m^2, damper +-"
             f"{100 * pop['damper_tolerance']:g} %",
             f"specifications: OV < {s['overshoot_pct']:g} %, ts < {s['settling_time_s']:g} s "
             f"({100 * s['settling_band']:g} % band), Ts {s['sample_time_s']:g} s, step {s['reference_rad']:g} rad, "
             f"disturbance {s['disturbance_Nm']:g} N m at {s['disturbance_time_s']:g} s",
             f"nominal controllers ({summary['nominal_source']}):"]
    for key, d in summary["nominal_controllers"].items():
        gains = f"Kp {d['Kp']:.5g}, Ki {d['Ki']:.5g}" + (f", Kd {d['Kd']:.5g}" if d["Kd"] is not None else "")
        lines.append(f"  {key}: {d['name']} ({gains})")
    if summary["redesign"]:
        lines.append("  pid_redesign: root-locus PID redesigned for each subject")
        lines.append("  patient: the per-patient rule (minimax-spec search of PID and PI gains) for each subject")
    lines.append(f"nonlinear leg: {summary['nonlinear_integrator']}")
    lines += ["", "fraction meeting the specifications (errors count as not met); OV and ts at the samples, "
                  "and the full specification (OV and ts over the continuous knee angle, gain and phase margins):",
              f"  {'controller':<14} {'linear':>8} {'nonlinear':>10} {'stable':>8} {'full lin':>9} {'full nl':>9}"]
    for key, m in summary["meets_specs"].items():
        lines.append(f"  {key:<14} {_pct(m['linear']):>8} {_pct(m['nonlinear']):>10} {_pct(m['stable']):>8} "
                     f"{_pct(m.get('linear_full')):>9} {_pct(m.get('nonlinear_full')):>9}")
    swing = summary["swing"]
    if isinstance(swing, dict):
        lines.append(f"  swing phase, semi-active controller: passive in {_pct(swing['passive'])}")
        p = summary["percentiles"]
        for col, label in (("swing_rms_error_deg", "RMS knee error [deg]"),
                           ("swing_peak_voltage_V", "peak voltage [V]")):
            if col in p:
                lines.append(f"    {label}: median {_num(p[col]['p50'])}, 95th percentile {_num(p[col]['p95'])}")
    else:
        lines.append(f"  swing phase: {swing}")
    lines.append(f"errors: {summary['errors']}" + (f" (e.g. {summary['error_examples'][0]})"
                                                   if summary["errors"] else ""))
    primary = summary["primary_controller"]
    lines += ["", f"percentiles of the {primary} controller's metrics (p5 / p50 / p95, undefined count):"]
    others = [k for k in summary["meets_specs"] if k != primary and k.startswith(primary + "_")]
    for col, entry in summary["percentiles"].items():
        if col.startswith(primary + "_") and not any(col.startswith(k + "_") for k in others):
            lines.append(f"  {col:<40} {_num(entry['p5']):>10} {_num(entry['p50']):>10} {_num(entry['p95']):>10}"
                         f"  {entry['undefined']}")
    band = "2pct" if s["settling_band"] == 0.02 else "5pct"
    lines += ["", f"ten worst subjects for {primary} on the nonlinear leg (score = max(OV/OV_spec, ts/ts_spec)):",
              f"  {'subject':>7} {'H [m]':>6} {'mass [kg]':>9} {'BMI':>5} {'m2 [kg]':>7} {'r2 [m]':>6} "
              f"{'OV [%]':>7} {'ts [s]':>6} {'score':>6}  error"]
    for w in summary["worst"]:
        lines.append(f"  {w['subject']:>7} {w['height_m']:>6.3f} {w['body_mass_kg']:>9.1f} {w['bmi']:>5.1f} "
                     f"{_num(w.get('leg_m2'), digits=3):>7} {_num(w.get('leg_r2'), digits=3):>6} "
                     f"{_num(w.get(f'{primary}_nl_overshoot_pct'), digits=3):>7} "
                     f"{_num(w.get(f'{primary}_nl_settling_time_{band}_s'), digits=3):>6} "
                     f"{_num(w['score'], digits=3) if w['score'] is not None else 'inf':>6}  {w.get('error') or ''}")
    run = summary.get("run") or {}
    if run:
        lines += ["", f"run: {run.get('workers')} workers, batches of {run.get('batch_size')}, "
                      f"{run.get('wall_time_s', math.nan):.1f} s ({run.get('subjects_per_s', math.nan):.1f} subjects/s)"
                      f", scheduler {run.get('scheduler')}"]
    return "\n".join(lines)


def _write_csv(df: pd.DataFrame, path: Path) -> Path:
    buf = io.StringIO()
    df.to_csv(buf, index=False, float_format="%.17g")
    return write_atomic(path, buf.getvalue())


def _write_parquet(df: pd.DataFrame, path: Path) -> Path:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False, engine="pyarrow")
    return write_atomic(path, buf.getvalue())


def write_sample(subjects: Sequence[Subject], folder: str | Path) -> Path:
    """``sample.csv``: the drawn subjects (before any evaluation)."""
    return _write_csv(sample_frame(subjects), Path(folder) / "sample.csv")


def write_figures(df: pd.DataFrame, ctx: SweepContext, folder: str | Path) -> list[Path]:
    """Histograms of overshoot and settling time, overshoot against body mass and height (nonlinear leg)."""
    from ..figures import new_figure, save_figure

    folder = Path(folder)
    spec = ctx.spec
    band = "2pct" if spec.settling_band == 0.02 else "5pct"
    keys = [k for k in ctx.controller_keys if f"{k}_nl_overshoot_pct" in df.columns]
    paths = []
    for metric, label, limit, name in (
            ("overshoot_pct", "overshoot [%]", spec.overshoot_pct, "overshoot_hist.png"),
            (f"settling_time_{band}_s", f"settling time, {100 * spec.settling_band:g} % band [s]",
             spec.settling_time_s, "settling_time_hist.png")):
        fig, ax = new_figure()
        values = [df[f"{k}_nl_{metric}"].to_numpy(float) for k in keys]
        finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
        if not finite.size or np.ptp(finite) == 0:
            bins = 20
        elif metric.startswith("settling"):  # sampled: multiples of Ts, one bin each
            ts = spec.sample_time_s
            bins = np.arange(finite.min() - ts / 2, finite.max() + ts, ts)
        else:
            bins = np.linspace(finite.min(), finite.max(), 41)
        for k, v in zip(keys, values):
            ok = v[np.isfinite(v)]
            ax.hist(ok, bins=bins, alpha=0.55, label=f"{k} ({v.size - ok.size} undefined)")
        unit = label.rsplit("[", 1)[-1].rstrip("]")
        ax.axvline(limit, color="k", ls="--", lw=1, label=f"specification {limit:g} {unit}")
        ax.set_xlabel(label)
        ax.set_ylabel("subjects")
        ax.set_title(f"nonlinear leg, {len(df)} subjects")
        ax.legend()
        paths.append(save_figure(fig, folder / name))
    for col, label, name in (("body_mass_kg", "body mass [kg]", "overshoot_vs_body_mass.png"),
                             ("height_m", "height [m]", "overshoot_vs_height.png")):
        fig, ax = new_figure()
        for k in keys:
            ax.scatter(df[col], df[f"{k}_nl_overshoot_pct"], s=6, alpha=0.6, label=k)
        ax.axhline(spec.overshoot_pct, color="k", ls="--", lw=1, label=f"specification {spec.overshoot_pct:g} %")
        ax.set_xlabel(label)
        ax.set_ylabel("overshoot on the nonlinear leg [%]")
        ax.set_title(f"step {spec.reference_rad:g} rad, {len(df)} subjects")
        ax.legend(markerscale=3)
        paths.append(save_figure(fig, folder / name))
    return paths


def write_results(df: pd.DataFrame, summary: dict, ctx: SweepContext, folder: str | Path,
                  figures: bool = True) -> list[Path]:
    """The table (Parquet, CSV), the summary (JSON, text) and the figures; returns the paths written."""
    folder = Path(folder)
    paths = [_write_parquet(df, folder / "results.parquet"), _write_csv(df, folder / "results.csv"),
             write_atomic(folder / "summary.json", json.dumps(summary, indent=2, allow_nan=False,
                                                              default=_finite) + "\n"),
             write_atomic(folder / "summary.txt", format_summary(summary) + "\n")]
    if figures:
        paths += write_figures(df, ctx, folder)
    return paths
