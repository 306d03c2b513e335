"""Errors the toolkit raises for input a user can correct.

Every such error derives from :class:`InputError`; the command line turns it
into one line on stderr and exit status 2, never a traceback. A result that
cannot be reported (:class:`ResultError`, e.g. one that came out NaN) is one
line and exit status 1, like a missing ``generated/``.
"""

__all__ = ["InputError", "ParameterError", "SpecificationError", "ResultError"]


class InputError(ValueError):
    """A value supplied by the user is unusable; the message says which and why."""


class ParameterError(InputError):
    """A physical parameter or parameter file is invalid (non-physical, unknown key, missing file)."""


class SpecificationError(InputError):
    """A design or simulation specification cannot be met by construction (e.g. OV outside (0, 100))."""


class ResultError(RuntimeError):
    """A computation produced a result that must not be reported (non-finite); the message says which."""
