"""Rows (i): the population that walks: ``prosthesis-sym sweep --walk --subjects 1000 --workers 2 [--knee rotary]``
end to end, as a user runs it (cluster start, the sample, ten strides of every subject with the phase-aware knee and
the two passive baselines, the faulted walk, the table, the summary and the figures), in a fresh process; on the
paper's damper and on the rotary MR knee.

Targets (:data:`TARGETS_S`): at most 10 minutes on 2 cores on the damper, 5 minutes on the rotary knee. The note
records the sweep's own wall time (``run.wall_time_s`` of summary.json: the walks alone) and the machine's load
before and after, which a shared machine makes part of the number.

    python benchmarks/row_walk_sweep.py [--subjects 1000] [--knee paper|rotary]

With ``PSYM_BENCH_KEEP=DIR`` in the environment the sweep's ``summary.txt`` is kept as ``DIR/walk_<knee>.txt``
(the docs quote it; the timed run is the one quoted).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: the project root on the path, for benchmarks.timing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import load_average, single_entry  # noqa: E402

__all__ = ["run", "TARGETS_S", "SUBJECTS", "WORKERS"]

TARGETS_S = {"paper": 600.0, "rotary": 300.0}
"""1000 subjects in at most 10 minutes on 2 cores on the paper's damper, 5 minutes on the rotary knee."""
SUBJECTS = 1000
WORKERS = 2


def run(subjects: int = SUBJECTS, workers: int = WORKERS, knee: str = "paper") -> dict:
    """The row of ``knee``: wall time of one ``sweep --walk`` [s] (one repeat: it is minutes of work)."""
    target = TARGETS_S[knee]
    load_before = load_average()
    with tempfile.TemporaryDirectory(prefix="prosthesis-walk-sweep-") as tmp:
        out = Path(tmp) / "sweep"
        cmd = [sys.executable, "-m", "prosthesis_sym", "sweep", "--walk", "--subjects", str(subjects), "--seed", "1"]
        cmd += ["--workers", str(workers), "--knee", knee, "--out", str(out)]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
        summary = json.loads((out / "summary.json").read_text())
        keep = os.environ.get("PSYM_BENCH_KEEP")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)
            (Path(keep) / f"walk_{knee}.txt").write_text((out / "summary.txt").read_text())
    sweep = summary["run"]
    note = (
        f"walks {sweep['wall_time_s']:.0f} s ({sweep['subjects_per_s']:.2f} subjects/s, batches of "
        f"{sweep['batch_size']}); semi-active walks {100 * summary['walks']['semi_active']:.1f} %, after the fault "
        f"{100 * summary['fault']['still_walks']:.1f} %"
        + (
            f", within every per-walk target {100 * summary['within_targets']['semi_active']:.1f} % "
            f"({100 * summary['fitting']['scheduled_within_targets']:.1f} % on the schedule's settings alone)"
            if summary.get("fitting")
            else ""
        )
        + f"; load {load_before} before, {load_average()} after"
    )
    rotary = knee == "rotary"
    return {
        "id": "i_walk_sweep_rotary" if rotary else "i_walk_sweep",
        "title": f"(i) walking: the population that walks, {subjects} subjects" + (", rotary knee" if rotary else ""),
        "unit": "s",
        "better": "lower",
        "target": target,
        "target_text": f"≤ {target:g} s on {workers} cores",
        "entries": [
            single_entry(
                f"prosthesis-sym sweep --walk{' --knee rotary' if rotary else ''} --subjects {subjects} "
                f"--workers {workers} (10 strides x 3 controllers + the faulted stride per subject"
                + (", a fitting session where the schedule's settings miss a target" if rotary else "")
                + ", the loop in C)",
                wall,
                note,
            )
        ],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--subjects", type=int, default=SUBJECTS)
    p.add_argument("--knee", choices=tuple(TARGETS_S), default="paper")
    args = p.parse_args(argv)
    row = run(args.subjects, knee=args.knee)
    print(json.dumps(row, indent=1))
    return 0 if row["entries"][0]["median"] <= row["target"] else 1


if __name__ == "__main__":
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
