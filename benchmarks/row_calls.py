"""Rows (a) and (b): one call from Python, and 10^5 points in one batched call.

Every candidate is first evaluated at the same points as the 30-digit
reference (:mod:`benchmarks.models`) and rejected if it disagrees by more than
``TOLERANCE`` (relative to the largest entry); only then is it timed.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from prosthesis_sym.runtime.fastcall import BatchedFunction, BatchOptions, CompiledFunction, default_threads
from prosthesis_sym.runtime.functions import load_function

from . import models
from .timing import time_call

__all__ = ["leg_one_call_candidates", "damper_one_call_candidates", "leg_batched_candidates",
           "check_candidates", "one_call_rows", "batched_rows", "TOLERANCE", "BATCH"]

TOLERANCE = 1e-12
BATCH = 100_000
CHECK_POINTS = 20


def check_candidates(candidates: dict, points, reference: np.ndarray) -> dict[str, float]:
    """Relative error of each candidate ``f(*point) -> value`` over the points; raises if one disagrees."""
    errors = {}
    for name, func in candidates.items():
        values = np.array([np.array(func(*pt), float).ravel() for pt in points])  # copies: fastcall reuses its buffer
        err = models.relative_error(values, reference)
        if not err <= TOLERANCE:
            raise AssertionError(f"{name} disagrees with the reference: relative error {err:.3g}")
        errors[name] = err
    return errors


def leg_one_call_candidates(include_pydy: bool = True) -> dict:
    """``{name: (who, f(x, u, p))}``: the one-call paths of the 2-segment leg's xdot."""
    x0, u0, p = models.leg_points(1)
    lam = models.leg_lambdified("math")
    cas = load_function("leg_ode", "compiled")
    fast = CompiledFunction("leg_ode")
    fast.inputs[2][:] = p
    bound = CompiledFunction("leg_ode")
    bound.inputs[2][:] = p

    def bound_call(x, u, p_):
        bound.inputs[0][:], bound.inputs[1][:] = x, u  # the caller's own writes, outside the timed call
        return bound.call()

    out = {
        "prosthesis-sym fastcall: call() on inputs in place": (
            "ours", bound_call, lambda x, u, p_: (bound.bind(0, x), bound.bind(1, u), bound.call)[-1]),
        "prosthesis-sym fastcall: f(x, u) copying into buffers": (
            "ours", lambda x, u, p_: fast(x, u, None), lambda x, u, p_: partial(fast, x, u, None)),
        "sympy.lambdify (math, cse)": ("peer", lam, lambda *a: partial(lam, *a)),
        "CasADi Function (numpy in/out)": ("peer", cas, lambda *a: partial(cas, *a)),
    }
    if include_pydy:
        leg = models.pydy_leg(2)
        # PyDy's native call: rhs(x, t, r, p), state (q, u) stacked; the permutation is only for the check.
        out["PyDy cython rhs(x, t, r, p)"] = (
            "peer", leg, lambda x, u, p_: partial(leg.rhs, np.concatenate([x[0::2], x[1::2]]), 0.0, u, p_))
    return out


def damper_one_call_candidates() -> dict:
    lam = models.damper_lambdified("math")
    cas = load_function("damper_ode", "compiled")
    fast = CompiledFunction("damper_ode")
    p = models.damper_points(1)[3]
    fast.inputs[3][:] = p
    bound = CompiledFunction("damper_ode")
    bound.inputs[3][:] = p

    def bound_call(s, xd, v, p_):
        bound.inputs[0][:], bound.inputs[1][:], bound.inputs[2][:] = s, xd, v
        return bound.call()

    return {
        "prosthesis-sym fastcall: call() on inputs in place": (
            "ours", bound_call,
            lambda s, xd, v, p_: (bound.bind(0, s), bound.bind(1, xd), bound.bind(2, v), bound.call)[-1]),
        "prosthesis-sym fastcall: f(s, xd, v) copying into buffers": (
            "ours", lambda s, xd, v, p_: fast(s, xd, v, None), lambda s, xd, v, p_: partial(fast, s, xd, v, None)),
        "sympy.lambdify (math, cse)": ("peer", lam, lambda *a: partial(lam, *a)),
        "CasADi Function (numpy in/out)": ("peer", cas, lambda *a: partial(cas, *a)),
    }


def _entry(name, who, timing, scale, err, note=""):
    return {"name": name, "who": who, "median": timing["median"] * scale, "q1": timing["q1"] * scale,
            "q3": timing["q3"] * scale, "repeats": timing["repeats"], "check_error": err, "note": note}


def _one_call_row(row_id, title, candidates, points, reference, timed_point, target):
    errors = check_candidates({name: c[1] for name, c in candidates.items()}, points, reference)
    entries = []
    for name, (who, _, make_timed) in candidates.items():
        point = tuple(np.array(a, float) for a in timed_point)
        timing = time_call(make_timed(*point))
        entries.append(_entry(name, who, timing, 1e6, errors[name]))
    return {"id": row_id, "title": title, "unit": "µs per call", "better": "lower", "target": target,
            "entries": entries}


def one_call_rows(include_pydy: bool = True) -> list[dict]:
    """Row (a) for leg_ode and damper_ode."""
    x, u, p = models.leg_points(CHECK_POINTS)
    leg_pts = [(xi, ui, p) for xi, ui in zip(x, u)]
    leg_ref = models.leg_reference(x, u, p)
    s, xd, v, pd = models.damper_points(CHECK_POINTS)
    dam_pts = [(a, b, c, pd) for a, b, c in zip(s, xd, v)]
    dam_ref = models.damper_reference(s, xd, v, pd)
    # The timed point: numpy arrays for the array-based paths; lambdify(math) gets the same arrays.
    return [
        _one_call_row("a_leg", "(a) one call of leg_ode from Python", leg_one_call_candidates(include_pydy),
                      leg_pts, leg_ref, leg_pts[0], 1.0),
        _one_call_row("a_damper", "(a) one call of damper_ode from Python", damper_one_call_candidates(),
                      dam_pts, dam_ref, dam_pts[0], None),
    ]


def leg_batched_candidates(count: int) -> dict:
    """``{name: (who, f(X, U, p) -> array (count, 4))}`` for points as rows of X, U."""
    lam = models.leg_lambdified("numpy")
    ext = load_function("leg_ode", "compiled")
    serial = ext.map(count)
    threads = default_threads()
    threaded = ext.map(count, "thread", threads)
    out = {
        "sympy.lambdify (numpy, cse)": ("peer", lambda X, U, p: np.array(lam(X.T, U.T, p)).T),
        "CasADi map of the compiled leg_ode (serial)": ("peer", lambda X, U, p: np.array(serial(X.T, U.T, p)).T),
        f"CasADi map of the compiled leg_ode (thread, {threads})":
            ("peer", lambda X, U, p: np.array(threaded(X.T, U.T, p)).T),
    }
    variants = {
        "prosthesis-sym C loop, inlined, 1 thread": BatchOptions(threads=1),
        f"prosthesis-sym C loop, inlined, OpenMP {threads} threads": BatchOptions(threads=threads),
        "prosthesis-sym C loop calling the library, 1 thread": BatchOptions(threads=1, inline=False),
    }
    for name, opts in variants.items():
        batched = BatchedFunction("leg_ode", opts)
        buf = np.empty((count, 4))
        out[name] = ("ours", lambda X, U, p, b=batched, o=buf: b(X, U, p, out=o))
    return out


def batched_rows(count: int = BATCH) -> list[dict]:
    """Row (b): xdot of the leg at ``count`` random points in one call; checked at every point first."""
    x, u, p = models.leg_points(count, seed=3)
    sub = slice(0, count, max(1, count // 200))
    reference = models.leg_reference(x[sub], u[sub], p)
    dense_reference = None
    entries = []
    for name, (who, f) in leg_batched_candidates(count).items():
        values = np.asarray(f(x, u, p))
        err = models.relative_error(values[sub], reference)
        if dense_reference is None:
            dense_reference = values.copy()  # lambdify (numpy), itself checked at the subset just above
        err_all = models.relative_error(values, dense_reference)
        if not (err <= TOLERANCE and err_all <= TOLERANCE):
            raise AssertionError(f"{name} disagrees: {err:.3g} (reference), {err_all:.3g} (all points)")
        timing = time_call(lambda: f(x, u, p), target=0.1, repeats=11)
        entries.append(_entry(name, who, timing, 1e9 / count, err))
    return [{"id": "b_leg", "title": f"(b) leg_ode batched over {count} points", "unit": "ns per point",
             "better": "lower", "target": 15.0, "entries": entries}]
