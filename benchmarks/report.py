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


def _band_verdict(row, low, high):
    """A band target (a coverage's 90 to 99 %): met when every qualifying entry of ours lies in [low, high]."""
    judged = [e for e in row["entries"] if e["who"] == "ours" and e.get("qualifies", True)]
    if not judged:
        return "–"
    outside = [e for e in judged if not low <= e["median"] <= high]
    if not outside:
        return f"met (all {len(judged)} in [{_fmt(low)}, {_fmt(high)}])"
    names = ", ".join(f"{e.get('label', e['name'])} {_fmt(e['median'])}" for e in outside)
    return f"**missed** ({names} outside [{_fmt(low)}, {_fmt(high)}])"


def _verdict(row, best_ours):
    target = row.get("target")
    if isinstance(target, (list, tuple)):
        return _band_verdict(row, *target)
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
    eligible = [
        e
        for e in row["entries"]
        if e["who"] == "ours"
        and e.get("qualifies", True)
        and not e["name"].endswith(("derivation", "code generation (all of generated/)", "compilation"))
    ]
    band = isinstance(row.get("target"), (list, tuple))  # every entry is judged, none is the best
    best_ours = (min if lower else max)(eligible, key=lambda e: e["median"]) if eligible and not band else None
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
        lines.append(
            f"| {row['title'] if not lines else ''} | {e['name']}{mark} | {e['who']} | "
            f"{_fmt(e['median'])} | {spread} | {ratio} | {note} |"
        )
    return lines, _verdict(row, best_ours), row.get("target_text")


def _load_text(meta) -> str:
    before, after = meta.get("load_before"), meta.get("load_after")
    if not before or not after:
        return ""
    return (
        f" (1-minute load average {before[0]:g} before, {after[0]:g} after: above the core count, other "
        "processes shared the machine)"
        if max(before[0], after[0]) > meta["cpus"]
        else f" (1-minute load average {before[0]:g} before, {after[0]:g} after)"
    )


def _reruns_text(meta) -> str:
    """The steps measured after the whole run (``benchmarks/run.py --only``), each with its time and load."""
    parts = []
    for rerun in meta.get("reruns", []):
        steps = ", ".join(f"'{step}'" for step in rerun["steps"])
        parts.append(
            f" The rows of the steps {steps} were measured again alone (`python benchmarks/run.py --only`, "
            f"{rerun['wall_s']:.0f} s{_load_text({**meta, **rerun})})."
        )
    return "".join(parts)


def _get(table: dict, n):
    return table.get(str(n), table.get(n))


def _chain_section(chains: dict) -> tuple[list[str], list[tuple[str, str]]]:
    """The table of row (e) and its verdicts: generation at N = 10, growth, natural call vs Pinocchio."""
    data = chains["data"]
    ours, sym, pydy = data["ours"], data.get("symforce", {}), data.get("pydy", {})
    limit = chains["target"].get("n10_generation_s_max", 30.0)
    lines = [
        "",
        "Chains of N segments (row e), each N in fresh processes. This toolkit: generation = derivation "
        "(SymPy) + code generation (SX, CSE, C of leg_ode) + compilation, then one call of the compiled "
        "leg_ode: the natural f(x, u, p) of the extension module and ctypes' call() on buffers; Pinocchio's "
        "aba and MuJoCo's mj_forward on the same chain, in the same process and minute, each checked "
        "against the 30-digit reference first. SymForce: its Lagrangian derivation + Python code generation "
        "of (M, F), and its call (+ numpy.linalg.solve). PyDy: KanesMethod + cython backend.",
        "",
        "| N | prosthesis-sym generation [s] (derive / codegen / compile) | f(x, u, p) [µs] (call() "
        "[µs]) | Pinocchio aba [µs] | MuJoCo mj_forward [µs] | f(x, u, p) / aba | SymForce generation [s] "
        "(derive / codegen) | SymForce call [µs] | PyDy generation [s] | PyDy call [µs] | peak RSS [MB] "
        "(ours / SymForce) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    slower = []
    for n, o in ours.items():
        s, d = _get(sym, n) or {}, _get(pydy, n) or {}
        pin = o.get("pinocchio_us")
        ratio = o["natural_us"] / pin if pin else None
        if ratio is not None and ratio >= 1.0:
            slower.append(str(n))
        lines.append(
            f"| {n} | {_fmt(o['generation_s'])} ({_fmt(o['derivation_s'])} / {_fmt(o['codegen_s'])} / "
            f"{_fmt(o['compile_s'])}) | {_fmt(o['natural_us'])} ({_fmt(o['one_call_us'])}) | {_fmt(pin)} | "
            f"{_fmt(o.get('mujoco_us'))} | {'–' if ratio is None else f'{ratio:.2f}'} | "
            f"{_fmt(s.get('generation_s'))} ({_fmt(s.get('derivation_s'))} / {_fmt(s.get('codegen_s'))}) | "
            f"{_fmt(s.get('one_call_us'))} | {_fmt(d.get('generation_s'))} | {_fmt(d.get('one_call_us'))} | "
            f"{_fmt(o['peak_rss_mb'])} / {_fmt(s.get('peak_rss_mb'))} |"
        )
    g = chains["growth_exponent"]
    last = list(ours)[-1]
    top = ours[last]
    ok_time = top["generation_s"] <= limit
    lines += [
        "",
        f"Generation time grows as N^{g['ours']:.2f} for this toolkit (its derivation alone as "
        f"N^{g.get('ours_derivation', float('nan')):.2f}; SymForce: N^{g.get('symforce', float('nan')):.2f}"
        f"; PyDy to N = 5: N^{g.get('pydy', float('nan')):.2f}), least-squares slope of log time over log N "
        f"for N = {list(ours)[0]}..{last}; N = {last} takes {top['generation_s']:.1f} s "
        f"({top['derivation_s']:.1f} s of it the SymPy derivation).",
    ]
    verdicts = [
        (
            f"(e) generation at N = {last} ≤ {limit:g} s",
            f"met ({_fmt(top['generation_s'])} ≤ {limit:g})"
            if ok_time
            else f"**missed** by {top['generation_s'] / limit:.2f}× ({_fmt(top['generation_s'])} vs {limit:g})",
        ),
        (f"(e) growth exponent of generation, N = {list(ours)[0]}..{last}", f"N^{g['ours']:.2f} (reported)"),
    ]
    if any(o.get("pinocchio_us") for o in ours.values()):
        verdicts.append(
            (
                "(e) natural f(x, u, p) faster than Pinocchio's aba at every N",
                "met" if not slower else f"**missed** at N = {', '.join(slower)}",
            )
        )
    return lines, verdicts


def markdown(results: dict) -> str:
    meta = results["meta"]
    v = meta["versions"]
    peers = ", ".join(f"{k} {v[k]}" for k in ("pin", "mujoco", "symforce") if k in v)
    out = [
        f"Measured by `make bench` on {meta['cpus']} cores ({meta['cpu']}), Python {meta['python']}, "
        f"sympy {v['sympy']}, casadi {v['casadi']}, pydy {v['pydy']}, numpy {v['numpy']}, scipy {v['scipy']}"
        f"{', ' + peers if peers else ''}; "
        f"whole run {meta['bench_wall_s']:.0f} s{_load_text(meta)}. Median of repeated runs; spread is the interquartile "
        "range (min – max for the process rows); ratio is the median over the best peer's "
        "(lower is better for times and memory, higher for simulation speed). ★ marks the best "
        "entry of this toolkit that qualifies for the target." + _reruns_text(meta),
        "",
    ]
    out += [
        "| row | implementation | who | median | spread | ratio to best peer | notes |",
        "|---|---|---|---|---|---|---|",
    ]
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
        lines, chain_verdicts = _chain_section(chains)
        out += lines
        verdicts += chain_verdicts
    out += ["", "| target | verdict |", "|---|---|"]
    out += [f"| {t} | {v} |" for t, v in verdicts]
    return "\n".join(out) + "\n"
