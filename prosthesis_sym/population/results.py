"""Results of a sweep: the table (Parquet, CSV), the summary (JSON, text) and the figures (PNG, SVG or PDF).

Files written by :func:`write_results` into the output folder, each atomically:

- ``results.parquet``, ``results.csv``: one row per subject, the sample
  columns first (subject, height, body mass, BMI, the Winter-scaled leg, the
  damper values and their tolerance factors), then per controller ``K``:
  ``K_stable``, ``K_max_pole``, margins, ``K_lin_*`` (linear discrete loop)
  and ``K_nl_*`` (nonlinear leg) metrics with ``K_*_meets_sampled_specs`` (OV and ts
  at the samples) and ``K_*_meets_specs`` (the full specification over the continuous
  knee angle: the exact read, the dense output), then the
  optional ``swing_*`` columns and ``error`` (empty when the subject ran);
- ``sample.csv``: the sample columns alone, written before the sweep starts;
- ``summary.json``, ``summary.txt``: fraction meeting the specifications per
  controller and loop, percentiles of every metric, the ten worst subjects,
  the controllers' names and where the nominal subject's parameters came from
  (``parameters``: ``"defaults"``, the paper's set, or the ``--params`` file);
- the figures (:data:`FIGURES`, in the format of ``--format``: ``.png``,
  ``.svg`` or ``.pdf``), all on the nonlinear leg's step response:
  ``overshoot_hist`` and ``settling_time_hist`` (histograms per controller),
  ``overshoot_vs_body_mass`` and ``overshoot_vs_height`` (scatter), and
  ``specs_by_height_and_mass``: one panel per controller, every subject a
  marker at its height and body mass showing which specification it meets
  (:func:`spec_categories`: both, overshoot only, settling time only,
  neither, or unstable or diverged), with the counts in the legend.

Controllers are named as in the text summary (:attr:`SweepContext.controller_names
<prosthesis_sym.population.evaluate.SweepContext.controller_names>`: "root-locus PID",
not the column prefix ``pid``). A figure mentions undefined values only when
there are some, and says what they are (the run was unstable or diverged, or
did not settle within the horizon).
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..design.family import perturbed_legs
from ..figures import DEFAULT_FORMAT, save_figure, styled
from ..files import write_atomic
from ..formatting import number_or_na, percent_text
from ..simulate.knee_loop import loop_backend
from .evaluate import SweepContext, band_suffix
from .identified_results import identified_lines, identified_summary
from .sampling import PopulationSpec, Subject

__all__ = [
    "TABLE_FILES",
    "SAMPLE_FILE",
    "results_frame",
    "sample_frame",
    "summarize",
    "format_summary",
    "write_results",
    "write_table_and_summary",
    "write_sample",
    "summary_json",
    "write_figures",
    "sweep_figures",
    "PERCENTILES",
    "WORST",
    "spec_score",
    "spec_categories",
    "spec_counts",
    "SPEC_CATEGORIES",
    "FIGURES",
    "is_sample_column",
    "fraction_true",
    "json_value",
    "column_floats",
    "legend_above_data",
]

PERCENTILES = (0, 5, 25, 50, 75, 95, 100)
WORST = 10
SAMPLE_PREFIXES = ("subject", "height_m", "body_mass_kg", "bmi", "leg_", "damper_")


def is_sample_column(col: str) -> bool:
    """Whether column ``col`` of a sweep table describes the sampled subject (not a result)."""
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
    order = [c for c in columns if is_sample_column(c)] + [c for c in columns if not is_sample_column(c)] + ["error"]
    df = pd.DataFrame.from_records(list(rows), columns=order)
    for col in order:
        values = [row.get(col) for row in rows]
        present = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if col == "error" or (present and all(isinstance(v, str) for v in present)):
            df[col] = pd.array([v if v else None for v in values], dtype="string")
        elif present and all(isinstance(v, (bool, np.bool_)) for v in present):
            df[col] = pd.array(
                [None if v is None or (isinstance(v, float) and math.isnan(v)) else bool(v) for v in values],
                dtype="boolean",
            )
        elif col == "subject":
            df[col] = df[col].astype("int64")
        else:
            df[col] = pd.to_numeric(df[col], errors="coerce").astype("float64")
    return df.reset_index(drop=True)


def spec_score(df: pd.DataFrame, key: str, ctx: SweepContext, where: str = "nl") -> pd.Series:
    """``max(OV / OV_spec, ts / ts_spec)`` of controller ``key``; > 1 misses the specs, inf if undefined."""
    spec = ctx.spec
    band = band_suffix(spec.settling_band)
    ov = df.get(f"{key}_{where}_overshoot_pct", pd.Series(np.nan, index=df.index)) / spec.overshoot_pct
    ts = df.get(f"{key}_{where}_settling_time_{band}_s", pd.Series(np.nan, index=df.index)) / spec.settling_time_s
    score = np.maximum(ov, ts)
    return score.where(np.isfinite(ov) & np.isfinite(ts), np.inf)


def fraction_true(series: pd.Series | None) -> float | None:
    """The fraction of ``series`` that is True (a missing value counts as not met); None for no rows."""
    if series is None or len(series) == 0:
        return None
    return float((series == True).sum() / len(series))  # noqa: E712 - NA counts as not met


def json_value(v) -> Any:
    """``v`` as a JSON value: NumPy scalars as Python ones, NaN, an infinity and pandas\' NA as None."""
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if v is pd.NA:
        return None
    return v


def _parameters_json(ctx: SweepContext, population: PopulationSpec) -> dict:
    """Where the nominal subject came from, and its leg, damper and knee mount."""
    leg, damper, knee = ctx.nominal_leg, population.damper, ctx.knee
    return {
        "source": ctx.parameters_source,
        "nominal_leg": {"name": leg.name, **leg.as_dict()},
        "nominal_damper": {"name": damper.name, **damper.as_dict()},
        "knee": dict(zip(knee.names(), knee.vector())),
    }


def summarize(df: pd.DataFrame, ctx: SweepContext, population: PopulationSpec, run: dict | None = None) -> dict:
    """Fractions meeting the specifications, percentiles of every metric, the worst subjects.

    The worst subjects are ranked by :func:`spec_score` of the first nominal
    controller on the nonlinear leg (the recommended design), errors and
    unsettled runs first, ties by subject index.
    """
    keys = ctx.controller_keys
    meets = {}
    for key in keys:
        meets[key] = {
            "linear_sampled": fraction_true(df.get(f"{key}_lin_meets_sampled_specs")),
            "nonlinear_sampled": fraction_true(df.get(f"{key}_nl_meets_sampled_specs")),
            "stable": fraction_true(df.get(f"{key}_stable")),
            # Without margins (--no-margins) the full specification is not judged: None, "n/a".
            "linear_full": fraction_true(df.get(f"{key}_lin_meets_specs")) if ctx.margins else None,
            "nonlinear_full": fraction_true(df.get(f"{key}_nl_meets_specs")) if ctx.margins else None,
        }
    metric_cols = [
        c for c in df.columns if not is_sample_column(c) and c != "error" and pd.api.types.is_float_dtype(df[c])
    ]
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
    band = band_suffix(ctx.spec.settling_band)
    worst_cols = [
        "subject",
        "height_m",
        "body_mass_kg",
        "bmi",
        "leg_m1",
        "leg_m2",
        "leg_l1",
        "leg_r1",
        "leg_r2",
        f"{primary}_nl_overshoot_pct",
        f"{primary}_nl_settling_time_{band}_s",
        f"{primary}_nl_dist_peak_deviation_rad",
        f"{primary}_max_pole",
        "error",
    ]
    worst = []
    for i in order:
        entry = {c: json_value(df[c].iloc[i]) for c in worst_cols if c in df.columns}
        entry["score"] = json_value(float(score.iloc[i]))
        worst.append(entry)
    swing = None
    if "swing_passive" in df.columns:
        swing = {"controller": "semi-active", "passive": fraction_true(df["swing_passive"])}
    errors = df["error"].notna()
    return {
        "population": population.as_dict(),
        "parameters": _parameters_json(ctx, population),
        "specs": ctx.spec.as_dict(),
        "nominal_controllers": {k: d.as_dict() for k, d in ctx.controllers},
        "controller_names": ctx.controller_names,
        "nominal_source": ctx.nominal_source,
        "redesign": ctx.redesign,
        "nonlinear_integrator": (
            f"RK4 at Ts/{ctx.substeps}, {loop_backend()}"
            if ctx.nonlinear == "rk4"
            else "CVODES over each sampling period (LegStepper)"
        ),
        "perturbed": perturbed_summary(df, ctx) if ctx.redesign and ctx.identify is None else None,
        "identify": identified_summary(df) if ctx.identify is not None else None,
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


PERTURBED_WORST = 10
"""Perturbed legs listed in the summary: those failing for the most subjects."""


def perturbed_summary(df: pd.DataFrame, ctx: SweepContext) -> dict:
    """How the per-patient rule's chosen designs fare on their perturbed legs, and where they fail.

    Every subject's family has the same factors (one seed), so leg ``i`` is the same perturbation of every
    subject's estimate: ``failing_legs`` counts, per leg, the subjects whose chosen design fails there and
    which requirements fail (OV, ts on the nonlinear leg; GM, PM on its linear loop), the most frequent first.
    """
    tol = ctx.tolerance
    legs = column_floats(df, "patient_perturbed_legs")
    meets = column_floats(df, "patient_perturbed_meets")
    ran = np.isfinite(legs)
    counts: dict[int, dict[str, int]] = {}
    subjects_by_requirement: dict[str, int] = {}
    for text in df.get("patient_perturbed_failing", pd.Series(dtype="string")).dropna():
        seen = set()
        for part in str(text).split(";"):
            index, requirements = part.split(":", 1)
            entry = counts.setdefault(int(index), {})
            entry["subjects"] = entry.get("subjects", 0) + 1
            for req in requirements.split("+"):
                entry[req] = entry.get(req, 0) + 1
                seen.add(req)
        for req in seen:
            subjects_by_requirement[req] = subjects_by_requirement.get(req, 0) + 1
    from ..parameters import leg_preset

    labels = [p.describe() for p in perturbed_legs(leg_preset(), tol)]  # the factors, the same for every subject
    worst = sorted(counts.items(), key=lambda kv: (-kv[1]["subjects"], kv[0]))[:PERTURBED_WORST]
    n = len(df)
    return {
        "description": tol.describe(),
        "tolerance": tol.as_dict(),
        "subjects": int(ran.sum()),
        "all_legs": float(np.sum(np.nan_to_num(meets[ran]) == legs[ran]) / n) if n else None,
        "mean_fraction": float(np.mean(meets[ran] / legs[ran])) if ran.any() else None,
        "subjects_failing_by_requirement": dict(sorted(subjects_by_requirement.items(), key=lambda kv: -kv[1])),
        "failing_legs": [
            {
                "leg": i,
                "label": labels[i] if i < len(labels) else str(i),
                "subjects": c["subjects"],
                "requirements": {k: v for k, v in c.items() if k != "subjects"},
            }
            for i, c in worst
        ],
    }


def _perturbed_lines(perturbed: dict | None, names: dict) -> list[str]:
    if not perturbed:
        return []
    name = names.get("patient", "patient")
    lines = [
        "",
        f"{name} on its perturbed legs ({perturbed['description']}): the chosen design meets the full "
        f"specification on all of them for {percent_text(perturbed['all_legs'])} of the subjects "
        f"(mean {percent_text(perturbed['mean_fraction'])} of the legs)",
    ]
    if perturbed["subjects_failing_by_requirement"]:
        lines.append(
            "  subjects with a perturbed leg failing, by requirement: "
            + ", ".join(f"{k} {v}" for k, v in perturbed["subjects_failing_by_requirement"].items())
        )
        lines.append("  the perturbed legs failing for the most subjects (requirement: subjects):")
        for entry in perturbed["failing_legs"]:
            reqs = ", ".join(f"{k} {v}" for k, v in sorted(entry["requirements"].items(), key=lambda kv: -kv[1]))
            lines.append(f"    {entry['label']}: {entry['subjects']} subjects ({reqs})")
    return lines


def _parameters_lines(parameters: dict | None) -> list[str]:
    if not parameters:
        return []
    source = parameters["source"]
    where = "the paper's set (no parameter file)" if source == "defaults" else source
    return [
        f"parameters: {where}; nominal leg {parameters['nominal_leg']['name']!r}, nominal damper "
        f"{parameters['nominal_damper']['name']!r}, knee moment arm {parameters['knee']['moment_arm']:g} m"
    ]


def format_summary(summary: dict) -> str:
    """The summary as text (what ``prosthesis-sym sweep`` prints)."""
    names = summary.get("controller_names", {})
    pop = summary["population"]
    s = summary["specs"]
    lines = [
        f"population sweep: {summary['subjects']} subjects, seed {pop['seed']}, height "
        f"{pop['height_range_m'][0]:g}-{pop['height_range_m'][1]:g} m, BMI "
        f"{pop['bmi_range_kg_m2'][0]:g}-{pop['bmi_range_kg_m2'][1]:g} kg/m^2, damper +-"
        f"{100 * pop['damper_tolerance']:g} %",
        f"specifications: OV < {s['overshoot_pct']:g} %, ts < {s['settling_time_s']:g} s "
        f"({100 * s['settling_band']:g} % band), Ts {s['sample_time_s']:g} s, step {s['reference_rad']:g} rad, "
        f"disturbance {s['disturbance_Nm']:g} N m at {s['disturbance_time_s']:g} s",
        *_parameters_lines(summary.get("parameters")),
        f"nominal controllers ({summary['nominal_source']}):",
    ]
    for key, d in summary["nominal_controllers"].items():
        gains = f"Kp {d['Kp']:.5g}, Ki {d['Ki']:.5g}" + (f", Kd {d['Kd']:.5g}" if d["Kd"] is not None else "")
        lines.append(f"  {key}: {d['name']} ({gains})")
    if summary.get("identify"):
        lines.append(
            "  true_leg, identified, table_rule: the per-patient rule (as prosthesis-sym design chooses) on the "
            "subject's true leg, on the leg its pendulum test identified (the identified family), and on the "
            "Winter-scaled leg (the table family)"
        )
    elif summary["redesign"]:
        lines.append(f"  pid_redesign: {names.get('pid_redesign', 'pid_redesign')}")
        lines.append(
            f"  patient: {names.get('patient', 'patient')} (global minimax-spec search of PID and PI gains "
            "for each subject, robust polish over its perturbed legs; the design prosthesis-sym design "
            "would choose among the rule's)"
        )
    lines.append(f"nonlinear leg: {summary['nonlinear_integrator']}")
    lines += [
        "",
        "fraction meeting the specifications (errors count as not met); OV and ts at the samples, "
        "and the full specification (OV and ts over the continuous knee angle, gain and phase margins):",
        f"  {'controller (key)':<54} {'lin smp':>8} {'nl smp':>10} {'stable':>8} {'full lin':>9} {'full nl':>9}",
    ]

    def named(key: str) -> str:
        """The summary's name of a controller with its key (the columns of results.csv use the key)."""
        return f"{names[key]} ({key})" if key in names else key

    for key, m in summary["meets_specs"].items():
        lines.append(
            f"  {named(key):<54} {percent_text(m['linear_sampled']):>8} "
            f"{percent_text(m['nonlinear_sampled']):>10} {percent_text(m['stable']):>8} "
            f"{percent_text(m.get('linear_full')):>9} {percent_text(m.get('nonlinear_full')):>9}"
        )
    lines += _perturbed_lines(summary.get("perturbed"), names)
    if summary.get("identify"):
        lines += identified_lines(summary["identify"], names)
    swing = summary["swing"]
    if isinstance(swing, dict):
        lines.append(f"  swing phase, semi-active controller: passive in {percent_text(swing['passive'])}")
        p = summary["percentiles"]
        for col, label in (
            ("swing_rms_error_deg", "RMS knee error [deg]"),
            ("swing_peak_voltage_V", "peak voltage [V]"),
        ):
            if col in p:
                lines.append(
                    f"    {label}: median {number_or_na(p[col]['p50'])}, 95th percentile {number_or_na(p[col]['p95'])}"
                )
    else:
        lines.append(f"  swing phase: {swing}")
    lines.append(
        f"errors: {summary['errors']}" + (f" (e.g. {summary['error_examples'][0]})" if summary["errors"] else "")
    )
    primary = summary["primary_controller"]
    lines += ["", f"percentiles of the {named(primary)} metrics (p5 / p50 / p95, undefined count):"]
    others = [k for k in summary["meets_specs"] if k != primary and k.startswith(primary + "_")]
    for col, entry in summary["percentiles"].items():
        if col.startswith(primary + "_") and not any(col.startswith(k + "_") for k in others):
            lines.append(
                f"  {col:<40} {number_or_na(entry['p5']):>10} {number_or_na(entry['p50']):>10} {number_or_na(entry['p95']):>10}"
                f"  {entry['undefined']}"
            )
    band = band_suffix(s["settling_band"])
    lines += [
        "",
        f"ten worst subjects for the {named(primary)} on the nonlinear leg (score = max(OV/OV_spec, ts/ts_spec); "
        "n/a: unstable, diverged or not settled, ranked first):",
        f"  {'subject':>7} {'H [m]':>6} {'mass [kg]':>9} {'BMI':>5} {'m2 [kg]':>7} {'r2 [m]':>6} "
        f"{'OV [%]':>7} {'ts [s]':>6} {'score':>6}  error",
    ]
    for w in summary["worst"]:
        lines.append(
            f"  {w['subject']:>7} {w['height_m']:>6.3f} {w['body_mass_kg']:>9.1f} {w['bmi']:>5.1f} "
            f"{number_or_na(w.get('leg_m2'), digits=3):>7} {number_or_na(w.get('leg_r2'), digits=3):>6} "
            f"{number_or_na(w.get(f'{primary}_nl_overshoot_pct'), digits=3):>7} "
            f"{number_or_na(w.get(f'{primary}_nl_settling_time_{band}_s'), digits=3):>6} "
            f"{number_or_na(w['score'], digits=3):>6}  {w.get('error') or ''}"
        )
    run = summary.get("run") or {}
    if run:
        lines += [
            "",
            f"run: {run.get('workers')} workers, batches of {run.get('batch_size')}, "
            f"{run.get('wall_time_s', math.nan):.1f} s ({run.get('subjects_per_s', math.nan):.1f} subjects/s)"
            f", scheduler {run.get('scheduler')}",
        ]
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
    return _write_csv(sample_frame(subjects), Path(folder) / SAMPLE_FILE)


FIGURES = (
    "overshoot_hist",
    "settling_time_hist",
    "overshoot_vs_body_mass",
    "overshoot_vs_height",
    "specs_by_height_and_mass",
)
"""The figures :func:`write_figures` writes, by file name without the suffix, in this order."""

SPEC_CATEGORIES = ("both", "overshoot only", "settling time only", "neither", "unstable or diverged")
"""What a subject meets on the nonlinear leg (:func:`spec_categories`), in the legend's order."""

_CATEGORY_STYLE = {  # Okabe-Ito colours (safe for colour-blind readers) and distinct markers (safe in grey)
    "both": ("#009E73", "o"),
    "overshoot only": ("#E69F00", "^"),
    "settling time only": ("#0072B2", "s"),
    "neither": ("#D55E00", "X"),
    "unstable or diverged": ("0.15", "x"),
}


def column_floats(df: pd.DataFrame, col: str) -> np.ndarray:
    """Column ``col`` of ``df`` as floats (NaN where missing or not a number; all NaN without the column)."""
    if col not in df.columns:
        return np.full(len(df), np.nan)
    return pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=float, na_value=np.nan)


def _trues(df: pd.DataFrame, col: str) -> np.ndarray:
    """``df[col] == True`` as a numpy array (missing values and a missing column are False)."""
    if col not in df.columns:
        return np.zeros(len(df), dtype=bool)
    return df[col].astype("boolean").fillna(False).to_numpy(dtype=bool)


def spec_categories(df: pd.DataFrame, key: str, ctx: SweepContext) -> pd.Series:
    """Which of the two step specifications controller ``key`` meets on the nonlinear leg, per subject.

    OV < OV_spec and ts < ts_spec (in ``spec.settling_band``), read at the
    samples as ``K_nl_meets_sampled_specs`` is (:func:`prosthesis_sym.design.meets_sampled_specs`):
    ``"both"`` (exactly the subjects that meet the specifications, the
    ``nonlinear_sampled`` fraction of ``summary["meets_specs"]``), ``"overshoot only"``,
    ``"settling time only"``, ``"neither"`` (a knee that never settles within the
    horizon fails ts), and ``"unstable or diverged"``: the closed loop is
    unstable, the nonlinear run diverged or the subject's evaluation failed, so
    that there is no overshoot to judge.

    Returns
    -------
    pandas.Series
        Categorical with the categories :data:`SPEC_CATEGORIES`, on ``df``'s index.
    """
    spec = ctx.spec
    ov = column_floats(df, f"{key}_nl_overshoot_pct")
    ts = column_floats(df, f"{key}_nl_settling_time_{band_suffix(spec.settling_band)}_s")
    undefined = ~_trues(df, f"{key}_stable") | ~np.isfinite(ov)
    with np.errstate(invalid="ignore"):
        ov_ok = np.isfinite(ov) & (ov < spec.overshoot_pct)
        ts_ok = np.isfinite(ts) & (ts < spec.settling_time_s)
    codes = np.select([undefined, ov_ok & ts_ok, ov_ok, ts_ok], [4, 0, 1, 2], default=3)
    return pd.Series(pd.Categorical.from_codes(codes, SPEC_CATEGORIES), index=df.index, name=f"{key}_nl_specs")


def spec_counts(df: pd.DataFrame, key: str, ctx: SweepContext) -> dict[str, int]:
    """Subjects per category of :func:`spec_categories`, every category present (0 when empty)."""
    counts = spec_categories(df, key, ctx).value_counts()
    return {c: int(counts.get(c, 0)) for c in SPEC_CATEGORIES}


def _undefined_note(n: int) -> str:
    """The legend entry's count of values not drawn, only when there are some."""
    return f" ({n} not shown)" if n else ""


def legend_above_data(ax, top: float, why: str | None, **kwargs):
    """A legend in the upper right, the y axis raised so that no data (up to ``top``) lies under it.

    ``why`` (what "not shown" means) becomes the legend's title when given.
    The figure is laid out once to measure the legend (deterministic).
    """
    legend = ax.legend(loc="upper right", title=why, **kwargs)
    if not np.isfinite(top):
        return legend
    fig = ax.figure
    fig.canvas.draw()
    box = legend.get_window_extent().transformed(ax.transAxes.inverted())
    free = max(box.y0 - 0.04, 0.35)  # the axes' fraction below the legend
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, max(hi, lo + (top - lo) / free))
    return legend


def _histogram(df, ctx, keys, names, metric: str, xlabel: str, limit: float, limit_label: str, title: str, why: str):
    from matplotlib.ticker import MaxNLocator

    from ..figures import new_figure

    spec = ctx.spec
    fig, ax = new_figure()
    values = [column_floats(df, f"{k}_nl_{metric}") for k in keys]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
    bins: int | np.ndarray  # a count, or the edges
    if not finite.size or np.ptp(finite) == 0:
        bins = 20
    elif metric.startswith("settling"):  # sampled: multiples of Ts, one bin each
        ts = spec.sample_time_s
        bins = np.arange(finite.min() - ts / 2, finite.max() + ts, ts)
    else:
        bins = np.linspace(finite.min(), finite.max(), 41)
    colors = _controller_colors(keys)
    top, missing = 0.0, 0
    for k, v in zip(keys, values):
        ok = v[np.isfinite(v)]
        missing += v.size - ok.size
        counts, _, _ = ax.hist(
            ok,
            bins=bins,
            histtype="stepfilled",
            facecolor=(*colors[k], 0.3),
            edgecolor=colors[k],
            linewidth=1.2,
            label=names[k] + _undefined_note(v.size - ok.size),
        )
        top = max(top, float(np.max(counts, initial=0.0)))
    ax.axvline(limit, color="k", ls="--", lw=1, label=limit_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("subjects")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(title)
    if top == 0.0:  # nothing to count: an axis of whole subjects from 0, not matplotlib's -0.05 to 0.05
        ax.set_ylim(0.0, 1.0)
    legend_above_data(ax, top, f"not shown: {why}" if missing else None)
    return fig


def _controller_colors(keys) -> dict[str, tuple[float, float, float]]:
    """One colour per controller, the same in every figure (matplotlib's default cycle, in the keys' order)."""
    from matplotlib.colors import to_rgb

    cycle = [f"C{i}" for i in range(10)]
    return {k: to_rgb(cycle[i % len(cycle)]) for i, k in enumerate(keys)}


def _scatter(df, ctx, keys, names, col: str, xlabel: str, title: str, why: str):
    from ..figures import new_figure

    spec = ctx.spec
    fig, ax = new_figure()
    colors = _controller_colors(keys)
    x = column_floats(df, col)
    size = float(np.clip(1000.0 / max(len(df), 1), 5.0, 14.0))
    top, missing = spec.overshoot_pct, 0
    for k in keys:
        y = column_floats(df, f"{k}_nl_overshoot_pct")
        ok = np.isfinite(y) & np.isfinite(x)
        missing += int((~ok).sum())
        ax.scatter(
            x[ok],
            y[ok],
            s=size,
            alpha=0.6,
            color=colors[k],
            linewidths=0,
            label=names[k] + _undefined_note(int((~ok).sum())),
        )
        top = max(top, float(np.max(y[ok], initial=-np.inf)))
    ax.axhline(spec.overshoot_pct, color="k", ls="--", lw=1, label=f"specification: OV < {spec.overshoot_pct:g} %")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("overshoot OV [%]")
    ax.set_title(title)
    legend_above_data(ax, top, f"not shown: {why}" if missing else None, markerscale=max(1.0, (30.0 / size) ** 0.5))
    return fig


def _specs_map(df, ctx, keys, names):
    """One panel per controller: each subject at (height, body mass), marked by what it meets."""
    from matplotlib import rcParams

    from ..figures import COLUMN_WIDTH, PAGE_WIDTH, new_figure

    spec = ctx.spec
    n = len(keys)
    cols = 1 if n == 1 else 2  # panels of about a column's width each
    rows = -(-n // cols)
    width = COLUMN_WIDTH * 1.15 if n == 1 else PAGE_WIDTH
    fig, axes = new_figure(rows, cols, figsize=(width, rows * 2.9 + 0.55), sharex=True, sharey=True, squeeze=False)
    height, mass = column_floats(df, "height_m"), column_floats(df, "body_mass_kg")
    size = float(np.clip(1500.0 / max(len(df), 1), 4.0, 18.0))
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.set_visible(False)
            above = axes.flat[i - cols]
            above.xaxis.set_tick_params(labelbottom=True)
            above.set_xlabel("body height [m]")
            continue
        key = keys[i]
        categories = spec_categories(df, key, ctx)
        for category in SPEC_CATEGORIES:
            mask = (categories == category).to_numpy()
            if category == "unstable or diverged" and not mask.any():
                continue  # shown only when it happens
            color, marker = _CATEGORY_STYLE[category]
            ax.scatter(
                height[mask],
                mass[mask],
                s=size,
                color=color,
                marker=marker,
                linewidths=0.7 if marker == "x" else 0,
                label=f"{category} ({int(mask.sum())})",
            )
        # Above the axes, titled with the controller's name: inside, a legend hides subjects wherever it goes.
        legend = ax.legend(
            loc="lower center",
            bbox_to_anchor=(0.5, 1.0),
            ncol=2,
            frameon=False,
            title=names[key],
            markerscale=max(1.0, (18.0 / size) ** 0.5),
            handletextpad=0.2,
            columnspacing=1.0,
            borderaxespad=0.2,
        )
        legend.get_title().set_fontsize(rcParams["axes.titlesize"])
        if i // cols == rows - 1:
            ax.set_xlabel("body height [m]")
        if i % cols == 0:
            ax.set_ylabel("body mass [kg]")
    fig.suptitle(
        f"Specifications met on the nonlinear leg, {len(df)} subjects: OV < {spec.overshoot_pct:g} % "
        f"and $t_s$ < {spec.settling_time_s:g} s ({100 * spec.settling_band:g} % band)\n"
        f"at the samples of the {spec.reference_rad:g} rad knee step"
    )
    return fig


@styled
def sweep_figures(df: pd.DataFrame, ctx: SweepContext) -> dict[str, Any]:
    """The figures of :data:`FIGURES` (see the module docstring), by name, in the house style, not written.

    Every controller of ``ctx`` is drawn, one whose runs all failed as "not shown".
    """
    spec = ctx.spec
    band = band_suffix(spec.settling_band)
    names = ctx.controller_names
    keys = list(ctx.controller_keys)  # a controller every subject's run failed for is drawn as "not shown"
    subjects = len(df)
    # Titles fit a column (3.5 in): what is shown, then on which runs.
    what = "on the nonlinear leg"
    step = f"{subjects} subjects, {spec.reference_rad:g} rad knee step"
    not_settled = f"unstable, diverged or not settled in {spec.horizon_s:g} s"
    figures = {
        "overshoot_hist": _histogram(
            df,
            ctx,
            keys,
            names,
            "overshoot_pct",
            "overshoot OV [%]",
            spec.overshoot_pct,
            f"specification: OV < {spec.overshoot_pct:g} %",
            f"Overshoot {what}\n{step}",
            "unstable or diverged",
        ),
        "settling_time_hist": _histogram(
            df,
            ctx,
            keys,
            names,
            f"settling_time_{band}_s",
            rf"settling time $t_s$ ({100 * spec.settling_band:g} % band) [s]",
            spec.settling_time_s,
            rf"specification: $t_s$ < {spec.settling_time_s:g} s",
            f"Settling time {what}\n{step}",
            not_settled,
        ),
        "overshoot_vs_body_mass": _scatter(
            df,
            ctx,
            keys,
            names,
            "body_mass_kg",
            "body mass [kg]",
            f"Overshoot against body mass\n{what}\n{step}",
            "unstable or diverged",
        ),
        "overshoot_vs_height": _scatter(
            df,
            ctx,
            keys,
            names,
            "height_m",
            "body height [m]",
            f"Overshoot against body height\n{what}\n{step}",
            "unstable or diverged",
        ),
    }
    if keys:
        figures["specs_by_height_and_mass"] = _specs_map(df, ctx, keys, names)
    return {name: figures[name] for name in FIGURES if name in figures}


def write_figures(df: pd.DataFrame, ctx: SweepContext, folder: str | Path, fmt: str = DEFAULT_FORMAT) -> list[Path]:
    """:func:`sweep_figures` written to ``folder`` as ``NAME.fmt`` (png, svg or pdf); returns the paths.

    In the order of :data:`FIGURES`. Every file is deterministic
    (:func:`prosthesis_sym.figures.save_figure`): the same table gives the same bytes.
    """
    folder = Path(folder)
    return [save_figure(fig, folder / f"{name}.{fmt}", fmt) for name, fig in sweep_figures(df, ctx).items()]


def summary_json(summary: dict) -> str:
    """``summary.json``'s text: the summary with its non-finite values made JSON-safe (:func:`json_value`)."""
    return json.dumps(summary, indent=2, allow_nan=False, default=json_value) + "\n"


TABLE_FILES = ("results.parquet", "results.csv", "summary.json", "summary.txt")
"""The files :func:`write_table_and_summary` writes into a sweep's folder (every sweep's)."""
SAMPLE_FILE = "sample.csv"
"""The file :func:`write_sample` writes into a sweep's folder before the sweep starts."""


def write_table_and_summary(df: pd.DataFrame, summary: dict, text: str, folder: Path) -> list[Path]:
    """``results.parquet``, ``results.csv``, ``summary.json`` and ``summary.txt`` (``text``) into ``folder``, each
    written atomically (every sweep's files, the step and the walk sweep's alike); returns the paths."""
    parquet, csv, summary_file, text_file = (folder / name for name in TABLE_FILES)
    return [
        _write_parquet(df, parquet),
        _write_csv(df, csv),
        write_atomic(summary_file, summary_json(summary)),
        write_atomic(text_file, text + "\n"),
    ]


def write_results(
    df: pd.DataFrame,
    summary: dict,
    ctx: SweepContext,
    folder: str | Path,
    figures: bool = True,
    fmt: str = DEFAULT_FORMAT,
) -> list[Path]:
    """The table (Parquet, CSV), the summary (JSON, text) and the figures in format ``fmt``; returns the paths."""
    folder = Path(folder)
    paths = write_table_and_summary(df, summary, format_summary(summary), folder)
    if figures:
        paths += write_figures(df, ctx, folder, fmt)
    return paths
