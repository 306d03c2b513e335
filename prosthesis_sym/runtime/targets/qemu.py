"""Running firmware on an emulated target (``qemu-system-arm``), its semihosting output back to the host.

The firmware (:func:`~.toolchain.link_firmware`) prints through semihosting to QEMU's stdout and ends with
``exit``, so QEMU ends with the program's status; no serial port, no monitor. A run can log every block of
instructions it translates and runs (``-d in_asm,exec,nochain``) into a FIFO that a reader thread consumes
as QEMU writes it (a
whole run's log is tens of MB), optionally only inside address ranges (``-dfilter``).

:func:`qemu_command` is the one place the command line is built, so that a long-running session (a host
simulation exchanging samples with the firmware, processor in the loop) starts QEMU the same way.
"""

from __future__ import annotations

import os
import subprocess
import threading
from pathlib import Path
from typing import Callable, TypeVar

from .toolchain import Target, TargetError

__all__ = ["QEMU_TIMEOUT", "qemu_command", "run", "run_traced"]

QEMU_TIMEOUT = 120.0
"""[s] A run that takes longer has hung (it should never: faults exit through semihosting)."""

T = TypeVar("T")


def qemu_command(target: Target, elf: Path, *, trace_log: Path | None = None, trace_ranges=(),
                 singlestep: bool = False) -> list[str]:
    """The ``qemu-system-arm`` command that runs ``elf`` on ``target`` with semihosting on stdout.

    Parameters
    ----------
    trace_log : Path, optional
        Log every translated and every executed block there (``-d in_asm,exec,nochain -D``; read with
        :func:`~.trace.executed_pcs`).
    trace_ranges : sequence of (int, int)
        Log only blocks in these ``[start, end)`` address ranges (``-dfilter``).
    singlestep : bool
        One instruction per block (``-singlestep``): the same addresses, about five times slower.
    """
    cmd = ["qemu-system-arm", "-M", target.machine, "-nographic", "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    if trace_log is not None:
        cmd += [*(["-singlestep"] if singlestep else []), "-d", "in_asm,exec,nochain", "-D", str(trace_log)]
        if trace_ranges:
            cmd += ["-dfilter", ",".join(f"0x{start:x}..0x{end - 1:x}" for start, end in trace_ranges)]
    return cmd


def run(target: Target, elf: Path, *, timeout: float = QEMU_TIMEOUT) -> list[str]:
    """Run ``elf`` on ``target``; its output lines.

    Raises
    ------
    TargetError
        The program ended with a non-zero status (a fault handler exits with one) or did not end in time.
    """
    try:
        proc = subprocess.run(qemu_command(target, elf), capture_output=True, text=True, check=False,
                              timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise TargetError(f"{target.name}: {elf.name} did not end within {timeout:g} s") from exc
    if proc.returncode != 0:
        raise TargetError(f"{target.name}: {elf.name} ended with status {proc.returncode}\n{proc.stderr}\n"
                          f"{proc.stdout[-2000:]}")
    return proc.stdout.splitlines()


def run_traced(target: Target, elf: Path, workdir: Path, consume: Callable[[object], T], *, trace_ranges=(),
               singlestep: bool = False, timeout: float = QEMU_TIMEOUT) -> tuple[list[str], T]:
    """Run ``elf`` with its executed instructions logged; ``consume`` reads the log as it is written.

    Parameters
    ----------
    workdir : Path
        Where the FIFO and the program's output go.
    consume : callable
        ``consume(log)`` gets the log as a binary file (in a reader thread) and returns what the caller wants
        of it (e.g. :func:`~.trace.executed_pcs`).
    trace_ranges : sequence of (int, int)
        Restrict the log to these address ranges (:func:`~.trace.traced_ranges`).
    singlestep : bool
        As :func:`qemu_command`.

    Returns
    -------
    (list of str, object)
        The program's output lines and what ``consume`` returned.

    Raises
    ------
    TargetError
        As :func:`run`; an exception of ``consume`` (a :class:`TargetError`, ``ValueError``, ``KeyError``) is
        re-raised in the caller's thread.
    """
    workdir.mkdir(parents=True, exist_ok=True)
    fifo = workdir / f"trace_{target.name}_{os.getpid()}.fifo"
    if fifo.exists():
        fifo.unlink()
    os.mkfifo(fifo)
    result: dict = {}

    def read():
        try:
            with open(fifo, "rb") as fh:
                result["value"] = consume(fh)
                while fh.read(1 << 20):  # drain: QEMU must never block on a full FIFO
                    pass
        except (TargetError, OSError, KeyError, ValueError) as exc:  # re-raised in the caller's thread
            result["error"] = exc

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    stdout = workdir / f"trace_{target.name}_{os.getpid()}.out"
    try:
        with open(stdout, "w") as out:
            proc = subprocess.run(qemu_command(target, elf, trace_log=fifo, trace_ranges=trace_ranges,
                                               singlestep=singlestep), stdout=out,
                                  stderr=subprocess.PIPE, text=True, check=False, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise TargetError(f"{target.name}: traced {elf.name} did not end within {timeout:g} s") from exc
    finally:
        if reader.is_alive():
            # QEMU ended (or timed out) without opening the log: unblock the reader's open() (non-blocking:
            # if the reader has just finished, there is no one to open for and ENXIO says so)
            try:
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass
        reader.join(timeout=60)
        fifo.unlink()
    if proc.returncode != 0:
        raise TargetError(f"{target.name}: traced {elf.name} ended with status {proc.returncode}\n{proc.stderr}")
    if "error" in result:
        raise result["error"]
    return stdout.read_text().splitlines(), result["value"]
