"""One writer for every output, and how a run ends when its output cannot be written.

The writer's policy (:mod:`prosthesis_sym.files`): regular files and new paths
are replaced atomically and leave nothing of the new content on any failure
(a full disk included); character devices and FIFOs are written in place,
never replaced; block devices, sockets and folders are refused; a symbolic
link's target is written, never the link. A command's files are one set:
all land, or none. Devices are fake nodes made in a scratch folder (root can
make them; elsewhere a FIFO stands in), never the machine's own.
"""

from __future__ import annotations

import errno
import io
import os
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from prosthesis_sym import files
from prosthesis_sym.files import OutputError, output_set, write_atomic

ROOT = os.geteuid() == 0
NULL, FULL = os.makedev(1, 3), os.makedev(1, 7)  # the numbers of /dev/null and /dev/full on Linux


def _char_device(folder: Path, name: str = "null", device: int = NULL) -> Path:
    """A character device node in ``folder`` (needs root; without it the FIFO tests cover in-place writes)."""
    path = folder / name
    os.mknod(path, stat.S_IFCHR | 0o666, device)
    return path


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# ------------------------------------------------------------------ the writer's policy


def test_a_regular_file_is_replaced_whole_and_keeps_its_permission_bits(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("old")
    target.chmod(0o600)
    write_atomic(target, "new")
    assert target.read_text() == "new" and stat.S_IMODE(target.stat().st_mode) == 0o600
    assert _leftovers(tmp_path) == []
    write_atomic(tmp_path / "fresh" / "x.txt", b"\x00\x01", mode=0o640)
    assert stat.S_IMODE((tmp_path / "fresh" / "x.txt").stat().st_mode) == 0o640


@pytest.mark.skipif(not ROOT, reason="making a character device node needs root")
def test_a_character_device_stays_a_device_and_is_written_in_place(tmp_path):
    device = _char_device(tmp_path)
    write_atomic(device, "{}\n")
    assert stat.S_ISCHR(device.stat().st_mode)
    assert _leftovers(tmp_path) == []


@pytest.mark.skipif(not ROOT, reason="making a character device node needs root")
def test_a_full_device_is_one_os_error_and_leaves_the_device(tmp_path):
    device = _char_device(tmp_path, "full", FULL)
    with pytest.raises(OSError) as info:
        write_atomic(device, "x" * 100)
    assert info.value.errno == errno.ENOSPC
    assert stat.S_ISCHR(device.stat().st_mode)


def test_a_fifo_with_a_reader_is_written_in_place(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # a reader that is there before the write
    try:
        write_atomic(fifo, "through the pipe")
        assert os.read(reader, 100) == b"through the pipe"
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_a_fifo_nobody_reads_is_refused_not_waited_for(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="no process reads"):
        write_atomic(fifo, "x")
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_a_symlink_is_followed_and_stays_a_link(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_atomic(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "made.json")
    write_atomic(dangling, "made")
    assert dangling.is_symlink() and (tmp_path / "made.json").read_text() == "made"


@pytest.mark.parametrize("kind", ["folder", "socket", "block device"])
def test_a_folder_socket_or_block_device_is_refused(tmp_path, kind):
    target = tmp_path / kind.replace(" ", "_")
    if kind == "folder":
        target.mkdir()
    elif kind == "socket":
        server = socket.socket(socket.AF_UNIX)
        server.bind(str(target))
    else:
        if not ROOT:
            pytest.skip("making a block device node needs root")
        os.mknod(target, stat.S_IFBLK | 0o600, os.makedev(240, 240))  # a local/experimental major: no driver
    with pytest.raises(OutputError, match=f"a {kind}, not a file"):
        write_atomic(target, "x")
    assert files.target_kind(target) == kind


def _small_disk(tmp_path):
    """A 64 kB tmpfs (root), or None where it cannot be mounted."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if not ROOT:
        return None
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    return mount if proc.returncode == 0 else None


def test_a_full_disk_leaves_the_old_file_and_nothing_of_the_new(tmp_path, monkeypatch):
    disk = _small_disk(tmp_path)
    try:
        folder = disk or tmp_path
        target = folder / "figure.png"
        target.write_bytes(b"old figure")
        if disk is None:  # no tmpfs to fill: the file system's answer is injected where the data is written
            real_write = os.write

            def full(fd, data):
                if ".figure.png." in os.readlink(f"/proc/self/fd/{fd}") and os.fstat(fd).st_size > 10_000:
                    raise OSError(errno.ENOSPC, "No space left on device")
                return real_write(fd, data)

            monkeypatch.setattr(files.os, "write", full)
        with pytest.raises(OSError) as info:
            write_atomic(target, b"\x89PNG" + b"x" * 200_000)
        assert info.value.errno in (errno.ENOSPC, errno.EFBIG)
        assert target.read_bytes() == b"old figure"
        assert _leftovers(folder) == []
    finally:
        if disk is not None:
            subprocess.run(["umount", str(disk)], check=True)


# ------------------------------------------------------------------ a command's files are one set


def test_an_output_set_lands_whole_or_not_at_all(tmp_path):
    with output_set():
        write_atomic(tmp_path / "a.txt", "a")
        write_atomic(tmp_path / "b.txt", "b")
        assert not (tmp_path / "a.txt").exists()  # staged, not yet in place
    assert (tmp_path / "a.txt").read_text() == "a" and (tmp_path / "b.txt").read_text() == "b"
    for interruption in (RuntimeError("a failure"), KeyboardInterrupt()):
        with pytest.raises(type(interruption)):
            with output_set():
                write_atomic(tmp_path / "c.txt", "c")
                raise interruption
        assert not (tmp_path / "c.txt").exists() and _leftovers(tmp_path) == []


@pytest.mark.skipif(not ROOT, reason="making a character device node needs root")
def test_a_failing_device_write_keeps_the_regular_files_of_the_set_out(tmp_path):
    device = _char_device(tmp_path, "full", FULL)
    with pytest.raises(OSError):
        with output_set():
            write_atomic(tmp_path / "table.csv", "a,b\n")
            write_atomic(device, "x")
    assert not (tmp_path / "table.csv").exists() and _leftovers(tmp_path) == []


# ------------------------------------------------------------------ through the command line


@pytest.mark.skipif(not ROOT, reason="making a character device node needs root")
def test_linearize_json_to_a_character_device_leaves_the_device(cli, tmp_path):
    # issue: --json renamed a temporary over the target: as root, `--json /dev/null` replaced /dev/null
    device = _char_device(tmp_path)
    result = cli("linearize", "--json", str(device))
    assert result.code == 0, result.err
    assert stat.S_ISCHR(device.stat().st_mode) and device.stat().st_rdev == NULL
    assert sorted(p.name for p in tmp_path.iterdir()) == ["null"]


@pytest.mark.skipif(not ROOT, reason="making a character device node needs root")
def test_a_json_to_a_full_device_is_one_line_exit_1(cli, tmp_path):
    device = _char_device(tmp_path, "full", FULL)
    result = cli("simulate", "leg", "--duration", "0.1", "--json", str(device))
    assert result.code == 1 and len(result.err_lines) == 1 and "No space left" in result.err, result.err
    assert stat.S_ISCHR(device.stat().st_mode)


def test_a_failure_after_the_first_figure_leaves_no_figure(cli, tmp_path, monkeypatch):
    # issue: a figure folder on a full disk gave exit 1 but left part of the set
    from prosthesis_sym import figures

    real, calls = figures.write_atomic, []

    def second_fails(path, data, *args, **kwargs):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data, *args, **kwargs)

    monkeypatch.setattr(figures, "write_atomic", second_fails)
    result = cli(
        "simulate", "leg", "--duration", "0.1", "--plot", str(tmp_path / "plots"), "--json", str(tmp_path / "leg.json")
    )
    assert result.code == 1 and len(result.err_lines) == 1 and "No space left" in result.err, result.err
    assert len(calls) == 2
    assert not (tmp_path / "leg.json").exists()
    assert not (tmp_path / "plots").exists() or list((tmp_path / "plots").iterdir()) == []


def test_plot_and_c_out_refuse_an_empty_folder_name(cli, tmp_path):
    # issue: `design --c-out ''` wrote into the current folder (Path('') is '.')
    for argv in (
        ["design", "--height", "1.7", "--mass", "70", "--c-out", ""],
        ["design", "--height", "1.7", "--mass", "70", "--plot", ""],
        ["simulate", "leg", "--plot", ""],
    ):
        result = cli(*argv)
        assert result.code == 2 and len(result.err_lines) == 1 and "empty" in result.err, (argv, result.err)


def test_a_closed_stdout_in_process_is_one_line_exit_1(cli, monkeypatch):
    # issue: `linearize >&-` was a traceback
    monkeypatch.setattr(sys, "stdout", None)
    result = cli("linearize")
    assert result.code == 1 and result.err_lines == ["prosthesis-sym: error: standard output is closed"]


def test_a_broken_pipe_in_process_is_one_line_exit_1(cli, monkeypatch):
    class Gone(io.StringIO):
        def write(self, text):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Gone())
    result = cli("simulate", "leg", "--duration", "0.1")
    assert result.code == 1 and len(result.err_lines) == 1 and "broken pipe" in result.err, result.err


def _entry(*argv, **kwargs):
    env = {**os.environ, **kwargs.pop("env", {})}
    return subprocess.run(
        [sys.executable, "-m", "prosthesis_sym", *argv], capture_output=True, text=True, env=env, timeout=120, **kwargs
    )


@pytest.mark.slow  # a subprocess or many runs: see --durations
def test_a_closed_stdout_descriptor_is_one_line_exit_1_not_a_silent_success():
    # issue: `simulate leg >&-` exited 0 with nothing written
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "import os, sys, runpy; os.close(1); sys.argv = ['x', 'simulate', "
            "'leg', '--duration', '0.1']; runpy.run_module('prosthesis_sym', run_name='__main__')",
        ],
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip() == "prosthesis-sym: error: standard output is closed"


@pytest.mark.slow  # a subprocess or many runs: see --durations
def test_a_reader_gone_before_the_output_is_one_line_exit_1():
    read, write = os.pipe()
    os.close(read)  # the reader is gone before anything is written: EPIPE at the first write
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "prosthesis_sym", "simulate", "leg", "--duration", "0.1"],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip() == "prosthesis-sym: error: standard output is closed (broken pipe)"


@pytest.mark.slow  # a subprocess or many runs: see --durations
def test_an_ascii_terminal_and_a_non_ascii_path_is_one_line_not_a_traceback(tmp_path):
    # issue: PYTHONIOENCODING=ascii with a non-ASCII parameter path was a UnicodeEncodeError traceback
    folder = tmp_path / "m\u00fcller"
    folder.mkdir()
    (folder / "p.toml").write_text("[leg]\nmass = 1\n")
    proc = _entry(
        "simulate", "leg", "--duration", "0.1", "--params", str(folder / "p.toml"), env={"PYTHONIOENCODING": "ascii"}
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "m\\xfcller" in lines[0] and "unknown key(s) in [leg]: mass" in lines[0], lines


def test_what_a_set_says_of_its_files_is_said_after_they_land_and_never_for_a_set_that_fails(tmp_path):
    said: list[bool] = []
    with output_set():
        write_atomic(tmp_path / "a.txt", "a")
        files.when_landed(lambda: said.append((tmp_path / "a.txt").exists()))
        assert said == []  # not yet: the file is only staged
    assert said == [True]  # after the rename
    with pytest.raises(RuntimeError):
        with output_set(before_commit=lambda: (_ for _ in ()).throw(RuntimeError("stopped"))):
            write_atomic(tmp_path / "b.txt", "b")
            files.when_landed(lambda: said.append(True))
    assert said == [True] and not (tmp_path / "b.txt").exists()
    files.when_landed(lambda: said.append(False))  # outside a set: at once
    assert said == [True, False]


def test_a_command_stopped_just_before_its_files_land_says_nothing_of_them(cli, tmp_path, monkeypatch):
    # issue: a SIGTERM between a sweep's staged writes and their renames printed "wrote PATH" for each file, then
    # removed them; the lines are now printed once the files are in place
    from prosthesis_sym.cli import process

    record = tmp_path / "rec.csv"

    def stop():
        raise process.Terminated()

    monkeypatch.setattr(process, "raise_if_asked_to_stop", stop)
    result = cli("simulate", "pendulum", "--csv", str(record))
    assert result.code == 143, result.err
    assert "wrote" not in result.err and "wrote" not in result.out and not record.exists()
    monkeypatch.undo()
    result = cli("simulate", "pendulum", "--csv", str(record))
    assert result.code == 0 and result.err_lines[-1] == f"wrote {record}" and record.exists(), result.err
