"""Generated code as a product: SymPy, CasADi SX and compiled C agree; C compiles clean; output is reproducible.

Agreement at random points. Every generated function (in memory, serialized and compiled) is compared, entry
by entry, with the SymPy model evaluated at 30 significant digits (:mod:`prosthesis_sym.symbolic.reference`),
and must satisfy ``|got - ref| <= ROUNDOFF_FACTOR * bound`` at the point, where ``bound`` is the first-order
bound of the rounding error that evaluating the reference's expression tree in double makes::

    bound = sum over the tree's operations r = op(a, b) of |d output / d r| * (k u |r| + 2^-1074)

(u = 2^-53, k = 1 for + - * / sqrt, 2 for the C library's sin, cos, pow; each operation's own rounding
carried to the output through the derivatives of the operations above it). Where terms of size S cancel
to a result r the bound is about u S, not u |r|: ``bound / (u |r|)`` is the point's condition number. The
generated code orders the same operations differently (common subexpressions, a linear solve in place of
the reference's inverse), so its error is of the bound's size, not inside it: ROUNDOFF_FACTOR = 4 allows a
few times it (measured: over 4 seeds x 1000 points of each of the 12 functions and 3 backends, the largest
error was 0.99 times the bound). The reference is compared as its 30-digit value, not its rounding to
double; its own error (about 1e-30 of the terms) is far below the tolerance. A coefficient off by 1e-10
fails the check at every point (test_a_coefficient_off_by_1e_10_fails_the_agreement_check).
"""

from __future__ import annotations

import json
import subprocess
import sys
from functools import cache

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prosthesis_sym.codegen.functions import all_functions
from prosthesis_sym.codegen.generate import generate, render_outputs, silence_unused_parameters
from prosthesis_sym.codegen.translate import TranslationError, to_sx
from prosthesis_sym.model import layout
from prosthesis_sym.parameters import KneeMount, ParameterSet, damper_preset, leg_preset
from prosthesis_sym.runtime.compiler import CompilerError, build_shared_library, find_compiler
from prosthesis_sym.runtime.functions import generated_dir, load_function
from prosthesis_sym.symbolic.damper import derive_damper
from prosthesis_sym.symbolic.leg import derive_leg
from prosthesis_sym.symbolic.reference import Rounded, reference_function, reference_values

from ..conftest import examples

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
C_STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


# --- SymPy references, built independently of the generator, evaluated at 30 digits ------------------

ROUNDOFF_FACTOR = 4.0  # times the rounding bound of the reference's tree (module docstring)


@cache
def leg_reference():
    """f(x, u, p) with the mass matrix inverted symbolically (fine for 2 segments, in a test)."""
    model = derive_leg(2)
    s = model.symbols
    qdd = model.mass_matrix.inv() * model.forcing
    f = sp.Matrix([s.qd[0], qdd[0], s.qd[1], qdd[1]])
    x, u, p = sp.Matrix(s.state), sp.Matrix(s.tau), s.params
    args = (list(s.state), list(s.tau), list(p))
    return {
        "leg_ode": reference_function(args, [f]),
        "leg_jacobians": reference_function(args, [f.jacobian(x), f.jacobian(u)]),
        "leg_mass_matrix": reference_function((list(s.q), list(p)), [model.mass_matrix]),
        "leg_energy": reference_function((list(s.state), list(p)), [model.kinetic_energy, model.potential_energy]),
    }


def rk4_reference(x, u, p, h):
    """One RK4 step of the reference leg_ode, each stage's rounding carried into the next."""
    f = leg_reference()["leg_ode"]
    ev = lambda xx: f.rounded(xx, u, p)[0].ravel()  # noqa: E731
    h = Rounded(h)
    k1 = ev(x)
    k2 = ev(x + h / 2 * k1)
    k3 = ev(x + h / 2 * k2)
    k4 = ev(x + h * k3)
    return [reference_values((x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)).reshape(4, 1))]


@cache
def damper_reference():
    model = derive_damper()
    s = model.symbols
    args = (list(s.state), list(s.drive), [s.voltage], list(s.params))
    return {
        "damper_ode": reference_function(args, [model.state_derivative]),
        "damper_force": reference_function(args, [model.force]),
        "damper_jacobians": reference_function(args, [model.jacobian_state, model.jacobian_input]),
    }


@cache
def in_memory_functions():
    return {spec.name: spec.function for spec in all_functions(2)}


BACKENDS = ["sx", "serialized"] + (["compiled"] if find_compiler() else [])


@cache
def _function(name, backend):
    if backend == "sx":
        return in_memory_functions()[name]
    return load_function(name, backend)


def roundoff_excess(reference, function_outputs) -> float:
    """The largest ``|got - ref| / (ROUNDOFF_FACTOR * bound)`` over every entry of every output (> 1: the
    outputs differ by more than rounding)."""
    return max(
        float(np.max(ref.error_ratio(np.array(got, float), ROUNDOFF_FACTOR)))
        for ref, got in zip(reference, function_outputs)
    )


def _agree(reference, function_outputs, where=""):
    excess = roundoff_excess(reference, function_outputs)
    assert excess <= 1.0, (
        f"{where}: differs from the 30-digit reference by {excess:.3g} times the allowed "
        f"rounding ({ROUNDOFF_FACTOR} x the bound)"
        f"\nreference {[r.value.tolist() for r in reference]}"
        f"\nbound {[r.bound.tolist() for r in reference]}"
        f"\ngot {[np.array(g).tolist() for g in function_outputs]}"
    )


def _check_backends(name, reference, args):
    for backend in BACKENDS:
        out = _function(name, backend)(*args)
        _agree(reference, out if isinstance(out, tuple) else [out], f"{name} ({backend})")


RANDOM_POINTS = 300
"""Points per function and run: 3 backends each, against the 30-digit reference (about 0.1 s a point). The
tolerance was measured over 4 seeds x 1000 points (module docstring); CI draws the same 300 every run
(derandomized), a local run new ones, so the points seen grow with every run."""

floats = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731
leg_points = st.tuples(
    st.lists(floats(-np.pi, np.pi), min_size=2, max_size=2),
    st.lists(floats(-10, 10), min_size=2, max_size=2),
    st.lists(floats(-50, 50), min_size=2, max_size=2),
    st.lists(floats(0.5, 2.0), min_size=10, max_size=10),
)


def _leg_arguments(name, point):
    angles, rates, u, scale = point
    x = np.array([angles[0], rates[0], angles[1], rates[1]])
    u = np.array(u)
    p = np.array(leg_preset().vector()) * np.array(scale)
    p[5:7] = scale[5:7]  # inertias around 1 kg m^2, not 0, so that they are exercised
    return {"leg_mass_matrix": (x[::2], p), "leg_energy": (x, p), "leg_rk4_step": (x, u, p, 1e-3)}.get(name, (x, u, p))


def _leg_reference_at(name, args):
    return rk4_reference(*args) if name == "leg_rk4_step" else leg_reference()[name](*args)


@pytest.mark.parametrize("name", ["leg_ode", "leg_jacobians", "leg_mass_matrix", "leg_energy", "leg_rk4_step"])
@settings(max_examples=examples(RANDOM_POINTS), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=leg_points)
def test_leg_functions_agree_with_sympy_at_random_points(name, point):
    """Within ROUNDOFF_FACTOR times the point's rounding bound of the 30-digit reference (module docstring)."""
    args = _leg_arguments(name, point)
    _check_backends(name, _leg_reference_at(name, args), args)


damper_points = st.tuples(
    floats(-0.05, 0.05),
    st.one_of(st.just(0.0), floats(-0.02, 0.02)),
    floats(0, 2.25),
    floats(-0.05, 0.05),
    floats(-1.0, 1.0),
    floats(0, 2.25),
    st.lists(floats(0.5, 1.5), min_size=14, max_size=14),
)


def _damper_arguments(point):
    y, z, u, x, xdot, v, scale = point
    p = np.array(damper_preset().vector()) * np.array(scale)
    p[12] = 1.0 + scale[12]  # the exponent n in [1.5, 2.5]
    p[10] = min(p[10], p[9])  # gamma >= |beta|
    return ([y, z, u], [x, xdot], [v], p)


@pytest.mark.parametrize("name", ["damper_ode", "damper_force", "damper_jacobians"])
@settings(max_examples=examples(RANDOM_POINTS), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=damper_points)
def test_damper_functions_agree_with_sympy_at_random_points(name, point):
    """Within ROUNDOFF_FACTOR times the point's rounding bound of the 30-digit reference (module docstring)."""
    args = _damper_arguments(point)
    _check_backends(name, damper_reference()[name](*args), args)


def test_damper_functions_are_finite_where_z_and_the_relative_velocity_vanish():
    p = damper_preset().vector()
    # xdot chosen so that xdot - ydot = 0 exactly at y = x, z = 0: ydot = c0 xdot / (c0 + c1).
    for backend in BACKENDS:
        js, jin = _function("damper_jacobians", backend)([0.0, 0.0, 0.0], [0.0, 0.0], [0.0], p)
        assert np.all(np.isfinite(np.array(js))) and np.all(np.isfinite(np.array(jin)))


# --- C: compiles clean, builds, errors carry stderr --------------------------------------------------


@needs_cc
def test_generated_c_compiles_clean_with_strict_flags(tmp_path):
    source = generated_dir() / "c" / "prosthesis_model.c"
    proc = subprocess.run(
        [find_compiler(), *C_STRICT, "-c", str(source), "-o", str(tmp_path / "m.o")], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


def test_generated_c_has_no_unsupported_constructs_and_a_header():
    text = (generated_dir() / "c" / "prosthesis_model.c").read_text()
    assert "Not supported" not in text
    head = text[:4000]
    assert "generated by prosthesis-sym" in head and "sympy 1.14.0" in head and "casadi 3.8.2" in head
    assert "leg_ode(x[4], u[2], p[10]) -> (xdot[4])" in head
    assert "theta1 [rad]" in head and "Input hash (sha256)" in head


@needs_cc
def test_compiler_failure_carries_its_stderr(tmp_path):
    bad = tmp_path / "bad.c"
    bad.write_text("int f(void) { return undefined_symbol_here; }\n")
    with pytest.raises(CompilerError, match="undefined_symbol_here"):
        build_shared_library(bad, tmp_path)


def test_silencing_unused_parameters_keeps_the_code_and_adds_casts():
    src = (
        "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
        "int mem) {\n  return 0;\n}\nint g(void) {\n  return 1;\n}\n"
    )
    out = silence_unused_parameters(src)
    assert "(void)arg; (void)res; (void)iw; (void)w; (void)mem;" in out
    assert "int g(void) {\n  return 1;" in out


# --- the translator: tiny printer cases ---------------------------------------------------------------


def test_translator_prints_abs_and_sign_as_valid_c():
    a = sp.Symbol("a", real=True)
    sym = ca.SX.sym("a")
    f = ca.Function("f", [sym], [to_sx(sp.Abs(a) * sp.sign(a), {a: sym})])
    code = ca.CodeGenerator("t.c")
    code.add(f)
    text = code.dump()
    assert "fabs(" in text and "casadi_sign" in text and "Not supported" not in text
    assert float(f(-2.0)) == -2.0 and float(f(0.0)) == 0.0


def test_translator_handles_piecewise_and_shares_subexpressions():
    a = sp.Symbol("a", real=True)
    sym = ca.SX.sym("a")
    expr = sp.Piecewise((sp.sin(a) ** 2, a > 0), (sp.cos(a), True)) + sp.sin(a) ** 2
    f = ca.Function("f", [sym], [to_sx(expr, {a: sym})])
    assert float(f(0.5)) == pytest.approx(2 * np.sin(0.5) ** 2)
    assert float(f(-0.5)) == pytest.approx(np.cos(-0.5) + np.sin(-0.5) ** 2)
    code = ca.CodeGenerator("t.c")
    code.add(f)
    body = code.dump().split("casadi_f0(")[1]
    assert body.count("sin(") == 1  # sin(a)^2 is one node, shared by both uses


def test_translator_refuses_unknown_constructs_and_undeclared_symbols():
    a, b = sp.symbols("a b", real=True)
    with pytest.raises(TranslationError, match="not among the function's arguments: b"):
        to_sx(a + b, {a: ca.SX.sym("a")})
    with pytest.raises(TranslationError, match="no CasADi translation"):
        to_sx(sp.gamma(a), {a: ca.SX.sym("a")})


# --- reproducibility, skipping, atomicity -------------------------------------------------------------


def test_committed_generated_files_equal_a_fresh_generation():
    files, digest, _ = render_outputs(2)
    for name, data in files.items():
        committed = (generated_dir() / name).read_bytes()
        assert committed == data, f"generated/{name} is stale: run `make generate` and commit"
    listed = {p.relative_to(generated_dir()).as_posix() for p in generated_dir().rglob("*") if p.is_file()}
    assert listed == set(files), "generated/ holds files the generator does not produce"


def test_two_generations_are_byte_identical(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    generate(first, force=True)
    generate(second, force=True)
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(second) for p in second.rglob("*") if p.is_file())
    for rel in files:
        assert (first / rel).read_bytes() == (second / rel).read_bytes(), rel


def test_generation_is_skipped_when_inputs_are_unchanged_and_redone_on_force(tmp_path):
    first = generate(tmp_path, force=True)
    assert not first.skipped
    assert generate(tmp_path).skipped
    (tmp_path / "equations.md").write_text("tampered")
    again = generate(tmp_path)
    assert not again.skipped and (tmp_path / "equations.md").read_text() != "tampered"
    assert not generate(tmp_path, force=True).skipped


def test_failed_generation_leaves_the_output_untouched(tmp_path, monkeypatch):
    generate(tmp_path, force=True)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    import prosthesis_sym.codegen.generate as gen

    def broken(*_args, **_kwargs):
        raise RuntimeError("simulated failure during C generation")

    monkeypatch.setattr(gen, "_c_sources", broken)
    with pytest.raises(RuntimeError, match="simulated failure"):
        generate(tmp_path, force=True)
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before


def test_manifest_names_every_function_with_shapes_and_hashes():
    manifest = json.loads((generated_dir() / "manifest.json").read_text())
    names = [f["name"] for f in manifest["functions"]]
    assert names == [
        "leg_ode",
        "leg_jacobians",
        "leg_mass_matrix",
        "leg_energy",
        "leg_rk4_step",
        "damper_ode",
        "damper_force",
        "damper_jacobians",
        "knee_mr_ode",
        "knee_mr_jacobian",
        "knee_mr_outputs",
        "knee_torque_ode",
        "walk_mr_ode",
        "walk_mr_outputs",
        "walk_mr_power",
        "walk_mr_rates",
        "walk_torque_ode",
        "walk_torque_outputs",
        "walk_torque_rates",
        "walk_rotary_ode",
        "walk_rotary_outputs",
        "walk_rotary_power",
        "walk_rotary_rates",
        "walk_mass_matrix",
        "walk_bias",
        "rotary_knee_torque",
        "rotary_knee_coil",
        "rotary_knee_power",
        "rotary_knee_mass",
    ]
    ode = manifest["functions"][0]
    assert [a["name"] for a in ode["inputs"]] == ["x", "u", "p"]
    assert ode["inputs"][0]["shape"] == [4, 1]
    assert manifest["parameter_order"]["leg"][:3] == ["m1", "m2", "l1"]
    assert manifest["versions"]["sympy"] == "1.14.0" and manifest["versions"]["casadi"] == "3.8.2"
    import hashlib

    for name, sha in manifest["files"].items():
        assert hashlib.sha256((generated_dir() / name).read_bytes()).hexdigest() == sha


def test_serialized_functions_load_in_a_fresh_process_with_only_casadi_and_numpy(tmp_path):
    script = f"""
import sys, casadi, numpy as np
f = casadi.Function.load({str(generated_dir() / "casadi" / "leg_ode.casadi")!r})
out = np.array(f([0.3, 0.1, -0.2, 0.5], [0.0, 1.0], {list(leg_preset().vector())!r})).ravel()
banned = [m for m in ("sympy", "prosthesis_sym") if m in sys.modules]
print(repr(out.tolist()), banned)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    values, banned = proc.stdout.rsplit(" ", 1)
    assert banned.strip() == "[]"
    expected = np.array(
        in_memory_functions()["leg_ode"]([0.3, 0.1, -0.2, 0.5], [0.0, 1.0], leg_preset().vector())
    ).ravel()
    np.testing.assert_array_equal(np.array(eval(values)), expected)


# --- the knee with the MR damper: every knee function against SymPy ----------------------------------


@cache
def knee_reference():
    """The knee functions from the SymPy model, solving the 1x1 distal block explicitly (a test may)."""
    from prosthesis_sym.symbolic.knee import derive_knee

    model = derive_knee(2)
    ls = model.leg.symbols
    hip, tau2 = sp.Symbol("hip_ref", real=True), sp.Symbol("tau2_ref", real=True)
    m = model.mass_matrix
    no_actuator = {t: 0 for t in ls.tau}
    qdd2 = ((model.forcing[1] - m[1, 0] * hip) / m[1, 1]).subs(no_actuator)
    xdot = sp.Matrix([ls.qd[0], hip, ls.qd[1], qdd2, *model.damper_rates])
    state = sp.Matrix(model.state)
    args = (list(model.state), [hip], [model.voltage], list(model.params))
    outputs = sp.Matrix(
        [
            model.knee_flexion,
            model.knee_flexion_rate,
            model.piston,
            model.piston_rate,
            model.force,
            model.generalized_forces[1],
            model.stored_energy,
            model.damper_power,
            model.alpha_rate_power,
            model.stop_forces[1],
        ]
    )
    leg = model.leg
    lm = leg.mass_matrix
    t_qdd2 = ((leg.forcing[1] + model.stop_forces[1] - lm[1, 0] * hip) / lm[1, 1]).subs({ls.tau[0]: 0, ls.tau[1]: tau2})
    t_xdot = sp.Matrix([ls.qd[0], hip, ls.qd[1], t_qdd2])
    return {
        "knee_mr_ode": reference_function(args, [xdot]),
        "knee_mr_jacobian": reference_function(args, [xdot.jacobian(state), xdot.diff(hip), xdot.diff(model.voltage)]),
        "knee_mr_outputs": reference_function((list(model.state), [model.voltage], list(model.params)), [outputs]),
        "knee_torque_ode": reference_function((list(ls.state), [hip], [tau2], list(model.params)), [t_xdot]),
    }


nonzero = lambda lo, hi: st.tuples(st.sampled_from([-1.0, 1.0]), floats(lo, hi)).map(lambda t: t[0] * t[1])  # noqa: E731,E501
knee_points = st.tuples(
    st.lists(floats(-1.0, 1.0), min_size=2, max_size=2),
    st.lists(floats(-6.0, 6.0), min_size=2, max_size=2),
    floats(-0.02, 0.02),
    nonzero(1e-6, 6e-3),
    floats(0, 2.25),
    floats(-50, 50),
    floats(0, 2.25),
    floats(0.005, 0.03),
    floats(-0.01, 0.01),
    floats(-0.5, 0.5),
    floats(0.0, 5000.0),
    floats(0.0, 10.0),
    floats(1e-3, 0.05),  # the extension stop
)


def _knee_arguments(name, point):
    angles, rates, y, z, u, hip, v, arm, x_mid, stop_angle, stiffness, damping, smoothing = point
    x = np.array([angles[0], rates[0], angles[1], rates[1], y, z, u])
    mount = KneeMount(
        moment_arm=arm,
        x_mid=x_mid,
        stop_angle=stop_angle,
        stop_stiffness=stiffness,
        stop_damping=damping,
        stop_smoothing=smoothing,
    )
    p = np.array(ParameterSet(leg_preset(), damper_preset(), mount).knee_vector())
    if name == "knee_mr_outputs":
        return (x, [v], p)
    if name == "knee_torque_ode":
        return (x[:4], [hip], [v * 10.0], p)
    return (x, [hip], [v], p)


@pytest.mark.parametrize("name", ["knee_mr_ode", "knee_mr_jacobian", "knee_mr_outputs", "knee_torque_ode"])
@settings(max_examples=examples(RANDOM_POINTS), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=knee_points)
def test_knee_functions_agree_with_sympy_at_random_points(name, point):
    """Within ROUNDOFF_FACTOR times the point's rounding bound of the 30-digit reference (module docstring)."""
    args = _knee_arguments(name, point)
    _check_backends(name, knee_reference()[name](*args), args)


# --- the rotary MR knee: every function against SymPy ---------------------------------------------


@cache
def rotary_knee_reference():
    from prosthesis_sym.symbolic.rotary_knee import derive_rotary_knee

    model = derive_rotary_knee()
    s = model.symbols
    p = list(s.params)
    return {
        "rotary_knee_torque": reference_function(([s.rate], [s.current], p), [model.knee_torque]),
        "rotary_knee_coil": reference_function(([s.current], [s.voltage], p), [model.current_rate]),
        "rotary_knee_power": reference_function(([s.current], p), [model.coil_power]),
        "rotary_knee_mass": reference_function((p,), [model.mass]),
    }


rotary_points = st.tuples(
    st.one_of(st.just(0.0), floats(-10.0, 10.0)),
    st.one_of(st.just(0.0), floats(-4.0, 4.0)),
    floats(-24.0, 24.0),
    st.lists(
        floats(0.5, 1.5), min_size=len(layout.ROTARY_KNEE_PARAMETERS), max_size=len(layout.ROTARY_KNEE_PARAMETERS)
    ),
)


def _rotary_arguments(name, point):
    from prosthesis_sym.parameters import rotary_knee_preset

    phidot, i, v, scale = point
    p = np.array(rotary_knee_preset().vector()) * np.array(scale)
    return {
        "rotary_knee_torque": ([phidot], [i], p),
        "rotary_knee_coil": ([i], [v], p),
        "rotary_knee_power": ([i], p),
        "rotary_knee_mass": (p,),
    }[name]


@pytest.mark.parametrize("name", ["rotary_knee_torque", "rotary_knee_coil", "rotary_knee_power", "rotary_knee_mass"])
@settings(max_examples=RANDOM_POINTS, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point=rotary_points)
def test_rotary_knee_functions_agree_with_sympy_at_random_points(name, point):
    """Within ROUNDOFF_FACTOR times the point's rounding bound of the 30-digit reference (module docstring)."""
    args = _rotary_arguments(name, point)
    _check_backends(name, rotary_knee_reference()[name](*args), args)


def _random_point(group: str, rng: np.random.Generator) -> tuple:
    """A point in the format of the group's strategy (leg_points, damper_points, knee_points), drawn by ``rng``."""
    u = lambda lo, hi, n=None: rng.uniform(lo, hi) if n is None else list(rng.uniform(lo, hi, n))  # noqa: E731
    if group == "leg":
        return u(-np.pi, np.pi, 2), u(-10, 10, 2), u(-50, 50, 2), u(0.5, 2.0, 10)
    if group == "damper":
        return u(-0.05, 0.05), u(-0.02, 0.02), u(0, 2.25), u(-0.05, 0.05), u(-1, 1), u(0, 2.25), u(0.5, 1.5, 14)
    if group == "rotary":
        return u(-10, 10), u(-4, 4), u(-24, 24), u(0.5, 1.5, len(layout.ROTARY_KNEE_PARAMETERS))
    return (
        u(-1, 1, 2),
        u(-6, 6, 2),
        u(-0.02, 0.02),
        u(1e-6, 6e-3),
        u(0, 2.25),
        u(-50, 50),
        u(0, 2.25),
        u(0.005, 0.03),
        u(-0.01, 0.01),
        u(-0.5, 0.5),
        u(0, 5000),
        u(0, 10),
        u(1e-3, 0.05),
    )


@pytest.mark.parametrize(
    "name, coefficient",
    [
        ("leg_jacobians", "l1"),
        ("damper_ode", "c0a"),
        ("knee_torque_ode", "m2"),
        ("rotary_knee_torque", "r_outer"),
        ("rotary_knee_coil", "turns"),
    ],
)
def test_a_coefficient_off_by_1e_10_fails_the_agreement_check(name, coefficient):
    """The check has teeth: the generated function with one parameter scaled by 1 + 1e-10 (a coefficient typed
    wrong in the tenth digit) differs from the reference by more than its rounding at every one of 20 points,
    where the function itself agrees."""
    group = name.split("_")[0]
    names = {
        "leg": layout.leg_parameters(2),
        "damper": layout.DAMPER_PARAMETERS,
        "knee": layout.knee_parameters(2),
        "rotary": layout.ROTARY_KNEE_PARAMETERS,
    }[group].names
    f = in_memory_functions()[name]
    args_sx = f.sx_in()
    scale = np.ones(len(names))
    scale[names.index(coefficient)] += 1e-10
    wrong = ca.Function("wrong", args_sx, f.call([*args_sx[:-1], args_sx[-1] * ca.DM(scale)]))
    rng = np.random.default_rng(24)
    excess = []
    for _ in range(20):
        point = _random_point(group, rng)
        if group == "leg":
            args = _leg_arguments(name, point)
            reference = _leg_reference_at(name, args)
        elif group == "damper":
            args = _damper_arguments(point)
            reference = damper_reference()[name](*args)
        elif group == "rotary":
            args = _rotary_arguments(name, point)
            reference = rotary_knee_reference()[name](*args)
        else:
            args = _knee_arguments(name, point)
            reference = knee_reference()[name](*args)
        out = wrong(*args)
        assert roundoff_excess(reference, f(*args) if isinstance(f(*args), tuple) else [f(*args)]) <= 1.0
        excess.append(roundoff_excess(reference, out if isinstance(out, tuple) else [out]))
    assert min(excess) > 1.0, sorted(excess)[:5]


def test_every_exported_symbol_of_the_generated_model_c_is_prefixed(tmp_path):
    """The model's C links into firmware beside other code: one prefix, and each .c includes its own header."""
    import re
    import shutil
    import subprocess

    from prosthesis_sym.codegen.header import C_SYMBOL_PREFIX
    from prosthesis_sym.runtime.compiler import find_compiler

    if find_compiler() is None:
        pytest.skip("no C compiler on this machine")
    for name in ("prosthesis_model", "prosthesis_model_soa"):
        source = generated_dir() / "c" / f"{name}.c"
        assert f'#include "{name}.h"' in source.read_text()
        obj = tmp_path / f"{name}.o"
        subprocess.run(
            [
                find_compiler(),
                "-std=c99",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-pedantic",
                "-c",
                str(source),
                "-o",
                str(obj),
            ],
            check=True,
        )
        listing = subprocess.run(
            [shutil.which("nm") or "nm", "-g", "--defined-only", str(obj)], capture_output=True, text=True, check=True
        ).stdout
        exported = re.findall(r"^\S+ [A-Za-z] (\S+)$", listing, flags=re.M)
        assert exported and all(symbol.startswith(C_SYMBOL_PREFIX) for symbol in exported), exported
