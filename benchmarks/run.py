"""``make bench``: measure every row for this toolkit and the peers in one run; write results.json and results.md.

Rows: (a) one call from Python, (b) batched over 10^5 points, (c)
``make generate`` from clean split into derivation, code generation and
compilation, (d) simulations as simulated seconds per wall second at a stated
accuracy (the free leg, the damper, the closed-loop swing with the MR knee), (e)
chains of N = 2..10 segments (this toolkit, Pinocchio, MuJoCo, SymForce; PyDy to N = 5),
(f) peak resident memory, (g) the population sweep
on Dask (``benchmarks/sweep_throughput.py``), (h) one patient's controller end
to end (``benchmarks/row_patient.py``), (i) the sweep with the per-patient
redesign, the population that walks (``benchmarks/row_walk_sweep.py``) and the rotary knee's sizing
(``benchmarks/row_size_knee.py``), (j) the exact read of one
design (``benchmarks/row_exact.py``), (k) the identification of the pendulum and the damper bench test from
50 synthetic records each (``benchmarks/row_identify.py``), (l) one patient from a pendulum record to the C
(``benchmarks/row_patient.py``).
Every timed function is checked against the reference at the same points
first.
"""

from __future__ import annotations

import json
import math
import platform
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    __package__ = "benchmarks"

from benchmarks import (  # noqa: E402
    report,
    row_calls,
    row_exact,
    row_identify,
    row_patient,
    row_simulate,
    row_size_knee,
    row_walk,
    row_walk_sweep,
)
from benchmarks.timing import load_average, run_measured, single_entry  # noqa: E402

HERE = Path(__file__).resolve().parent
CHAIN = tuple(range(2, 11))
PYDY_CHAIN = (2, 3, 4, 5)  # PyDy's KanesMethod + cython build grows too slow for the 5-minute bench beyond
GEN_REPEATS = 3
CHAIN_TARGET_S = 30.0  # generation at N = 10


def _child(*args):
    return run_measured([sys.executable, "-m", "benchmarks.gen_child", *map(str, args)])


def _median(values):
    values = sorted(values)
    return values[len(values) // 2]


def generate_rows(tmp: Path) -> list[dict]:
    runs = [_child("generate", tmp / f"gen{i}") for i in range(GEN_REPEATS)]
    parts = [json.loads(r["stdout"].splitlines()[-1]) for r in runs]
    total = [r["wall_s"] for r in runs]
    pydy = [_child("pydy", 2) for _ in range(GEN_REPEATS)]
    pydy_parts = [json.loads(r["stdout"].splitlines()[-1]) for r in pydy]
    casadi = [_child("casadi_codegen", tmp / f"cc{i}") for i in range(GEN_REPEATS)]
    casadi_parts = [json.loads(r["stdout"].splitlines()[-1]) for r in casadi]

    def entry(name, who, samples, note=""):
        s = sorted(samples)
        return {
            "name": name,
            "who": who,
            "median": _median(s),
            "q1": s[0],
            "q3": s[-1],
            "repeats": len(s),
            "note": note,
        }

    split = {k: _median([p[k] for p in parts]) for k in ("imports_s", "derivation_s", "codegen_s", "compile_s")}
    note = ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in split.items())
    return [
        {
            "id": "c_generate",
            "title": "(c) make generate from clean (+ compile of the library)",
            "unit": "s",
            "better": "lower",
            "target": 5.0,
            "spread": "min-max",
            "entries": [
                entry("prosthesis-sym: whole process", "ours", total, note),
                entry("prosthesis-sym: derivation", "ours", [p["derivation_s"] for p in parts]),
                entry("prosthesis-sym: code generation (all of generated/)", "ours", [p["codegen_s"] for p in parts]),
                entry("prosthesis-sym: compilation", "ours", [p["compile_s"] for p in parts]),
                entry(
                    "PyDy cython backend (derive + generate + compile, in process)",
                    "peer",
                    [p["generation_s"] for p in pydy_parts],
                ),
                entry(
                    "CasADi generate + gcc of leg_ode alone (no derivation)",
                    "peer",
                    [p["generation_s"] for p in casadi_parts],
                ),
            ],
        },
        {
            "id": "f_generate_memory",
            "title": "(f) peak resident memory of make generate (+ compile)",
            "unit": "MB",
            "better": "lower",
            "target": 1024.0,
            "spread": "min-max",
            "entries": [
                entry("prosthesis-sym", "ours", [r["peak_rss_mb"] for r in runs]),
                entry("PyDy cython backend", "peer", [r["peak_rss_mb"] for r in pydy]),
            ],
        },
    ]


def _slope(points: dict) -> float:
    """Least-squares slope of log(value) over log(N)."""
    xs = [math.log(int(n)) for n in points]
    ys = [math.log(v) for v in points.values()]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def chain_rows(tmp: Path) -> list[dict]:
    """Row (e): per N, this toolkit's generation of leg_ode (derive, C, compile) and its one call next to
    Pinocchio's aba and MuJoCo's mj_forward on the same chain (same child process), SymForce's derivation and
    code generation, PyDy's (to N = 5)."""
    data = {"ours": {}, "symforce": {}, "pydy": {}}
    for n in CHAIN:
        r = _child("chain", n, tmp / f"chain{n}")
        data["ours"][n] = {
            **json.loads(r["stdout"].splitlines()[-1]),
            "peak_rss_mb": r["peak_rss_mb"],
            "wall_s": r["wall_s"],
        }
        r = _child("symforce", n, tmp / f"chain{n}" / "reference.json")  # the chain child's reference points
        data["symforce"][n] = {
            **json.loads(r["stdout"].splitlines()[-1]),
            "peak_rss_mb": r["peak_rss_mb"],
            "wall_s": r["wall_s"],
        }
        if n in PYDY_CHAIN:
            r = _child("pydy", n)
            data["pydy"][n] = {
                **json.loads(r["stdout"].splitlines()[-1]),
                "peak_rss_mb": r["peak_rss_mb"],
                "wall_s": r["wall_s"],
            }
    growth = {
        "ours": _slope({n: d["generation_s"] for n, d in data["ours"].items()}),
        "ours_derivation": _slope({n: d["derivation_s"] for n, d in data["ours"].items()}),
        "symforce": _slope({n: d["generation_s"] for n, d in data["symforce"].items()}),
        "pydy": _slope({n: d["generation_s"] for n, d in data["pydy"].items()}),
    }
    return [
        {
            "id": "e_chains",
            "title": "(e) chains of N segments",
            "data": data,
            "growth_exponent": growth,
            "target": {"n10_generation_s_max": CHAIN_TARGET_S, "natural_faster_than_pinocchio": True},
        }
    ]


def simulation_memory_row() -> dict:
    entries = []
    for what, name in (
        ("leg", "free leg 10 s (StepAccumulator RK4)"),
        ("damper", "damper 2 s (simulate_cycle)"),
        ("gait", "closed-loop swing 0.4 s (simulate_swing, semi-active)"),
    ):
        runs = [_child("simulate", what) for _ in range(3)]
        s = sorted(r["peak_rss_mb"] for r in runs)
        entries.append(
            {
                "name": f"prosthesis-sym {name}, whole process",
                "who": "ours",
                "median": _median(s),
                "q1": s[0],
                "q3": s[-1],
                "repeats": 3,
                "note": "",
            }
        )
    return {
        "id": "f_sim_memory",
        "title": "(f) peak resident memory of the simulations",
        "unit": "MB",
        "better": "lower",
        "target": None,
        "spread": "min-max",
        "entries": entries,
    }


SWEEP_SUBJECTS = 200
SWEEP_FULL = 1000


def sweep_rows(subjects: int = SWEEP_SUBJECTS, full: int = SWEEP_FULL) -> list[dict]:
    """Row (g) from ``benchmarks.sweep_throughput.run``: subjects/s with 1 and 2 workers, their ratio, and the
    wall time of a ``full``-subject ``prosthesis-sym sweep`` (or a "not available yet" row without the script)."""
    title = "(g) population sweep on Dask"
    try:
        from benchmarks import sweep_throughput
    except ImportError as exc:
        return [
            {
                "id": "g_sweep",
                "title": title,
                "unit": "subjects/s",
                "better": "higher",
                "target": None,
                "entries": [],
                "status": "not available yet",
                "note": f"benchmarks/sweep_throughput.py: {exc}",
            }
        ]
    r = sweep_throughput.run(subjects=subjects, full=full)
    best = f"best of {r['repeats']} sweeps of {r['subjects']} subjects on one warmed LocalCluster"
    tables = "the 1- and 2-worker tables are identical" if r["identical"] else "**the 1- and 2-worker tables DIFFER**"
    rows = [
        {
            "id": "g_sweep_rate",
            "title": f"{title}, throughput",
            "unit": "subjects per s",
            "better": "higher",
            "target": None,
            "sweep": r,
            "entries": [
                single_entry("prosthesis-sym sweep, 1 worker process", r["per_s_1"], best),
                single_entry("prosthesis-sym sweep, 2 worker processes", r["per_s_2"], tables),
            ],
        },
        {
            "id": "g_sweep_speedup",
            "title": f"{title}, 2 workers over 1",
            "unit": "×",
            "better": "higher",
            "target": r["speedup_target"],
            "target_text": f"≥ {r['speedup_target']:g}× on 2 workers",
            "entries": [single_entry("prosthesis-sym sweep, subjects/s with 2 workers / with 1", r["speedup"])],
        },
    ]
    if r.get("full_wall_s") is not None:
        rows.append(
            {
                "id": "g_sweep_full",
                "title": f"{title}, {r['full_subjects']} subjects end to end",
                "unit": "s",
                "better": "lower",
                "target": r["full_target_s"],
                "target_text": f"< {r['full_target_s']:g} s",
                "entries": [
                    single_entry(
                        f"prosthesis-sym sweep --subjects {r['full_subjects']} --workers 2 "
                        "(cluster start, design, sweep, table, summary, figures)",
                        r["full_wall_s"],
                    )
                ],
            }
        )
    return rows


def _slack_note(slacks: dict) -> str:
    """What the exact read of every chosen design says of the slacks the sweep's rows state."""
    n, short, differ = slacks["subjects"], slacks["short"], slacks["verdicts_differ"]
    text = f"every chosen design read again exactly: {n - short} of {n} meet by at least the slack their row states"
    return text + ("" if not differ else f"; **{differ} rows' verdict is not their slacks'**")


def redesign_row(subjects: int = SWEEP_FULL) -> dict:
    """Row (i): ``prosthesis-sym sweep --redesign --subjects 1000 --workers 2``, end to end."""
    from benchmarks import sweep_throughput

    r = sweep_throughput.redesign(subjects)
    return {
        "id": "i_redesign",
        "title": f"(i) population sweep with the per-patient redesign, {subjects} subjects",
        "unit": "s",
        "better": "lower",
        "target": r["target_s"],
        "target_text": f"≤ {r['target_s']:g} s on 2 cores",
        "entries": [
            single_entry(
                f"prosthesis-sym sweep --redesign --subjects {subjects} --workers 2 (the rule's global and robust "
                "search per subject, its designs on 64 perturbed legs)",
                r["wall_s"],
                _slack_note(r["slacks"]),
            )
        ],
    }


class StepProgress:
    """The bench's progress bar (tqdm, on a terminal only), its ETA from the previous run's step times.

    The steps differ in cost by a factor of 50 (one call: seconds; chains:
    minutes), so a rate per step would be no estimate at all. The bar instead
    advances by each step's wall time in the last run (``results.json``,
    ``meta.step_wall_s``) and tqdm's ETA is then "the rest of the last run,
    scaled by how this run compares": honest within the machine's noise.
    Without a previous run it counts steps and shows no ETA. Off a terminal
    it prints one line per finished step instead.
    """

    def __init__(self, labels, previous: dict[str, float] | None, stream=None):
        from tqdm import tqdm

        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        known = previous is not None and all(label in previous for label in labels)
        self.weights = {label: max(float(previous[label]), 0.1) if known else 1.0 for label in labels}
        bar_format = (
            "{desc}: {percentage:3.0f}% of the last run's time [{elapsed}<{remaining}]"
            if known
            else "{desc}: {n:.0f}/{total:.0f} steps [{elapsed}]"
        )
        self.bar = tqdm(
            total=sum(self.weights.values()),
            file=self.stream,
            disable=not self.tty,
            desc="bench",
            smoothing=0,
            dynamic_ncols=True,
            bar_format=bar_format,
        )

    def start(self, label: str) -> None:
        self.bar.set_description_str(f"bench ({label})")

    def done(self, label: str, seconds: float) -> None:
        self.bar.update(self.weights[label])
        if not self.tty:
            print(f"bench: {label} done in {seconds:.1f} s", file=self.stream, flush=True)

    def close(self) -> None:
        self.bar.close()


def _previous_step_times() -> dict[str, float] | None:
    try:
        return json.loads((HERE / "results.json").read_text())["meta"]["step_wall_s"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


STEP_ROWS = {
    "one call": lambda tmp: row_calls.one_call_rows(),
    "batched": lambda tmp: row_calls.batched_rows(),
    "generate": generate_rows,
    "free leg": lambda tmp: [row_simulate.free_leg_row()],
    "damper": lambda tmp: [row_simulate.damper_row()],
    "gait": lambda tmp: [row_simulate.gait_row()],
    "chains": chain_rows,
    "simulation memory": lambda tmp: [simulation_memory_row()],
    "population sweep": lambda tmp: sweep_rows(),
    "exact read": lambda tmp: [row_exact.run()],
    "one patient": lambda tmp: [row_patient.run()],
    "walking": lambda tmp: row_walk.run(),
    "walk sweep": lambda tmp: [row_walk_sweep.run(), row_walk_sweep.run(knee="rotary")],
    "sizing": lambda tmp: [row_size_knee.run()],
    "redesign sweep": lambda tmp: [redesign_row()],
    "identification": lambda tmp: row_identify.run(),
    "identified patient": lambda tmp: [row_patient.run_identified()],
}
"""The bench's steps in the order they run (``--only`` names some of them): label -> rows measured now, given the
run's scratch folder."""
STEPS = tuple(STEP_ROWS)


def _step(label: str, tmp: Path):
    """The rows of the step ``label`` (a name of :data:`STEPS`), measured now."""
    return STEP_ROWS[label](tmp)


def merged_rows(previous: list[dict], measured: list[dict]) -> list[dict]:
    """``previous`` rows with each row of ``measured`` in the place of the one of its id; new ids at the end."""
    fresh = {row["id"]: row for row in measured}
    rows = [fresh.pop(row["id"], row) for row in previous]
    return rows + [row for row in measured if row["id"] in fresh]


def _arguments(argv):
    from prosthesis_sym.cli import OneLineParser

    parser = OneLineParser(
        prog="benchmarks/run.py",
        description="Measure every row (make bench), or with --only the rows of some steps, which replace "
        "those rows of the last results.json (the rest is kept, and the table says which steps were rerun).",
    )
    parser.add_argument(
        "--only", nargs="+", choices=STEPS, metavar="STEP", help=f"steps to rerun, of: {', '.join(STEPS)}"
    )
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = _arguments(argv)
    previous = None
    if args.only:
        try:
            previous = json.loads((HERE / "results.json").read_text())
        except (OSError, ValueError) as exc:
            print(f"benchmarks/run.py: --only needs a whole run's results.json first ({exc})", file=sys.stderr)
            return 2
    labels = [label for label in STEPS if not args.only or label in args.only]
    t0 = time.perf_counter()
    load_before = load_average()
    rows = []
    with tempfile.TemporaryDirectory(prefix="prosthesis-bench-") as tmp:
        tmp = Path(tmp)
        progress = StepProgress(labels, _previous_step_times())
        step_wall = {}
        try:
            for label in labels:
                progress.start(label)
                ts = time.perf_counter()
                rows += _step(label, tmp)
                step_wall[label] = round(time.perf_counter() - ts, 2)
                progress.done(label, step_wall[label])
        finally:
            progress.close()
    import casadi
    import numpy
    import pydy
    import scipy
    import sympy

    versions = {
        "sympy": sympy.__version__,
        "casadi": casadi.__version__,
        "pydy": pydy.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
    }
    for dist in ("pin", "mujoco", "symforce"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "absent"
    run_meta = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": report.cpu_count(),
        "cpu": report.cpu_model(),
        "versions": versions,
        "bench_wall_s": time.perf_counter() - t0,
        "step_wall_s": step_wall,
        "load_before": load_before,
        "load_after": load_average(),
    }
    if previous is None:
        results = {"meta": run_meta, "rows": rows}
    else:
        meta = dict(previous["meta"])
        meta["step_wall_s"] = {**meta.get("step_wall_s", {}), **step_wall}
        reruns = [  # an earlier rerun keeps the steps not measured again now
            {**r, "steps": [step for step in r["steps"] if step not in labels]} for r in meta.get("reruns", [])
        ]
        reruns = [r for r in reruns if r["steps"]]
        reruns.append(
            {
                "steps": labels,
                "wall_s": run_meta["bench_wall_s"],
                "load_before": load_before,
                "load_after": run_meta["load_after"],
                "versions": versions,
            }
        )
        meta["reruns"] = reruns
        results = {"meta": meta, "rows": merged_rows(previous["rows"], rows)}
    from prosthesis_sym.files import output_set, write_atomic

    with output_set():  # the two land together: results.md is always the table of results.json
        write_atomic(HERE / "results.json", json.dumps(results, indent=1) + "\n")
        write_atomic(HERE / "results.md", report.markdown(results))
    print((HERE / "results.md").read_text())
    print(f"bench: wrote {HERE / 'results.json'} and results.md in {run_meta['bench_wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
