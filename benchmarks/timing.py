"""Timing and peak-memory helpers shared by the rows."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
import timeit
from pathlib import Path

__all__ = ["Timing", "time_call", "time_once", "run_measured", "load_average", "single_entry", "ROOT"]

ROOT = Path(__file__).resolve().parents[1]


def load_average() -> list[float] | None:
    """The machine's 1-, 5- and 15-minute load averages, rounded to 0.01 (None where the OS has none): a row
    that runs for minutes states them before and after, since a shared machine makes them part of its number."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def single_entry(name: str, value: float, note: str = "") -> dict:
    """A row's entry of this toolkit measured once (a run of minutes): ``value`` is its median and its spread."""
    return {"name": name, "who": "ours", "median": value, "q1": value, "q3": value, "repeats": 1, "note": note}


class Timing(dict):
    """``{"median": s, "q1": s, "q3": s, "min": s, "repeats": k}`` for one timed quantity [s]."""


def _summary(samples: list[float]) -> Timing:
    samples = sorted(samples)
    q = statistics.quantiles(samples, n=4) if len(samples) > 1 else [samples[0]] * 3
    return Timing(median=statistics.median(samples), q1=q[0], q3=q[2], min=samples[0], repeats=len(samples))


def time_call(func, target: float = 0.02, repeats: int = 15) -> Timing:
    """Median per-call time of ``func()`` over ``repeats`` runs of a loop lasting about ``target`` seconds."""
    timer = timeit.Timer(func)
    number, elapsed = 1, timer.timeit(1)
    while elapsed < target / 4 and number < 10**7:
        number *= 4
        elapsed = timer.timeit(number)
    number = max(1, int(number * target / max(elapsed, 1e-9)))
    return _summary([t / number for t in timer.repeat(repeats, number)])


def time_once(func, repeats: int = 7) -> tuple[Timing, object]:
    """Median wall time of single calls of ``func()`` (for calls of milliseconds and more)."""
    samples, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = func()
        samples.append(time.perf_counter() - t0)
    return _summary(samples), result


def run_measured(args: list[str], timeout: float = 300.0, env: dict | None = None) -> dict:
    """Run ``python -m benchmarks.memory ARGS`` and return ``{"wall_s", "peak_rss_mb", "stdout"}``.

    The wrapper runs ARGS as its only child and reports
    ``getrusage(RUSAGE_CHILDREN).ru_maxrss``: the peak resident memory of
    ARGS (and anything it waited for, e.g. the C compiler), isolated from
    every other row.
    """
    cmd = [sys.executable, "-m", "benchmarks.memory", "--", *args]
    proc = subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env={**os.environ, **(env or {})}
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed:\n{proc.stderr[-3000:]}")
    *body, last = proc.stdout.rstrip("\n").split("\n")
    info = json.loads(last)
    info["stdout"] = "\n".join(body)
    return info
