"""How a command-line program ends: signals, standard streams and exit statuses, for every command.

:func:`run_program` runs one program (``prosthesis-sym``, ``scripts/design_pi.py``):

- **SIGINT** (Ctrl-C) and **SIGTERM** end it with one line on stderr
  (``PROG: interrupted (SIGINT)``, ``PROG: terminated (SIGTERM)``) and exit
  status **130** and **143** (128 + the signal's number, as a shell reports a
  program killed by it), never a traceback. The command's files are one
  output set (:func:`prosthesis_sym.files.output_set`): a signal before the
  set is complete leaves none of them, and one that arrives while the set is
  being renamed into place waits until it is (then the files are whole and
  the exit status is still 130 or 143);
- a **closed or broken standard output** (``>&-``, a pipe whose reader is
  gone) is one line on stderr and exit status 1 (a run whose output nobody
  received did not succeed), where stderr is open; a closed standard
  output is seen at the first write to it, not at start;
- the standard streams write what their encoding cannot hold as backslash
  escapes (``PYTHONIOENCODING=ascii`` and a non-ASCII path print ``\\xfc``,
  not a traceback).

Everything else (bad input: exit 2; a broken install or result, a file that
could not be written: exit 1) is :func:`prosthesis_sym.cli.run_command`'s.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import threading
from typing import Any, Callable, Iterator

__all__ = ["run_program", "Terminated", "StdoutClosed", "EXIT_INTERRUPTED", "EXIT_TERMINATED", "flush_stdout"]

EXIT_INTERRUPTED = 128 + signal.SIGINT
"""Exit status after SIGINT (130)."""
EXIT_TERMINATED = 128 + signal.SIGTERM
"""Exit status after SIGTERM (143)."""


class Terminated(BaseException):
    """SIGTERM arrived (a BaseException, like KeyboardInterrupt: no ``except Exception`` swallows it)."""


class StdoutClosed(OSError):
    """Standard output is closed or its reader is gone."""


class _Stdout(io.TextIOBase):
    """Standard output that turns a closed stream or a broken pipe into :class:`StdoutClosed`."""

    def __init__(self, stream: Any):
        super().__init__()
        self._stream = stream

    def _call(self, name: str, *args):
        if self._stream is None:
            raise StdoutClosed("standard output is closed")
        try:
            return getattr(self._stream, name)(*args)
        except (BrokenPipeError, ConnectionResetError):
            raise StdoutClosed("standard output is closed (broken pipe)") from None
        except (OSError, ValueError) as exc:
            if isinstance(exc, ValueError) and "closed file" not in str(exc):
                raise
            if isinstance(exc, OSError) and exc.errno not in (None, 9):  # EBADF
                raise
            raise StdoutClosed("standard output is closed") from None

    def write(self, text: str) -> int:
        return self._call("write", text)

    def flush(self) -> None:
        if self._stream is not None:
            self._call("flush")

    def writable(self) -> bool:
        return True

    def isatty(self) -> bool:
        return self._stream is not None and self._stream.isatty()

    def fileno(self) -> int:
        if self._stream is None:
            raise StdoutClosed("standard output is closed")
        return self._stream.fileno()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def flush_stdout() -> None:
    """Flush standard output now, so that a broken pipe is seen inside the command, not at exit."""
    sys.stdout.flush()


@contextlib.contextmanager
def _streams() -> Iterator[None]:
    """Standard streams for one run: escapes for unencodable text, :class:`_Stdout`, a sink for a closed stderr."""
    closed = set()
    for fd in (1, 2):
        # A closed descriptor 1 or 2 would be reused by the next file opened (a temporary output file, say),
        # and whatever a C library prints would land in it: /dev/null takes its place, and the stream
        # stays closed for Python's writes.
        try:
            os.fstat(fd)
        except OSError:
            closed.add(fd)
            null = os.open(os.devnull, os.O_WRONLY)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
    saved_out, saved_err = sys.stdout, sys.stderr
    for stream in (saved_out, saved_err):
        if stream is not None and hasattr(stream, "reconfigure"):
            with contextlib.suppress(ValueError, io.UnsupportedOperation):
                stream.reconfigure(errors="backslashreplace")
    sink = None
    if saved_err is None or 2 in closed:
        sink = sys.stderr = open(os.devnull, "w", encoding="utf-8")
    sys.stdout = _Stdout(None if 1 in closed else saved_out)
    try:
        yield
    finally:
        sys.stdout, sys.stderr = saved_out, saved_err
        if sink is not None:
            sink.close()


def _silence_stdout() -> None:
    """After a broken pipe: point descriptor 1 at /dev/null so that the interpreter's last flush succeeds."""
    stream = sys.stdout
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, fd)
    finally:
        os.close(null)


@contextlib.contextmanager
def _signals() -> Iterator[list[int]]:
    """SIGINT raises KeyboardInterrupt and SIGTERM :class:`Terminated`, except while an output set is renamed.

    Yields the list of signals that arrived during such a commit (raised by :func:`run_program` after it).
    """
    from ..files import committing

    deferred: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield deferred  # signal handlers can only be set from the main thread
        return

    def handler(signum, frame):
        if committing():
            deferred.append(signum)
            return
        raise KeyboardInterrupt if signum == signal.SIGINT else Terminated

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield deferred
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def run_program(prog: str, parse: Callable[[], Any], work: Callable[[Any], int]) -> int:
    """Parse the arguments (``parse()``) and run ``work(args)``, ending as the module docstring says.

    ``work`` returns the exit status (it is :func:`prosthesis_sym.cli.run_command` wrapped around the
    command). argparse's own exits (usage errors, ``--help``, ``--version``) pass through as SystemExit.
    """
    with _streams(), _signals() as deferred:
        try:
            try:
                args = parse()
                code = work(args)
                flush_stdout()
            except StdoutClosed as exc:
                print(f"{prog}: error: {exc}", file=sys.stderr)
                _silence_stdout()
                return 1
            if deferred:
                raise KeyboardInterrupt if deferred[0] == signal.SIGINT else Terminated
            return code
        except KeyboardInterrupt:
            _finish_line(f"{prog}: interrupted (SIGINT)")
            return EXIT_INTERRUPTED
        except Terminated:
            _finish_line(f"{prog}: terminated (SIGTERM)")
            return EXIT_TERMINATED


def _finish_line(text: str) -> None:
    """The one line of an interrupted run; standard output is flushed quietly first (it may be gone too)."""
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()
    print(text, file=sys.stderr)
