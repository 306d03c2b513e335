"""The Markdown table of results.json: medians, spread, ratio to the best peer, target met or missed."""

from __future__ import annotations

import os

__all__ = ["markdown", "cpu_count", "cpu_model"]


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def _fmt(v: float) -> str:
    if v is None:
        return "–"
    if v >= 100:
        return f"{v:.0f}"
    if v >= 10:
        return f"{v:.1f}"
    return f"{v:.3g}"


def _verdict(row, best_ours):
    target = row.get("target")
    if target is None or best_ours is None:
        return "–"
    lower = row["better"] == "lower"
    met = best_ours["median"] <= target if lower else best_ours["median"] >= target
    if met:
        return f"met ({_fmt(best_ours['median'])} {'≤' if lower else '≥'} {_fmt(target)})"
    by = best_ours["median"] / target if lower else target / best_ours["median"]
    return f"**missed** by {by:.2f}× ({_fmt(best_ours['median'])} vs {_fmt(target)})"


def _table_row(row):
    peers = [e for e in row["entries"] if e["who"] == "peer"]
    lower = row["better"] == "lower"
    best_peer = (min if lower else max)(peers, key=lambda e: e["median"]) if peers else None
    eligible = [e for e in row["entries"] if e["who"] == "ours" and e.get("qualifies", True)
                and not e["name"].endswith(("derivation", "code generation (all of generated/)", "compilation"))]
    best_ours = (min if lower else max)(eligible, key=lambda e: e["median"]) if eligible else None
    lines = []
    for e in row["entries"]:
        if best_peer is None:
            ratio = "–"
        else:
            r = e["median"] / best_peer["median"]
            ratio = f"{r:.2f}×" if lower else f"{r:.2f}×"
        spread = f"{_fmt(e['q1'])} – {_fmt(e['q3'])}"
        mark = " ★" if e is best_ours else ""
        note = e.get("note", "")
        if "check_error" in e and "error" not in note:
            note = (note + "; " if note else "") + f"check {e['check_error']:.0e}"
        lines.append(f"| {row['title'] if not lines else ''} | {e['name']}{mark} | {e['who']} | "
                     f"{_fmt(e['median'])} | {spread} | {ratio} | {note} |")
    return lines, _verdict(row, best_ours), row.get("target_text")


def _load_text(meta) -> str:
    before, after = meta.get("load_before"), meta.get("load_after")
    if not before or not after:
        return ""
    return (f" (1-minute load average {before[0]:g} before, {after[0]:g} after: above the core count, other "
            "processes shared the machine)" if max(before[0], after[0]) > meta["cpus"] else
            f" (1-minute load average {before[0]:g} before, {after[0]:g} after)")


def markdown(results: dict) -> str:
    meta = results["meta"]
    v = meta["versions"]
    out = [f"Measured by `make bench` on {meta['cpus']} cores ({meta['cpu']}), Python {meta['python']}, "
           f"sympy {v['sympy']}, casadi {v['casadi']}, pydy {v['pydy']}, numpy {v['numpy']}, scipy {v['scipy']}; "
           f"whole run {meta['bench_wall_s']:.0f} s{_load_text(meta)}. Median of repeated runs; spread is the interquartile "
           "range (min – max for the process rows); ratio is the median over the best peer's "
           "(lower is better for times and memory, higher for simulation speed). ★ marks the best "
           "entry of this toolkit that qualifies for the target.", ""]
    out += ["| row | implementation | who | median | spread | ratio to best peer | notes |",
            "|---|---|---|---|---|---|---|"]
    verdicts = []
    for row in results["rows"]:
        if row["id"] == "e_chains":
            continue
        if row.get("status"):
            out.append(f"| {row['title']} | {row['status']} | – | – | – | – | {row.get('note', '')} |")
            verdicts.append((row["title"], row["status"]))
            continue
        lines, verdict, text = _table_row(row)
        out += lines
        out[-len(lines)] = out[-len(lines)].replace(f"| {row['title']} |", f"| {row['title']} [{row['unit']}] |", 1)
        verdicts.append((row["title"], verdict + (f"; target: {text}" if text and verdict != "–" else "")))
    chains = next((r for r in results["rows"] if r["id"] == "e_chains"), None)
    if chains:
        out += ["", "Chains of N segments (row e): generation = derivation + code generation + compilation of "
                "the leg's functions, in one fresh process; one call of the compiled leg_ode.", "",
                "| N | prosthesis-sym generation [s] (derive / codegen / compile) | peak RSS [MB] | one call "
                "[µs] (call() / f(x, u)) | PyDy cython generation [s] | PyDy peak RSS [MB] | PyDy one call [µs] |",
                "|---|---|---|---|---|---|---|"]
        for n, o in chains["data"]["ours"].items():
            p = chains["data"]["pydy"][n]
            out.append(f"| {n} | {_fmt(o['generation_s'])} ({_fmt(o['derivation_s'])} / {_fmt(o['codegen_s'])} / "
                       f"{_fmt(o['compile_s'])}) | {_fmt(o['peak_rss_mb'])} | {_fmt(o['one_call_us'])} / "
                       f"{_fmt(o['one_call_copy_us'])} | {_fmt(p['generation_s'])} | {_fmt(p['peak_rss_mb'])} | "
                       f"{_fmt(p['one_call_us'])} |")
        g = chains["growth_exponent"]
        n5 = chains["data"]["ours"].get("5", chains["data"]["ours"].get(5))
        ok = g["ours"] <= 3.0 and n5["generation_s"] < 30.0
        out += ["", f"Generation time grows as N^{g['ours']:.2f} for this toolkit (PyDy: N^{g['pydy']:.2f}), "
                f"least-squares slope of log time over log N for N = 2..5; N = 5 takes "
                f"{n5['generation_s']:.1f} s. Target (≤ N^3, N = 5 under 30 s): {'met' if ok else '**missed**'}."]
        verdicts.append(("(e) growth with N", "met" if ok else "missed"))
    out += ["", "| target | verdict |", "|---|---|"]
    out += [f"| {t} | {v} |" for t, v in verdicts]
    return "\n".join(out) + "\n"
