"""Every number bounded to a documented range, TOML bounded and typed, values echoed short.

Each case is a failure the issue reproduced; runs are in-process
(``prosthesis_sym.cli.main``, ``scripts/design_pi.py``'s ``main``). Work that
valid input would start (a cluster, a design) is replaced by a sentinel, so a
case that is accepted costs nothing.
"""

from __future__ import annotations

import io
import math
import sys

import pytest

from prosthesis_sym import validate
from prosthesis_sym.design.specs import SPEC_BOUNDS, DesignSpec
from prosthesis_sym.errors import ParameterError, SpecificationError
from prosthesis_sym.parameters import load_parameters, parameters_from_mapping
from prosthesis_sym.population.sampling import PopulationSpec, sample_population


class ReachedWork(Exception):
    """Raised where an accepted command would start its real work."""


@pytest.fixture
def no_work(monkeypatch):
    """Every expensive command stops with ReachedWork where its work would begin."""
    import prosthesis_sym.design.patient_report as patient_report
    import prosthesis_sym.population.engine as engine
    import prosthesis_sym.population.evaluate as evaluate

    def stop(*args, **kwargs):
        raise ReachedWork

    monkeypatch.setattr(evaluate, "nominal_context", stop)  # the sweep's nominal designs, before its cluster
    monkeypatch.setattr(engine, "open_client", stop)
    monkeypatch.setattr(patient_report, "design_patient", stop)


def _refused(result, needle: str) -> None:
    assert result.code == 2, (result.code, result.err)
    assert len(result.err_lines) == 1 and needle in result.err_lines[0], result.err
    assert "Traceback" not in result.err and result.out == ""


DESIGN = ["design", "--height", "1.7", "--mass", "70"]


@pytest.mark.parametrize(
    "option, value, needle",
    [
        ("--overshoot", "5e-324", "--overshoot must be in [0.01, 95] %"),  # was: math domain error
        ("--overshoot", "99.99", "--overshoot must be in"),
        ("--ts", "5e-324", "--ts must be in [0.001, 1] s"),  # was: singular matrix
        ("--ts", "1e-6", "--ts must be in"),  # was: empty sequence
        ("--ts", "1e-4", "--ts must be in"),  # was: past 2 minutes
        ("--settling-time", "123456789012345678901234567890", "--settling-time must be in"),  # maximum dimension
        ("--disturbance", "1e29", "--disturbance must be in [-100, 100] N m"),  # was: exit 0
        ("--reference", "1e29", "--reference must be in"),  # was: exit 0
        ("--gain-margin", "1e29", "--gain-margin must be in [0, 60] dB"),
        ("--phase-margin", "180", "--phase-margin must be in [0, 180) deg"),
    ],
)
def test_design_spec_options_are_bounded(cli, no_work, option, value, needle):
    _refused(cli(*DESIGN, option, value), needle)


def test_design_refuses_a_horizon_of_more_samples_than_its_work_bound(cli, no_work):
    # ts = 2 s at Ts = 0.002 s: 10000 samples, 220 s of design on a loaded machine
    _refused(cli(*DESIGN, "--ts", "0.002"), "samples, more than 2000")


def test_a_horizon_at_its_floor_says_the_smallest_ts_rather_than_a_shorter_settling_time(cli, no_work):
    # the horizon is at least 20 s: no settling time lets --ts 0.005 s under design's 2000 samples
    _refused(cli(*DESIGN, "--ts", "0.005", "--settling-time", "0.1"), "--ts must be at least 0.01 s here")


def test_design_accepts_the_ends_of_every_range(cli, no_work):
    for option, field in (("--overshoot", "overshoot_pct"), ("--gain-margin", "gain_margin_dB")):
        for value in (SPEC_BOUNDS[field].low, SPEC_BOUNDS[field].high):
            with pytest.raises(ReachedWork):
                cli(*DESIGN, option, repr(value))


def test_design_pi_overshoot_is_bounded(design_pi, capsys):
    # issue: `design_pi.py --overshoot 5e-324` was a math domain error
    code = design_pi.main(["--overshoot", "5e-324"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--overshoot must be in [0.01, 95] %" in err, err


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"overshoot_pct": 5e-324}, "overshoot must be in"),
        ({"sample_time_s": 5e-324}, "sampling period Ts must be in"),
        ({"settling_time_s": 1.2e29}, "settling time must be in"),
        ({"disturbance_Nm": 1e29}, "disturbance must be in"),
        ({"settling_time_s": 20.0, "sample_time_s": 0.001}, "more than 20000"),
    ],
)
def test_the_python_api_refuses_the_same_specifications(kwargs, words):
    with pytest.raises(SpecificationError, match=words):
        DesignSpec(**kwargs)


# ------------------------------------------------------------------ the sweep's options

SWEEP = ["sweep", "--subjects", "3", "--no-figures"]


def test_a_damper_tolerance_of_minus_zero_is_zero(cli, no_work, tmp_path):
    # issue: `sweep --damper-tolerance -0` ended in numpy's "high - low < 0"
    spec = PopulationSpec(subjects=2, damper_tolerance=-0.0)
    assert math.copysign(1.0, spec.damper_tolerance) == 1.0
    assert all(f == 1.0 for s in sample_population(spec) for f in s.damper_factors)
    with pytest.raises(ReachedWork):
        cli(*SWEEP, "--damper-tolerance", "-0", "--out", str(tmp_path / "out"))


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--workers", "9999999999"], "the number of workers must be at most"),  # was: MemoryError
        (["--height-range", "0.5", "2.5"], "outside the plausible 1 to 2.3 m"),  # was: inf printed, exit 0
        (["--subjects", "100001"], "the number of subjects must be between 1 and 100000"),
        (["--batch-size", "100000000"], "--batch-size must be at most"),
        (["--bmi-range", "5", "20"], "plausible"),
    ],
)
def test_sweep_options_are_bounded(cli, no_work, tmp_path, args, needle):
    _refused(cli(*SWEEP, *args, "--out", str(tmp_path / "out")), needle)
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ TOML: bounded, typed, its own line ends


def _file(tmp_path, data: bytes) -> str:
    path = tmp_path / "p.toml"
    path.write_bytes(data)
    return str(path)


@pytest.mark.parametrize(
    "data, needle",
    [
        (b"[leg]\nm1 = " + b"[" * 300 + b"]" * 300 + b"\n", "nested deeper than 16"),  # was: RecursionError
        (b"[leg]\nm1 = " + b"9" * 5000 + b"\n", "a number of more than 1000 digits"),  # was: int-string limit
        (b"[leg]\npreset = [1]\n", "unknown [leg] preset [1]"),  # was: unhashable type
        (b"[leg]\npreset = {a = 1}\n", "unknown [leg] preset"),
        (b"[damper]\npreset = {a = 1}\n", "unknown [damper] preset"),  # was: unhashable type
        (b"[leg]\r\nm2 = 3.9\rg = 9.81\n", "a carriage return without a line feed on line 2"),  # was: accepted
        (b"[leg]\nsegments = 1000000\n", "segments must be at most 3"),
        (b"[leg]\nsegments = 2.0\n", "segments must be an integer"),
        (b"x" * (2**20 + 1), "larger than 1 MiB"),
    ],
)
def test_a_hostile_parameter_file_is_one_line(cli, tmp_path, data, needle):
    _refused(cli("simulate", "leg", "--duration", "0.1", "--params", _file(tmp_path, data)), needle)


def test_the_same_hostile_toml_on_standard_input(cli, monkeypatch):
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"[leg]\nm1 = " + b"[" * 500 + b"]" * 500)))
    _refused(cli("linearize", "--params", "-"), "standard input: arrays or tables nested deeper")


def test_crlf_line_ends_are_toml(tmp_path):
    assert load_parameters(_file(tmp_path, b"[leg]\r\nm2 = 3.9\r\n")).leg.m[1] == 3.9


def test_winter_with_one_segment_is_a_leg_not_a_missing_argument():
    # issue: `preset = "winter"` with `segments = 1` ended in a dataclass's missing argument
    leg = parameters_from_mapping({"leg": {"preset": "winter", "segments": 1}}).leg
    assert leg.segments == 1 and leg.l == ()


def test_a_one_segment_leg_is_refused_by_the_commands_that_need_a_knee(cli, tmp_path):
    path = _file(tmp_path, b'[leg]\npreset = "winter"\nsegments = 1\n')
    for argv in (["linearize"], ["simulate", "leg", "--duration", "0.1"], ["simulate", "gait"]):
        _refused(cli(*argv, "--params", path), "segment")


def test_toml_document_is_the_one_reader_and_names_its_source():
    with pytest.raises(ParameterError, match="^here: invalid TOML"):
        validate.toml_document(b"[leg\n", "here", error=ParameterError)
    assert validate.toml_document(b'a = "[[[["\n# [[[[[[[[[[[[[[[[[[[[\n', "x") == {"a": "[[[["}


# ------------------------------------------------------------------ values echoed short


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "leg", "--params", "x" * 10_000_000],
        ["simulate", "gait", "--controller", "x" * 10_000_000],
        ["design", "--overshoot", "1" * 10_000_000],
        ["sweep", "--scheduler", "x" * 10_000_000],
    ],
)
def test_an_error_echoing_a_10_mb_value_is_a_short_line(cli, argv):
    result = cli(*argv)
    assert result.code == 2 and len(result.err_lines) == 1 and len(result.err) < 500, len(result.err)


def test_an_integer_too_long_to_print_is_shown_by_its_size():
    assert validate.show_value(10**5000) == "an integer of about 5000 digits"
