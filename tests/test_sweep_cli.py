"""``prosthesis-sym sweep``: files on a small population, one-line errors within seconds."""

from __future__ import annotations

import json
import time

import pandas as pd
import pytest

from prosthesis_sym.population.engine import open_client


@pytest.fixture(scope="module")
def scheduler():
    """Address of a running 2-worker cluster, to exercise --scheduler."""
    with open_client(workers=2) as client:
        yield client.scheduler.address


@pytest.mark.parametrize("args, words", [
    (["--height-range", "1.95", "1.50"], "upside down"),
    (["--subjects", "0"], "number of subjects"),
    (["--workers", "0"], "workers"),
    (["--damper-tolerance", "2"], "tolerance"),
    (["--subjects", "many"], "integer"),
    (["--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"),
    (["--scheduler", "not an address"], "not of the form"),
])
def test_bad_input_is_one_line_and_status_2(cli, tmp_path, args, words):
    start = time.monotonic()
    result = cli("sweep", "--out", str(tmp_path / "out"), *args)
    assert time.monotonic() - start < 6.0
    assert result.code == 2
    assert len(result.err_lines) == 1, result.err
    assert words in result.err_lines[0]
    assert "Traceback" not in result.err
    assert not (tmp_path / "out").exists()


def test_help_names_the_nominal_controllers(cli):
    result = cli("sweep", "--help")
    assert result.code == 0
    assert "root-locus" in result.out and "--scheduler ADDRESS" in result.out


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
    frac = summary["meets_specs"]["pid"]["nonlinear"]
    assert frac == pytest.approx(table["pid_nl_meets_specs"].mean())
    assert len(summary["worst"]) == 8
    assert summary["percentiles"]["pid_nl_overshoot_pct"]["p50"] == pytest.approx(
        table["pid_nl_overshoot_pct"].median())
    for name in ("overshoot_hist.png", "settling_time_hist.png", "overshoot_vs_body_mass.png",
                 "overshoot_vs_height.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_same_seed_same_files(cli, tmp_path, scheduler):
    for name in ("a", "b"):
        assert cli("sweep", "--subjects", "4", "--seed", "7", "--scheduler", scheduler, "--no-figures",
                   "--out", str(tmp_path / name)).code == 0
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()
