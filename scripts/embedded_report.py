#!/usr/bin/env python3
"""The generated knee controller on emulated Cortex-M4F and Cortex-M0+: size, stack, instructions per step.

    python scripts/embedded_report.py [--steps N] [--json FILE]

For each target (QEMU ``mps2-an386`` Cortex-M4F, ``microbit`` Cortex-M0 running Cortex-M0+ code) and precision
(float, double): cross-compiles ``generated/c/knee_controller.c`` strict with ``-O2``, records
``arm-none-eabi-size`` of the object and its ``-fstack-usage`` lines, replays the closed-loop semi-active swing
and the fault sequences on the target and checks the output against the host build and the Python controller
bit for bit, then traces the first ``N`` swing samples instruction by instruction (default: the whole swing)
for the executed instructions, the cycle estimate and the measured stack depth of ``psym_knee_step`` (callees
and libgcc's soft-float routines included). Prints a Markdown table; ``--json`` writes the numbers.

Bad arguments give one line on stderr and exit status 2; a missing tool or a failed build or run gives one
line and exit status 1. Nothing is written but the JSON (atomically, after everything ran).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np

from prosthesis_sym.codegen.controller_c import config_fields
from prosthesis_sym.control.knee import MODE_CODES
from prosthesis_sym.files import write_atomic
from tests import embedded_support as es
from tests.knee_c import PRECISIONS

log = logging.getLogger("embedded_report")

ASSUMPTIONS = ("zero wait states (code and data in single-cycle memory: on a real part, flash at these clocks "
               "needs a cache/accelerator or adds wait states), no interrupt during the step (no FPU lazy "
               "stacking), loads counted at 2 cycles, a taken branch at 2-3 cycles (M4) or 2 (M0+, BL 3), "
               "the M0+ single-cycle multiplier; instruction timings of the Cortex-M4 and Cortex-M0+ TRMs")


def measure(workdir: Path, steps: int | None) -> list[dict]:
    """Every target and precision: build, replay, compare, trace; one dict each."""
    config = es.default_config("semi-active")
    mode, real_fields = MODE_CODES[config.mode], len(config_fields(config))
    results = []
    for precision in PRECISIONS:
        single = precision == "float"
        pdir = workdir / precision
        (pdir / "traced").mkdir(parents=True)
        swing = es.swing_rows(config, single)
        rows = swing + es.fault_rows(config)
        traced = swing if steps is None else swing[:steps]
        es.write_header(pdir / "replay_data.h", rows, mode, real_fields)
        es.write_header(pdir / "traced" / "replay_data.h", traced, mode, real_fields)
        mirror = es.mirror_lines(config, rows, single, mode)
        host = es.run_host(pdir, precision, pdir)
        for target in es.TARGETS.values():
            log.info("%s %s", target.name, precision)
            build = es.compile_controller(target, precision, pdir)
            lines = es.run_qemu(target, es.link_replay(build, pdir, pdir, "replay"))
            elf = es.link_replay(build, pdir / "traced", pdir / "traced", "traced")
            dis = es.disassemble(elf)
            traced_lines, calls = es.run_traced(target, elf, pdir / "traced", dis)
            instructions = np.array([len(c) - 1 for c in calls])
            cycles = np.array([es.cycles(c, dis, target.name) for c in calls])
            usage = es.stack_usage(build.stack_usage)
            deepest = max(usage, key=lambda name: usage[name][0])
            budget = target.clock_hz * config.Ts
            results.append({
                "target": target.name, "machine": target.machine, "precision": precision,
                "cpu_flags": list(target.cpu), "size": es.code_size(build.obj),
                "stack_su": {"psym_knee_step": usage["psym_knee_step"][0], "deepest": [deepest, usage[deepest][0]],
                             "lines": {k: v[0] for k, v in usage.items()}},
                "stack_measured_max": max(es.stack_depth(c, dis) for c in calls),
                "steps_traced": len(calls),
                "instructions": {"mean": float(instructions.mean()), "max": int(instructions.max()),
                                 "min": int(instructions.min())},
                "cycles": {"mean": float(cycles.mean()), "max": int(cycles.max())},
                "clock_hz": target.clock_hz, "budget_cycles": budget,
                "budget_share_max": float(cycles.max() / budget),
                "records": len(rows),
                "target_equals_host": lines == host, "host_equals_python": host == mirror,
                "traced_run_equals_python": traced_lines == mirror[:len(traced)] + [f"end {len(traced)}"],
            })
    return results


def table(results: list[dict]) -> str:
    head = ("| target | precision | text / data / bss [B] | stack: step frame / deepest frame / measured [B] "
            "| instructions per step mean / max | cycles per step max (est.) | share of 1 ms | bit-identical |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in results:
        s, st = r["size"], r["stack_su"]
        same = "yes" if r["target_equals_host"] and r["host_equals_python"] and r["traced_run_equals_python"] \
            else "**no**"
        lines.append(
            f"| {r['target']} ({r['machine']}) | {r['precision']} | {s['text']} / {s['data']} / {s['bss']} "
            f"| {st['psym_knee_step']} / {st['deepest'][1]} ({st['deepest'][0]}) / {r['stack_measured_max']} "
            f"| {r['instructions']['mean']:.0f} / {r['instructions']['max']} "
            f"| {r['cycles']['max']} at {r['clock_hz'] / 1e6:.0f} MHz "
            f"| {100 * r['budget_share_max']:.2f} % | {same} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=None, help="swing samples to trace (default: all)")
    parser.add_argument("--json", type=Path, default=None, help="write the numbers here")
    args = parser.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        print(f"error: --steps must be a positive integer, got {args.steps}", file=sys.stderr)
        return 2
    if args.json is not None and not args.json.parent.is_dir():
        print(f"error: --json: no folder {args.json.parent}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    missing = es.missing_tools()
    if missing:
        print(f"error: missing {', '.join(missing)} (install {es.DEBIAN_PACKAGES})", file=sys.stderr)
        return 1
    try:
        with tempfile.TemporaryDirectory(prefix="psym_embedded_") as tmp:
            results = measure(Path(tmp), args.steps)
    except (RuntimeError, OSError) as exc:
        print(f"error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return 1
    print(table(results))
    print()
    print(f"Cycle estimate assumptions: {ASSUMPTIONS}.")
    if args.json is not None:
        write_atomic(args.json, json.dumps({"assumptions": ASSUMPTIONS, "results": results}, indent=2) + "\n")
    return 0 if all(r["target_equals_host"] and r["host_equals_python"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
