"""One path, one role: a command refuses, before its work, an output that is another output or one of its inputs.

:func:`prosthesis_sym.validate.claim_path`: ``identify rec.csv --out rec.csv`` would replace the record with its fit,
``--json X --plot X`` would find X taken by the other at the end, and two outputs that write one file inside a
folder (``--json c/knee_controller.c --c-out c``, ``sweep --out s --json s/summary.json``) would lose one of them
at the end.
"""

from __future__ import annotations

import pytest

from prosthesis_sym.files import output_set
from prosthesis_sym.validate import claim_path


@pytest.fixture
def record(cli, tmp_path):
    path = tmp_path / "rec.csv"
    assert cli("simulate", "pendulum", "--csv", str(path), "--voltages", "0").code == 0
    return path


def test_an_output_that_is_the_record_it_reads_is_refused_and_the_record_kept(cli, record):
    before = record.read_bytes()
    result = cli("identify", str(record), "--out", str(record))
    assert result.code == 2 and len(result.err_lines) == 1, result.err
    assert "is the record, which this command reads" in result.err
    assert record.read_bytes() == before


def test_an_output_that_is_the_parameter_file_it_reads_is_refused_and_the_file_kept(cli, tmp_path):
    params = tmp_path / "device.toml"
    params.write_text("[walk]\n")
    result = cli("simulate", "pendulum", "--csv", str(params), "--params", str(params))
    assert result.code == 2 and len(result.err_lines) == 1, result.err
    assert "is the parameter file, which this command reads" in result.err
    assert params.read_text() == "[walk]\n"


def test_two_outputs_on_one_path_are_refused_before_the_work(cli, record, tmp_path):
    target = tmp_path / "same"
    result = cli("identify", str(record), "--out", str(target), "--json", str(target))
    assert result.code == 2 and len(result.err_lines) == 1, result.err
    assert "--json" in result.err and "is also --out's output file" in result.err
    assert not target.exists()
    result = cli("design", "--height", "1.7", "--mass", "70", "--json", str(target), "--plot", str(target))
    assert result.code == 2 and "is also --plot's output folder" in result.err, result.err
    assert not target.exists() and not list(tmp_path.glob(".same*"))  # not a temporary file left either


@pytest.mark.parametrize(
    "argv, inside",
    [
        (("design", "--height", "1.7", "--mass", "70"), ("--c-out", "knee_controller.c")),
        (("sweep", "--subjects", "2"), ("--out", "summary.json")),
        (("sweep", "--walk", "--knee", "rotary", "--subjects", "2"), ("--out", "sample.csv")),
        (("sweep", "--subjects", "2"), ("--out", ".lock")),  # the folder's lock, which --json would replace
        (("sweep", "--subjects", "2"), ("--out", "overshoot_hist.png")),  # a figure's
        (("sweep", "--walk", "--subjects", "2", "--format", "svg"), ("--out", "stance_knee_hist.svg")),
    ],
)
def test_an_output_that_is_a_file_a_folder_option_writes_is_refused_before_the_work(cli, tmp_path, argv, inside):
    # issue: `sweep --out s --json s/summary.json` and `design --json c/knee_controller.c --c-out c` failed only at
    # the end (exit 1, after the whole sweep or design); the folder option's files are claimed before the work
    option, name = inside
    folder = tmp_path / "folder"
    result = cli(*argv, option, str(folder), "--json", str(folder / name))
    assert result.code == 2 and len(result.err_lines) == 1, result.err
    assert f"is also {option}'s output file" in result.err
    assert not folder.exists()


@pytest.mark.parametrize(
    "argv, figure",
    [
        (("design", "--height", "1.7", "--mass", "70"), "step.png"),
        (("design", "--height", "1.7", "--mass", "70", "--format", "svg"), "bode.svg"),
        (("simulate", "walk", "--controller", "semi-active"), "walk_fault.png"),
        (("simulate", "leg", "--duration", "0.1"), "leg_knee_angle.png"),
        (("simulate", "gait"), "gait_torque.png"),
        (("damper",), "damper_force_time.png"),
        (("size-knee",), "sizing.png"),
    ],
)
def test_an_output_that_is_one_of_the_plot_folders_figures_is_refused_before_the_work(cli, tmp_path, argv, figure):
    # issue: `design --plot p --json p/step.png` failed after the work (exit 1): the figures' names are claimed too
    folder = tmp_path / "plots"
    result = cli(*argv, "--plot", str(folder), "--json", str(folder / figure))
    assert result.code == 2 and len(result.err_lines) == 1, result.err
    assert "--plot" in result.err and "is also --json's output file; give each output its own path" in result.err
    assert not folder.exists()


def test_identify_claims_the_figure_of_its_record_kind(cli, record, tmp_path):
    folder = tmp_path / "plots"
    argv = ("identify", str(record), "--out", str(tmp_path / "fit.toml"), "--plot", str(folder))
    result = cli(*argv, "--json", str(folder / "identify_pendulum_fit.png"))
    assert result.code == 2 and "is also --json's output file" in result.err, result.err
    assert not folder.exists() and not (tmp_path / "fit.toml").exists()


def test_the_design_figures_claimed_are_the_figures_written(cli, tmp_path):
    """The design figures' names are listed beside their writers (design/plots.py): what each program writes is
    what it claims, so that the refusal above can neither miss one nor refuse a name no figure has."""
    import subprocess
    import sys

    from prosthesis_sym.design.plots import DESIGN_FIGURE_FILES, PATIENT_FIGURE_FILES
    from prosthesis_sym.runtime.functions import PROJECT_ROOT

    assert cli("design", "--height", "1.7", "--mass", "70", "--plot", str(tmp_path / "d"), "--format", "pdf").code == 0
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == sorted(
        name.replace(".png", ".pdf") for name in PATIENT_FIGURE_FILES
    )
    script = PROJECT_ROOT / "scripts" / "design_pi.py"
    proc = subprocess.run([sys.executable, str(script), "--plot", str(tmp_path / "p")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == sorted(DESIGN_FIGURE_FILES)
    proc = subprocess.run(
        [sys.executable, str(script), "--plot", str(tmp_path / "q"), "--json", str(tmp_path / "q" / "bode.png")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "is also --json's output file" in proc.stderr, proc.stderr


def test_two_writes_of_one_file_in_one_set_fail_and_neither_lands(tmp_path):
    # the writer's own guard, behind the claims: a set that writes one file twice fails whole
    from prosthesis_sym.files import OutputError, write_atomic

    with pytest.raises(OutputError, match="written twice"), output_set():
        write_atomic(tmp_path / "a.txt", "first")
        write_atomic(tmp_path / "a.txt", "second")
    assert list(tmp_path.iterdir()) == []


def test_one_folder_for_two_outputs_and_one_input_read_twice_are_allowed(tmp_path):
    with output_set():
        claim_path("--plot", tmp_path / "out", "folder")
        claim_path("--c-out", tmp_path / "out", "folder")
        claim_path("the parameter file", tmp_path / "p.toml", "input")
        claim_path("the parameter file", tmp_path / "p.toml", "input")
        claim_path("--json", tmp_path / "r.json", "file")
        claim_path("--json", tmp_path / "r.json", "file")  # the same option checked twice
    claim_path("--json", tmp_path / "out", "file")  # outside a command's output set: nothing to compare


def test_a_symbolic_link_to_an_input_is_that_input(tmp_path):
    from prosthesis_sym.errors import InputError

    real = tmp_path / "rec.csv"
    real.write_text("x")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    with output_set(), pytest.raises(InputError, match="which this command reads"):
        claim_path("the record", real, "input")
        claim_path("--out", link, "file")
