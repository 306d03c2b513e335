"""``prosthesis-sym sweep``: files on a small population, one-line errors within seconds."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from prosthesis_sym.parameters import KneeMount, damper_preset, leg_preset
from prosthesis_sym.population.engine import open_client
from prosthesis_sym.population.evaluate import nominal_context
from prosthesis_sym.population.results import FIGURES, spec_counts


@pytest.fixture(scope="module")
def scheduler():
    """Address of a running 2-worker cluster, to exercise --scheduler."""
    with open_client(workers=2) as client:
        yield client.scheduler.address


@pytest.mark.parametrize(
    "args, words",
    [
        (["--height-range", "1.95", "1.50"], "upside down"),
        (["--subjects", "0"], "number of subjects"),
        (["--workers", "0"], "workers"),
        (["--damper-tolerance", "2"], "tolerance"),
        (["--subjects", "many"], "integer"),
        (["--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
        (["--scheduler", "not an address"], "not of the form"),
        (["--identify"], "needs --redesign"),
        (["--walk", "--identify"], "--identify"),
    ],
)
def test_bad_input_is_one_line_and_status_2(cli, tmp_path, monkeypatch, args, words):
    """Refused before any work: an option error before the nominal design and the cluster (patched to fail);
    a scheduler's address when the client connects, within CONNECT_TIMEOUT_S (no wall-clock bound: a busy
    machine may take longer to get there)."""
    import prosthesis_sym.population.engine as engine
    import prosthesis_sym.population.evaluate as evaluate

    if "--scheduler" not in args:
        monkeypatch.setattr(evaluate, "nominal_context", lambda *a, **k: pytest.fail("the nominal design started"))
        monkeypatch.setattr(engine, "open_client", lambda *a, **k: pytest.fail("a cluster started"))
    result = cli("sweep", "--out", str(tmp_path / "out"), *args)
    if "cannot reach" in words:
        assert f"within {engine.CONNECT_TIMEOUT_S:g} s" in result.err
    assert result.code == 2
    assert len(result.err_lines) == 1, result.err
    assert words in result.err_lines[0]
    assert "Traceback" not in result.err
    assert not (tmp_path / "out").exists()


def test_help_names_the_nominal_controllers(cli):
    result = cli("sweep", "--help")
    assert result.code == 0
    assert "root-locus" in result.out and "--scheduler ADDRESS" in result.out
    assert "--params FILE" in result.out and "--format {png,svg,pdf}" in result.out


def test_sweep_writes_table_summary_and_figures(cli, tmp_path, scheduler):
    out = tmp_path / "sweep"
    result = cli("sweep", "--subjects", "8", "--seed", "3", "--scheduler", scheduler, "--redesign", "--out", str(out))
    assert result.code == 0, result.err
    assert "fraction meeting the specifications" in result.out
    assert "root-locus PID" in result.out and "searched PI" in result.out
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["subject"]) == list(range(8))
    csv = pd.read_csv(out / "results.csv")
    assert list(csv.columns) == list(table.columns)
    pd.testing.assert_series_equal(csv["pid_nl_overshoot_pct"], table["pid_nl_overshoot_pct"], check_exact=True)
    sample = pd.read_csv(out / "sample.csv")
    pd.testing.assert_frame_equal(sample, csv[sample.columns], check_exact=True)
    assert "pid_redesign_nl_meets_specs" in table.columns
    summary = json.loads((out / "summary.json").read_text())
    assert summary["subjects"] == 8 and summary["errors"] == 0
    assert set(summary["meets_specs"]) == {"pid", "pi", "pid_redesign", "patient"}
    frac = summary["meets_specs"]["pid"]["nonlinear_sampled"]
    assert frac == pytest.approx(table["pid_nl_meets_sampled_specs"].mean())
    assert len(summary["worst"]) == 8
    assert summary["percentiles"]["pid_nl_overshoot_pct"]["p50"] == pytest.approx(
        table["pid_nl_overshoot_pct"].median()
    )
    for name in FIGURES:
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the pass/fail figure's categories count what summary.json counts
    ctx = nominal_context(redesign=True)
    for key, fractions in summary["meets_specs"].items():
        counts = spec_counts(table, key, ctx)
        assert counts["both"] == round(fractions["nonlinear_sampled"] * 8) and sum(counts.values()) == 8, key
    assert summary["controller_names"]["pid_redesign"] == "root-locus PID redesigned per subject"
    assert "root-locus PID redesigned per subject" in result.out
    # The per-patient rule's chosen design on its perturbed legs: per subject, and summed up.
    assert {"patient_design", "patient_perturbed_meets", "patient_perturbed_all", "patient_box_meets_specs"} <= set(
        table.columns
    )
    perturbed = summary["perturbed"]
    assert perturbed["subjects"] == 8 and perturbed["tolerance"]["legs"] == 64
    assert perturbed["all_legs"] == pytest.approx(table["patient_perturbed_all"].astype(float).mean())
    failing = table["patient_perturbed_failing"].dropna()
    assert sum(e["subjects"] for e in perturbed["failing_legs"]) <= sum(len(f.split(";")) for f in failing)
    assert "on its perturbed legs" in result.out


def test_same_seed_same_files(cli, tmp_path, scheduler):
    for name in ("a", "b"):
        assert (
            cli(
                "sweep",
                "--subjects",
                "4",
                "--seed",
                "7",
                "--scheduler",
                scheduler,
                "--no-figures",
                "--out",
                str(tmp_path / name),
            ).code
            == 0
        )
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


# --------------------------------------------------------------------------- --params


def _paper_file(path):
    """The paper's parameter set written out value by value (what the default must equal)."""
    leg = leg_preset("paper").as_dict()
    damper = damper_preset("paper").as_dict()
    knee = dict(zip(KneeMount.names(), KneeMount().vector()))
    lines = [
        "[leg]",
        'preset = "paper"',
        *(f"{k} = {v!r}" for k, v in leg.items()),
        "[damper]",
        'preset = "paper"',
        *(f"{k} = {v!r}" for k, v in damper.items()),
        "[knee]",
        *(f"{k} = {v!r}" for k, v in knee.items()),
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


SMALL = ("--subjects", "4", "--seed", "5", "--no-margins")


@pytest.fixture(scope="module")
def default_run(scheduler, tmp_path_factory):
    """A small sweep without --params (and with the swing check, which uses the knee mount)."""
    from prosthesis_sym.cli import main

    out = tmp_path_factory.mktemp("default") / "sweep"
    assert main(["sweep", *SMALL, "--swing", "--no-figures", "--scheduler", scheduler, "--out", str(out)]) == 0
    return out


def _without(summary: dict, *keys) -> dict:
    return {k: v for k, v in summary.items() if k not in keys}


def test_the_default_is_the_paper_file_passed_explicitly(cli, tmp_path, scheduler, default_run):
    out = tmp_path / "paper"
    paper = _paper_file(tmp_path / "paper.toml")
    result = cli(
        "sweep", *SMALL, "--swing", "--no-figures", "--scheduler", scheduler, "--params", str(paper), "--out", str(out)
    )
    assert result.code == 0, result.err
    for name in ("results.csv", "sample.csv", "results.parquet"):
        assert (out / name).read_bytes() == (default_run / name).read_bytes(), name
    ours = json.loads((out / "summary.json").read_text())
    default = json.loads((default_run / "summary.json").read_text())
    assert default["parameters"]["source"] == "defaults" and ours["parameters"]["source"] == str(paper)
    for part in ("nominal_leg", "nominal_damper", "knee"):  # the same values, whatever the names
        assert _without(ours["parameters"][part], "name") == _without(default["parameters"][part], "name")
    assert _without(ours, "parameters", "nominal_source", "run") == _without(
        default, "parameters", "nominal_source", "run"
    )


def test_params_from_standard_input_change_the_drawn_dampers(cli, tmp_path, scheduler, default_run, monkeypatch):
    import io
    import sys

    toml = b"[damper]\nc0a = 4000.0\nk0 = 3000.0\n"
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(toml), encoding="utf-8"))
    out = tmp_path / "stdin"
    result = cli(
        "sweep", *SMALL, "--swing", "--scheduler", scheduler, "--params", "-", "--format", "svg", "--out", str(out)
    )
    assert result.code == 0, result.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["source"] == "<stdin>"
    assert summary["parameters"]["nominal_damper"]["c0a"] == 4000.0
    assert "parameters: <stdin>" in result.out
    ours, default = pd.read_csv(out / "sample.csv"), pd.read_csv(default_run / "sample.csv")
    factors = [c for c in default.columns if c.startswith("damper_factor_")]
    pd.testing.assert_frame_equal(ours[factors], default[factors], check_exact=True)  # the same draws...
    assert (ours["damper_c0a"] == 4000.0 * ours["damper_factor_c0a"]).all()  # ...around another damper
    assert (ours["damper_c0a"] != default["damper_c0a"]).all() and (ours["damper_k0"] != default["damper_k0"]).all()
    pd.testing.assert_series_equal(ours["damper_c1a"], default["damper_c1a"], check_exact=True)
    pd.testing.assert_frame_equal(
        ours[["height_m", "body_mass_kg", "leg_m2", "leg_r2"]],
        default[["height_m", "body_mass_kg", "leg_m2", "leg_r2"]],
        check_exact=True,
    )
    # the swing check runs with the drawn dampers, so its torques change; the knee step does not use the damper
    table, reference = pd.read_csv(out / "results.csv"), pd.read_csv(default_run / "results.csv")
    assert (table["swing_peak_torque_Nm"] != reference["swing_peak_torque_Nm"]).any()
    pd.testing.assert_series_equal(table["pid_nl_overshoot_pct"], reference["pid_nl_overshoot_pct"], check_exact=True)
    for name in FIGURES:
        assert (out / f"{name}.svg").read_bytes().lstrip().startswith((b"<?xml", b"<svg")), name
        assert not (out / f"{name}.png").exists()


@pytest.mark.parametrize(
    "text, words",
    [
        ("[damper]\nc0 = 1.0\n", "unknown key(s) in [damper]: c0"),
        ("[leg]\nm2 = -3.0\n", "m2"),
        ("[knee]\nmoment_arm = 1e9\n", "moment_arm"),
        ("[leg\n", "invalid TOML"),
        ("[leg]\nsegments = 3\n", "two-segment"),
        ("[damper]\nc0a = 1.05\n", "tolerance"),  # +-10 % would draw c0a below its plausible 1 N s/m
        (None, "not found"),
    ],
)
def test_a_bad_parameter_file_is_one_line_and_no_cluster(cli, tmp_path, monkeypatch, text, words):
    import prosthesis_sym.population.engine as engine

    monkeypatch.setattr(engine, "open_client", lambda *a, **k: pytest.fail("a cluster started"))
    path = tmp_path / "params.toml"
    if text is not None:
        path.write_text(text)
    result = cli("sweep", "--subjects", "2", "--params", str(path), "--out", str(tmp_path / "out"))
    assert result.code == 2, result.err
    assert len(result.err_lines) == 1 and words in result.err_lines[0], result.err
    assert "Traceback" not in result.err and "Dask dashboard" not in result.err
    assert not (tmp_path / "out").exists()


def test_a_bad_parameter_file_on_standard_input_is_one_line(cli, tmp_path, monkeypatch):
    import io
    import sys

    import prosthesis_sym.population.engine as engine

    monkeypatch.setattr(engine, "open_client", lambda *a, **k: pytest.fail("a cluster started"))
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"[damper]\nc0a = \n"), encoding="utf-8"))
    result = cli("sweep", "--params", "-", "--out", str(tmp_path / "out"))
    assert result.code == 2 and len(result.err_lines) == 1 and "standard input" in result.err_lines[0]
