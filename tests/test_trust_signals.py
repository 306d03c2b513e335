"""Issue 20, part 5: SIGINT and SIGTERM end every command with one line and exit 130 / 143, and no file.

Each case runs the real entry point in its own session, waits until its
signal handlers are installed (``SigCgt`` of ``/proc/PID/status``) and its
work has begun, then signals it: the whole process group for SIGINT, as
Ctrl-C in a terminal does (so the sweep's worker processes get it too), the
process alone for SIGTERM, as ``kill`` does. Two sweeps into one folder are
refused, not mixed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from prosthesis_sym.runtime.functions import PROJECT_ROOT

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux's /proc")


def _handles(pid: int, signum: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(caught >> (signum - 1) & 1)


def _interrupt(argv, signum, tmp_path, settle_s=2.0, after=None):
    """Run ``argv``, signal it once its handlers are in and ``after`` (a stderr text) or ``settle_s`` passed."""
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, cwd=tmp_path, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not _handles(proc.pid, signal.SIGTERM) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        while after is not None and after not in err_path.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, err_path.read_text()
            time.sleep(0.05)
        time.sleep(settle_s)
        assert proc.poll() is None, f"finished before the signal: {err_path.read_text()}"
        if signum == signal.SIGINT:
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    lines = [line for line in err_path.read_text().splitlines() if line.strip()]
    return code, lines


PS = [sys.executable, "-m", "prosthesis_sym"]
NAME = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}


def _outputs_left(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in tmp_path.rglob("*") if p.name != "stderr.txt" and not p.is_dir())


@pytest.mark.parametrize("name, argv, signum", [
    ("design", [*PS, "design", "--height", "1.7", "--mass", "70", "--json", "d.json", "--plot", "plots",
                "--c-out", "c"], signal.SIGINT),
    ("simulate gait", [*PS, "simulate", "gait", "--cycles", "30", "--json", "g.json", "--plot", "plots"],
     signal.SIGTERM),
    ("linearize", [*PS, "linearize", "--segments", "3", "--json", "lin.json"], signal.SIGINT),
    ("generate", [*PS, "generate", "--out", "gen", "--force"], signal.SIGTERM),
    ("design_pi.py", [sys.executable, str(PROJECT_ROOT / "scripts" / "design_pi.py"), "--json", "d.json",
                      "--plot", "plots"], signal.SIGINT),
])
def test_a_signal_ends_the_command_in_one_line_and_leaves_no_file(tmp_path, name, argv, signum):
    # issue: Ctrl-C printed a KeyboardInterrupt traceback of 36 to 90 lines
    code, lines = _interrupt(argv, signum, tmp_path)
    prog = "design_pi.py" if name == "design_pi.py" else "prosthesis-sym"
    assert code == 128 + signum and lines == [f"{prog}: {NAME[signum]}"], (code, lines)
    assert _outputs_left(tmp_path) == []


def test_ctrl_c_during_a_sweep_is_one_line_and_leaves_no_sample(tmp_path):
    # issue: Ctrl-C during sweep printed tracebacks (the workers' too) and left sample.csv
    argv = [*PS, "sweep", "--subjects", "60", "--workers", "1", "--no-margins", "--no-figures", "--out", "out"]
    code, lines = _interrupt(argv, signal.SIGINT, tmp_path, settle_s=1.0, after="Dask dashboard")
    assert code == 130, lines
    assert lines[0].startswith("Dask dashboard") and lines[1:] == ["prosthesis-sym: interrupted (SIGINT)"], lines
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".lock"]


def test_a_second_sweep_into_a_folder_in_use_is_refused_in_one_line(cli, tmp_path):
    # issue: two sweeps writing one --out at once left the sample of one and the results of the other
    from prosthesis_sym.files import folder_lock

    out = tmp_path / "out"
    with folder_lock(out, "a sweep"):
        result = cli("sweep", "--subjects", "3", "--no-figures", "--out", str(out))
    assert result.code == 2 and len(result.err_lines) == 1, result.err
    assert f"a sweep (pid {os.getpid()}) is writing there" in result.err
    assert sorted(p.name for p in out.iterdir()) == [".lock"]
