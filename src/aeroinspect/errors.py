"""Exceptions for bad input.

Every error a user can cause (a missing file, a corrupt image, a bad parameter) raises a
subclass of :class:`AeroinspectError` whose message says what is wrong and what to do. The
CLI turns it into one line on stderr and exit status 2.
"""

from pathlib import Path


class AeroinspectError(Exception):
    """Base class of every user-facing error."""


class InvalidImageError(AeroinspectError, ValueError):
    """An array is not an image the function accepts (dtype, shape, emptiness)."""


class InputError(AeroinspectError):
    """A file or folder given as input is missing, unreadable or of the wrong kind."""


class ConfigError(AeroinspectError, ValueError):
    """A configuration value or parameter override is unknown or malformed."""


def read_text(path: Path) -> str:
    """The text of an input file, or :class:`InputError` naming it: missing, a folder,
    unreadable, or not UTF-8 text (every text format we read is ASCII or UTF-8)."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: a folder, expected a file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror})") from None
