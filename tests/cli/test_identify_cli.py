"""``simulate pendulum``, ``simulate bench`` and ``identify``: records written, bad records refused in one line."""

from __future__ import annotations

import pytest

from prosthesis_sym.identify.records import BENCH_COLUMNS, PENDULUM_COLUMNS


@pytest.fixture(scope="module")
def record_text(tmp_path_factory):
    from prosthesis_sym.cli import main

    path = tmp_path_factory.mktemp("rec") / "rec.csv"
    assert main(["simulate", "pendulum", "--csv", str(path), "--duration", "1", "--seed", "4"]) == 0
    return path.read_text()


def test_pendulum_record_has_the_documented_columns(record_text):
    lines = record_text.splitlines()
    assert lines[0] == ",".join(PENDULUM_COLUMNS)
    assert len(lines) == 1 + 3 * 101  # three voltages, 1 s at 100 Hz and the release


def test_bench_record_has_the_documented_columns(cli, tmp_path):
    path = tmp_path / "bench.csv"
    result = cli("simulate", "bench", "--csv", str(path), "--voltages", "0,1")
    assert result.code == 0, result.err
    assert path.read_text().splitlines()[0] == ",".join(BENCH_COLUMNS)


def test_same_seed_gives_the_same_record(record_text, tmp_path, cli):
    path = tmp_path / "again.csv"
    assert cli("simulate", "pendulum", "--csv", str(path), "--duration", "1", "--seed", "4").code == 0
    assert path.read_text() == record_text


def _broken(record_text: str, kind: str) -> str:
    lines = record_text.splitlines()
    header, rows = lines[0], lines[1:]
    columns = header.split(",")
    k = columns.index("knee_angle_rad")
    if kind == "missing column":
        return "\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != k) for line in lines)
    if kind == "nan":
        cells = rows[5].split(",")
        cells[k] = "nan"
        rows[5] = ",".join(cells)
    if kind == "time backwards":
        rows[4], rows[5] = rows[5], rows[4]
    if kind == "too few samples":
        rows = rows[:10]
    if kind == "degrees":
        t = columns.index("knee_angle_rad")
        rows = [
            ",".join(f"{float(c) * 57.2958:.6g}" if i == t else c for i, c in enumerate(r.split(","))) for r in rows
        ]
    if kind == "milliseconds":
        t = columns.index("time_s")
        rows = [",".join(f"{float(c) * 1e3:.6g}" if i == t else c for i, c in enumerate(r.split(","))) for r in rows]
    return "\n".join([header, *rows]) + "\n"


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("missing column", "missing column(s) knee_angle_rad"),
        ("nan", "not a finite number"),
        ("time backwards", "not strictly increasing"),
        ("too few samples", "fewer than 20"),
        ("degrees", "knee_angle_rad"),
        ("milliseconds", "wrong units?"),
    ],
)
def test_bad_record_is_one_line_and_exit_2(kind, message, record_text, tmp_path, cli):
    path = tmp_path / "bad.csv"
    path.write_text(_broken(record_text, kind))
    result = cli("identify", str(path), "--out", str(tmp_path / "fit.toml"))
    assert result.code == 2
    assert len(result.err.strip().splitlines()) == 1 and message in result.err, result.err
    assert not (tmp_path / "fit.toml").exists()


def test_identify_fits_a_bench_record_writes_a_loadable_file_and_draws_its_loops(tmp_path, cli):
    from prosthesis_sym.identify.figures import BENCH_FIGURE_FILES
    from prosthesis_sym.parameters import load_parameters

    path = tmp_path / "bench.csv"
    assert cli("simulate", "bench", "--csv", str(path), "--voltages", "0,2.25").code == 0
    out = tmp_path / "fit.toml"
    result = cli("identify", str(path), "--out", str(out), "--plot", str(tmp_path / "figs"))
    assert result.code == 0, result.err
    assert result.out.startswith("damper bench test") and "least-squares iterations" in result.out
    assert "poorly identifiable" in result.out  # a bench record does not determine every Bouc-Wen parameter
    assert out.read_text().startswith("# prosthesis-sym identify: the damper bench test")
    assert load_parameters(out).damper.c0a > 0
    assert (tmp_path / "figs" / BENCH_FIGURE_FILES[0]).stat().st_size > 10_000


@pytest.mark.parametrize(
    ("dropped", "message"),
    [
        ("displacement_m", "missing column(s) displacement_m"),
        # a bench record without its force is still a bench record: told the bench's columns, not the pendulum's
        ("force_N", "missing column(s) force_N; a record needs run, time_s, displacement_m"),
    ],
)
def test_a_bench_record_missing_a_column_is_one_line_and_exit_2(tmp_path, cli, dropped, message):
    path = tmp_path / "bench.csv"
    assert cli("simulate", "bench", "--csv", str(path), "--voltages", "0").code == 0
    lines = path.read_text().splitlines()
    drop = lines[0].split(",").index(dropped)
    path.write_text("\n".join(",".join(c for i, c in enumerate(l.split(",")) if i != drop) for l in lines) + "\n")
    result = cli("identify", str(path), "--out", str(tmp_path / "fit.toml"))
    assert result.code == 2 and len(result.err_lines) == 1 and message in result.err, result.err
    assert not (tmp_path / "fit.toml").exists()


def test_the_header_that_decides_the_record_kind_is_read_within_its_bound(tmp_path, monkeypatch):
    from prosthesis_sym.cli import identify

    path = tmp_path / "bench.csv"
    path.write_text("run,time_s,displacement_m,voltage_V,force_N\n")
    assert identify._kind(str(path)) == "bench"
    monkeypatch.setattr(identify, "HEADER_BYTES", 8)  # "run,time": no bench column within the bound
    assert identify._kind(str(path)) == "pendulum"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"run,time_s,knee_angle_rad,voltage_V,thigh_angle_rad\n1,0\x00,0,0,1.5\n", "line 2: a NUL byte"),
        (b"\x00" * 200_000, "line 1: a NUL byte"),
        (b"run,time_s,knee_angle_rad,voltage_V,thigh_angle_rad\n1," + b"9" * 200_000 + b",0,0,1\n", "not a CSV"),
    ],
    ids=["nul in a row", "nul and no line end", "a field past csv's limit"],
)
def test_a_file_that_is_not_csv_text_is_one_line_and_exit_2(tmp_path, cli, content, message):
    path = tmp_path / "rec.csv"
    path.write_bytes(content)
    result = cli("identify", str(path), "--out", str(tmp_path / "fit.toml"))
    assert result.code == 2 and len(result.err_lines) == 1 and message in result.err, result.err
    assert not (tmp_path / "fit.toml").exists()


def test_pendulum_options_are_checked_before_any_work(tmp_path, cli):
    for args, message in (
        (("--noise", "2"), "--noise"),
        (("--voltages", "0,9"), "voltage 9"),
        (("--params", "x.toml", "--height", "1.8"), "--height and --mass"),
        (("--angle", "400"), "--angle"),
    ):
        result = cli("simulate", "pendulum", "--csv", str(tmp_path / "r.csv"), *args)
        assert result.code == 2 and message in result.err, result.err


def test_identify_profile_prints_and_writes_which_intervals_are_the_profile_likelihoods(tmp_path, cli):
    from prosthesis_sym.identify.fitfile import read_identified

    path = tmp_path / "bench.csv"
    assert cli("simulate", "bench", "--csv", str(path), "--seed", "0").code == 0
    out = tmp_path / "fit.toml"
    result = cli("identify", str(path), "--out", str(out), "--profile")
    assert result.code == 0, result.err
    line = next(line for line in result.out.splitlines() if line.startswith("profile likelihood:"))
    profiled = line.split(": ")[-1].split(", ")
    assert profiled != ["none"]
    for name in profiled:
        assert any(row.startswith(name) and row.endswith("(profile likelihood)") for row in result.out.splitlines())
    identified = read_identified(out)
    assert sorted(n for n in identified.names if identified.interval(n) == "profile") == sorted(profiled)


def test_identify_profile_of_a_pendulum_record_reports_its_refits_and_writes_each_intervals_source(
    record_text, tmp_path, cli
):
    from prosthesis_sym.identify.fitfile import read_identified

    path = tmp_path / "rec.csv"
    path.write_text(record_text)
    out = tmp_path / "fit.toml"
    result = cli("identify", str(path), "--out", str(out), "--profile")
    assert result.code == 0, result.err
    line = next(line for line in result.out.splitlines() if line.startswith("profile likelihood:"))
    refits = int(line.split(":")[1].split()[0])
    identified = read_identified(out)
    assert refits >= 2 * len(identified.names)  # a refit at each Gauss-Newton end at least
    profiled = line.split(": ")[-1].split(", ")
    assert sorted(n for n in identified.names if identified.interval(n) == "profile") == sorted(
        name for name in profiled if name != "none"
    )
