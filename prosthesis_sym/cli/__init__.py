"""The ``prosthesis-sym`` command line.

Each sub-command lives in its own module of this package, which defines
``register(subparsers)``; this module only dispatches and turns user errors
into one line on stderr with exit status 2 (argparse's own usage errors
included), never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Callable, Sequence

from ..errors import InputError

__all__ = ["main", "OneLineParser", "run_command", "COMMAND_MODULES"]

COMMAND_MODULES = ("show", "generate", "simulate", "damper", "sweep")
"""Modules of this package that define sub-commands, in the order of ``--help``."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, exit status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse's API
        self.exit(2, f"{self.prog}: error: {message}\n")


def run_command(prog: str, func: Callable[[], int | None]) -> int:
    """Run ``func``; user errors become one line on stderr.

    An :class:`InputError` (bad parameters, specifications, options) gives
    status 2; a missing ``generated/`` or a failing C compiler gives status 1,
    with the first line of the reason (the compiler's full stderr goes to the
    log at ``--verbose``).
    """
    from ..runtime.functions import CompilerError, GeneratedFilesMissing

    try:
        return int(func() or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except (GeneratedFilesMissing, CompilerError) as exc:
        first, _, rest = str(exc).partition("\n")
        if rest:
            logging.getLogger(__name__).info("%s", rest)
        print(f"{prog}: error: {first}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return 0


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="prosthesis-sym",
                           description="Symbolic-to-numeric models of an MR-damped transfemoral prosthesis.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    return run_command(parser.prog, lambda: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
