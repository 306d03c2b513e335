"""Rows (k): identification from synthetic records, the pendulum test and the damper bench test.

For each experiment, over :data:`SEEDS` of the synthetic record that ``simulate pendulum`` and ``simulate bench``
write by default (the default device, which is also ``identify``'s default prior, :data:`NOISE` of noise), the
library's fit (:func:`~prosthesis_sym.identify.pendulum.fit_pendulum`,
:func:`~prosthesis_sym.identify.bench.fit_bench`) is run in this process:

- fits converged: the fits that returned estimates (a fit that raises ``ResultError`` did not);
- CPU time per fit per 10 s of record: the process's CPU time of the whole fit (its problem built, every
  subset round, the covariance), of every fit, converged or not, times 10 s over the record's duration (the sum
  of its runs' spans: 9 s for the pendulum, 1.6 s for the bench). The scaling is linear in the record's length.
  Target: at most :data:`TIME_TARGET_S` on one core, judged on the median (the spread is min - max);
- coverage: per candidate, of the fits in which it was identified, the percentage whose 95 % interval holds
  the truth, and the count of fits in which it was poorly identifiable (kept at its prior). Target: 90 to 99 %
  (:data:`COVERAGE_TARGET`) for each parameter identified in at least :data:`JUDGED_FRACTION` of the converged
  fits (a coverage over a handful of fits says nothing); the rest are listed, not judged;
- the bench's loops: the RMS of the fitted force minus the noise-free record's, over that run's peak
  ``max |F|``, the worst run of each fit. Target: at most :data:`LOOP_TARGET_PERCENT`;
- coverage with the profile likelihood (``identify --profile``): each record fitted again with ``profile=True``,
  its intervals counted the same way, against the same band. The profile's CPU time is not part of the time
  row (it is asked for, not the default); its refits and CPU time ride along in the summary.

The records are built as the commands build them (the same simulation and :func:`with_noise` with the seed),
without the CSV round trip (which rounds to 9 digits). BLAS may use more threads than one core: the CPU time
counts them all.

    python benchmarks/row_identify.py [--seeds N]       # measure and print the coverage table
    python benchmarks/row_identify.py --from-results    # print the table of benchmarks/results.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from prosthesis_sym.cli.experiments import DEFAULT_NOISE, prior_parameters
from prosthesis_sym.errors import ResultError
from prosthesis_sym.identify import records
from prosthesis_sym.identify.records import Record, with_noise
from prosthesis_sym.model import layout
from prosthesis_sym.simulate.damper import DEFAULT_VOLTAGES as BENCH_VOLTAGES
from prosthesis_sym.simulate.pendulum import DEFAULT_DURATION
from prosthesis_sym.simulate.pendulum import DEFAULT_VOLTAGES as PENDULUM_VOLTAGES

__all__ = [
    "SEEDS",
    "NOISE",
    "COVERAGE_TARGET",
    "TIME_TARGET_S",
    "LOOP_TARGET_PERCENT",
    "RECORD_S",
    "JUDGED_FRACTION",
    "WORKERS",
    "ONE_THREAD",
    "pendulum_record",
    "bench_record",
    "fits",
    "summarize",
    "measure",
    "time_row",
    "coverage_row",
    "loop_row",
    "rows",
    "run",
    "coverage_table",
]

SEEDS = tuple(range(50))
NOISE = DEFAULT_NOISE
COVERAGE_TARGET = (90.0, 99.0)
"""Percentage of the fits identifying a parameter whose 95 % interval holds the truth: the band the issue sets."""
TIME_TARGET_S = 10.0
"""CPU seconds of one fit per :data:`RECORD_S` of record, on one core."""
LOOP_TARGET_PERCENT = 2.0
"""RMS of the fitted minus the true force, per cent of the run's peak force."""
RECORD_S = 10.0
"""The record length [s] the time target is stated for."""
JUDGED_FRACTION = 0.5
"""A parameter's coverage is judged against the band when it was identified in at least this fraction of the
converged fits."""

WORKERS = 1
"""Processes of the step: one fits the 100 records in about five minutes on an idle machine, and again with the
profile likelihood in about ten more."""
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The workers' environment: with BLAS's threads (numpy's, scipy's and CasADi's OpenBLAS, gomp) the CPU time of
a fit was 30 % larger on an idle two-core machine, and is not one core's."""
ROOT = Path(__file__).resolve().parents[1]

_LABEL = {"pendulum": "pendulum test", "bench": "damper bench test"}


def pendulum_record(truth, voltages=PENDULUM_VOLTAGES, duration: float = DEFAULT_DURATION) -> Record:
    """The noise-free pendulum record of ``truth`` that ``simulate pendulum`` writes (``duration`` [s] a run)."""
    from prosthesis_sym.simulate.pendulum import pendulum_runs

    return records.pendulum_record(pendulum_runs(truth, voltages, duration=duration), "synthetic pendulum record")


def bench_record(truth, voltages=BENCH_VOLTAGES, samples_per_cycle: int = 400) -> Record:
    """The noise-free bench record of ``truth``'s damper that ``simulate bench`` writes (the paper's drive)."""
    from prosthesis_sym.simulate.damper import DEFAULT_AMPLITUDE, DEFAULT_FREQUENCY, hysteresis_loops

    cycles = hysteresis_loops(
        truth.damper, voltages, DEFAULT_AMPLITUDE, DEFAULT_FREQUENCY, samples_per_cycle=samples_per_cycle
    )
    return records.bench_record(cycles, "synthetic bench record")


def _duration(record: Record) -> float:
    """The record's length [s]: the sum of its runs' spans."""
    return float(sum(run.time[-1] - run.time[0] for run in record.runs))


def _fit_one(
    experiment: str, fit, clean: Record, signal: str, truth_values, seed: int, noise: float, prior, profile: bool
) -> dict:
    """One seed's fit of the noisy ``clean`` record: its CPU time [s], whether it converged, per identified
    parameter whether its 95 % interval holds the truth, the poorly identifiable ones, the bench's loop errors;
    with ``profile``, under ``"profile"`` the same of the fit with the profile likelihood, and its refits."""
    record = with_noise(clean, noise, seed, [signal])
    out = _fitted(experiment, fit, record, clean, truth_values, seed, prior, {})
    if profile:
        again = _fitted(experiment, fit, record, clean, truth_values, seed, prior, {"profile": True})
        out["profile"] = {
            key: again[key] for key in ("cpu_s", "converged", "covered", "poor", "refits") if key in again
        }
    return out


def _fitted(experiment: str, fit, record: Record, clean: Record, truth_values, seed: int, prior, options) -> dict:
    """One fit of ``record`` with ``options`` (the keywords of ``fit``), measured as :func:`_fit_one` says."""
    t0 = time.process_time()
    try:
        result = fit(record, prior, **options)
    except ResultError as exc:
        return {"seed": seed, "cpu_s": time.process_time() - t0, "converged": False, "failure": str(exc)}
    out = {
        "seed": seed,
        "cpu_s": time.process_time() - t0,
        "converged": True,
        "covered": {e.name: bool(e.low <= truth_values[e.name] <= e.high) for e in result.statistics.estimates},
        "poor": [e.name for e in result.poorly_identifiable],
        "refits": result.profile_refits,
    }
    if experiment == "bench":
        true = [run.signals["force_N"] for run in clean.runs]
        out["loop_error_percent"] = 100 * max(
            float(np.sqrt(np.mean((p - f) ** 2)) / np.max(np.abs(f))) for f, p in zip(true, result.predicted)
        )
        out["loop_residual_percent"] = 100 * max(result.loop_rms)
    return out


def fits(experiment: str, seeds, noise: float = NOISE, profile: bool = True, **record) -> dict:
    """Fit the record of ``experiment`` (``"pendulum"`` or ``"bench"``) with the noise of every seed, here.

    The truth and the prior are the default device (``prior_parameters(None, None, None)``: what ``simulate``
    and ``identify`` take without ``--params``). ``record`` are the keywords of :func:`pendulum_record` or
    :func:`bench_record` (a shorter record for the tests); ``profile``: each record fitted with the profile
    likelihood too (:func:`_fit_one`). Returns ``{"record": its runs, samples, duration [s]
    and voltages [V], "candidates": the fit's, "fits": one dict per seed}``.
    """
    truth = prior_parameters(None, None, None)
    from prosthesis_sym.identify import bench, pendulum

    if experiment == "pendulum":
        fit, candidates, signal = pendulum.fit_pendulum, pendulum.CANDIDATES, "knee_angle_rad"
        clean = pendulum_record(truth, **record)
        values = dict(zip(layout.knee_parameters(2).names, truth.knee_vector()))
    else:
        fit, candidates, signal = bench.fit_bench, bench.CANDIDATES, "force_N"
        clean = bench_record(truth, **record)
        values = truth.damper.as_dict()
    return {
        "record": {
            "runs": len(clean.runs),
            "samples": clean.samples,
            "duration_s": _duration(clean),
            "voltages": [run.voltage for run in clean.runs],
        },
        "candidates": list(candidates),
        "fits": [_fit_one(experiment, fit, clean, signal, values, int(seed), noise, truth, profile) for seed in seeds],
    }


def _range(values) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def summarize(experiment: str, measured: dict, noise: float = NOISE) -> dict:
    """The summary the rows and the table are built from, of :func:`fits`'s ``measured`` (fits in any order)."""
    trials = sorted(measured["fits"], key=lambda f: f["seed"])
    duration = measured["record"]["duration_s"]
    cpu = [f["cpu_s"] * RECORD_S / duration for f in trials]
    worst = int(np.argmax(cpu))
    converged = [f for f in trials if f["converged"]]
    counts = _counts(measured["candidates"], converged)
    summary = {
        "experiment": experiment,
        "record": measured["record"],
        "noise": noise,
        "seeds": [trials[0]["seed"], trials[-1]["seed"]],
        "fits": len(trials),
        "converged": len(converged),
        "failures": {str(f["seed"]): f["failure"] for f in trials if not f["converged"]},
        "cpu_per_record_s": {**_range(cpu), "p90": float(np.percentile(cpu, 90)), "worst_seed": trials[worst]["seed"]},
        "parameters": counts,
    }
    if converged and "loop_error_percent" in converged[0]:
        summary["loop_error_percent"] = _range([f["loop_error_percent"] for f in converged])
        summary["loop_residual_percent"] = _range([f["loop_residual_percent"] for f in converged])
    if all("profile" in f for f in trials):
        profiled = [f["profile"] for f in trials]
        ok = [f for f in profiled if f["converged"]]
        summary["profile"] = {
            "converged": len(ok),
            "failures": [t["seed"] for t in trials if not t["profile"]["converged"]],
            "parameters": _counts(measured["candidates"], ok),
            "refits": _range([f["refits"] for f in ok]) if ok else None,
            "cpu_per_record_s": _range([f["cpu_s"] * RECORD_S / duration for f in profiled]),
        }
    return summary


def _counts(candidates, converged) -> dict:
    """Per candidate: the fits identifying it, those whose interval holds the truth, those keeping it at its prior."""
    counts = {}
    for name in candidates:
        identified = [f["covered"][name] for f in converged if name in f["covered"]]
        counts[name] = {
            "identified": len(identified),
            "covered": sum(identified),
            "poor": sum(name in f["poor"] for f in converged),
        }
    return counts


def _describe(summary: dict) -> str:
    r = summary["record"]
    return f"{r['runs']} runs, {r['duration_s']:g} s, {r['samples']} samples, {100 * summary['noise']:g} % noise"


def _binomial_interval(k: int, n: int) -> tuple[float, float]:
    """The exact (Clopper-Pearson) 95 % interval of a proportion ``k`` of ``n`` [-]."""
    from scipy.stats import beta

    low = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return low, high


def _entry(name, value, low=None, high=None, *, repeats=1, note="", qualifies=True, label=None) -> dict:
    entry = {
        "name": name,
        "who": "ours",
        "median": value,
        "q1": value if low is None else low,
        "q3": value if high is None else high,
        "repeats": repeats,
        "note": note,
        "qualifies": qualifies,
    }
    if label is not None:
        entry["label"] = label
    return entry


def time_row(summary: dict) -> dict:
    """The row of the CPU time per fit per 10 s of record [s] (median, min - max over the seeds)."""
    t, experiment = summary["cpu_per_record_s"], summary["experiment"]
    note = (
        f"CPU time of the whole fit x {RECORD_S:g} s / {summary['record']['duration_s']:g} s of record, every fit; "
        f"90 % of fits below {t['p90']:.2f} s, the slowest seed {t['worst_seed']}"
    )
    return {
        "id": f"k_{experiment}_time",
        "title": f"(k) identification, {_LABEL[experiment]}: CPU time per fit per {RECORD_S:g} s of record",
        "unit": "s",
        "better": "lower",
        "target": TIME_TARGET_S,
        "target_text": f"≤ {TIME_TARGET_S:g} s per {RECORD_S:g} s record on one core",
        "spread": "min-max",
        "entries": [
            _entry(
                f"fit_{experiment}, default record ({_describe(summary)}), {summary['fits']} seeds",
                t["median"],
                t["min"],
                t["max"],
                repeats=summary["fits"],
                note=note,
            )
        ],
    }


def _fits(n: int) -> str:
    return f"{n} fit" if n == 1 else f"{n} fits"


def _judged(summary: dict, counts: dict) -> bool:
    return counts["identified"] > 0 and counts["identified"] >= JUDGED_FRACTION * summary["converged"]


def coverage_row(summary: dict, profile: bool = False) -> dict:
    """The row of the 95 % intervals' coverage [%], one entry per candidate; the summary rides along. ``profile``:
    the intervals of the fits with the profile likelihood (``summary["profile"]``)."""
    experiment = summary["experiment"]
    counted = summary["profile"] if profile else summary
    failures = [str(seed) for seed in counted["failures"]]
    entries = [
        _entry(
            f"fits converged, of {summary['fits']} seeds",
            100 * counted["converged"] / summary["fits"],
            repeats=summary["fits"],
            note=f"{counted['converged']} of {summary['fits']}"
            + (f"; failed: seeds {', '.join(failures)}" if failures else ""),
            qualifies=False,
        )
    ]
    for name, c in counted["parameters"].items():
        n, k = c["identified"], c["covered"]
        poor = f"poorly identifiable in {_fits(c['poor'])}"
        if n == 0:
            entries.append(_entry(f"{name}: never identified", None, note=poor, qualifies=False, label=name))
            continue
        low, high = _binomial_interval(k, n)
        judged = _judged(counted, c)
        note = (
            f"{k} of {n} intervals hold the truth (exact 95 % interval of the coverage {100 * low:.0f} – "
            f"{100 * high:.0f} %); {poor}" + ("" if judged else "; not judged: identified in too few fits")
        )
        entries.append(
            _entry(f"{name}: identified in {_fits(n)}", 100 * k / n, repeats=n, note=note, qualifies=judged, label=name)
        )
    low, high = COVERAGE_TARGET
    row = {
        "id": f"k_{experiment}_coverage" + ("_profile" if profile else ""),
        "title": f"(k) identification, {_LABEL[experiment]}: 95 % intervals holding the truth"
        + (", with the profile likelihood (--profile)" if profile else ""),
        "unit": "%",
        "better": "higher",
        "target": [low, high],
        "target_text": f"{low:g} to {high:g} % for each parameter identified in at least "
        f"{100 * JUDGED_FRACTION:g} % of the converged fits ({_describe(summary)}, seeds "
        f"{summary['seeds'][0]} to {summary['seeds'][1]})",
        "entries": entries,
    }
    if not profile:
        row["identification"] = summary
    return row


def loop_row(summary: dict) -> dict:
    """The bench's row of the fitted loops' RMS error [% of the run's peak force]."""
    true, recorded = summary["loop_error_percent"], summary["loop_residual_percent"]
    return {
        "id": "k_bench_loops",
        "title": "(k) identification, damper bench test: fitted force-displacement loops",
        "unit": "% of peak force",
        "better": "lower",
        "target": LOOP_TARGET_PERCENT,
        "target_text": f"≤ {LOOP_TARGET_PERCENT:g} % RMS of the peak force",
        "spread": "min-max",
        "entries": [
            _entry(
                "RMS of fitted minus true (noise-free) force, the worst run of each fit",
                true["median"],
                true["min"],
                true["max"],
                repeats=summary["converged"],
                note=f"converged fits of {summary['fits']} seeds",
            ),
            _entry(
                "RMS of recorded minus fitted force (the worst run of each fit)",
                recorded["median"],
                recorded["min"],
                recorded["max"],
                repeats=summary["converged"],
                note="the record's noise itself: 1 % of the file's force range",
                qualifies=False,
            ),
        ],
    }


def rows(pendulum: dict, bench: dict) -> list[dict]:
    """The step's rows from the two summaries."""
    out = [time_row(pendulum), coverage_row(pendulum), time_row(bench), coverage_row(bench)]
    out += [coverage_row(summary, profile=True) for summary in (pendulum, bench) if "profile" in summary]
    if "loop_error_percent" in bench:
        out.append(loop_row(bench))
    return out


def measure(seeds=SEEDS, noise: float = NOISE, workers: int = WORKERS) -> tuple[dict, dict]:
    """The pendulum's and the bench's summaries, fitted in ``workers`` fresh processes (the seeds dealt in turn),
    each with one BLAS and OpenMP thread (:data:`ONE_THREAD`): the CPU time is then one core's."""
    seeds = tuple(seeds)
    with tempfile.TemporaryDirectory(prefix="prosthesis-identify-") as tmp:
        children = []
        for k in range(workers):
            out = Path(tmp) / f"worker{k}.json"
            cmd = [sys.executable, "-m", "benchmarks.row_identify", "--worker", ",".join(map(str, seeds[k::workers]))]
            cmd += ["--noise", repr(noise), "--out", str(out)]
            env = {**os.environ, **ONE_THREAD}
            children.append((subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True), out))
        parts = []
        for child, out in children:
            _, err = child.communicate()
            if child.returncode != 0:
                last = err.strip().splitlines()[-1] if err.strip() else f"exit status {child.returncode}"
                raise RuntimeError(f"benchmarks/row_identify.py worker: {last}")
            parts.append(json.loads(out.read_text()))
    return tuple(
        summarize(
            experiment, {**parts[0][experiment], "fits": [f for p in parts for f in p[experiment]["fits"]]}, noise
        )
        for experiment in ("pendulum", "bench")
    )


def run(seeds=SEEDS, noise: float = NOISE, workers: int = WORKERS) -> list[dict]:
    """The step ``identification`` of ``benchmarks/run.py``: both experiments measured (:func:`measure`), their rows."""
    return rows(*measure(seeds, noise, workers))


def coverage_table(summary: dict) -> str:
    """The per-parameter coverage of one experiment's summary, as text (what docs/identify.md quotes)."""
    t = summary["cpu_per_record_s"]
    lines = [
        f"{_LABEL[summary['experiment']]}: seeds {summary['seeds'][0]} to {summary['seeds'][1]} of the default "
        f"record ({_describe(summary)}), {summary['converged']} of {summary['fits']} fits converged",
        *_count_lines(summary),
    ]
    for seed, reason in summary["failures"].items():
        lines.append(f"seed {seed} failed: {reason}")
    lines.append(
        f"CPU time per fit per {RECORD_S:g} s of record: median {t['median']:.2f} s, 90 % below {t['p90']:.2f} s, "
        f"slowest {t['max']:.2f} s (seed {t['worst_seed']})"
    )
    if "loop_error_percent" in summary:
        e = summary["loop_error_percent"]
        lines.append(
            f"fitted minus true loop, RMS over the run's peak force (worst run of each fit): median {e['median']:.2f} %, "
            f"worst {e['max']:.2f} %"
        )
    if "profile" in summary:
        p = summary["profile"]
        refits, t = p["refits"], p["cpu_per_record_s"]
        lines.append(
            f"with the profile likelihood (--profile): {p['converged']} of {summary['fits']} fits converged"
            + (f" (failed: seeds {', '.join(map(str, p['failures']))})" if p["failures"] else "")
        )
        lines += _count_lines(p)
        if refits is not None:
            lines.append(
                f"refits per fit: median {refits['median']:g}, {refits['min']:g} to {refits['max']:g}; CPU time per "
                f"fit per {RECORD_S:g} s of record: median {t['median']:.2f} s, slowest {t['max']:.2f} s"
            )
    return "\n".join(lines) + "\n"


def _count_lines(counted: dict) -> list[str]:
    lines = [f"{'parameter':<10} {'identified':>10} {'truth inside':>13} {'coverage':>9} {'poorly identifiable':>20}"]
    for name, c in counted["parameters"].items():
        n, k = c["identified"], c["covered"]
        coverage = f"{100 * k / n:7.1f} %" if n else f"{'-':>9}"
        mark = "" if n == 0 or _judged(counted, c) else "  (not judged)"
        lines.append(f"{name:<10} {n:>10} {k:>13} {coverage} {c['poor']:>20}{mark}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=len(SEEDS), help=f"seeds 0..N-1 (default {len(SEEDS)})")
    parser.add_argument("--workers", type=int, default=WORKERS, help=f"processes (default {WORKERS})")
    parser.add_argument(
        "--from-results", action="store_true", help="print the tables of benchmarks/results.json instead of measuring"
    )
    parser.add_argument("--worker", metavar="SEED,SEED,...", help=argparse.SUPPRESS)
    parser.add_argument("--noise", type=float, default=NOISE, help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:  # one process of measure(): both experiments' fits of its seeds, as JSON
        seeds = [int(seed) for seed in args.worker.split(",")]
        measured = {experiment: fits(experiment, seeds, args.noise) for experiment in ("pendulum", "bench")}
        Path(args.out).write_text(json.dumps(measured))
        return 0
    if args.from_results:
        results = json.loads((ROOT / "benchmarks" / "results.json").read_text())
        summaries = [row["identification"] for row in results["rows"] if "identification" in row]
        if not summaries:
            parser.error("benchmarks/results.json has no identification rows (run.py --only identification)")
    else:
        if args.seeds < 1 or args.workers < 1:
            parser.error("--seeds and --workers must be at least 1")
        summaries = list(measure(range(args.seeds), NOISE, args.workers))
    print("\n".join(coverage_table(s) for s in summaries), end="")
    return 0


if __name__ == "__main__":
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
