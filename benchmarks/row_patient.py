"""Rows (h) and (l): one patient's controller end to end, from the height and mass, and from a pendulum record.

(h) ``prosthesis-sym design`` for one patient (search, every verification, C, no figures).

What one run does: the paper's designs, the per-patient rule's global stage
(a Sobol scan of the box) and its local polish, the robust polish over the
perturbed legs, and every design verified on the linear loop, the nonlinear
leg and the 64 perturbed legs (linear and nonlinear), the chosen design's C
written. Target: at most 5 s on one core. Each repeat runs the
command in a fresh process (``taskset`` to one core where available), so that
the imports, the loading of the generated functions and of the compiled loop
are counted as a user meets them; the compiled libraries are built once before
the timed repeats (a user's first run builds them into the cache).

(l) the patient as measured: ``prosthesis-sym identify`` of the pendulum test's record (``simulate pendulum``'s
default, written once before the timed repeats), then ``design --identified`` of the file it wrote, with the C:
both commands, each in a fresh process on one core, timed together. Target: at most :data:`IDENTIFIED_TARGET_S`.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["run", "run_identified", "TARGET_S", "IDENTIFIED_TARGET_S", "REPEATS"]

TARGET_S = 5.0
IDENTIFIED_TARGET_S = 10.0
REPEATS = 3
SUBJECT = ("1.77", "80")


def _one_core(*args: str) -> list[str]:
    """``python -m prosthesis_sym ARGS`` on one core (``taskset`` where available)."""
    taskset = shutil.which("taskset")
    return ([taskset, "-c", "0"] if taskset else []) + [sys.executable, "-m", "prosthesis_sym", *args]


def _command(out: Path, *extra: str) -> list[str]:
    subject = ("--height", SUBJECT[0], "--mass", SUBJECT[1])
    return _one_core("design", *subject, *extra, "--json", str(out / "patient.json"), "--c-out", str(out / "c"))


def _identify(out: Path) -> list[str]:
    return _one_core(
        "identify", str(out / "rec.csv"), "--height", SUBJECT[0], "--mass", SUBJECT[1], "--out", str(out / "fit.toml")
    )


def _timed(commands: list[list[str]], repeats: int) -> list[float]:
    """Wall time [s] of ``commands`` run one after the other, once untimed (builds the compiled loop) and then
    ``repeats`` times."""
    for cmd in commands:
        subprocess.run(cmd, check=True, capture_output=True)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for cmd in commands:
            subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return times


def _row(row_id: str, title: str, target: float, name: str, note: str, times: list[float]) -> dict:
    """The row of one timed entry: median, spread (min - max), the target."""
    s = sorted(times)
    entry = {"name": name, "who": "ours", "median": s[len(s) // 2], "q1": s[0], "q3": s[-1]}
    return {
        "id": row_id,
        "title": title,
        "unit": "s",
        "better": "lower",
        "target": target,
        "target_text": f"≤ {target:g} s on one core",
        "spread": "min-max",
        "entries": [{**entry, "repeats": len(times), "note": note}],
    }


def run(repeats: int = REPEATS) -> dict:
    """Row (h): median, spread and whether the target is met (one core, fresh process per repeat)."""
    with tempfile.TemporaryDirectory(prefix="prosthesis-patient-") as tmp:
        times = _timed([_command(Path(tmp))], repeats)
    return _row(
        "h_patient",
        "(h) one patient's controller, end to end",
        TARGET_S,
        f"prosthesis-sym design --height {SUBJECT[0]} --mass {SUBJECT[1]} --json --c-out (one core, fresh process)",
        "global and local search, nominal and 64 perturbed legs verified (linear and nonlinear), C written",
        times,
    )


def run_identified(repeats: int = REPEATS) -> dict:
    """Row (l): identify a pendulum record, then design on it with the C (one core, fresh processes)."""
    with tempfile.TemporaryDirectory(prefix="prosthesis-identified-") as tmp:
        out = Path(tmp)
        record = _one_core("simulate", "pendulum", "--height", SUBJECT[0], "--mass", SUBJECT[1])
        subprocess.run([*record, "--csv", str(out / "rec.csv")], check=True, capture_output=True)
        times = _timed([_identify(out), _command(out, "--identified", str(out / "fit.toml"))], repeats)
    return _row(
        "l_identified_patient",
        "(l) one patient from a pendulum record, end to end",
        IDENTIFIED_TARGET_S,
        f"prosthesis-sym identify rec.csv, then design --height {SUBJECT[0]} --mass {SUBJECT[1]} "
        "--identified fit.toml --json --c-out (one core, fresh processes)",
        "the pendulum test's default record (9 s) fitted; the design's perturbed legs from the fit's ellipsoid",
        times,
    )


if __name__ == "__main__":
    print(run())
    print(run_identified())
