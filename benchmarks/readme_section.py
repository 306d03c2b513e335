"""Paste ``benchmarks/results.md`` into ``benchmarks/README_SECTION.md`` and that section into ``README.md``.

``python -m benchmarks.readme_section`` after ``make bench``. README_SECTION.md is
the README's benchmark section: the text before the table (up to the line that
opens with "Measured by `make bench`"), the table ``results.md`` holds, and the
text after it (from the first line opening with one of ``AFTER``). README.md's
benchmark section runs from its ``## Benchmarks`` heading to the end of the
file; nothing else of README.md is touched. ``tests/test_readme.py`` checks
that the two agree with results.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from prosthesis_sym.files import write_atomic  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
HEADING = "## Benchmarks"
TABLE_START = "Measured by `make bench`"
AFTER = ("Why ", "How ", "What the new targets")


def section_with(results: str, section: str) -> str:
    """``section`` with its results table replaced by ``results``."""
    lines = section.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(TABLE_START))
    end = next((i for i, line in enumerate(lines) if i > start and line.startswith(AFTER)), len(lines))
    body = lines[:start] + results.strip().splitlines() + [""] + lines[end:]
    return "\n".join(body).rstrip("\n") + "\n"


def readme_with(section: str, readme: str) -> str:
    """``readme`` with everything from its benchmark heading on replaced by ``section``."""
    at = readme.index(f"\n{HEADING}\n") + 1
    return readme[:at] + section


def main() -> int:
    results = (HERE / "results.md").read_text()
    section = section_with(results, (HERE / "README_SECTION.md").read_text())
    write_atomic(HERE / "README_SECTION.md", section)
    write_atomic(ROOT / "README.md", readme_with(section, (ROOT / "README.md").read_text()))
    print("pasted benchmarks/results.md into benchmarks/README_SECTION.md and README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
