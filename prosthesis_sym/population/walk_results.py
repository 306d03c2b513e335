"""Results of ``prosthesis-sym sweep --walk``: the table, the summary (JSON, text) and the figures.

Files written by :func:`write_walk_results` into the output folder, each atomically, as the step sweep's
(:mod:`.results`):

- ``results.parquet``, ``results.csv``: one row per subject (:func:`~.walking.walk_row`): the sample columns
  (subject, height, body mass, BMI, the damper's values and tolerance factors), then per controller the walk's
  verdicts and metrics, the fault's columns and ``error``;
- ``sample.csv``: the sample alone, written before the sweep starts;
- ``summary.json``, ``summary.txt``: per controller the fraction that walks without buckling, the fraction
  within the gait targets and the fraction that fell, the fraction meeting each per-walk target, the fraction
  that still walks after the fault at heel strike, percentiles of every metric, and the :data:`WORST` subjects
  by the semi-active knee's stance flexion with their height, body mass and damper draws;
- the figures (:data:`WALK_FIGURES`): ``walk_fractions_by_height`` and ``walk_fractions_by_body_mass``
  (both fractions per controller, and the fraction walking after the fault, in bins of height and of body
  mass) and ``stance_knee_hist`` (the largest stance knee flexion per controller, with the 25 deg limit).

Fractions count an error, or a row without the column, as "does not walk".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..figures import DEFAULT_FORMAT, save_figure, styled
from ..formatting import number_or_na, percent_text
from ..parameters import walking_subject, with_knee
from ..simulate.walk.simulation import (
    HIP_STIFFNESS,
    SAFE_STANCE_KNEE,
    STANCE_WINDOW,
    WALK_TARGETS,
    default_safe_voltage,
    walk_targets,
)
from .results import (
    PERCENTILES,
    column_floats,
    fraction_true,
    is_sample_column,
    json_value,
    legend_above_data,
    write_table_and_summary,
)
from .sampling import PERTURBED_DAMPER, PopulationSpec
from .walking import GAIT_TARGETS, WalkSweepContext

__all__ = [
    "summarize_walk",
    "format_walk_summary",
    "walk_figures",
    "write_walk_figures",
    "write_walk_results",
    "WALK_FIGURES",
    "WORST",
    "TARGET_LABELS",
    "walk_gait_target_names",
]

WORST = 10
"""Subjects listed in the summary: the largest stance knee flexion of the semi-active knee."""
WALK_FIGURES = ("walk_fractions_by_height", "walk_fractions_by_body_mass", "stance_knee_hist")
"""The figures :func:`write_walk_figures` writes, by file name without the suffix, in this order."""
PRIMARY = "semi_active"
"""The controller the worst subjects are ranked by."""


def _labels() -> dict[str, str]:
    """Each per-walk target's name and wanted range, as ``walk_targets`` words them (one source of the ranges)."""
    from ..simulate.walk.simulation import WalkMetrics

    nan = math.nan
    blank = WalkMetrics("", 0, False, *(nan,) * 9, (nan, nan), nan, nan, True, nan, nan, (nan,) * 2, (nan,) * 2,
                        (nan,) * 2, nan)  # fmt: skip
    return {k: f"{t.name.split(': ', 1)[1]}: {t.wanted}" for k, t in walk_targets(blank, "").items()}


TARGET_LABELS = _labels()
"""Per-walk target key -> "what: wanted", e.g. ``"knee RMS against Winter: <= 8 deg"``."""


def _trues(df: pd.DataFrame, col: str) -> np.ndarray:
    if col not in df.columns:
        return np.zeros(len(df), dtype=bool)
    return df[col].astype("boolean").fillna(False).to_numpy(dtype=bool)


def summarize_walk(
    df: pd.DataFrame, ctx: WalkSweepContext, population: PopulationSpec, run: dict | None = None
) -> dict:
    """The fractions, the targets met, the fault, percentiles and the worst subjects (see the module docstring)."""
    names = ctx.controller_names
    keys = list(names)
    walks = {k: fraction_true(df.get(f"{k}_walks")) for k in keys}
    within = {k: fraction_true(df.get(f"{k}_within_targets")) for k in keys}
    fell = {k: fraction_true(df.get(f"{k}_fell")) for k in keys}
    targets = {k: {t: fraction_true(df.get(f"{k}_target_{t}")) for t in WALK_TARGETS} for k in keys}
    metric_cols = [
        c for c in df.columns if not is_sample_column(c) and c != "error" and pd.api.types.is_float_dtype(df[c])
    ]
    percentiles = {}
    for col in metric_cols:
        values = df[col].to_numpy(float)
        finite = values[np.isfinite(values)]
        entry: dict[str, Any] = {
            f"p{q}": (float(np.percentile(finite, q)) if finite.size else None) for q in PERCENTILES
        }
        entry["undefined"] = int(values.size - finite.size)
        percentiles[col] = entry
    knee = column_floats(df, f"{PRIMARY}_max_stance_knee_deg")
    rank = np.where(np.isfinite(knee), knee, np.inf)  # a walk that fell before a stride, or an error, first
    order = sorted(range(len(df)), key=lambda i: (-rank[i], int(df["subject"].iloc[i])))[:WORST]
    factor_cols = [f"damper_factor_{'_'.join(g)}" for g in PERTURBED_DAMPER]
    worst_cols = [
        "subject",
        "height_m",
        "body_mass_kg",
        "bmi",
        f"{PRIMARY}_max_stance_knee_deg",
        f"{PRIMARY}_walks",
        f"{PRIMARY}_fell",
        "fault_stance_knee_deg",
        "fault_walks",
        *factor_cols,
        "error",
    ]
    worst = [{c: json_value(df[c].iloc[i]) for c in worst_cols if c in df.columns} for i in order]
    errors = df["error"].notna() if "error" in df.columns else pd.Series(False, index=df.index)
    fitting: dict[str, Any] = {}
    if f"{PRIMARY}_fitting_walks" in df.columns:
        sessions = column_floats(df, f"{PRIMARY}_fitting_walks")
        done = sessions[np.isfinite(sessions)]
        fitting = {
            "scheduled_within_targets": fraction_true(df.get(f"{PRIMARY}_scheduled_within_targets")),
            "settings_moved": int(_trues(df, f"{PRIMARY}_settings_moved").sum()),
            "settings_tried": int(done.sum()),
            "settings_tried_max": int(done.max()) if done.size else 0,
            "strides_total": int(np.nansum(column_floats(df, f"{PRIMARY}_fitting_strides"))),
        }
    return {
        "kind": "walk",
        "population": population.as_dict(),
        "walk": {
            **ctx.as_dict(),
            "hip_stiffness_N_m_rad": HIP_STIFFNESS,
            # the knee's default (the same for every subject: the draws leave v_max alone)
            "safe_voltage_V": default_safe_voltage(with_knee(walking_subject(), ctx.knee)),
        },
        "controller_names": names,
        "target_labels": TARGET_LABELS,
        "subjects": int(len(df)),
        "errors": int(errors.sum()),
        "error_examples": [str(e) for e in df.loc[errors, "error"].head(3)],
        "walks": walks,
        "within_targets": within,
        "fell": fell,
        "targets_met": targets,
        "fitting": fitting,
        "fault": {
            "still_walks": fraction_true(df.get("fault_walks")),
            "fell": fraction_true(df.get("fault_fell")),
            "not_reached": int((~_trues(df, "fault_reached")).sum()),
        },
        "percentiles": percentiles,
        "worst": worst,
        "run": run or {},
    }


def _percent_off(factor: float | None) -> str:
    return f"{'n/a':>7}" if factor is None else f"{100.0 * (factor - 1.0):>+7.1f}"


def _knee_text(knee: str, fitted: bool) -> str:
    """The knee the subjects walked on, in words (``WalkSweepContext.knee``; ``fitted``: with fitting sessions)."""
    if knee == "paper":
        return "paper, the paper's linear MR damper, each subject's drawn within its tolerance"
    settings = "the schedule's at each wearer's stature and body-mass index"
    if fitted:
        settings += ", then fitted on the wearer's own walk"
    return (
        f"{knee}, the rotary MR knee's preset (the same brake for every subject, its controller's settings "
        f"{settings}; the damper draws do not walk)"
    )


def format_walk_summary(summary: dict) -> str:
    """The summary as text (what ``prosthesis-sym sweep --walk`` prints)."""
    pop, walk, names = summary["population"], summary["walk"], summary["controller_names"]
    labels = summary["target_labels"]
    lines = [
        f"population walk sweep: {summary['subjects']} subjects, seed {pop['seed']}, height "
        f"{pop['height_range_m'][0]:g}-{pop['height_range_m'][1]:g} m, BMI "
        f"{pop['bmi_range_kg_m2'][0]:g}-{pop['bmi_range_kg_m2'][1]:g} kg/m^2, damper +-"
        f"{100 * pop['damper_tolerance']:g} %",
        f"each subject: {walk['strides']} strides from one heel strike at Winter's cadence, Winter-scaled loaded leg, "
        f"hip {walk['hip_stiffness_N_m_rad']:g} N m/rad; the phase-aware controller is the generated C "
        f"({walk['precision']})",
        f"the knee: {_knee_text(walk.get('knee', 'paper'), bool(walk.get('fitting_walks')))}",
        f"walks without buckling: no fall, all {walk['strides']} strides, the stance knee (first "
        f"{walk['stance_window_pct']:g} % of every stride) at most {walk['stance_knee_limit_deg']:g} deg",
        "within the gait targets: walks, and on the strides after the third meets each of",
        *(f"  {labels[t]}" for t in walk["gait_targets"]),
        "",
        f"  {'controller (key)':<42} {'walks':>8} {'within targets':>15} {'fell':>8}",
    ]
    for key, name in names.items():
        lines.append(
            f"  {f'{name} ({key})':<42} {percent_text(summary['walks'][key]):>8} "
            f"{percent_text(summary['within_targets'][key]):>15} {percent_text(summary['fell'][key]):>8}"
        )
    fitting = summary.get("fitting") or {}
    if fitting:
        moved = fitting["settings_moved"]
        lines += [
            "",
            f"fitting session (each wearer's own walk, the semi-active knee's settings moved from the schedule's "
            f"until it meets every per-walk target, at most {walk['fitting_walks']} settings tried): on the "
            f"schedule's settings alone {percent_text(fitting['scheduled_within_targets'])} within every per-walk "
            f"target; settings moved for {moved} subject{'' if moved == 1 else 's'}; {fitting['settings_tried']} settings "
            f"tried (at most {fitting['settings_tried_max']} a subject), {fitting['strides_total']} strides walked beyond "
            "the sweep's own",
        ]
    fault = summary["fault"]
    p = summary["percentiles"]
    knee = p.get("fault_stance_knee_deg", {})
    lines += [
        "",
        "sensor fault at heel strike (the knee encoder fails, its reading not a number, from "
        f"{walk['fault_at_pct']:g} % of stride {walk['fault_stride']} on; the controller latches and holds its "
        f"safe voltage, {walk['safe_voltage_V']:g} V):",
        f"  still walks (no fall, the next stance knee at most {walk['stance_knee_limit_deg']:g} deg, the stride "
        f"completed): {percent_text(fault['still_walks'])}; fell {percent_text(fault['fell'])}; stance knee after the fault p50 "
        f"{number_or_na(knee.get('p50'), ' deg', 3)}, p95 {number_or_na(knee.get('p95'), ' deg', 3)}, max "
        f"{number_or_na(knee.get('p100'), ' deg', 3)}"
        + (f"; {fault['not_reached']} subjects never reached the fault's stride" if fault["not_reached"] else ""),
        "",
        "fraction meeting each per-walk target (passivity and support are reported, not required):",
        f"  {'target':<58}" + "".join(f" {k:>12}" for k in names),
    ]
    for t in WALK_TARGETS:
        lines.append(
            f"  {labels[t]:<58}" + "".join(f" {percent_text(summary['targets_met'][k][t]):>12}" for k in names)
        )
    lines += ["", "largest stance knee flexion per walk [deg] (p5 / p50 / p95 / max):"]
    for key, name in names.items():
        e = p.get(f"{key}_max_stance_knee_deg", {})
        lines.append(
            f"  {name:<32} {number_or_na(e.get('p5'), digits=3):>7} {number_or_na(e.get('p50'), digits=3):>7} "
            f"{number_or_na(e.get('p95'), digits=3):>7} {number_or_na(e.get('p100'), digits=3):>7}"
        )
    groups = ["_".join(g) for g in PERTURBED_DAMPER]
    lines += [
        "",
        f"{len(summary['worst'])} worst subjects for the {names.get(PRIMARY, PRIMARY)} knee by the largest stance "
        "knee flexion (n/a: no complete stride, ranked first); damper factors as % off nominal:",
        f"  {'subject':>7} {'H [m]':>6} {'mass':>6} {'BMI':>5} {'knee':>6} {'walks':>5} {'fault':>6} "
        + " ".join(f"{g[:7]:>7}" for g in groups)
        + "  error",
    ]
    for w in summary["worst"]:
        factors = " ".join(_percent_off(w.get(f"damper_factor_{g}")) for g in groups)
        lines.append(
            f"  {w['subject']:>7} {w['height_m']:>6.3f} {w['body_mass_kg']:>6.1f} {w['bmi']:>5.1f} "
            f"{number_or_na(w.get(f'{PRIMARY}_max_stance_knee_deg'), digits=3):>6} "
            f"{'yes' if w.get(f'{PRIMARY}_walks') else 'no':>5} {number_or_na(w.get('fault_stance_knee_deg'), digits=3):>6} "
            f"{factors}  {w.get('error') or ''}"
        )
    lines.append(
        f"errors: {summary['errors']}" + (f" (e.g. {summary['error_examples'][0]})" if summary["errors"] else "")
    )
    run = summary.get("run") or {}
    if run:
        lines += [
            "",
            f"run: {run.get('workers')} workers, batches of {run.get('batch_size')}, "
            f"{run.get('wall_time_s', math.nan):.1f} s ({run.get('subjects_per_s', math.nan):.2f} subjects/s)"
            f", scheduler {run.get('scheduler')}",
        ]
    return "\n".join(lines)


def _bins(values: np.ndarray, count: int) -> np.ndarray:
    finite = values[np.isfinite(values)]
    if not finite.size or np.ptp(finite) == 0:
        lo = float(finite[0]) if finite.size else 0.0
        return np.array([lo - 0.5, lo + 0.5])
    return np.linspace(float(finite.min()), float(finite.max()), count + 1)


def _binned_fraction(x: np.ndarray, yes: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin centres, the fraction [%] of ``yes`` in each bin, and each bin's count (empty bins dropped)."""
    index = np.clip(np.digitize(x, edges[1:-1]), 0, len(edges) - 2)
    centres, fractions, counts = [], [], []
    for b in range(len(edges) - 1):
        inside = (index == b) & np.isfinite(x)
        if inside.any():
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            fractions.append(100.0 * float(np.mean(yes[inside])))
            counts.append(int(inside.sum()))
    return np.array(centres), np.array(fractions), np.array(counts)


def _fractions_figure(df: pd.DataFrame, ctx: WalkSweepContext, col: str, xlabel: str, what: str):
    from ..figures import PAGE_WIDTH, new_figure

    names = ctx.controller_names
    fig, axes = new_figure(1, 2, width=PAGE_WIDTH, aspect=0.42, sharex=True, sharey=True)
    x = column_floats(df, col)
    edges = _bins(x, int(np.clip(round(math.sqrt(len(df)) / 3), 2, 10)))
    markers = ("o", "s", "^", "D")
    for ax, (verdict, title) in zip(
        axes,
        (
            ("walks", f"walks without buckling (stance knee <= {SAFE_STANCE_KNEE:g} deg, no fall)"),
            ("within_targets", "walks within the gait targets"),
        ),
    ):
        for i, (key, name) in enumerate(names.items()):
            centres, fractions, _ = _binned_fraction(x, _trues(df, f"{key}_{verdict}"), edges)
            ax.plot(centres, fractions, marker=markers[i % len(markers)], color=f"C{i}", label=name)
        if verdict == "walks":
            centres, fractions, _ = _binned_fraction(x, _trues(df, "fault_walks"), edges)
            ax.plot(centres, fractions, marker="x", ls="--", color="0.2", label="semi-active, fault at heel strike")
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylim(-5.0, 105.0)
    axes[0].set_ylabel("subjects [%]")
    _, _, counts = _binned_fraction(x, np.ones(len(x), dtype=bool), edges)
    if not any(_trues(df, f"{key}_within_targets").any() for key in names):
        axes[1].text(
            0.5,
            0.5,
            f"no subject meets all {len(GAIT_TARGETS)} targets\nwith any controller:\nsummary.txt gives each one",
            transform=axes[1].transAxes,
            ha="center",
            va="center",
        )
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=2, frameon=False)
    fig.suptitle(
        f"{what}: {len(df)} subjects, {ctx.strides} strides each\n{len(edges) - 1} bins of "
        f"{int(counts.min()) if counts.size else 0} to {int(counts.max()) if counts.size else 0} subjects"
    )
    return fig


def _stance_knee_hist(df: pd.DataFrame, ctx: WalkSweepContext):
    from ..figures import new_figure

    names = ctx.controller_names
    fig, ax = new_figure()
    values = {k: column_floats(df, f"{k}_max_stance_knee_deg") for k in names}
    finite = np.concatenate([v[np.isfinite(v)] for v in values.values()])
    bins = np.linspace(finite.min(), finite.max(), 41) if finite.size and np.ptp(finite) > 0 else 20
    top = 0.0
    for i, (key, name) in enumerate(names.items()):
        v = values[key]
        ok = v[np.isfinite(v)]
        missing = v.size - ok.size
        counts, _, _ = ax.hist(ok, bins=bins, histtype="step", color=f"C{i}", linewidth=1.2,
                               label=name + (f" ({missing} not shown: no stride)" if missing else ""))  # fmt: skip
        top = max(top, float(np.max(counts, initial=0.0)))
    ax.axvline(SAFE_STANCE_KNEE, color="k", ls="--", lw=1, label=f"buckling limit {SAFE_STANCE_KNEE:g} deg")
    ax.set_xlabel("largest stance knee flexion [deg]")
    ax.set_ylabel("subjects")
    ax.set_title(f"Stance knee flexion, {len(df)} subjects\n{ctx.strides} strides, first {STANCE_WINDOW:g} % of each")
    legend_above_data(ax, top, None)
    return fig


@styled
def walk_figures(df: pd.DataFrame, ctx: WalkSweepContext) -> dict[str, Any]:
    """The figures of :data:`WALK_FIGURES`, by name, in the house style, not written."""
    return {
        "walk_fractions_by_height": _fractions_figure(df, ctx, "height_m", "body height [m]", "Walking over height"),
        "walk_fractions_by_body_mass": _fractions_figure(
            df, ctx, "body_mass_kg", "body mass [kg]", "Walking over body mass"
        ),
        "stance_knee_hist": _stance_knee_hist(df, ctx),
    }


def write_walk_figures(
    df: pd.DataFrame, ctx: WalkSweepContext, folder: str | Path, fmt: str = DEFAULT_FORMAT
) -> list[Path]:
    """:func:`walk_figures` written to ``folder`` as ``NAME.fmt``; returns the paths (deterministic bytes)."""
    folder = Path(folder)
    return [save_figure(fig, folder / f"{name}.{fmt}", fmt) for name, fig in walk_figures(df, ctx).items()]


def write_walk_results(
    df: pd.DataFrame,
    summary: dict,
    ctx: WalkSweepContext,
    folder: str | Path,
    figures: bool = True,
    fmt: str = DEFAULT_FORMAT,
) -> list[Path]:
    """The table (Parquet, CSV), the summary (JSON, text) and the figures in format ``fmt``; returns the paths."""
    folder = Path(folder)
    paths = write_table_and_summary(df, summary, format_walk_summary(summary), folder)
    if figures:
        paths += write_walk_figures(df, ctx, folder, fmt)
    return paths


def walk_gait_target_names() -> Sequence[str]:
    """The labels of the targets ``K_within_targets`` requires (for help texts)."""
    return [TARGET_LABELS[t] for t in GAIT_TARGETS]
