"""The README is a front page a newcomer reads in five minutes, and it tells the truth.

Its two opening commands; at most 150 lines; every link resolves to a built page of the documentation (or, for
an image, to a file the build copies); and every line of its tour is what the command prints now. The tables it
keeps (the walking controller's device table, the population) are checked in test_tables.py.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"


def test_readme_opens_with_the_two_newcomer_commands():
    head = README.read_text().splitlines()[:8]
    assert any(line.split("#")[0].strip() == "make" for line in head)
    assert any(line.split("#")[0].strip() == "make test" for line in head)


def test_readme_is_at_most_150_lines():
    assert len(README.read_text().splitlines()) <= 150


def test_ci_runs_the_readme_test_command():
    assert "make test" in (ROOT / ".ci" / "run").read_text()


@pytest.mark.slow
def test_every_readme_link_resolves_to_a_built_page(built_docs):
    out, proc = built_docs
    assert proc.returncode == 0, proc.stderr[-6000:]
    links = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", README.read_text())
    assert len(links) >= 10
    broken = []
    for link in links:
        target, _, anchor = link.partition("#")
        if not target.startswith("docs/"):
            broken.append(f"{link}: not a documentation page")
            continue
        page = Path(target).relative_to("docs")
        built = out / (page if page.parts[0] == "_static" else page.with_suffix(".html"))
        if not built.is_file():
            broken.append(f"{link}: {built.name} was not built")
        elif anchor and f'id="{anchor}"' not in built.read_text(encoding="utf-8"):
            broken.append(f"{link}: no #{anchor} in {built.name}")
    assert not broken, "\n".join(broken)


def _tour() -> list[tuple[str, list[str]]]:
    """The README's tour: ``(command, the lines shown under it)`` for each ``$ prosthesis-sym ...`` line."""
    block = re.search(r"<!-- tour:begin -->\n```console\n(.*?)```\n<!-- tour:end -->", README.read_text(), re.S)
    assert block, "README.md has no tour block"
    steps: list[tuple[str, list[str]]] = []
    for line in block.group(1).splitlines():
        if line.startswith("$ "):
            steps.append((line[2:], []))
        else:
            steps[-1][1].append(line)
    return steps


def _shows(line: str, printed: list[str]) -> bool:
    """``line`` is a printed line, or its pieces between ellipses ("…", the trimmed parts) in order in one."""
    pieces = [p.strip() for p in line.split("…")]
    pattern = ".*".join(re.escape(p) for p in pieces)
    return any(re.fullmatch(pattern if len(pieces) > 1 else re.escape(line), p.rstrip()) for p in printed)


def _run_tour_command(argv: list[str], folder) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "prosthesis_sym", *argv], capture_output=True, text=True, cwd=folder, timeout=300
    )


@pytest.fixture(scope="module")
def tour_folder(tmp_path_factory):
    """One folder for the whole tour, as a newcomer runs it: a command reads what an earlier one wrote there."""
    return tmp_path_factory.mktemp("tour")


@pytest.mark.slow
@pytest.mark.parametrize("command", [c for c, _ in _tour()])
def test_the_readme_tour_shows_what_each_command_prints(command, tour_folder):
    """Runs each command of the tour in one folder (about 2 s each; ``generate`` on a copy of generated/, where
    it finds the input hash unchanged and skips) and finds every shown line in what it printed. A command that
    reads a file an earlier command of the tour writes (``--csv FILE``, ``--out FILE``) runs that command first if
    the file is not there yet (the test run alone)."""
    shown = dict(_tour())[command]
    argv = shlex.split(command)[1:]
    earlier = [shlex.split(c)[1:] for c, _ in _tour()[: [c for c, _ in _tour()].index(command)]]
    needed, first = set(argv), []  # the earlier commands that write what this one reads, and what they read
    for before in reversed(earlier):
        written = {before[i + 1] for i, a in enumerate(before[:-1]) if a in ("--csv", "--out")}
        if any(name in needed and not (tour_folder / name).exists() for name in written):
            first.insert(0, before)
            needed |= set(before)
    for before in first:
        assert _run_tour_command(before, tour_folder).returncode == 0
    if argv[0] == "generate":
        shutil.copytree(ROOT / "generated", tour_folder / "generated", dirs_exist_ok=True)
        argv += ["--out", str(tour_folder / "generated")]
    proc = _run_tour_command(argv, tour_folder)
    assert proc.returncode == 0, proc.stderr[-3000:]
    printed = (proc.stdout + proc.stderr).splitlines()
    missing = [line for line in shown if not _shows(line, printed)]
    assert not missing, "README tour lines the command no longer prints:\n" + "\n".join(missing)
