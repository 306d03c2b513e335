"""Errors the toolkit raises for input a user can correct.

Every such error derives from :class:`InputError`; the command line turns it
into one line on stderr and exit status 2, never a traceback.
"""

__all__ = ["InputError", "ParameterError", "SpecificationError"]


class InputError(ValueError):
    """A value supplied by the user is unusable; the message says which and why."""


class ParameterError(InputError):
    """A physical parameter or parameter file is invalid (non-physical, unknown key, missing file)."""


class SpecificationError(InputError):
    """A design or simulation specification cannot be met by construction (e.g. OV outside (0, 100))."""
