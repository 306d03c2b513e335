"""The README tells the truth: its two opening commands, and the benchmark table make bench wrote."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_opens_with_the_two_newcomer_commands():
    head = (ROOT / "README.md").read_text().splitlines()[:8]
    assert any(
        line.startswith("make ") or line.strip().startswith("make  ") or line.split("#")[0].strip() == "make"
        for line in head
    )
    assert any(line.split("#")[0].strip() == "make test" for line in head)


def test_readme_benchmark_table_is_the_one_make_bench_wrote():
    readme = (ROOT / "README.md").read_text()
    results = (ROOT / "benchmarks" / "results.md").read_text().strip()
    assert results in readme, "README's benchmark table differs from benchmarks/results.md: paste it again"


def test_ci_runs_the_readme_test_command():
    assert "make test" in (ROOT / ".ci" / "run").read_text()
