"""The command line's conventions: --version, --json FILE|-, -v after the sub-command, --params -."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

from prosthesis_sym import __version__
from prosthesis_sym.cli import build_parser, main
from prosthesis_sym.runtime.functions import PROJECT_ROOT

SCRIPT = PROJECT_ROOT / "scripts" / "design_pi.py"


def _cli(*args, stdin: str | None = None):
    return subprocess.run(
        [sys.executable, "-m", "prosthesis_sym", *args], capture_output=True, text=True, input=stdin, timeout=300
    )


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"prosthesis-sym {__version__}"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and __version__ in proc.stdout


@pytest.mark.parametrize(
    "argv",
    [
        ["-v", "linearize"],
        ["linearize", "-v"],
        ["linearize", "--verbose"],
        ["-v", "simulate", "leg"],
        ["simulate", "leg", "-v"],
        ["simulate", "-v", "leg"],
    ],
)
def test_verbose_before_or_after_the_sub_command(argv):
    assert build_parser().parse_args(argv).verbose is True


@pytest.mark.parametrize("argv", [["linearize"], ["simulate", "gait"], ["sweep"], ["damper"]])
def test_verbose_defaults_to_false(argv):
    assert build_parser().parse_args(argv).verbose is False


@pytest.mark.parametrize(
    "argv", [["linearize"], ["simulate", "leg"], ["simulate", "gait"], ["damper"], ["sweep"], ["design"]]
)
def test_every_json_command_takes_a_file_a_dash_or_nothing(argv):
    parser = build_parser()
    assert parser.parse_args([*argv, "--json", "out.json"]).json == "out.json"
    assert parser.parse_args([*argv, "--json", "-"]).json == "-"
    assert parser.parse_args([*argv, "--json"]).json == "-"


def test_linearize_json_file_equals_stdout(tmp_path):
    target = tmp_path / "lin.json"
    assert main(["linearize", "--json", str(target)]) == 0
    out = io.StringIO()
    from contextlib import redirect_stdout

    with redirect_stdout(out):
        assert main(["linearize", "--json", "-"]) == 0
    assert json.loads(target.read_text()) == json.loads(out.getvalue())


def test_damper_json_file_and_text(tmp_path, capsys):
    target = tmp_path / "loops.json"
    assert main(["damper", "--voltages", "0,1", "--json", str(target)]) == 0
    text = capsys.readouterr().out
    assert "force_max" in text and not text.lstrip().startswith("{")  # the text report, and the JSON in the file
    data = json.loads(target.read_text())
    assert [c["voltage"] for c in data["cycles"]] == [0.0, 1.0]


def test_json_into_a_folder_is_refused_before_any_work(tmp_path, capsys):
    assert main(["damper", "--json", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--json" in err


def test_params_from_standard_input():
    toml = "[damper]\nc0a = 2100.0\n"
    proc = _cli("damper", "--voltages", "0", "--params", "-", "--json", "-", stdin=toml)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["damper"]["c0a"] == 2100.0 and "<stdin>" in data["damper"]["name"]
    bad = _cli("damper", "--params", "-", stdin="[damper]\nc0a = \n")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "standard input" in bad.stderr


def test_design_pi_json_dash_prints_the_json_only():
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--linear-only", "--json", "-"], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert "specs" in json.loads(proc.stdout)


def test_sweep_progress_shows_an_eta_only_after_the_warm_up():
    from prosthesis_sym.population.engine import _SweepProgress

    stream = io.StringIO()
    with _SweepProgress(100, stream, warmup_batches=2) as bar:
        bar.update(10)
        bar.update(10)
        during = stream.getvalue()
        bar.update(10)
        after = stream.getvalue()[len(during) :]
    assert "warming up" in during and "<" not in during  # tqdm writes the ETA as elapsed<remaining
    assert "30/100" in after and "<" in after and "subject/s" in after


def test_sweep_json_on_stdout_and_the_dashboard_address(tmp_path):
    proc = _cli(
        "sweep",
        "--subjects",
        "4",
        "--workers",
        "1",
        "--no-margins",
        "--no-figures",
        "--out",
        str(tmp_path / "sweep"),
        "--json",
        "-",
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["subjects"] == 4
    assert json.loads((tmp_path / "sweep" / "summary.json").read_text()) == summary
    assert "Dask dashboard: http://127.0.0.1:" in proc.stderr


def test_params_dash_with_nothing_piped_in_is_refused_not_read_as_the_defaults():
    proc = _cli("damper", "--voltages", "0", "--params", "-", stdin="  \n")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "standard input is empty" in proc.stderr


def test_the_command_line_runs_its_linear_algebra_on_one_thread_unless_the_user_says_otherwise(cli, monkeypatch):
    # a second thread of the linear algebra only spun beside the pendulum fit: twice its CPU, the same wall time
    import os

    from prosthesis_sym.cli import LINEAR_ALGEBRA_THREADS

    monkeypatch.setenv("OMP_NUM_THREADS", "unset below")  # recorded as it was, so that the test leaves it so
    monkeypatch.delenv("OMP_NUM_THREADS")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    assert cli("--version").code == 0
    assert os.environ["OMP_NUM_THREADS"] == LINEAR_ALGEBRA_THREADS["OMP_NUM_THREADS"] == "1"
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"  # the user's own setting is kept
