"""The one exception type users see.

Every failure the program can explain (bad input, unsupported file, a scene the
equation cannot solve) raises :class:`RadiosityError` with a one-line message;
the command line prints that line and exits 1, never a traceback.
"""


class RadiosityError(Exception):
    """A failure with a message meant for the user."""


class SceneError(RadiosityError):
    """The scene is malformed: bad geometry, bad material, or nothing to light."""


class ArgumentError(RadiosityError, TypeError):
    """A Python API argument of the wrong type (a TypeError too, as Python's own would be)."""


def type_name(value) -> str:
    """``value``'s type, for a message: ``'int'``, ``'NoneType'``."""
    return type(value).__name__
