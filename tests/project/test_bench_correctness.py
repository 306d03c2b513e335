"""The correctness checks of `make bench`: every timed candidate agrees with the reference (no timing here)."""

from __future__ import annotations

import io

import numpy as np
import pytest

from prosthesis_sym.runtime.compiler import find_compiler

pytestmark = [pytest.mark.compiler, pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")]

models = pytest.importorskip("benchmarks.models")
row_calls = pytest.importorskip("benchmarks.row_calls")
row_simulate = pytest.importorskip("benchmarks.row_simulate")


def test_reference_leg_matches_the_generated_leg_ode_at_30_digit_precision():
    from prosthesis_sym.runtime.functions import load_function

    x, u, p = models.leg_points(5)
    ref = models.leg_reference(x, u, p)
    got = np.array(load_function("leg_ode", "serialized").map(5)(x.T, u.T, p)).T
    assert models.relative_error(got, ref) < 1e-13


def _check(candidates, points, reference):
    errors = row_calls.check_candidates({k: c[1] for k, c in candidates.items()}, points, reference)
    assert all(err <= row_calls.TOLERANCE for err in errors.values())


def test_one_call_candidates_agree_with_the_reference():
    x, u, p = models.leg_points(8)
    _check(
        row_calls.leg_one_call_candidates(include_pydy=False), list(zip(x, u, [p] * 8)), models.leg_reference(x, u, p)
    )
    s, xd, v, pd = models.damper_points(8)
    _check(row_calls.damper_one_call_candidates(), list(zip(s, xd, v, [pd] * 8)), models.damper_reference(s, xd, v, pd))


def test_pydy_peer_agrees_with_the_reference(tmp_path):
    pytest.importorskip("pydy")
    pytest.importorskip("Cython")
    leg = models.pydy_leg(2, tmp_dir=str(tmp_path))
    x, u, p = models.leg_points(5)
    got = np.array([leg(a, b, p) for a, b in zip(x, u)])
    assert models.relative_error(got, models.leg_reference(x, u, p)) < 1e-12


def test_batched_candidates_agree_with_the_reference():
    x, u, p = models.leg_points(500, seed=3)
    ref = models.leg_reference(x[::25], u[::25], p)
    candidates = row_calls.leg_batched_candidates(500)
    assert any("structure-of-arrays" in name for name in candidates)
    for name, (_, f, prepare) in candidates.items():
        values = row_calls._soa_to_rows(f(*prepare(x, u, p)))
        assert values.shape == (500, 4), name
        assert models.relative_error(values[::25], ref) <= row_calls.TOLERANCE, name


PEERS = {"pinocchio": "pinocchio_leg", "mujoco": "mujoco_leg"}


@pytest.mark.parametrize("segments", [2, 3, 4])
@pytest.mark.parametrize("peer", sorted(PEERS))
def test_pinocchio_and_mujoco_agree_with_the_reference_on_the_same_chain(peer, segments):
    """The peers' chains (relative angles, friction as applied forces) give the toolkit's xdot."""
    pytest.importorskip(peer, reason=f"{peer} is a peer of make bench: install the bench extra")
    peers = pytest.importorskip("benchmarks.peers")
    x, u, p = models.leg_points(6, segments, seed=segments)
    leg = getattr(peers, PEERS[peer])(p, segments)
    got = np.array([leg(a, b, p) for a, b in zip(x, u)])
    assert models.relative_error(got, models.leg_reference(x, u, p, segments)) < row_calls.TOLERANCE
    leg.timed(x[0], u[0], p)()  # the timed call runs on the prepared point


@pytest.mark.parametrize("segments", [2, 4])
def test_symforce_peer_agrees_with_the_reference(segments):
    pytest.importorskip("symforce", reason="symforce is a peer of make bench: install the bench extra")
    peers = pytest.importorskip("benchmarks.peers")
    leg = peers.symforce_leg(segments)
    x, u, p = models.leg_points(5, segments)
    got = np.array([leg(a, b, p) for a, b in zip(x, u)])
    assert models.relative_error(got, models.leg_reference(x, u, p, segments)) < row_calls.TOLERANCE
    assert leg.derivation_s >= 0 and leg.codegen_s > 0


def test_friction_and_relative_angles_matter_in_the_peer_conversion():
    """A peer check that can fail: dropping the friction, or passing absolute angles, breaks the agreement."""
    pytest.importorskip("pinocchio", reason="pinocchio is a peer of make bench: install the bench extra")
    import pinocchio as pin

    peers = pytest.importorskip("benchmarks.peers")
    x, u, p = models.leg_points(4, 2, seed=1)
    leg = peers.pinocchio_leg(p, 2)
    ref = models.leg_reference(x, u, p)
    absolute = np.array([peers._absolute(a, pin.aba(leg.model, leg.data, a[0::2], a[1::2], b)) for a, b in zip(x, u)])
    assert models.relative_error(absolute, ref) > 1e-3


def test_chain_child_checks_the_extension_and_the_peers(tmp_path):
    """gen_child's chain mode: leg_ode alone of a 3-segment chain, its extension call and the peers, checked."""
    gen_child = pytest.importorskip("benchmarks.gen_child")
    result = gen_child.chain(3, tmp_path)
    assert result["check_error"] < 1e-12 and result["natural_us"] > 0
    import importlib.util

    for peer in ("pinocchio", "mujoco"):
        if importlib.util.find_spec(peer) is not None:
            assert result[f"{peer}_check_error"] < 1e-12


def test_report_of_the_chains_states_the_verdicts():
    from benchmarks import report

    def entry(gen, natural, pin):
        return {
            "generation_s": gen,
            "derivation_s": gen / 2,
            "codegen_s": 0.1,
            "compile_s": 0.1,
            "natural_us": natural,
            "one_call_us": 0.2,
            "pinocchio_us": pin,
            "mujoco_us": 1.0,
            "peak_rss_mb": 100.0,
        }

    chains = {
        "id": "e_chains",
        "data": {"ours": {"2": entry(1.0, 0.1, 0.8), "10": entry(40.0, 3.0, 2.0)}, "symforce": {}, "pydy": {}},
        "growth_exponent": {"ours": 2.3},
        "target": {"n10_generation_s_max": 30.0},
    }
    lines, verdicts = report._chain_section(chains)
    text = "\n".join(lines) + repr(verdicts)
    assert "**missed** by 1.33× (40.0 vs 30)" in text
    assert "**missed** at N = 10" in text
    assert "N^2.30" in text


def test_simulation_candidates_reach_the_reference():
    duration = 1.0
    reference = row_simulate.leg_reference(duration)
    for name, (_, run) in row_simulate.leg_candidates(duration).items():
        err = np.max(np.abs(run() - reference))
        assert err < 1e-5, (name, err)


def test_gait_candidates_reach_the_tight_reference_and_the_peer_loop_is_the_toolkit_loop():
    """Every closed-loop swing candidate is within 1e-6 rad of the rtol 1e-12 loop; the default path is at least
    as accurate as plain CVODES at rtol 1e-9 (what qualifies it for the target), and the plain peer's loop is
    the toolkit's: with the same CVODES tolerances it gives the toolkit's cvodes path's knee angle."""
    reference = row_simulate.gait_reference()
    assert reference.size == 401 and 0.9 < reference.max() < 1.2
    candidates, duration = row_simulate.gait_candidates()
    assert duration == pytest.approx(0.4)
    errors, phis = {}, {}
    for name, (_, run) in candidates.items():
        phis[name] = phi = run()
        assert phi.shape == reference.shape, name
        errors[name] = float(np.max(np.abs(phi - reference)))
        assert errors[name] < 1e-6, (name, errors[name])
    plain = next(k for k in errors if k.startswith("CasADi CVODES, plain"))
    default = next(k for k in errors if "default" in k)
    cvodes = next(k for k in errors if "integrator=" in k)
    assert errors[default] <= row_simulate.ACCURACY_SLACK * errors[plain]
    assert np.max(np.abs(phis[cvodes] - phis[plain])) < 1e-8


def test_sweep_row_reuses_the_report_layout_and_states_missing_results():
    import benchmarks.run as bench_run
    from benchmarks import report

    fake = {
        "subjects": 10,
        "repeats": 3,
        "per_s_1": 20.0,
        "per_s_2": 36.0,
        "speedup": 1.8,
        "speedup_target": 1.7,
        "identical": True,
        "full_subjects": 1000,
        "full_wall_s": 60.0,
        "full_target_s": 120.0,
    }
    sweep = pytest.importorskip("benchmarks.sweep_throughput")
    original = sweep.run
    try:
        sweep.run = lambda subjects, full: fake
        rows = bench_run.sweep_rows()
    finally:
        sweep.run = original
    assert [r["id"] for r in rows] == ["g_sweep_rate", "g_sweep_speedup", "g_sweep_full"]
    meta = {
        "cpus": 2,
        "cpu": "x",
        "python": "3",
        "bench_wall_s": 1.0,
        "versions": {k: "0" for k in ("sympy", "casadi", "pydy", "numpy", "scipy")},
    }
    text = report.markdown({"meta": meta, "rows": rows})
    assert "met (1.8 ≥ 1.7)" in text and "met (60.0 ≤ 120)" in text
    fake.update(speedup=1.5, full_wall_s=130.0)
    sweep.run = lambda subjects, full: fake
    try:
        text = report.markdown({"meta": meta, "rows": bench_run.sweep_rows()})
    finally:
        sweep.run = original
    assert "**missed** by 1.13×" in text and "**missed** by 1.08×" in text


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bench_progress_weighs_each_step_by_its_time_in_the_last_run():
    from benchmarks.run import StepProgress

    stream = _Terminal()
    bar = StepProgress(["one call", "chains"], {"one call": 1.0, "chains": 3.0}, stream)
    bar.start("one call")
    bar.done("one call", 1.2)
    bar.bar.refresh()
    shown = stream.getvalue().replace("\r", "\n")
    bar.close()
    assert "25% of the last run's time" in shown and "<" in shown  # the ETA: elapsed<remaining
    assert "done in" not in shown  # on a terminal the bar, not the lines


def test_bench_progress_without_a_last_run_counts_steps_and_claims_no_eta():
    from benchmarks.run import StepProgress

    stream = _Terminal()
    bar = StepProgress(["one call", "chains"], None, stream)
    bar.done("one call", 1.0)
    bar.bar.refresh()
    shown = stream.getvalue()
    bar.close()
    assert "1/2 steps" in shown and "<" not in shown


def test_bench_progress_off_a_terminal_is_one_line_per_step():
    from benchmarks.run import StepProgress

    stream = io.StringIO()
    bar = StepProgress(["one call"], None, stream)
    bar.done("one call", 1.25)
    bar.close()
    assert stream.getvalue() == "bench: one call done in 1.2 s\n"


def test_a_rerun_of_some_steps_replaces_their_rows_keeps_the_rest_and_says_so(tmp_path, monkeypatch):
    import json

    import benchmarks.run as bench_run

    meta = {
        "cpus": 2,
        "cpu": "x",
        "python": "3",
        "machine": "m",
        "bench_wall_s": 100.0,
        "step_wall_s": {"one patient": 9.0, "exact read": 1.0},
        "load_before": [0.5, 0, 0],
        "load_after": [0.7, 0, 0],
        "versions": {k: "0" for k in ("sympy", "casadi", "pydy", "numpy", "scipy")},
    }

    def row(name, value):
        return {
            "id": name,
            "title": name,
            "unit": "s",
            "better": "lower",
            "entries": [
                {"name": name, "who": "ours", "median": value, "q1": value, "q3": value, "repeats": 1, "note": ""}
            ],
        }

    (tmp_path / "results.json").write_text(json.dumps({"meta": meta, "rows": [row("a", 1.0), row("h", 2.0)]}))
    monkeypatch.setattr(bench_run, "HERE", tmp_path)
    monkeypatch.setattr(bench_run, "_step", lambda label, tmp: [row("h", 3.0), row("j", 4.0)])
    assert bench_run.main(["--only", "one patient"]) == 0
    written = json.loads((tmp_path / "results.json").read_text())
    assert [(r["id"], r["entries"][0]["median"]) for r in written["rows"]] == [("a", 1.0), ("h", 3.0), ("j", 4.0)]
    assert written["meta"]["bench_wall_s"] == 100.0 and written["meta"]["step_wall_s"]["exact read"] == 1.0
    assert [r["steps"] for r in written["meta"]["reruns"]] == [["one patient"]]
    assert "steps 'one patient' were measured again alone" in (tmp_path / "results.md").read_text()
    # A second rerun of the same step replaces the first's statement instead of adding one.
    assert bench_run.main(["--only", "one patient"]) == 0
    assert len(json.loads((tmp_path / "results.json").read_text())["meta"]["reruns"]) == 1


def test_a_rerun_without_a_whole_run_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    import benchmarks.run as bench_run

    monkeypatch.setattr(bench_run, "HERE", tmp_path)
    assert bench_run.main(["--only", "exact read"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "whole run" in err


def test_sizing_row_names_the_chosen_knee_or_says_none_meets():
    """The sizing row's note states the search's verdict from ``size-knee --json``: how many of the grid's rotary
    knees were walked (the paper's damper counted apart), and the chosen candidate's label and mass or that no
    candidate meets every target."""
    from benchmarks.row_size_knee import verdict

    knee = {"surfaces": 8.0}
    candidates = [
        {"label": "rotary preset", "mass_kg": 1.1, "walked": True, "geometry": knee},
        {"label": "grid 3", "mass_kg": 0.8, "walked": True, "geometry": knee},
        {"label": "grid 4", "mass_kg": 0.6, "walked": False, "geometry": knee},
        {"label": "paper's damper", "mass_kg": 1.5, "walked": True, "geometry": None},
    ]
    assert verdict({"candidates": candidates, "chosen": None}) == (
        "2 of 3 rotary knees walked, and the paper's damper; no candidate meets every target"
    )
    assert verdict({"candidates": candidates, "chosen": 1}) == (
        "2 of 3 rotary knees walked, and the paper's damper; the lightest meeting every target: grid 3, 0.80 kg"
    )
    candidates[-1]["walked"] = False
    assert (
        verdict({"candidates": candidates, "chosen": None})
        == "2 of 3 rotary knees walked; no candidate meets every target"
    )
