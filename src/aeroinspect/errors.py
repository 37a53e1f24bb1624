"""Exceptions for bad input.

Every error a user can cause (a missing file, a corrupt image, a bad parameter) raises a
subclass of :class:`AeroinspectError` whose message says what is wrong and what to do. The
CLI turns it into one line on stderr and exit status 2.
"""


class AeroinspectError(Exception):
    """Base class of every user-facing error."""


class InvalidImageError(AeroinspectError, ValueError):
    """An array is not an image the function accepts (dtype, shape, emptiness)."""


class InputError(AeroinspectError):
    """A file or folder given as input is missing, unreadable or of the wrong kind."""


class ConfigError(AeroinspectError, ValueError):
    """A configuration value or parameter override is unknown or malformed."""
