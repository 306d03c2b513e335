"""The ``prosthesis-sym`` command line.

Each sub-command lives in its own module of this package, which defines
``register(subparsers)``; this module only dispatches and turns user errors
into one line on stderr with exit status 2 (argparse's own usage errors
included), never a traceback. A missing or invalid ``generated/``, a failing
compiler, a result that came out non-finite and a file that could not be
written are one line and exit status 1.

Options that take numbers parse them with :func:`prosthesis_sym.validate.ascii_float`
and :func:`~prosthesis_sym.validate.ascii_int` (ASCII numerals only, finite, at
most 1000 characters; integers at most 18 digits, refused before conversion);
output paths are checked with :func:`~prosthesis_sym.validate.output_dir` and
:func:`~prosthesis_sym.validate.output_file` before any work; parameter files
and standard input are read by :func:`~prosthesis_sym.validate.read_toml` (at
most 1 MiB, nesting at most 16 deep, numbers of at most 1000 digits, LF or
CR LF line ends). An error line is cut to :data:`MAX_MESSAGE` characters. What
a user typed is echoed through :func:`prosthesis_sym.validate.quote` (``$'...'``
with every character that is not printable escaped), and every error line
through :func:`one_line`: no control character, DEL, U+2028 or U+2029 reaches
stderr raw. A command that fails after it made folders removes them
(:func:`prosthesis_sym.files.will_create`).

The bounds of every option, in one place (each is checked before any work;
outside it, one line and exit status 2), with where each bound lives:

- ``show`` / ``linearize --segments``: 2 or 3 (the paper's leg has no 1-segment form; a parameter file's
  ``[leg] segments`` is 1 to ``parameters.MAX_SEGMENTS``, 3);
- ``simulate leg``: ``--theta1``/``--theta2`` in [-pi, pi] rad, ``--duration``
  in (0, 120] s, ``--dt`` in [1e-4 s, duration] and at most 200000 samples
  (``cli.simulate.MAX_ANGLE``, ``MAX_DURATION``, ``MIN_DT``, ``MAX_SAMPLES``);
- ``simulate gait --cycles``: 1 to 20 (``simulate.swing.MAX_CYCLES``);
- ``damper``: ``--amplitude`` in [1e-5, 0.2] m, ``--frequency`` in [0.01, 50] Hz,
  ``--cycles`` 2 to 100, ``--voltages`` at most 16, each in [0, v_max] V
  (``simulate.damper.AMPLITUDE_RANGE``, ``FREQUENCY_RANGE``, ``MAX_CYCLES``,
  ``cli.damper.MAX_VOLTAGES``);
- ``design --height`` / ``--mass``: [1, 2.3] m / [20, 250] kg, the subject
  ranges of ``parameters.PLAUSIBLE`` (the same for the sweep and the TOML
  ``winter`` preset);
- the specification (``design`` and ``scripts/design_pi.py``): ``--overshoot``
  [0.01, 95] %, ``--settling-time`` [0.05, 20] s, ``--ts`` [0.001, 1] s with
  ts/Ts >= 10, ``--reference`` [-pi/2, pi/2] rad and not 0, ``--disturbance``
  [-100, 100] N m, ``--gain-margin`` [0, 60] dB, ``--phase-margin`` [0, 180) deg
  (``design.specs.SPEC_BOUNDS``); at most 2000 samples per simulation for
  ``design`` and 20000 for ``design_pi.py`` (``cli.design.MAX_SAMPLES``,
  ``design.specs.MAX_SAMPLES``);
- ``size-knee``: each value of ``--surfaces``, ``--r-inner``, ``--r-outer``, ``--gap``, ``--turns`` a knee
  ``parameters.RotaryKneeParams`` accepts (whole surfaces >= 1, r_inner < r_outer, a positive gap, each in
  its ``parameters.PLAUSIBLE`` range), at most 16 values a list and 16 subjects (``cli.size_knee.MAX_VALUES``);
  ``--subjects`` within the plausible height and mass; ``--cadences`` in [0.5, 1.5]
  (``simulate.walk.reference.CADENCE_RANGE``); ``--strides`` 2 to 30 (``simulate.walk.simulation.MAX_STRIDES``);
  ``--workers`` 1 to 8 (``design.actuator.MAX_WORKERS``);
- ``sweep``: ``--subjects`` and ``--batch-size`` 1 to 100000
  (``population.sampling.MAX_SUBJECTS``); ``--seed`` and ``--train-seed`` 0 to
  10^18 - 1; ``--height-range`` within [1, 2.3] m and ``--bmi-range`` within
  [10, 70] kg/m^2, every drawn body mass within [20, 250] kg
  (``parameters.PLAUSIBLE``); ``--damper-tolerance`` in [0, 1) with every drawn
  damper plausible; ``--workers`` 1 to 4 per usable core
  (``population.engine.WORKERS_PER_CORE``); ``--train-subjects`` 5 to 400;
  ``--scheduler`` must answer as a Dask scheduler within 3 s
  (``population.engine.CONNECT_TIMEOUT_S``).

How a run ends (:mod:`.process`): SIGINT (Ctrl-C) and SIGTERM give one line
and exit status 130 and 143, and leave none of the command's files; a closed
or broken standard output is one line and exit status 1. The files a command
writes are one output set (:func:`prosthesis_sym.files.output_set`): all land
when it succeeds, none when it fails.

Conventions shared by every command (and ``scripts/design_pi.py``):

- ``--version`` prints ``prosthesis-sym VERSION``;
- ``-v/--verbose`` is accepted before or after the sub-command;
- ``--json FILE`` writes the command's JSON to ``FILE`` (atomically), and
  ``--json -`` or a bare ``--json`` to standard output (:func:`add_json_option`,
  :func:`emit_json`);
- ``--params FILE`` reads a TOML parameter file, ``--params -`` reads it from
  standard input (:func:`prosthesis_sym.parameters.load_parameters`);
- ``--format png|svg|pdf`` on every command that plots chooses the figures'
  file format (:func:`add_format_option`, :mod:`prosthesis_sym.figures`);
- OpenMP and OpenBLAS run on one thread (``OMP_NUM_THREADS`` and
  ``OPENBLAS_NUM_THREADS`` each set to 1 unless already set,
  :func:`one_linear_algebra_thread`): the matrices are small and a second
  thread only spins.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from ..errors import InputError, ResultError
from ..version import __version__

__all__ = [
    "main",
    "OneLineParser",
    "run_command",
    "one_line",
    "show_text",
    "MAX_MESSAGE",
    "ascii_numbers",
    "COMMAND_MODULES",
    "add_global_options",
    "add_json_option",
    "add_format_option",
    "add_device_option",
    "figure_format",
    "progress_stream",
    "json_target",
    "emit_json",
    "report_written",
    "claim_figures",
    "STDOUT",
    "LINEAR_ALGEBRA_THREADS",
    "one_linear_algebra_thread",
]

COMMAND_MODULES = ("show", "generate", "simulate", "damper", "identify", "sweep", "design", "size_knee")
"""Modules of this package that define sub-commands, in the order of ``--help``."""


def one_line(text: str) -> str:
    """``text`` as one line of printable text: the last guard of every error line a program prints.

    The user input a message echoes is quoted where the message is made
    (:func:`prosthesis_sym.validate.quote`); whatever still is not printable
    (a line break, a form feed, U+2028, ESC) is shown as its backslash escape
    here (:func:`prosthesis_sym.validate.escape_unprintable`), so that no
    control character reaches the terminal or a log collector raw.
    """
    from ..validate import escape_unprintable

    return escape_unprintable(text)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, exit status 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D401 - argparse's API
        self.exit(2, f"{self.prog}: error: {one_line(show_text(message))}\n")


def run_command(prog: str, func: Callable[[], int | None]) -> int:
    """Run ``func`` with its files as one output set; user errors become one line on stderr.

    An :class:`InputError` (bad parameters, specifications, options) gives
    status 2; a missing or invalid ``generated/``, a failing C compiler, a
    non-finite result (:class:`~prosthesis_sym.errors.ResultError`) or a
    file that could not be written give status 1, with the first line of the
    reason (the compiler's full stderr goes to the log at ``--verbose``).
    Every file ``func`` writes through :func:`prosthesis_sym.files.write_atomic`
    lands when it returns, none when it fails (:func:`prosthesis_sym.files.output_set`).
    A closed standard output (:class:`~.process.StdoutClosed`), SIGINT and
    SIGTERM are :func:`~.process.run_program`'s.
    """
    from ..files import output_set
    from ..runtime.compiler import CompilerError
    from ..runtime.functions import GeneratedFilesMissing
    from .process import StdoutClosed, raise_if_asked_to_stop, report_work_begun

    try:
        with output_set(before_commit=raise_if_asked_to_stop):
            report_work_begun()
            return int(func() or 0)
    except InputError as exc:
        print(f"{prog}: error: {one_line(show_text(str(exc)))}", file=sys.stderr)
        return 2
    except (GeneratedFilesMissing, CompilerError, ResultError) as exc:
        first, _, rest = str(exc).partition("\n")
        if rest:
            logging.getLogger(__name__).info("%s", rest)
        print(f"{prog}: error: {one_line(show_text(first))}", file=sys.stderr)
        return 1
    except StdoutClosed:
        raise
    except OSError as exc:
        # The output paths were checked before the work; this is the disk filling up, a folder
        # removed meanwhile, or a target the writer refuses (a FIFO nobody reads). One line, not a traceback.
        from ..validate import quote

        where = f" {quote(exc.filename)}" if exc.filename else ""
        print(f"{prog}: error: {one_line(show_text(f'cannot write{where}: {exc.strerror or exc}'))}", file=sys.stderr)
        return 1


MAX_MESSAGE = 400
"""Longest error line [characters]: a message echoing a 10 MB value is cut (:func:`show_text`)."""


def show_text(text: str) -> str:
    """``text`` cut to :data:`MAX_MESSAGE` characters, saying how long it was."""
    if len(text) <= MAX_MESSAGE:
        return text
    return f"{text[: MAX_MESSAGE - 30]}... ({len(text)} characters)"


STDOUT = "-"
"""The ``--json`` value (and the bare ``--json``) that means standard output."""


def add_json_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--json [FILE]``: write ``what`` as JSON to FILE, or to standard output for ``-`` or no value.

    The bare flag means standard output because that is what ``--json`` did
    before it took a file (backwards compatible); ``--json -`` says the same
    explicitly. Check the value with :func:`json_target` before any work.
    """
    parser.add_argument(
        "--json",
        nargs="?",
        const=STDOUT,
        default=None,
        metavar="FILE",
        help=f"write {what} as JSON to FILE (- or no FILE: standard output)",
    )


def add_device_option(parser: argparse.ArgumentParser) -> None:
    """``--device FILE``: the prosthesis as a measured device, a TOML file of one ``[device]`` table
    (:class:`prosthesis_sym.parameters.DeviceParams`), used as the ``[device]`` of ``--params``."""
    parser.add_argument(
        "--device",
        default=None,
        metavar="FILE",
        help="the prosthesis as a measured device: a TOML file of one [device] table (- reads standard input); "
        "the leg is the device's shank on the subject's residual thigh, the damper the device's",
    )


def add_format_option(parser: argparse.ArgumentParser, where: str = "--plot") -> None:
    """``--format {png,svg,pdf}``: the file format of the figures the command writes (default png).

    ``where`` names the option whose folder receives them (``--plot``; the sweep's ``--out``).
    """
    from ..figures import DEFAULT_FORMAT, FORMATS

    parser.add_argument(
        "--format",
        choices=FORMATS,
        default=None,
        dest="figure_format",
        help=f"file format of the figures written to {where} (default {DEFAULT_FORMAT})",
    )


def figure_format(
    args: argparse.Namespace, writes_figures: bool, why_not: str = "needs --plot DIR: without it no figure is written"
) -> str:
    """The checked ``--format``: its value, or png; an :class:`InputError` when no figure would be written.

    A ``--format`` without ``--plot`` (or with the sweep's ``--no-figures``) would be ignored in
    silence: a user who asked for PDFs and got nothing should hear why.
    """
    from ..figures import DEFAULT_FORMAT

    if args.figure_format is not None and not writes_figures:
        raise InputError(f"--format {args.figure_format} {why_not}")
    return args.figure_format or DEFAULT_FORMAT


def progress_stream(force: bool = False):
    """Where a command draws its progress bar: stderr when it is a terminal (or ``force``, ``--progress``), else None."""
    return sys.stderr if force or sys.stderr.isatty() else None


def given_options(args, table) -> list[str]:
    """The flags of ``table`` (``(attribute, flag)`` pairs) given on the command line: an attribute that is neither
    None (an option's default) nor False (a switch's). A value 0 counts as given (``not in (None, False)`` would
    miss it: ``0 == False``), as ``--fault-at 0`` or ``--train-seed 0`` are."""
    given = []
    for attr, flag in table:
        value = getattr(args, attr, None)
        if value is not None and value is not False:
            given.append(flag)
    return given


def json_target(value: str | None) -> Path | str | None:
    """The checked ``--json`` value: None (not asked), :data:`STDOUT`, or a writable file path.

    Raises
    ------
    InputError
        For an empty name, a folder, a path under a file or a read-only folder.
    """
    from .. import validate

    if value is None or value == STDOUT:
        return value
    return validate.output_file("--json", value)


def claim_figures(plot, files, fmt: str, option: str = "--plot") -> None:
    """Claim, before the work, the figures the folder ``plot`` of ``option`` will hold: ``files`` (each ``NAME.png``
    or ``NAME``, as the figure modules list them) under the names :func:`prosthesis_sym.figures.save_figure` gives
    them in the format ``fmt``. No other output of the command may be one (``--json p/step.png`` would be found
    only when both are written, after the work). Nothing without the folder (None)."""
    from ..figures import figure_path
    from ..validate import claim_files

    if plot is not None:
        claim_files(option, plot, [figure_path(f"{Path(name).stem}.png", fmt).name for name in files])


def report_written(path, where: str | logging.Logger = "stderr") -> None:
    """Say ``wrote PATH`` once the command's files have landed (:func:`prosthesis_sym.files.when_landed`), never
    for a set that fails: on standard error (``"stderr"``), standard output (``"stdout"``) or at INFO on the
    logger ``where`` (shown with ``--verbose``)."""
    from ..files import when_landed
    from ..validate import quote

    line = f"wrote {quote(path)}"
    if isinstance(where, logging.Logger):
        when_landed(lambda: where.info("%s", line))
    elif where in ("stderr", "stdout"):
        when_landed(lambda: print(line, file=getattr(sys, where)))
    else:
        raise ValueError(f"report_written: unknown stream {where!r}")


def emit_json(target, text: str) -> None:
    """Write ``text`` (one JSON document, newline added if missing) to standard output or atomically to a file."""
    from ..files import write_atomic

    if not text.endswith("\n"):
        text += "\n"
    if target == STDOUT:
        sys.stdout.write(text)
    else:
        write_atomic(target, text)
        report_written(target, logging.getLogger(__name__))


def add_global_options(parser: argparse.ArgumentParser, top: bool = True) -> argparse.ArgumentParser:
    """``-v/--verbose`` on ``parser`` and on every sub-command under it, so that it may follow the sub-command.

    On the sub-commands the option's default is suppressed: ``prosthesis-sym -v
    sweep`` and ``prosthesis-sym sweep -v`` both set ``verbose``, and a
    sub-command without ``-v`` does not reset the value given before it.
    """
    default = False if top else argparse.SUPPRESS
    parser.add_argument("-v", "--verbose", action="store_true", default=default, help="log progress to stderr")
    for action in parser._actions:  # argparse has no public API to walk its sub-commands
        if isinstance(action, argparse._SubParsersAction):
            for child in set(action.choices.values()):
                add_global_options(child, top=False)
    return parser


def build_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="prosthesis-sym", description="Symbolic-to-numeric models of an MR-damped transfemoral prosthesis."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    add_global_options(parser)
    ascii_numbers(parser)
    return parser


def ascii_numbers(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make every ``type=float`` / ``type=int`` option of ``parser`` and its sub-commands ASCII-only.

    Python's ``float`` and ``int`` accept digits of every script (``float("١")``
    is 1.0); a command line value must be what its reader sees. One policy for
    every command, present and future: ``float`` becomes
    :func:`~prosthesis_sym.validate.ascii_real` (NaN and infinities still reach
    the command's own range check, which names the option) and ``int``
    :func:`~prosthesis_sym.validate.ascii_int`.
    """
    from .. import validate

    replacement = {float: validate.ascii_real, int: validate.ascii_int}
    for action in parser._actions:  # argparse has no public API to walk its options
        if action.type in replacement:
            action.type = replacement[action.type]
        if isinstance(action, argparse._SubParsersAction):
            for child in set(action.choices.values()):
                ascii_numbers(child)
    return parser


LINEAR_ALGEBRA_THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
"""What the command line sets in its own environment when the user has not (:func:`main`): one thread for OpenMP
(CasADi's bundled OpenBLAS and MUMPS under IPOPT) and for numpy's OpenBLAS. The toolkit's matrices are small; a second thread
only spins beside the work (``identify --profile`` on the default record: 12.5 s of CPU on two cores against
6.7 s on one, the same wall time). Read when each library loads, which is after this."""


def one_linear_algebra_thread() -> None:
    """Set :data:`LINEAR_ALGEBRA_THREADS` in this process's environment, each unless already set: called first by
    every program's ``main`` (the console script's, ``scripts/design_pi.py``'s), before numpy or CasADi loads."""
    for name, value in LINEAR_ALGEBRA_THREADS.items():
        os.environ.setdefault(name, value)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status (:func:`~.process.run_program`)."""
    from .process import run_program

    one_linear_algebra_thread()

    parser: argparse.ArgumentParser | None = None

    def parse():
        nonlocal parser
        parser = build_parser()
        args = parser.parse_args(argv)
        logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
        return args

    def command(args):
        assert parser is not None, "run_program parses (and so builds the parser) before it runs the command"
        return run_command(parser.prog, lambda: args.func(args))

    return run_program("prosthesis-sym", parse, command)


if __name__ == "__main__":
    sys.exit(main())
