"""Row (i): sizing the rotary knee: ``prosthesis-sym size-knee --workers 2`` end to end, as ``make`` runs it (the
default grid, three subjects at three cadences, every candidate that passes the free-swing and stance-torque
screens walked with its comparisons, the paper's damper walked too, the table and the figure), in a fresh process.

Target (:data:`TARGET_S`): at most 10 minutes on 2 cores. The note records how many candidates were walked, the
search's verdict (the lightest knee meeting every target, or none) and the machine's load before and after, which
a shared machine makes part of the number.

    python benchmarks/row_size_knee.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: the project root on the path, for benchmarks.timing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import load_average, single_entry  # noqa: E402

__all__ = ["run", "TARGET_S", "WORKERS"]

TARGET_S = 600.0
"""The sizing in at most 10 minutes on 2 cores."""
WORKERS = 2


def verdict(result: dict) -> str:
    """What the search found, in words: the rotary knees walked (of those the grid gave; the paper's damper, the
    candidate without a geometry, is walked beside them), and the chosen knee's label and mass or that none meets
    every target (``size-knee --json``'s document)."""
    candidates = result["candidates"]
    rotary = [c for c in candidates if c["geometry"] is not None]
    walked = sum(1 for c in rotary if c["walked"])
    damper = any(c["walked"] for c in candidates if c["geometry"] is None)
    chosen = result["chosen"]
    if chosen is None:
        found = "no candidate meets every target"
    else:
        knee = candidates[chosen]
        found = f"the lightest meeting every target: {knee['label']}, {knee['mass_kg']:.2f} kg"
    beside = ", and the paper's damper" if damper else ""
    return f"{walked} of {len(rotary)} rotary knees walked{beside}; {found}"


def run(workers: int = WORKERS) -> dict:
    """The row: wall time of one ``size-knee`` [s] (one repeat: it is minutes of work)."""
    load_before = load_average()
    with tempfile.TemporaryDirectory(prefix="prosthesis-size-knee-") as tmp:
        out = Path(tmp)
        cmd = [sys.executable, "-m", "prosthesis_sym", "size-knee", "--workers", str(workers)]
        cmd += ["--plot", str(out / "plot"), "--json", str(out / "sizing.json")]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
        result = json.loads((out / "sizing.json").read_text())
    note = f"{verdict(result)}; load {load_before} before, {load_average()} after"
    return {
        "id": "i_size_knee",
        "title": "(i) sizing the rotary knee, size-knee with its default grid",
        "unit": "s",
        "better": "lower",
        "target": TARGET_S,
        "target_text": f"≤ {TARGET_S:g} s on 2 cores",
        "entries": [
            single_entry(
                f"prosthesis-sym size-knee --workers {workers} (the grid screened, every candidate walked "
                "at 3 subjects x 3 cadences with the comparisons, the table and the figure)",
                wall,
                note,
            )
        ],
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
