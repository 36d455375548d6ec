"""Exceptions and warnings of mesg.

Each exception subclasses the built-in it refines, so callers that already catch
``ValueError`` or ``OSError`` keep working (the pattern of ``control/exception.py``).
Messages name the parameter, file or line, the bad value, and what is allowed; the
command line prints them as one line.
"""

from __future__ import annotations


class MesgError(Exception):
    """Base class of every error raised on purpose by mesg."""


class ParameterError(MesgError, ValueError):
    """A parameter file or value is invalid (unknown key, wrong type, out of range)."""


class ParameterFileError(ParameterError):
    """A parameter file cannot be read or parsed (missing, unreadable, TOML syntax)."""


class ConfigurationError(MesgError, ValueError):
    """A loop configuration or analysis option is invalid or inconsistent."""


class DesignError(MesgError, ValueError):
    """The controller design procedure cannot meet its specifications."""


class MesgWarning(UserWarning):
    """A legal but physically odd value, or a result the user should look at."""


class OutputError(MesgError, OSError):
    """An output file cannot be written (missing folder, permissions)."""


class MeasuredDataError(MesgError, ValueError):
    """An analyzer or measurement file is missing, truncated, corrupt or not an FRF."""


class ExportError(MesgError, ValueError):
    """Exported DSP code cannot be read, built or used (a folder that is not the output
    of ``mesg export``, a compiler error, a DSP for another sample rate)."""


class ResourceError(MesgError, MemoryError):
    """A job would need more memory than the limit allows, estimated before it runs
    (:func:`mesg.resources.require_within`); nothing was computed or written.

    Attributes
    ----------
    estimate : mesg.resources.MemoryEstimate or None
    limit : int or None
        The limit it exceeds, bytes.
    """

    def __init__(self, message: str, *, estimate=None, limit: int | None = None) -> None:
        super().__init__(message)
        self.estimate = estimate
        self.limit = limit


class NonFiniteResultError(MesgError, ArithmeticError):
    """A computed result holds NaN or infinity (an overflow, an underflow to 0 that was
    divided by, a singular solve): it is refused, never printed or written
    (:func:`mesg.finite.require_finite`)."""


class ArgumentTypeError(MesgError, TypeError):
    """An argument of a public function has the wrong type (None for a loop, a number
    for a waveform, complex frequencies)."""


class NotFoundError(MesgError, KeyError):
    """A name asked for is not there (a claim id, a loop of the reproduction); the
    message lists what is."""

    def __str__(self) -> str:  # KeyError's str() would quote the message
        return str(self.args[0]) if self.args else ""
